#include "idm/baseline.hpp"

#include "idm/label_batch.hpp"
#include "media/video_reader.hpp"
#include "owa/reader.hpp"
#include "util/error.hpp"
#include "util/progress.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fftw3.h>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <numbers>
#include <stdexcept>

#ifndef D2E_VERSION
#define D2E_VERSION "unknown"
#endif

namespace fs = std::filesystem;

namespace d2e::idm {

// ---------------------------------------------------------------------------------------------
// Phase correlation

namespace {
std::mutex& fftw_planner_mutex() {  // FFTW's planner is not thread-safe; executing a plan is
  static std::mutex m;
  return m;
}
std::shared_ptr<void> make_plan(int n, int sign) {
  std::lock_guard lk(fftw_planner_mutex());
  std::vector<fftw_complex> scratch(static_cast<size_t>(n) * n);
  // FFTW_ESTIMATE leaves the scratch untouched; FFTW_UNALIGNED lets fftw_execute_dft take any std::vector.
  fftw_plan p = fftw_plan_dft_2d(n, n, scratch.data(), scratch.data(), sign, FFTW_ESTIMATE | FFTW_UNALIGNED);
  if (!p) throw std::runtime_error(fmt::format("FFTW could not plan a {0} x {0} transform", n));
  return std::shared_ptr<void>(p, [](void* q) {
    std::lock_guard lk2(fftw_planner_mutex());
    fftw_destroy_plan(static_cast<fftw_plan>(q));
  });
}
}  // namespace

PhaseCorrelator::PhaseCorrelator(int n) : n_(n) {
  if (n < 8 || n > 2048 || (n & (n - 1)) != 0)
    throw std::invalid_argument(fmt::format("motion size {}: must be a power of two from 8 to 2048", n));
  forward_ = make_plan(n, FFTW_FORWARD);
  inverse_ = make_plan(n, FFTW_BACKWARD);
}

void PhaseCorrelator::fft2(std::vector<std::complex<double>>& a, bool inverse) const {
  // std::complex<double> and fftw_complex have the same layout (FFTW's documented guarantee). Unnormalised,
  // as the inverse's scale is applied by shift().
  auto* d = reinterpret_cast<fftw_complex*>(a.data());
  fftw_execute_dft(static_cast<fftw_plan>((inverse ? inverse_ : forward_).get()), d, d);
}

PhaseCorrelator::Spectrum PhaseCorrelator::prepare_gray(const double* gray, const Rect& rr) const {
  const size_t n = static_cast<size_t>(n_), nn = n * n;
  Rect r{std::clamp(rr.x0, 0, n_), std::clamp(rr.y0, 0, n_), std::clamp(rr.x1, 0, n_), std::clamp(rr.y1, 0, n_)};
  const int w = r.x1 - r.x0, h = r.y1 - r.y0;
  if (w < 4 || h < 4) return {};
  double mean = 0;
  for (int y = r.y0; y < r.y1; ++y)
    for (int x = r.x0; x < r.x1; ++x) mean += gray[static_cast<size_t>(y) * n + x];
  mean /= static_cast<double>(w) * h;
  double var = 0;
  for (int y = r.y0; y < r.y1; ++y)
    for (int x = r.x0; x < r.x1; ++x) {
      const double d = gray[static_cast<size_t>(y) * n + x] - mean;
      var += d * d;
    }
  var /= static_cast<double>(w) * h;
  if (var < 1e-4) return {};  // flat (black, one colour): no motion can be seen
  auto hann = [](int i, int len) { return 0.5 - 0.5 * std::cos(2 * std::numbers::pi * (i + 0.5) / len); };
  std::vector<double> wx(static_cast<size_t>(w)), wy(static_cast<size_t>(h));
  for (int i = 0; i < w; ++i) wx[i] = hann(i, w);
  for (int i = 0; i < h; ++i) wy[i] = hann(i, h);
  Spectrum s(nn);
  for (int y = r.y0; y < r.y1; ++y)
    for (int x = r.x0; x < r.x1; ++x)
      s[static_cast<size_t>(y) * n + x] = (gray[static_cast<size_t>(y) * n + x] - mean) * wy[y - r.y0] * wx[x - r.x0];
  fft2(s, false);
  return s;
}

PhaseCorrelator::Spectrum PhaseCorrelator::prepare(const uint8_t* rgb, const Rect& r) const {
  const size_t nn = static_cast<size_t>(n_) * static_cast<size_t>(n_);
  std::vector<double> gray(nn);
  for (size_t i = 0; i < nn; ++i) gray[i] = 0.299 * rgb[3 * i] + 0.587 * rgb[3 * i + 1] + 0.114 * rgb[3 * i + 2];
  return prepare_gray(gray.data(), r);
}

PhaseCorrelator::Shift PhaseCorrelator::shift(const Spectrum& prev, const Spectrum& cur) const {
  Shift out;
  const size_t n = static_cast<size_t>(n_), nn = n * n;
  if (prev.size() != nn || cur.size() != nn) return out;
  std::vector<std::complex<double>> r(nn);
  for (size_t i = 0; i < nn; ++i) {
    const auto c = cur[i] * std::conj(prev[i]);
    const double m = std::abs(c);
    r[i] = m > 1e-12 ? c / m : std::complex<double>(0, 0);
  }
  fft2(r, true);
  size_t best = 0;
  for (size_t i = 1; i < nn; ++i)
    if (r[i].real() > r[best].real()) best = i;
  const double scale = 1.0 / static_cast<double>(nn);
  const int bx = static_cast<int>(best % n), by = static_cast<int>(best / n);
  auto val = [&](int x, int y) {
    const int N = n_;
    return r[static_cast<size_t>((y + N) % N) * n + static_cast<size_t>((x + N) % N)].real() * scale;
  };
  // sub-pixel: a parabola through the peak and its two neighbours on each axis
  auto refine = [](double l, double c, double rr) {
    const double d = l - 2 * c + rr;
    if (d >= 0) return 0.0;
    return std::clamp(0.5 * (l - rr) / d, -0.5, 0.5);
  };
  const double c = val(bx, by);
  double fx = bx + refine(val(bx - 1, by), c, val(bx + 1, by));
  double fy = by + refine(val(bx, by - 1), c, val(bx, by + 1));
  if (fx >= n_ / 2.0) fx -= n_;
  if (fy >= n_ / 2.0) fy -= n_;
  out.dx = fx, out.dy = fy, out.peak = c, out.valid = true;
  return out;
}

// ---------------------------------------------------------------------------------------------
// Parameters

std::string MotionRegion::text() const { return fmt::format("{},{},{},{}", x0, y0, x1, y1); }

MotionRegion MotionRegion::parse(const std::string& s) {
  MotionRegion r;
  char c1 = 0, c2 = 0, c3 = 0, extra = 0;
  if (std::sscanf(s.c_str(), "%lf%c%lf%c%lf%c%lf%c", &r.x0, &c1, &r.y0, &c2, &r.x1, &c3, &r.y1, &extra) != 7 ||
      c1 != ',' || c2 != ',' || c3 != ',')
    throw std::invalid_argument("region '" + s + "': expected X0,Y0,X1,Y1 (fractions of the frame, e.g. 0,0,1,0.6)");
  if (!(r.x0 >= 0 && r.y0 >= 0 && r.x1 <= 1 && r.y1 <= 1 && r.x1 - r.x0 >= 0.1 && r.y1 - r.y0 >= 0.1))
    throw std::invalid_argument("region '" + s +
                                "': needs 0 <= X0 < X1 <= 1 and 0 <= Y0 < Y1 <= 1, at least 0.1 of the frame each way");
  return r;
}

PhaseCorrelator::Rect MotionRegion::rect(int n) const {
  auto px = [n](double f) { return static_cast<int>(std::lround(std::clamp(f, 0.0, 1.0) * n)); };
  return {px(x0), px(y0), px(x1), px(y1)};
}

std::vector<MotionRegion> default_fit_regions() {
  return {{0, 0, 1, 1}, {0.1, 0.1, 0.9, 0.9}, {0, 0, 1, 0.6}, {0.15, 0.05, 0.85, 0.6}};
}

namespace {

nlohmann::json opt_num(const std::optional<double>& v) { return v ? nlohmann::json(*v) : nlohmann::json(nullptr); }

double num_field(const nlohmann::json& j, const char* key, const std::string& source, bool required,
                 double fallback = 0) {
  if (!j.contains(key)) {
    if (required) throw d2e::Error(fmt::format("motion parameters: no '{}' field", key), source);
    return fallback;
  }
  const auto& v = j.at(key);
  if (!v.is_number() || !std::isfinite(v.get<double>()))
    throw d2e::Error(fmt::format("motion parameters: '{}' must be a finite number, not {}", key, v.dump()), source);
  return v.get<double>();
}

}  // namespace

nlohmann::json MotionParams::to_json() const {
  nlohmann::json j;
  j["d2e_idm_baseline"] = "motion";
  j["version"] = 1;
  j["size"] = settings.size;
  j["region"] = settings.region.text();
  j["min_shift_px"] = settings.min_shift_px;
  j["min_peak"] = settings.min_peak;
  j["lag_ms"] = lag_ms;
  j["a_x"] = a_x, j["b_x"] = b_x, j["a_y"] = a_y, j["b_y"] = b_y;
  j["formula"] =
      "per pair of consecutive 20 Hz frames with global shift (sx, sy) in source pixels, |shift| >= min_shift_px and "
      "peak >= min_peak: mouse/raw dx = round(a_x*sx + b_x), dy = round(a_y*sy + b_y) at t_frame - lag - step/2";
  if (fit) {
    nlohmann::json f;
    f["files"] = fit->files;
    f["intervals"] = fit->intervals;
    f["samples"] = fit->samples;
    f["pearson_x"] = opt_num(fit->pearson_x);
    f["pearson_y"] = opt_num(fit->pearson_y);
    f["predicted_pearson_x"] = opt_num(fit->predicted_pearson_x);
    f["predicted_pearson_y"] = opt_num(fit->predicted_pearson_y);
    auto lags = nlohmann::json::array();
    for (auto& l : fit->lags)
      lags.push_back({{"lag_ms", l.lag_ms}, {"pearson_x", opt_num(l.pearson_x)}, {"pearson_y", opt_num(l.pearson_y)}});
    f["lags"] = lags;
    auto regs = nlohmann::json::array();
    for (auto& r : fit->regions)
      regs.push_back({{"region", r.region.text()},
                      {"lag_ms", r.lag_ms},
                      {"pearson_x", opt_num(r.pearson_x)},
                      {"pearson_y", opt_num(r.pearson_y)}});
    if (!fit->regions.empty()) f["regions"] = regs;
    j["fit"] = f;
  }
  return j;
}

MotionParams MotionParams::from_json(const nlohmann::json& j, const std::string& source) {
  if (!j.is_object()) throw d2e::Error("motion parameters: expected a JSON object", source);
  if (!j.contains("d2e_idm_baseline") || j["d2e_idm_baseline"] != "motion")
    throw d2e::Error("not motion-baseline parameters (no \"d2e_idm_baseline\": \"motion\")", source);
  MotionParams p;
  const double size = num_field(j, "size", source, false, p.settings.size);
  if (size != std::floor(size) || size < 8 || size > 2048)
    throw d2e::Error(fmt::format("motion parameters: size {} is not a power of two from 8 to 2048", size), source);
  p.settings.size = static_cast<int>(size);
  if ((p.settings.size & (p.settings.size - 1)) != 0)
    throw d2e::Error(fmt::format("motion parameters: size {} is not a power of two", p.settings.size), source);
  if (j.contains("region")) {
    if (!j["region"].is_string()) throw d2e::Error("motion parameters: 'region' must be a string X0,Y0,X1,Y1", source);
    try {
      p.settings.region = MotionRegion::parse(j["region"].get<std::string>());
    } catch (const std::invalid_argument& e) {
      throw d2e::Error(std::string("motion parameters: ") + e.what(), source);
    }
  }
  p.settings.min_shift_px = num_field(j, "min_shift_px", source, false, p.settings.min_shift_px);
  p.settings.min_peak = num_field(j, "min_peak", source, false, p.settings.min_peak);
  p.lag_ms = num_field(j, "lag_ms", source, false, 0);
  p.a_x = num_field(j, "a_x", source, true);
  p.b_x = num_field(j, "b_x", source, true);
  p.a_y = num_field(j, "a_y", source, true);
  p.b_y = num_field(j, "b_y", source, true);
  if (j.contains("fit") && j["fit"].is_object()) {
    const auto& f = j["fit"];
    Fit fit;
    if (f.contains("files") && f["files"].is_array())
      for (auto& x : f["files"])
        if (x.is_string()) fit.files.push_back(x.get<std::string>());
    if (f.contains("intervals") && f["intervals"].is_number_unsigned()) fit.intervals = f["intervals"];
    if (f.contains("samples") && f["samples"].is_number_unsigned()) fit.samples = f["samples"];
    if (f.contains("pearson_x") && f["pearson_x"].is_number()) fit.pearson_x = f["pearson_x"].get<double>();
    if (f.contains("pearson_y") && f["pearson_y"].is_number()) fit.pearson_y = f["pearson_y"].get<double>();
    p.fit = fit;
  }
  return p;
}

MotionParams MotionParams::load(const std::string& path) {
  std::ifstream f(path);
  if (!f) throw d2e::Error("cannot read the motion parameters", path);
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(f);
  } catch (const std::exception& e) {
    throw d2e::Error(std::string("motion parameters are not valid JSON: ") + e.what(), path);
  }
  return from_json(j, path);
}

