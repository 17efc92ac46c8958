// Streaming IDM inference (the paper's Algorithm 1 as the reference inference.py runs it, idm.md §3)
// over any InferenceModel, and the pseudo-label output.
//
//   screens (20 Hz grid) --> FIFO window of whole events --> generate per gap --> decode, unwrap,
//   stop test --> append re-encoded event --> ... --> consistency checks --> OWAMcap
//
// Cache modes (how the model's context follows the window; docs/idm-inference.md):
//   Recompute  prefill the whole window before every generation step (the reference's cost)
//   Exact      prefill only after a trim changed the window's start (positions restart at 0 as in
//              the reference); otherwise append; the same tokens as Recompute
//   Fast       after a trim, evict the dropped tokens from the cache (positions keep growing); a
//              re-prefill only when the model's max_positions would be passed
//   Chunked    trims drop whole events down to max_context - trim_chunk tokens, then prefill: fewer
//              prefills, a window that is sometimes shorter than the reference's
#pragma once

#include "data/event.hpp"
#include "data/factorized.hpp"
#include "idm/inference_model.hpp"

#include <array>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <random>
#include <string>
#include <vector>

namespace d2e::idm {

enum class CacheMode : uint8_t { Exact, Fast, Chunked, Recompute };
const char* to_string(CacheMode m);
CacheMode parse_cache_mode(const std::string& s);  // throws std::invalid_argument

struct DecodeSettings {
  double temperature = 0;  // 0: greedy (argmax, first maximum)
  double top_p = 1.0;
  uint64_t seed = 0;
};

struct LabelConfig {
  // The window in tokens; 0: the model's training sequence length (InferenceModel::training_seq_len),
  // else (unknown, or reference_compat) 2048, the reference's.
  size_t max_context_tokens = 0;
  int max_new_tokens = 21;        // >= 21 so that a scroll event (21 tokens) fits
  bool reference_compat = false;  // 20 new tokens and the first frame (t = 0) dropped, as inference.py
  // Constrained decoding (docs/idm-inference.md "Constrained decoding"): each generated token is
  // chosen among those the event grammar allows next, a timestamp only among the values that fall
  // inside the gap (after the last event, at or before the next screen), and "action or <SCREEN>"
  // is decided on p(any action) = p(<KEYBOARD>) + p(<MOUSE>) against p(<SCREEN>). Off: the reference's
  // plain argmax with the time stop (also with reference_compat).
  bool constrained = true;
  // At most this many actions per gap (a model that keeps emitting events at the same time would
  // otherwise never leave a gap once the time stop cannot fire); 0: no limit. Human play has 1-4
  // events per 50 ms gap after Stage 1 (mouse moves aggregated at 20 Hz); an untrained model that
  // always prefers actions costs up to 8 x 21 generated tokens per gap.
  size_t max_actions_per_gap = 8;
  // Mouse deltas by their mean (docs/idm-inference.md "Mouse deltas by their mean"): each axis's value is
  // p(+) E[|v| | +] - p(-) E[|v| | -], each magnitude the sum of its digits' expected values along the greedy
  // digits, rounded; greedy (off) takes the sign and every digit by argmax, whose value is 0 whenever the model is
  // unsure of the sign (<SIGN_PLUS> also carries every zero). Needs constrained greedy decoding and a cached mode.
  bool mean_mouse_deltas = false;
  // Added to <KEYBOARD>'s logit where constrained greedy decoding decides an action's type (docs/idm-inference.md
  // "Key bias"): a model that puts less mass on key events than the player's rate of them never emits one; > 0
  // makes keys likelier, both against <MOUSE> and against <SCREEN>. 0: the model's own odds.
  double key_bias = 0;
  // A blind model (InferenceModel::blind_mouse_history) under constrained greedy decoding: feed a mouse event's ten
  // <pad> deltas in one call (InferenceModel::append_each) instead of one call per token. The labels are the same
  // up to float rounding (the batched forward pass sums in another order); off only to compare.
  bool batch_blind_deltas = true;
  CacheMode mode = CacheMode::Exact;
  size_t trim_chunk = 512;  // Chunked mode
  DecodeSettings decoding;
  double screen_hz = 20;
  double max_duration_s = 0;      // 0: whole input
  std::optional<int64_t> tau_ns;  // override of the model's tau (only for experiments)
  size_t prefix_tokens = 2048;    // few-shot prefix budget
  // Segment-parallel labeling of one input (label_segments; docs/idm-inference.md "Segments"):
  unsigned segments = 1;          // 1: one sequential run (the output is exactly Labeler::run's)
  double segment_overlap_s = -1;  // warm-up before each segment but the first; < 0: auto (the window's span)
  int threads = 0;                // intra-op threads of all segments together (0: hardware concurrency)
};

// Throws std::invalid_argument (one line) for settings that cannot run together: mean mouse deltas outside
// constrained greedy cached decoding. The Labeler checks it; owl checks it before loading a model.
void check_label_config(const LabelConfig& c);

// One screen event of the input: its timestamp (ns, on the output's time axis) and the frame.
struct ScreenInput {
  int64_t timestamp_ns = 0;
  int64_t pts_ns = 0;
  uint32_t uri_index = 0;  // into LabelInput::uris
};

// Delivers frames as RGB24 image_size x image_size (resized by the source).
class FrameSource {
 public:
  virtual ~FrameSource() = default;
  // Frame of screens[i]; i increases by one per call. A frame that cannot be decoded comes back black
  // (and is counted in failed()).
  virtual std::vector<uint8_t> next_frame(size_t i) = 0;
  virtual size_t failed() const { return 0; }
  // An independent source over the same frames (its own decoders), for another labeling thread;
  // nullptr when not supported.
  virtual std::unique_ptr<FrameSource> clone() const { return nullptr; }
};

struct LabelInput {
  std::string path;               // the input file (video or .mcap)
  std::vector<std::string> uris;  // absolute video paths the screens refer to
  std::vector<ScreenInput> screens;
  std::unique_ptr<FrameSource> frames;
  double duration_s = 0;  // media time covered
};

// Screens on a screen_hz grid from a video file (any container/codec FFmpeg reads): frame i at
// t = i / screen_hz (t from 0), pts = first frame pts + t, played-at selection; reference_compat
// drops i = 0. Throws with the file named for an unreadable or empty video.
LabelInput open_video_input(const std::string& path, int image_size, const LabelConfig& cfg);
// Screens of an OWAMcap recording's `screen` topic (input topics are ignored), dropped to screen_hz
// by Stage 1's rule (a frame is kept when >= data::screen_min_gap_ns(screen_hz) after the previous
// kept one, so labeling sees the spacing training saw; the first is kept), or with reference_compat
// the reference's (>= 1/screen_hz, and the first only when >= 1/screen_hz after t = 0). Throws when
// there is no screen topic.
LabelInput open_mcap_input(const std::string& path, int image_size, const LabelConfig& cfg);
// Either of the above by file content (.mcap magic or extension).
LabelInput open_input(const std::string& path, int image_size, const LabelConfig& cfg);

// A few-shot prefix: ground-truth events (screens with frames, actions) to fill the window with.
struct PrefixInput {
  std::vector<data::Event> events;           // NEP-tau order, timestamps in the model's token convention
  std::vector<std::vector<uint8_t>> frames;  // one per screen event, in order
};
// Reads GT.mcap (Stage 1 at 20 Hz, whole file), keeps the first events up to `tokens` tokens (whole
// events) after NEP-tau ordering, and loads their frames.
PrefixInput load_prefix(const std::string& mcap_path, InferenceModel& model, const data::FactorizedIds& ids,
                        size_t tokens);

struct ConsistencyReport {
  uint64_t release_without_press = 0;   // dropped
  uint64_t keys_never_released = 0;     // release added at the end
  uint64_t button_up_without_down = 0;  // bit cleared (event dropped when nothing is left)
  uint64_t buttons_never_released = 0;  // release added at the end
  uint64_t bad_vk = 0;                  // vk 0 or 255: dropped
  uint64_t scroll_fixed = 0;            // wheel data without a wheel flag or a flag without data: fixed
  uint64_t emptied_dropped = 0;         // mouse events with nothing left after a fix: dropped
  uint64_t total() const {
    return release_without_press + keys_never_released + button_up_without_down + buttons_never_released + bad_vk +
           scroll_fixed + emptied_dropped;
  }
};

// Rules of docs/idm-inference.md "Consistency checks"; events must be sorted by time; end_ns is where
// missing releases are added.
ConsistencyReport check_consistency(std::vector<data::Event>& actions, int64_t end_ns);

struct LabelStats {
  uint64_t screens = 0, actions = 0, gaps = 0;
  uint64_t stop_decode = 0, stop_time = 0, stop_token_limit = 0, reencoded_differs = 0;
  // Constrained decoding: type steps where p(any action) chose an action over <SCREEN> although
  // <SCREEN> alone was the argmax, and gaps where no timestamp fits (the gap is then closed).
  uint64_t action_by_mass = 0, no_time_left = 0, stop_action_limit = 0;
  uint64_t mean_deltas = 0;  // mouse axes decoded by their mean (LabelConfig::mean_mouse_deltas)
  uint64_t generated_tokens = 0;
  uint64_t prefills = 0, prefill_tokens = 0, appended_tokens = 0, evictions = 0;
  uint64_t frames_encoded = 0, frames_failed = 0;
  // Segment-parallel runs: screens labeled only as warm-up, and the actions generated there (discarded).
  // The other work counters (gaps, tokens, prefills, frames_encoded, ...) include the warm-ups.
  uint64_t segments = 1, warmup_screens = 0, warmup_actions = 0;
  double wall_s = 0, media_s = 0;
  double realtime_factor() const { return wall_s > 0 ? media_s / wall_s : 0; }
};

struct LabelOutput {
  std::vector<data::Event> screens;              // as appended (uri_index/pts_ns from the input)
  std::vector<data::Event> actions;              // output time (tau subtracted), sorted, after checks
  std::vector<std::vector<int32_t>> gap_tokens;  // optional trace: raw generated tokens per step
  // With the trace, per step: the model's p(<KEYBOARD>), p(<MOUSE>), p(<SCREEN>) where the step chose its type (after
  // <EVENT_START>, before any --key-bias), over the whole vocabulary; NaN where the step ended before that choice.
  std::vector<std::array<float, 3>> gap_type_probs;
  ConsistencyReport checks;
  LabelStats stats;
  int64_t tau_ns = 0;
};

// Observes the loop (tests, progress).
struct LabelHooks {
  std::function<void(size_t screen_index, size_t screens)> on_screen;
  bool trace_tokens = false;  // fill LabelOutput::gap_tokens
};

class Labeler {
 public:
  Labeler(InferenceModel& model, LabelConfig config);
  const data::FactorizedIds& ids() const { return *ids_; }
  int64_t tau_ns() const { return tau_; }
  // The configuration in force (the window resolved from the model's training length when 0).
  const LabelConfig& config() const { return cfg_; }

