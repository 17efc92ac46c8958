// IDM evaluation: the metrics of the reference evaluate.py (idm.md §4), for one ground-truth /
// prediction pair of OWAMcap files, plus pooling over many pairs.
//
// Per file: aligned time = log_time - (first screen's log_time - its media_ref.pts_ns); the file
// ends at first_pts + (summary end - first screen log_time). Common range [start, end) with
// start = max(first pts), end = min(aligned ends); bins of B ns from start (the last one shorter).
// Events of `screen`, `keyboard`, `mouse/raw` are binned in log-time order; an event at exactly
// `end` stops binning for that file (quirk 17: half-open range).
//
// Reference metrics (same JSON keys, same order as evaluate.py):
//   mouse_move.pearson_x/y   over the bins where either side has a movement (button_flags == 0)
//                            event; < 2 entries or zero variance -> null
//   mouse_move.scale_ratio   over all bins, q = mean|S| / mean|P|; mean|P| = 0 -> null; reported
//                            max(q, 1/q), so q = 0 -> Infinity
//   mouse_button / keyboard  per (label, bin) in the union of both sides' labels: 1 if the counts
//                            are equal; empty bins count as one 1.0 with empty_bins_as_correct
// Extra metrics (own keys, under "extra"): Pearson over all bins (the paper's formula), and scroll
// accuracy: per bin where either side has a wheel event, 1 if the summed signed vertical and
// horizontal wheel deltas both match (empty bins never count).
#pragma once

#include "util/error.hpp"

#include <cstdint>
#include <map>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

namespace d2e::idm {

// A problem with one input file (the message names the file).
struct EvalError : d2e::Error {  // the reason alone
  explicit EvalError(const std::string& what) : d2e::Error(what) {}
};

struct EvalOptions {
  int bin_ms = 50;
  bool empty_bins_as_correct = false;
};

// One file's events on its video pts axis.
struct EvalTrack {
  std::string path;
  int64_t first_pts = 0;    // aligned start
  int64_t end_aligned = 0;  // aligned end
  struct Ev {
    int64_t t = 0;       // aligned time
    uint8_t kind = 0;    // 0 screen, 1 keyboard, 2 mouse/raw
    bool press = false;  // keyboard
    int32_t vk = 0;
    int64_t dx = 0, dy = 0;
    int64_t button_flags = 0;
    int32_t wheel_v = 0, wheel_h = 0;  // signed wheel deltas (mouse/raw)
  };
  std::vector<Ev> events;  // sorted by t
};

// Reads a file (throws EvalError naming it: unreadable, no screen topic, screen without pts,
// absolute raw mouse movement).
EvalTrack load_track(const std::string& path);

// Per-bin sums of one side.
struct BinnedTrack {
  std::vector<int64_t> sx, sy;  // movement sums
  std::vector<uint8_t> moved;   // at least one movement event
  std::vector<std::map<std::string, int>> keys, buttons;
  std::vector<int64_t> wheel_v, wheel_h;
  std::vector<uint8_t> wheeled;
};

// Everything the metrics are computed from; concatenating two of these pools their bins.
struct EvalSamples {
  std::vector<double> px_gt, px_pred, py_gt, py_pred;                 // Pearson lists (moved bins)
  std::vector<double> ax_gt, ax_pred, ay_gt, ay_pred;                 // all bins
  double abs_gt_x = 0, abs_gt_y = 0, abs_pred_x = 0, abs_pred_y = 0;  // sums of |S|, |P| over all bins
  uint64_t bins = 0;
  uint64_t key_hits = 0, key_count = 0, button_hits = 0, button_count = 0, scroll_hits = 0, scroll_count = 0;
  // Acting (any keyboard or mouse event in a bin): bins where the player acted / did not, and of
  // those, the bins where the prediction acted too.
  uint64_t gt_acted = 0, gt_acted_pred_acted = 0, gt_idle = 0, gt_idle_pred_acted = 0;
  void append(const EvalSamples& o);
};

struct EvalMetrics {
  double bin_size_ms = 50;
  bool empty_bins_as_correct = false;
  double duration_sec = 0;
  uint64_t num_bins = 0;
  std::optional<double> pearson_x, pearson_y, scale_ratio_x, scale_ratio_y;  // scale may be +inf
  uint64_t move_samples = 0;
  std::optional<double> button_accuracy;
  uint64_t button_samples = 0;
  std::optional<double> key_accuracy;
  uint64_t key_samples = 0;
  // extra
  std::optional<double> pearson_all_x, pearson_all_y, scroll_accuracy;
  uint64_t scroll_samples = 0;
  // Share of the bins where the player acted in which the prediction acted too, and of the bins
  // where the player did not act in which it did (null without such bins).
  std::optional<double> acts_when_player_acted, acts_when_player_idle;
  uint64_t player_acted_bins = 0, player_idle_bins = 0;
};

struct PairResult {
  EvalMetrics metrics;
  EvalSamples samples;
  int64_t start = 0, end = 0;  // common range (aligned ns)
};

// Scores one pair. Throws EvalError (naming both files) when there is no temporal overlap.
PairResult evaluate_pair(const EvalTrack& gt, const EvalTrack& pred, const EvalOptions& opt);
// A few lines for people: what the player did and what was predicted in the scored range (mouse
// moves, key presses, button and wheel events), each metric with what it means, and why a metric
// is undefined where it is ("no predicted mouse movement: Pearson undefined").
std::string summary_text(const EvalTrack& gt, const EvalTrack& pred, const PairResult& r);
PairResult evaluate_files(const std::string& gt, const std::string& pred, const EvalOptions& opt);

// Metrics of (pooled) samples.
EvalMetrics metrics_from(const EvalSamples& s, const EvalOptions& opt);

// Pearson correlation; nullopt for < 2 entries or zero variance.
std::optional<double> pearson(const std::vector<double>& a, const std::vector<double>& b);
// evaluate.py's scale ratio from mean|S| and mean|P|.
std::optional<double> scale_ratio(double abs_gt, double abs_pred);

// JSON text of one pair's metrics exactly as evaluate.py prints it (indent 2, key order, Python float
// repr, NaN-free, +inf as Infinity), with the extra metrics in an "extra" object at the end (omitted
// with reference_only).
std::string metrics_json(const EvalMetrics& m, bool reference_only = false, int indent = 2, int level = 0);
// Python repr of a float ("50.0", "0.2", "1e-05", "Infinity").
std::string py_float(double v);

// Many pairs.
struct EpisodeResult {
  std::string name, game, gt, pred;
  std::optional<PairResult> result;
  std::string error;  // when result is empty
};

struct BatchSummary {
  EvalMetrics pooled;  // bins of all episodes concatenated
  EvalMetrics mean;    // unweighted mean of per-episode values (null episode values skipped)
  size_t episodes = 0, failed = 0;
};
BatchSummary summarize(const std::vector<const EpisodeResult*>& episodes, const EvalOptions& opt);

// The batch JSON: {"config", "episodes": [{name, game, gt, pred, metrics | error}], "pooled",
// "mean_of_episodes", "games": {game: {"episodes", "pooled", "mean_of_episodes"}}}.
std::string batch_json(const std::vector<EpisodeResult>& eps, const EvalOptions& opt);
// Per-game table (mean of episodes and pooled rows per game, then "all"), Markdown or CSV.
std::string games_table(const std::vector<EpisodeResult>& eps, const EvalOptions& opt, bool csv);

}  // namespace d2e::idm