void MotionParams::save(const std::string& path) const {
  if (auto dir = fs::path(path).parent_path(); !dir.empty()) {
    std::error_code ec;
    fs::create_directories(dir, ec);
  }
  const std::string tmp = path + ".tmp";
  {
    std::ofstream f(tmp, std::ios::binary);
    f << to_json().dump(2) << "\n";
    if (!f.flush()) throw d2e::Error("cannot write the motion parameters", path);
  }
  std::error_code ec;
  fs::rename(tmp, path, ec);
  if (ec) throw d2e::Error("cannot write the motion parameters: " + ec.message(), path);
}

// ---------------------------------------------------------------------------------------------
// Shifts, ground truth

std::vector<std::vector<IntervalShift>> estimate_shifts(LabelInput& input, int size,
                                                        const std::vector<MotionRegion>& regions,
                                                        const std::function<void(size_t, size_t)>& on_frame) {
  PhaseCorrelator pc(size);
  // source size of each video: shifts are reported in its pixels
  std::vector<std::pair<double, double>> scale(input.uris.size(), {0.0, 0.0});
  for (size_t u = 0; u < input.uris.size(); ++u) {
    try {
      media::VideoReader r(input.uris[u]);
      scale[u] = {static_cast<double>(r.info().width) / size, static_cast<double>(r.info().height) / size};
    } catch (const std::exception&) {
      // its frames come back black (the frame source warns): no valid shift
    }
  }
  const size_t n = input.screens.size(), nr = regions.size();
  const size_t bytes = static_cast<size_t>(size) * static_cast<size_t>(size) * 3;
  std::vector<PhaseCorrelator::Rect> rects;
  for (auto& r : regions) rects.push_back(r.rect(size));
  std::vector<std::vector<IntervalShift>> out(nr);
  std::vector<PhaseCorrelator::Spectrum> prev(nr), cur(nr);
  for (size_t i = 0; i < n; ++i) {
    auto rgb = input.frames->next_frame(i);
    for (size_t k = 0; k < nr; ++k)
      cur[k] = rgb.size() == bytes ? pc.prepare(rgb.data(), rects[k]) : PhaseCorrelator::Spectrum{};
    if (i > 0) {
      const uint32_t u = input.screens[i].uri_index;
      for (size_t k = 0; k < nr; ++k) {
        IntervalShift s;
        s.index = i;
        if (u == input.screens[i - 1].uri_index && scale[u].first > 0 && !prev[k].empty() && !cur[k].empty()) {
          auto sh = pc.shift(prev[k], cur[k]);
          s.valid = sh.valid;
          s.sx = sh.dx * scale[u].first;
          s.sy = sh.dy * scale[u].second;
          s.peak = sh.peak;
        }
        out[k].push_back(s);
      }
    }
    std::swap(prev, cur);
    if (on_frame) on_frame(i + 1, n);
  }
  return out;
}

