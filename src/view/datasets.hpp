// The JSON behind the directory, comparison, dataset and run views (see server.hpp for routes).
#pragma once

#include "view/paths.hpp"

#include <cstdint>
#include <filesystem>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

namespace d2e::data {
class FslDataset;
}

namespace d2e::view {

// {"path": REL, "entries": [{"name","path","kind","size", ...}]}; kind: "dir", "recording"
// (.mcap: duration_ns, topics, messages, video), "video", "run" (a metrics.jsonl), "fsl" (an FSL
// dataset folder), "events" (an event dataset folder), "file". Entries that lead outside the
// root (symbolic links) are left out; one that cannot be read says so in "error".
std::string list_json(const Root& root, const std::filesystem::path& dir);

// An event dataset folder (`owl data events`): {"path","meta","episodes":[episodes.jsonl lines,
// each with "recording": the episode's .mcap relative to the root, "" when it is not served],
// "truncated"} (at most 10000 episodes, 16 MiB of episodes.jsonl).
std::string event_dataset_json(const Root& root, const std::filesystem::path& dir);

// The .mcap files anywhere under the root (candidates for "compare with…"), sorted, without
// `except`: {"files":[REL...],"truncated"}. Links are not followed, hidden folders are skipped;
// at most max_files files and 200000 entries visited.
std::string label_files_json(const Root& root, const std::filesystem::path& except, size_t max_files = 2000);

// `owl idm eval GT PRED` of one pair: {"gt","pred","metrics": <evaluate.py's JSON>, "start","end"}.
std::string compare_json(const std::string& gt, const std::string& pred, int bin_ms);

// The lines of a metrics.jsonl from byte `offset` on (at most max_bytes, whole lines only):
// {"offset": next offset, "size": file size, "records": [...]}. Polling with the returned offset
// gives a live curve without reading the file again.
std::string run_json(const std::string& path, uint64_t offset, uint64_t max_bytes = 4u << 20);

// FSL datasets, opened once and kept while their files stay the same (device, inode, size and
// mtime; a changed dataset is opened again). Tokens are read from the file for each request,
// never through the mapping, so a file cut short while served is an error answer, not SIGBUS.
class FslCache {
 public:
  // {"meta", "num_sequences", "seq_len"} of the dataset.
  std::string summary_json(const std::string& dir);
  // Sequence i: {"index","episode","num_tokens","num_events","tokens":[[id, "text"]...],"frames":[{uri,pts_ns,
  // "video"}]}; frame videos relative to the root ("" when they cannot be served).
  std::string sequence_json(const Root& root, const std::string& dir, size_t index);

 private:
  struct Entry {
    std::string dir, stamp;
    std::shared_ptr<data::FslDataset> ds;
  };
  std::shared_ptr<data::FslDataset> open(const std::string& dir);
  static std::vector<int32_t> read_tokens(const data::FslDataset& ds, size_t index);
  std::mutex mu_;
  std::vector<Entry> open_;  // at most 4
};

}  // namespace d2e::view