  // Runs Algorithm 1 over the input's screens. `prefix` (optional) is fed into the window first.
  LabelOutput run(LabelInput& input, const PrefixInput* prefix = nullptr, const LabelHooks& hooks = {});

  // One segment: Algorithm 1 over screens [first, end) read from `frames`, keeping the screens and the
  // actions of the gaps before screens >= keep_from (the gap before screen i is generated after
  // screen i - 1); what comes before keep_from is warm-up. Actions are in output time, in generation
  // order, before the consistency checks. The prefix is re-timed before screens[first].
  struct RangeOutput {
    std::vector<data::Event> screens, actions;
    std::vector<std::vector<int32_t>> gap_tokens;      // with trace: the steps of the kept gaps
    std::vector<std::array<float, 3>> gap_type_probs;  // with trace: LabelOutput::gap_type_probs of those steps
    LabelStats stats;
  };
  RangeOutput run_range(const LabelInput& input, FrameSource& frames, size_t first, size_t keep_from, size_t end,
                        const PrefixInput* prefix, const std::function<void(size_t screen_index)>& on_screen,
                        bool trace_tokens);

 private:
  struct WindowEvent {
    std::vector<int32_t> tokens;
    std::shared_ptr<const FrameFeatures> frame;  // screens only
  };
  InferenceModel& model_;
  LabelConfig cfg_;
  std::unique_ptr<data::FactorizedIds> ids_;
  int64_t tau_ = 0;
  bool add_tau_back_ = false;
  bool blind_ = false;  // model_.blind_mouse_history(): mouse deltas enter the model as <pad>
  // With blind_: whether token i of a mouse event's encoding is a delta token (data::kMouseDeltaBegin..End),
  // which the model reads as <pad>; and an event's encoding as the model reads it.
  bool blind_at(const std::vector<int32_t>& event_tokens, size_t i) const;
  std::vector<int32_t> blinded(std::vector<int32_t> event_tokens) const;
  std::vector<WindowEvent> window_;  // FIFO (front erased on trim)
  size_t window_tokens_ = 0;
  size_t model_len_ = 0;        // tokens in the model's context
  size_t model_positions_ = 0;  // next position (fast mode)
  bool model_synced_ = false;   // model context == window
  LabelStats* stats_ = nullptr;
  std::mt19937_64 rng_;