std::vector<IntervalShift> estimate_shifts(LabelInput& input, const MotionSettings& settings,
                                           const std::function<void(size_t, size_t)>& on_frame) {
  return std::move(estimate_shifts(input, settings.size, {settings.region}, on_frame).front());
}

std::vector<MouseMove> read_mouse_moves(const std::string& mcap_path) {
  if (!fs::is_regular_file(mcap_path)) throw d2e::Error("no such file", mcap_path);
  std::vector<MouseMove> out;
  uint64_t absolute = 0;
  try {
    owa::Reader r(mcap_path);
    auto cur = r.messages(owa::ReadFilter::only({"mouse/raw"}));
    owa::McapMessage m;
    while (cur.next(m)) {
      auto k = m.as<owa::RawMouseEvent>();
      if (k.button_flags != 0) continue;  // as owl idm eval: movement is what button-free reports carry
      if (!k.is_relative()) {
        ++absolute;
        continue;
      }
      out.push_back({static_cast<int64_t>(m.log_time), k.last_x, k.last_y});
    }
  } catch (const d2e::Error& e) {
    std::string w = e.what();
    if (w.find(mcap_path) == std::string::npos) throw d2e::Error(w, mcap_path);
    throw;
  }
  if (out.empty())
    throw d2e::Error(absolute ? fmt::format("no relative mouse/raw movement ({} absolute reports): the motion fit "
                                            "needs ground-truth relative mouse moves",
                                            absolute)
                              : "no mouse/raw movement events: the motion fit needs ground-truth mouse moves",
                     mcap_path);
  std::stable_sort(out.begin(), out.end(), [](auto& a, auto& b) { return a.t < b.t; });
  return out;
}

