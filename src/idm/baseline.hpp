// Non-learned baselines for the IDM's scores (issue 16, item 5; docs/idm.md "Baselines"):
//
//   noop    predicts no action at all: the output holds only the input's screens.
//   motion  the mouse from global image motion: for each pair of consecutive frames on the 20 Hz
//           grid of `owl idm label` (open_input), the global shift (sx, sy) of the picture in
//           source pixels by phase correlation of downscaled, windowed grayscale frames; then one
//           mouse/raw event dx = round(a_x sx + b_x), dy = round(a_y sy + b_y), nothing when the
//           shift is below a threshold or the correlation peak is weak. a, b and the lag between
//           the mouse and the picture are fitted by least squares on ground-truth recordings.
//
// Both write what `owl idm label` writes (write_label_mcap: screen, mouse/raw topics, d2e/idm_label
// metadata), so `owl idm eval GT PRED` scores them. No libtorch.
#pragma once

#include "idm/labeler.hpp"

#include <nlohmann/json.hpp>

#include <complex>
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

namespace d2e::idm {

// ---------------------------------------------------------------------------------------------
// Global motion by phase correlation

// The phase correlation of two n x n grayscale images (n a power of two). prepare() turns an RGB24
// n x n frame into its spectrum (gray, mean removed, Hann window, 2D FFT by FFTW); shift() correlates two.
class PhaseCorrelator {
 public:
  explicit PhaseCorrelator(int n);  // throws std::invalid_argument unless n is a power of two in [8, 2048]
  int size() const { return n_; }

  using Spectrum = std::vector<std::complex<double>>;
  // The part of the frame that is correlated, in pixels of the n x n frame: [x0, x1) x [y0, y1). It is
  // windowed on its own and the rest of the n x n transform is zero.
  struct Rect {
    int x0 = 0, y0 = 0, x1 = 0, y1 = 0;
  };
  Rect full() const { return {0, 0, n_, n_}; }
  Spectrum prepare(const uint8_t* rgb, const Rect& r) const;       // n*n*3 bytes
  Spectrum prepare_gray(const double* gray, const Rect& r) const;  // n*n values
  Spectrum prepare(const uint8_t* rgb) const { return prepare(rgb, full()); }
  Spectrum prepare_gray(const double* gray) const { return prepare_gray(gray, full()); }
  bool is_blank(const Spectrum& s) const { return s.empty(); }  // a flat frame has no spectrum

  struct Shift {
    double dx = 0, dy = 0;  // where `cur` shows what `prev` showed at (0, 0): cur(x) = prev(x - d), in working pixels
    double peak = 0;        // height of the correlation peak (1 for a pure circular shift, ~0 for noise)
    bool valid = false;     // false when either frame is flat
  };
  Shift shift(const Spectrum& prev, const Spectrum& cur) const;

 private:
  int n_;
  std::shared_ptr<void> forward_, inverse_;  // FFTW plans (fftw_plan) of the n x n 2-D transform, shared by copies
  void fft2(std::vector<std::complex<double>>& a, bool inverse) const;  // in place, n x n values (FFTW)
};

// ---------------------------------------------------------------------------------------------
// Motion baseline parameters

// A part of the frame, as fractions of its width and height.
struct MotionRegion {
  double x0 = 0, y0 = 0, x1 = 1, y1 = 1;
  std::string text() const;                         // "x0,y0,x1,y1"
  static MotionRegion parse(const std::string& s);  // throws std::invalid_argument
  PhaseCorrelator::Rect rect(int n) const;
  bool operator==(const MotionRegion&) const = default;
};
// The regions the fit tries when none is given: the whole frame, its centre, and its upper part
// without the bottom (where mouse-look games draw the weapon and the status bar).
std::vector<MotionRegion> default_fit_regions();

struct MotionSettings {
  int size = 128;             // frames are decoded (stretched) at size x size, a power of two
  MotionRegion region;        // the part of the frame that is correlated
  double min_shift_px = 1.0;  // |shift| below this (source pixels): no event
  double min_peak = 0.03;     // weaker correlation peak: no event
};

struct MotionParams {
  MotionSettings settings;
  double a_x = 0, b_x = 0, a_y = 0, b_y = 0;  // dx = round(a_x sx + b_x), dy = round(a_y sy + b_y)
  double lag_ms = 0;  // the picture shows mouse motion this late: the event for frames (i-1, i) goes at
                      // t_i - lag - step/2, the middle of the mouse window (t_{i-1} - lag, t_i - lag]
  // What the fit saw (for the JSON; not needed to predict).
  struct Fit {
    std::vector<std::string> files;
    uint64_t intervals = 0;                      // frame pairs with a valid shift
    uint64_t samples = 0;                        // of them, above the thresholds (the least-squares samples)
    std::optional<double> pearson_x, pearson_y;  // shift against mouse over the least-squares samples
    // the fitted predictions (nothing below the thresholds) against the mouse, over the frame pairs
    // where either moved: what lag and region are chosen by
    std::optional<double> predicted_pearson_x, predicted_pearson_y;
    struct Lag {
      double lag_ms = 0;
      std::optional<double> pearson_x, pearson_y;  // predicted, as above
    };
    std::vector<Lag> lags;  // every lag tried (for the chosen region)
    struct RegionScore {
      MotionRegion region;
      double lag_ms = 0;
      std::optional<double> pearson_x, pearson_y;
    };
    std::vector<RegionScore> regions;  // the best lag of every region tried
  };
  std::optional<Fit> fit;

