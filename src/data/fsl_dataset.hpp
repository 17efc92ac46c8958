// On-disk layout of a d2e FSL dataset (format "d2e-fsl/1"), loadable with numpy alone:
//
//   DIR/meta.json            {"format":"d2e-fsl/1","stage":"fsl","num_sequences":N,"seq_len":L,
//                             "pad_token_id":P,"config":{...},"stats":{...},"source":"..."}
//                            written last: a directory without it is incomplete
//   DIR/tokens.npy           int32 [N, L]  token ids, right-padded with pad_token_id
//   DIR/attention_mask.npy   uint8 [N, L]  1 for real tokens, 0 for padding
//   DIR/vocab.json           the Vocabulary (data/vocabulary.hpp): token <-> id, host, pad id
//   DIR/sequences.jsonl      line i describes row i: {"index":i,"episode":E,"num_tokens":n,
//                             "num_events":k,"events":{"keyboard":..,"mouse/raw":..,"screen":..},
//                             "frames":[{"uri":"a.mkv","pts_ns":50000000},...]}
//                            frames in token order: frame j belongs to the j-th image block
//   DIR/episodes.jsonl       line e: {"index":e,"path":"...","first_sequence":s,"num_sequences":m,
//                             "events":{...},"skipped_bad":{...},"skipped_too_long":..,
//                             "clamped_values":..,"clamped_events":..,"tokens":..}
//
// Python:
//   tokens = np.load(f"{d}/tokens.npy", mmap_mode="r"); mask = np.load(f"{d}/attention_mask.npy", mmap_mode="r")
//   seqs = [json.loads(l) for l in open(f"{d}/sequences.jsonl")]
// Frame uris are as given in the event input (for recordings: relative to the episode's
// directory, like OWAMcap MediaRefs); resolve them against the episode path.
#pragma once

#include "data/event.hpp"
#include "data/npy.hpp"
#include "data/vocabulary.hpp"

#include <nlohmann/json.hpp>

#include <cstdint>
#include <span>
#include <string>
#include <vector>

namespace d2e::data {

inline constexpr const char* kFslFormat = "d2e-fsl/1";

struct FslSequenceInfo {
  uint32_t episode = 0;
  uint32_t num_tokens = 0;
  uint32_t num_events = 0;
  std::vector<Frame> frames;
};

// A read-only view of a dataset directory; the token and mask arrays are memory-mapped.
class FslDataset {
 public:
  explicit FslDataset(const std::string& dir);

  size_t size() const { return sequences_.size(); }
  int32_t seq_len() const { return seq_len_; }
  std::span<const int32_t> tokens(size_t i) const { return tokens_.subspan(i * seq_len_, seq_len_); }
  std::span<const uint8_t> mask(size_t i) const { return mask_.subspan(i * seq_len_, seq_len_); }
  const FslSequenceInfo& sequence(size_t i) const { return sequences_.at(i); }
  const std::vector<nlohmann::json>& episodes() const { return episodes_; }
  const nlohmann::json& meta() const { return meta_; }
  const Vocabulary& vocabulary() const { return vocab_; }
  const std::string& dir() const { return dir_; }

 private:
  std::string dir_;
  nlohmann::json meta_;
  Vocabulary vocab_;
  int32_t seq_len_ = 0;
  npy::Array tokens_file_, mask_file_;
  std::span<const int32_t> tokens_;
  std::span<const uint8_t> mask_;
  std::vector<FslSequenceInfo> sequences_;
  std::vector<nlohmann::json> episodes_;
};

// Statistics over a dataset, computed from the arrays themselves (not from meta.json), except
// the clamping and skip counts which only the build can know.
struct FslInspectStats {
  size_t sequences = 0;
  uint64_t tokens = 0, padding = 0;  // real tokens, padding tokens
  uint32_t min_tokens = 0, max_tokens = 0;
  uint64_t events[kEventKinds]{};  // counted from <EVENT_START><TYPE> in the tokens
  uint64_t frames = 0;
  uint32_t min_frames = 0, max_frames = 0;
  uint64_t mismatches = 0;  // sequences whose frame list, mask or token count disagree
  uint64_t clamped_values = 0, clamped_events = 0, skipped_bad = 0, skipped_too_long = 0;
};
FslInspectStats inspect_fsl(const FslDataset& ds);

}  // namespace d2e::data