// ---------------------------------------------------------------------------------------------
// Fit

namespace {

struct LineFit {
  double a = 0, b = 0;
  std::optional<double> r;
};

LineFit least_squares_all(const std::vector<double>& s, const std::vector<double>& g) {
  LineFit f;
  const size_t n = s.size();
  if (n == 0) return f;
  double ms = 0, mg = 0;
  for (size_t i = 0; i < n; ++i) ms += s[i], mg += g[i];
  ms /= static_cast<double>(n), mg /= static_cast<double>(n);
  double ss = 0, gg = 0, sg = 0;
  for (size_t i = 0; i < n; ++i) {
    ss += (s[i] - ms) * (s[i] - ms);
    gg += (g[i] - mg) * (g[i] - mg);
    sg += (s[i] - ms) * (g[i] - mg);
  }
  if (ss <= 1e-12) {  // the picture never moved along this axis: predict the mean
    f.a = 0, f.b = mg;
    return f;
  }
  f.a = sg / ss;
  f.b = mg - f.a * ms;
  if (gg > 1e-12 && n >= 2) f.r = sg / std::sqrt(ss * gg);
  return f;
}

// Least squares, then twice: drop the samples whose residual is beyond 3 robust standard deviations
// (1.4826 MAD, at least 1 count) and refit. Phase correlation sometimes locks on a wrong peak (a
// scene change, a menu, walking forward): those few points would otherwise set the slope.
LineFit least_squares(const std::vector<double>& s, const std::vector<double>& g) {
  auto f = least_squares_all(s, g);
  std::vector<double> ks = s, kg = g;
  for (int it = 0; it < 2 && ks.size() >= 10; ++it) {
    std::vector<double> res(ks.size());
    for (size_t i = 0; i < ks.size(); ++i) res[i] = std::abs(kg[i] - (f.a * ks[i] + f.b));
    auto sorted = res;
    std::nth_element(sorted.begin(), sorted.begin() + static_cast<std::ptrdiff_t>(sorted.size() / 2), sorted.end());
    const double limit = 3 * std::max(1.0, 1.4826 * sorted[sorted.size() / 2]);
    std::vector<double> ns, ng;
    for (size_t i = 0; i < ks.size(); ++i)
      if (res[i] <= limit) ns.push_back(ks[i]), ng.push_back(kg[i]);
    if (ns.size() == ks.size() || ns.size() < 10) break;
    ks = std::move(ns), kg = std::move(ng);
    f = least_squares_all(ks, kg);
  }
  // the correlation reported (and compared between lags) is that of all samples under the final line
  const auto all = least_squares_all(s, g);
  f.r = all.r;
  return f;
}

bool above(const IntervalShift& s, const MotionSettings& st) {
  return s.valid && s.peak >= st.min_peak && std::hypot(s.sx, s.sy) >= st.min_shift_px;
}

int64_t step_of(double hz) { return static_cast<int64_t>(std::llround(1e9 / hz)); }

}  // namespace