  void push_event(WindowEvent ev);  // append + trim
  std::vector<float> sync_for_generation();
  int32_t pick(const std::vector<float>& logits);
  // Constrained decoding: the ids the event grammar allows after `gen` (the tokens of the event so
  // far), timestamps restricted to `valid_time` (by 3-digit value).
  struct GrammarIds {
    int32_t start = -1, end = -1, kbd = -1, mouse = -1, screen = -1, press = -1, release = -1, plus = -1, minus = -1;
    int32_t digit[10] = {}, mb[16] = {}, vk[256] = {};
  };
  GrammarIds g_;
  bool constrained_ = false;
  void allowed_next(const std::vector<int32_t>& gen, const std::vector<bool>& valid_time,
                    std::vector<int32_t>& out) const;
  int32_t pick_among(const std::vector<float>& logits, const std::vector<int32_t>& allowed);
  std::vector<std::shared_ptr<const FrameFeatures>> window_frames() const;
  std::vector<int32_t> window_token_list() const;
};

// Segment-parallel labeling (docs/idm-inference.md "Segments").
//
// The screens are split into cfg.segments consecutive ranges of equal size; segment k > 0 starts its
// loop at a warm-up screen before its range (cfg.segment_overlap_s earlier, at least one screen; auto:
// as many screens as a window holds without actions), and only the gaps from its range on are kept.
// Each segment runs on its own thread with its own model session (InferenceModel::new_session) and
// frame source (FrameSource::clone), with cfg.threads / segments intra-op threads. The kept screens
// and actions are concatenated in time order and the consistency checks run once over the whole, as
// for one sequential run. segments <= 1 is exactly Labeler::run.
struct Segment {
  size_t warmup_begin = 0, begin = 0, end = 0;  // screen indices: loop from warmup_begin, keep [begin, end)
};
std::vector<Segment> plan_segments(const std::vector<ScreenInput>& screens, unsigned segments, int64_t warmup_ns);
// The auto warm-up: the time a window of screen events only spans (ceil(window / screen tokens) frames).
int64_t auto_segment_overlap_ns(const data::FactorizedIds& ids, const LabelConfig& cfg);
// The warm-up used for cfg (explicit or auto), in ns.
int64_t segment_overlap_ns(const data::FactorizedIds& ids, const LabelConfig& cfg);
LabelOutput label_segments(InferenceModel& model, const LabelConfig& cfg, LabelInput& input,
                           const PrefixInput* prefix = nullptr, const LabelHooks& hooks = {});

// Unwrapping state of §3.6 (R = 10 s).
struct Unwrapper {
  int64_t bias = 0, last = 0;
  void input(int64_t ts) {
    bias = ts - (ts % data::kTimestampRangeNs);
    last = ts;
  }
  // Dry run for a decoded timestamp d (in [0, R)): the absolute time it would get.
  int64_t peek(int64_t d, int64_t* new_bias = nullptr) const {
    const int64_t R = data::kTimestampRangeNs;
    int64_t b = bias;
    d %= R;
    if (last % R > d) b += R;
    if (new_bias) *new_bias = b;
    return d + b;
  }
  void accept(int64_t d) {
    int64_t b;
    last = peek(d, &b);
    bias = b;
  }
};

// Writes the pseudo-labels as OWAMcap (atomically: OUT.tmp then rename). Screen uris are written
// relative to the output's folder when the video lies under it (or beside it), else absolute.
struct OutputMetadata {
  std::map<std::string, std::string> values;
};
void write_label_mcap(const std::string& out_path, const LabelInput& input, const LabelOutput& out,
                      const OutputMetadata& meta);

}  // namespace d2e::idm
