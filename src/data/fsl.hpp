// Fixed-sequence-length (FSL) packing with NEP-tau ordering.
//
// For each episode (in the order given; read_events_jsonl sorts them by path) the events are
// packed greedily into sequences of at most seq_len tokens: an event is never split; when the
// next event does not fit, or the episode ends, the sequence is closed and right-padded. An
// event longer than seq_len on its own is skipped and counted (as the reference does).
//
// NEP-tau (next-event prediction with a time shift): action events (keyboard, mouse/raw) are
// ordered as if they happened tau later, i.e. sorted by (timestamp + (action ? tau : 0), original
// position). Their tokens keep the true timestamp; only their position moves. tau = 0 keeps the
// original order. Where the order is taken (NepScope):
//   Episode   (default) over the whole episode, then packed greedily in that order: a sequence is
//             a contiguous run of the episode's NEP-tau order, so the actions of its first tau are
//             in it, as the labeler's window has them.
//   Sequence  inside each packed sequence (the reference fsl_processing.py): events never move
//             across sequences, so the actions of a sequence's first tau move into the previous
//             sequence and every sequence starts with action-free gaps (docs/data-quirks.md).
//
// The result is deterministic: the plan is computed sequentially, and the parallel fill step
// writes each sequence into its own row, so the output does not depend on the thread count.
#pragma once

#include "data/event.hpp"
#include "data/factorized.hpp"
#include "data/vocabulary.hpp"

#include <array>
#include <cstdint>
#include <span>
#include <string>
#include <vector>

namespace d2e {
class Progress;
}

namespace d2e::data {

enum class BadEventPolicy : uint8_t { Error, Skip };
enum class NepScope : uint8_t { Episode, Sequence };
const char* to_string(NepScope s);               // "episode", "sequence"
NepScope parse_nep_scope(const std::string& s);  // throws Error for anything else

struct FslConfig {
  int32_t seq_len = 8192;
  int64_t tau_ns = 100'000'000;  // NEP-tau shift of action events; 0 = no reordering
  NepScope nep_scope = NepScope::Episode;
  bool drop_imageless = false;  // drop sequences without any screen event (see docs/data-quirks.md)
  BadEventPolicy on_bad = BadEventPolicy::Error;
  unsigned threads = 1;
  std::string media_root;  // written to meta.json: the folder episode paths are relative to (frame loader)
};

struct EpisodeStats {
  std::array<uint64_t, kEventKinds> events{};           // packed events per kind
  std::array<uint64_t, kEncodeProblems> skipped_bad{};  // events that cannot be encoded, per problem
  uint64_t skipped_too_long = 0;                        // events longer than seq_len
  uint64_t clamped_events = 0, clamped_values = 0;      // mouse deltas clamped to +-1999
  uint64_t sequences = 0, dropped_imageless = 0;
  uint64_t tokens = 0;  // real (unpadded) tokens
  void operator+=(const EpisodeStats& o);
};

struct PackedSequence {
  uint32_t episode = 0;
  uint32_t first = 0, count = 0;  // range in FslPlan::order
  uint32_t num_tokens = 0;
  uint32_t num_frames = 0;
};

struct FslPlan {
  int32_t seq_len = 0;
  std::vector<PackedSequence> sequences;
  std::vector<uint32_t> order;           // event indices (into the episode's events), NEP-tau order
  std::vector<EpisodeStats> episodes;    // one per input episode
  std::vector<uint32_t> first_sequence;  // per episode: index of its first sequence
  EpisodeStats total;
  std::span<const uint32_t> events_of(const PackedSequence& s) const { return {order.data() + s.first, s.count}; }
};

// Decides every sequence's events and order. Throws InvalidInputError (episode, event index,
// timestamp, reason) for an unencodable event when on_bad == Error.
FslPlan plan_fsl(const std::vector<Episode>& episodes, const FactorizedEncoder& encoder, const FslConfig& config);

// Writes the plan's token ids and attention mask, row-major [sequences x seq_len], padding with
// the vocabulary's pad id. `threads` workers split the rows; the output is identical for any count.
void fill_fsl(const std::vector<Episode>& episodes, const FslPlan& plan, const FactorizedIds& ids, int32_t* tokens,
              uint8_t* mask, unsigned threads = 1);

// The frames of a sequence, in token order.
std::vector<Frame> sequence_frames(const std::vector<Episode>& episodes, const FslPlan& plan, const PackedSequence& s);

// Builds a whole FSL dataset directory (layout in data/fsl_dataset.hpp). Returns the plan's
// totals. Files are written under temporary names and renamed when complete; meta.json last.
struct FslBuildResult {
  EpisodeStats total;
  uint64_t sequences = 0;
  std::vector<EpisodeStats> episodes;  // per input episode
};
FslBuildResult write_fsl_dataset(const std::vector<Episode>& episodes, const FactorizedEncoder& encoder,
                                 const Vocabulary& vocab, const FslConfig& config, const std::string& out_dir,
                                 const std::string& source_description = "", d2e::Progress* progress = nullptr);

}  // namespace d2e::data