MotionParams fit_motion(const std::vector<FitData>& data, const MotionSettings& settings, double screen_hz) {
  (void)screen_hz;
  MotionParams best;
  best.settings = settings;
  MotionParams::Fit fit;
  for (auto& d : data) {
    fit.files.push_back(d.path);
    for (auto& s : d.shifts) fit.intervals += s.valid;
  }
  double best_score = -1;
  for (int lag = 0; lag <= 250; lag += 25) {
    const int64_t lag_ns = static_cast<int64_t>(lag) * 1'000'000;
    struct Row {
      bool above;
      double sx, sy, gx, gy;
    };
    std::vector<Row> rows;  // every frame pair
    for (auto& d : data) {
      // prefix sums of the moves by time
      std::vector<int64_t> ts(d.moves.size());
      std::vector<int64_t> cx(d.moves.size() + 1, 0), cy(d.moves.size() + 1, 0);
      for (size_t k = 0; k < d.moves.size(); ++k) {
        ts[k] = d.moves[k].t;
        cx[k + 1] = cx[k] + d.moves[k].dx;
        cy[k + 1] = cy[k] + d.moves[k].dy;
      }
      for (auto& s : d.shifts) {
        if (s.index == 0 || s.index >= d.screen_ts.size()) continue;
        // moves in (t_{i-1} - lag, t_i - lag]
        const int64_t lo = d.screen_ts[s.index - 1] - lag_ns, hi = d.screen_ts[s.index] - lag_ns;
        const size_t a = static_cast<size_t>(std::upper_bound(ts.begin(), ts.end(), lo) - ts.begin());
        const size_t b = static_cast<size_t>(std::upper_bound(ts.begin(), ts.end(), hi) - ts.begin());
        rows.push_back(
            {above(s, settings), s.sx, s.sy, static_cast<double>(cx[b] - cx[a]), static_cast<double>(cy[b] - cy[a])});
      }
    }
    std::vector<double> sx, sy, gx, gy;
    for (auto& r : rows)
      if (r.above) sx.push_back(r.sx), sy.push_back(r.sy), gx.push_back(r.gx), gy.push_back(r.gy);
    if (sx.size() < 10)
      throw d2e::Error(fmt::format(
          "only {} frame pairs with a global shift >= {} px (correlation peak >= {}) in {} training recording(s): "
          "too few to fit the motion baseline (needed: 10)",
          sx.size(), settings.min_shift_px, settings.min_peak, data.size()));
    const auto fx = least_squares(sx, gx), fy = least_squares(sy, gy);
    // The predictions this line makes (nothing below the thresholds), against the ground truth over the
    // frame pairs where either moved: what `owl idm eval`'s Pearson measures, so what lag and region
    // are chosen by.
    std::vector<double> px, py, tx, ty;
    for (auto& r : rows) {
      const double ex = r.above ? std::round(fx.a * r.sx + fx.b) : 0, ey = r.above ? std::round(fy.a * r.sy + fy.b) : 0;
      if (ex == 0 && ey == 0 && r.gx == 0 && r.gy == 0) continue;
      px.push_back(ex), py.push_back(ey), tx.push_back(r.gx), ty.push_back(r.gy);
    }
    const auto rx = least_squares_all(px, tx).r, ry = least_squares_all(py, ty).r;
    fit.lags.push_back({static_cast<double>(lag), rx, ry});
    auto sq = [](const std::optional<double>& r) { return r && *r > 0 ? *r * *r : 0.0; };
    const double score = sq(rx) + sq(ry);
    if (score > best_score + 1e-12) {
      best_score = score;
      best.a_x = fx.a, best.b_x = fx.b, best.a_y = fy.a, best.b_y = fy.b;
      best.lag_ms = lag;
      fit.samples = sx.size();
      fit.pearson_x = fx.r, fit.pearson_y = fy.r;
      fit.predicted_pearson_x = rx, fit.predicted_pearson_y = ry;
    }
  }
  best.fit = std::move(fit);
  return best;
}

