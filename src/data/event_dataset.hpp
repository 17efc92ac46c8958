// Event dataset (Stage 1 output, format "d2e-events/1"): built by `owl data events`, read by
// `owl data fsl`.
//
//   DIR/meta.json           {"format":"d2e-events/1","stage":"event","mcap_root_directory":"/abs/root",
//                            "num_episodes":n,"splits":{"train":a,"test":b},"config":{...},
//                            "shard":{"index":i,"count":N} or null}     written last
//   DIR/episodes.jsonl      one line per recording, sorted by path:
//                            {"path":"sub/a.mcap","split":"train","intervals":[[s,e],..],"kept_ns":..,
//                             "messages":{topic:n},"ignored_topics":{topic:n},
//                             "events":{"keyboard":..,"mouse/raw":..,"screen":..},
//                             "bad":{"unsupported":..,"out_of_range":..,"missing_media":..},
//                             "bad_examples":[...],"error":"..." (only if the file was skipped)}
//   DIR/train/events.jsonl  the events of the train episodes, DIR/test/events.jsonl the test ones,
//                            in the JSONL event format of data/event.hpp (episode = path relative
//                            to mcap_root_directory; screen uri as in the recording, i.e. relative
//                            to the recording's folder), episodes sorted by path, events by time.
//
// Split: an episode is "test" when hash(seed, path) / 2^64 < test_fraction (SplitMix64 over
// FNV-1a of the path), so the split of an episode depends only on its path and the seed, never
// on which other files are processed: shards split exactly like the whole set.
// Sharding: of the sorted recordings, shard i of N takes those with index % N == i.
// Determinism: files are converted by `threads` workers but written in path order, so the
// output is byte-identical for any thread count, and merging the shards of a run gives the
// unsharded dataset (meta.json differs only in "shard").
#pragma once

#include "data/owa_events.hpp"

#include <functional>
#include <map>
#include <string>
#include <vector>

namespace d2e {
class Progress;
}

namespace d2e::data {

inline constexpr const char* kEventFormat = "d2e-events/1";

struct EventDatasetConfig {
  Stage1Config stage1;
  double test_fraction = 0.0;
  uint64_t seed = 42;
  unsigned threads = 1;
  unsigned shard_index = 0, shard_count = 1;
  bool follow_symlinks = false;  // follow symbolic links to directories (loops are detected and skipped)
  // Splits decided elsewhere (a gameplay corpus' manifest): absolute recording path with symbolic links
  // resolved (fs::weakly_canonical, as find_recordings keeps them) -> "train" or "test". A recording listed here gets
  // that split; the others the hash of test_fraction and seed.
  std::map<std::string, std::string> given_splits;
};

struct Recording {
  std::string path;     // as found
  std::string episode;  // relative to the root
};
// Inputs: .mcap files and directories (searched recursively for *.mcap). Returns the sorted
// recordings and sets `root` to the deepest common folder of them all (absolute).
// Symbolic links to directories are not followed unless follow_symlinks (then a directory
// reached twice, e.g. through a loop, is searched once); each entry left out is described in
// `skipped`. A recording whose path is not valid UTF-8 is an error naming it.
std::vector<Recording> find_recordings(const std::vector<std::string>& inputs, std::string& root,
                                       std::vector<std::string>* skipped = nullptr, bool follow_symlinks = false);

bool is_test_episode(const std::string& episode_path, uint64_t seed, double test_fraction);

struct EventDatasetSummary {
  size_t episodes = 0, train = 0, test = 0, failed = 0;
  Stage1Stats total;
  std::vector<std::string> skipped;  // directory entries not searched (see find_recordings)
};

// Builds DIR. on_episode is called in path order (from the calling thread) for each episode.
// The output directory and files are created (or the error thrown, naming them) before any
// recording is converted; an error in any thread ends the build with that error (workers
// are stopped and joined first), never with std::terminate.
EventDatasetSummary build_event_dataset(const std::vector<std::string>& inputs, const std::string& out_dir,
                                        const EventDatasetConfig& config, d2e::Progress* progress = nullptr,
                                        const std::function<void(const std::string& line)>& on_episode = {});

// Joins shard directories (same config and root) into one dataset. The shards must form one
// complete set (shards 0..N-1 of the same N, each once; an unsharded dataset is shard 0 of 1),
// else the merge is refused before anything is written, naming what is missing or mixed;
// allow_partial merges them anyway and records {"partial":{"shard_count":N,"shards":[...]}} in
// meta.json (shard_count null and shards "I/N" strings for a mixed set).
EventDatasetSummary merge_event_datasets(const std::vector<std::string>& shard_dirs, const std::string& out_dir,
                                         bool allow_partial = false);

// For `owl data fsl`: the events file of a split and the media root of an event dataset dir.
bool is_event_dataset(const std::string& dir);
std::string event_dataset_split_file(const std::string& dir, const std::string& split);
std::string event_dataset_media_root(const std::string& dir);

}  // namespace d2e::data