  nlohmann::json to_json() const;
  // Throws d2e::Error naming `source` for a missing or malformed field.
  static MotionParams from_json(const nlohmann::json& j, const std::string& source);
  static MotionParams load(const std::string& path);  // throws d2e::Error naming the file
  void save(const std::string& path) const;           // throws d2e::Error naming the file
};

// The global shift between each screen and the one before it, in source pixels.
struct IntervalShift {
  size_t index = 0;       // into LabelInput::screens (the later frame); index >= 1
  double sx = 0, sy = 0;  // source pixels
  double peak = 0;
  bool valid = false;  // both frames decoded, not flat, same video
};

// Decodes the input's frames (at settings.size, once each) and correlates consecutive ones. `on_frame`
// is called after each frame (progress). The input must come from open_input(..., settings.size, ...).
std::vector<IntervalShift> estimate_shifts(LabelInput& input, const MotionSettings& settings,
                                           const std::function<void(size_t done, size_t total)>& on_frame = {});
// The same for several regions of the same frames (decoded once): one list per region.
std::vector<std::vector<IntervalShift>> estimate_shifts(LabelInput& input, int size,
                                                        const std::vector<MotionRegion>& regions,
                                                        const std::function<void(size_t, size_t)>& on_frame = {});

// Relative mouse movement (mouse/raw events with button_flags 0 and us_flags 0) of a recording, by
// log_time, summed per time. Throws d2e::Error naming the file when it has none.
struct MouseMove {
  int64_t t = 0;
  int64_t dx = 0, dy = 0;
};
std::vector<MouseMove> read_mouse_moves(const std::string& mcap_path);

// Least-squares fit on ground-truth OWAMcap recordings with video (each: open_mcap_input at settings.size,
// estimate_shifts, read_mouse_moves). Tries lags 0, 25, ..., 250 ms and, when `regions` is not empty,
// each of those regions instead of settings.region; keeps the lag (and region) with the highest
// predicted_pearson_x^2 + predicted_pearson_y^2 (negative correlations count 0). Throws d2e::Error naming the file that
// has no video screens or no mouse moves, or when there are too few samples above the thresholds.
MotionParams fit_motion(const std::vector<std::string>& recordings, const MotionSettings& settings,
                        const LabelConfig& config = {}, bool progress = false,
                        const std::vector<MotionRegion>& regions = {});
// The same fit from already estimated data (one entry per recording).
struct FitData {
  std::string path;
  std::vector<int64_t> screen_ts;  // LabelInput::screens timestamps
  std::vector<IntervalShift> shifts;
  std::vector<MouseMove> moves;
};
MotionParams fit_motion(const std::vector<FitData>& data, const MotionSettings& settings, double screen_hz = 20);

// Predictions.
LabelOutput predict_noop(const LabelInput& input);
LabelOutput predict_motion(const LabelInput& input, const std::vector<IntervalShift>& shifts,
                           const MotionParams& params, double screen_hz = 20);

// ---------------------------------------------------------------------------------------------
// Many inputs (the entry point of `owl idm baseline noop|motion`)

struct BaselineBatchOptions {
  std::vector<std::string> inputs;  // videos, .mcap recordings, directories (as owl idm label)
  std::string output;               // directory, or OUT.mcap for one input (plan_outputs)
  std::string kind = "noop";        // "noop" or "motion"
  MotionParams params;              // motion
  std::string params_source;        // for the metadata ("fit: ..." or the JSON path)
  LabelConfig config;               // screen_hz, max_duration_s
  std::string dump_shifts;          // motion: also write OUT.shifts.csv here (a directory) per input
  bool progress = true;
};
struct BaselineBatchResult {
  size_t written = 0, failed = 0;
  std::vector<std::string> errors;
};
// Every output is written (no skipping of complete ones: a baseline is cheap, and stale outputs of
// other parameters would be wrong). A bad input is reported on stderr and the others go on.
BaselineBatchResult run_baseline_batch(const BaselineBatchOptions& opt);

}  // namespace d2e::idm