MotionParams fit_motion(const std::vector<std::string>& recordings, const MotionSettings& settings,
                        const LabelConfig& config, bool progress, const std::vector<MotionRegion>& regions) {
  if (recordings.empty()) throw std::invalid_argument("no training recordings to fit on");
  const std::vector<MotionRegion> tried = regions.empty() ? std::vector<MotionRegion>{settings.region} : regions;
  std::vector<std::vector<FitData>> data(tried.size());  // per region, per recording
  for (auto& path : recordings) {
    FitData d;
    d.path = path;
    d.moves = read_mouse_moves(path);  // first: cheap, and names a file without mouse moves at once
    auto in = open_mcap_input(path, settings.size, config);
    for (auto& s : in.screens) d.screen_ts.push_back(s.timestamp_ns);
    Progress bar("fit " + fs::path(path).filename().string(), in.screens.size(), "frames");
    bar.set_enabled(progress);
    auto shifts = estimate_shifts(in, settings.size, tried, [&](size_t k, size_t) { bar.update(k); });
    bar.finish();
    if (in.frames->failed() == in.screens.size()) throw d2e::Error("none of its video frames could be decoded", path);
    for (size_t k = 0; k < tried.size(); ++k) {
      FitData dk = d;
      dk.shifts = std::move(shifts[k]);
      data[k].push_back(std::move(dk));
    }
  }
  std::optional<MotionParams> best;
  double best_score = -1;
  std::vector<MotionParams::Fit::RegionScore> scores;
  std::string last_error;
  for (size_t k = 0; k < tried.size(); ++k) {
    MotionSettings st = settings;
    st.region = tried[k];
    MotionParams p;
    try {
      p = fit_motion(data[k], st, config.screen_hz);
    } catch (const d2e::Error& e) {
      last_error = e.what();
      continue;
    }
    auto sq = [](const std::optional<double>& r) { return r && *r > 0 ? *r * *r : 0.0; };
    const double score = sq(p.fit->predicted_pearson_x) + sq(p.fit->predicted_pearson_y);
    scores.push_back({tried[k], p.lag_ms, p.fit->predicted_pearson_x, p.fit->predicted_pearson_y});
    if (score > best_score + 1e-12) best_score = score, best = std::move(p);
  }
  if (!best) throw d2e::Error(last_error);
  if (tried.size() > 1) best->fit->regions = std::move(scores);
  return *best;
}

// ---------------------------------------------------------------------------------------------
// Predictions

namespace {

LabelOutput screens_only(const LabelInput& input) {
  LabelOutput out;
  for (auto& s : input.screens) out.screens.push_back(data::Event::screen(s.timestamp_ns, s.uri_index, s.pts_ns));
  out.stats.screens = out.screens.size();
  out.stats.media_s = input.duration_s;
  return out;
}

}  // namespace

LabelOutput predict_noop(const LabelInput& input) { return screens_only(input); }

LabelOutput predict_motion(const LabelInput& input, const std::vector<IntervalShift>& shifts,
                           const MotionParams& params, double screen_hz) {
  LabelOutput out = screens_only(input);
  if (input.screens.empty()) return out;
  const int64_t first = input.screens.front().timestamp_ns;
  const int64_t step = step_of(screen_hz);
  const int64_t back = static_cast<int64_t>(std::llround(params.lag_ms * 1e6)) + step / 2;
  auto to_int = [](double v) { return static_cast<int32_t>(std::clamp(std::round(v), -1e6, 1e6)); };
  for (auto& s : shifts) {
    if (!above(s, params.settings) || s.index >= input.screens.size()) continue;
    const int32_t dx = to_int(params.a_x * s.sx + params.b_x), dy = to_int(params.a_y * s.sy + params.b_y);
    if (dx == 0 && dy == 0) continue;
    // one event per screen step of the interval (two for a 100 ms gap left by a dropped frame), the
    // motion shared out evenly, so that it lands in the bins where the mouse moved
    const int64_t t1 = input.screens[s.index].timestamp_ns, t0 = input.screens[s.index - 1].timestamp_ns;
    const int64_t span = std::max<int64_t>(1, t1 - t0);
    const int parts = static_cast<int>(std::clamp<int64_t>((span + step / 2) / step, 1, 8));
    const int64_t start = t1 - back + step / 2 - span;  // the mouse window (t0 - lag, t1 - lag]
    int32_t done_x = 0, done_y = 0;
    for (int k = 0; k < parts; ++k) {
      const int32_t px = static_cast<int32_t>(static_cast<int64_t>(dx) * (k + 1) / parts) - done_x;
      const int32_t py = static_cast<int32_t>(static_cast<int64_t>(dy) * (k + 1) / parts) - done_y;
      done_x += px, done_y += py;
      if (px == 0 && py == 0) continue;
      const int64_t t = std::max(first, start + span * (2 * k + 1) / (2 * parts));
      out.actions.push_back(data::Event::mouse(t, px, py));
    }
  }
  std::stable_sort(out.actions.begin(), out.actions.end(),
                   [](auto& a, auto& b) { return a.timestamp_ns < b.timestamp_ns; });
  out.stats.actions = out.actions.size();
  out.stats.gaps = shifts.size();
  return out;
}

// ---------------------------------------------------------------------------------------------
// Batch

BaselineBatchResult run_baseline_batch(const BaselineBatchOptions& opt) {
  if (opt.kind != "noop" && opt.kind != "motion")
    throw std::invalid_argument("unknown baseline '" + opt.kind + "' (noop, motion)");
  BaselineBatchResult res;
  auto plan = plan_outputs(opt.inputs, opt.output);
  if (plan.empty()) throw std::invalid_argument("no inputs (videos or .mcap files)");
  const bool motion = opt.kind == "motion";
  for (auto& [input, output] : plan) {
    try {
      // noop decodes no frame: the frame size only matters to the motion baseline
      auto in = open_input(input, motion ? opt.params.settings.size : 8, opt.config);
      LabelOutput out;
      if (motion) {
        Progress bar(fs::path(input).filename().string(), in.screens.size(), "frames");
        bar.set_enabled(opt.progress);
        auto shifts = estimate_shifts(in, opt.params.settings, [&](size_t k, size_t) { bar.update(k); });
        bar.finish();
        out = predict_motion(in, shifts, opt.params, opt.config.screen_hz);
        if (!opt.dump_shifts.empty()) {
          fs::create_directories(opt.dump_shifts);
          const auto csv = (fs::path(opt.dump_shifts) / fs::path(output).filename().replace_extension(".shifts.csv"));
          std::ofstream f(csv);
          f << "index,timestamp_ns,sx,sy,peak,valid\n";
          for (auto& s : shifts)
            f << fmt::format("{},{},{:.4f},{:.4f},{:.5f},{}\n", s.index, in.screens[s.index].timestamp_ns, s.sx, s.sy,
                             s.peak, s.valid ? 1 : 0);
          if (!f.flush()) throw d2e::Error("cannot write the shift table", csv.string());
        }
        out.stats.frames_failed = in.frames->failed();
      } else {
        out = predict_noop(in);
      }
      OutputMetadata meta;
      auto& m = meta.values;
      m["d2e_version"] = D2E_VERSION;
      m["model"] = "baseline:" + opt.kind;
      m["model_description"] = motion ? "motion baseline: global phase correlation, linear fit to the mouse"
                                      : "no-op baseline: no actions";
      m["baseline"] = opt.kind;
      m["screen_hz"] = fmt::format("{}", opt.config.screen_hz);
      if (opt.config.max_duration_s > 0) m["max_duration_s"] = fmt::format("{}", opt.config.max_duration_s);
      m["input"] = input;
      if (motion) {
        auto j = opt.params.to_json();
        j.erase("fit");
        j.erase("formula");
        m["motion_params"] = j.dump();
        if (!opt.params_source.empty()) m["motion_params_source"] = opt.params_source;
      }
      write_label_mcap(output, in, out, meta);
      ++res.written;
      if (opt.progress)
        std::fprintf(stderr, "%s -> %s: %zu screens, %zu actions%s\n", input.c_str(), output.c_str(),
                     out.screens.size(), out.actions.size(),
                     out.stats.frames_failed ? fmt::format(" ({} frames black)", out.stats.frames_failed).c_str() : "");
    } catch (const std::exception& e) {
      ++res.failed;
      res.errors.push_back(e.what());
      std::fprintf(stderr, "error: %s\n", e.what());
    }
  }
  return res;
}

}  // namespace d2e::idm
