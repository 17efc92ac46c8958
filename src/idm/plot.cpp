#include "idm/plot.hpp"

#include "owa/media_ref.hpp"
#include "owa/vk.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <map>
#include <stdexcept>

namespace d2e::idm {

namespace {

// 3x5 glyphs, rows top to bottom, '#' = ink.
const char* glyph(char c) {
  switch (std::toupper(static_cast<unsigned char>(c))) {
    case '0': return "####.##.##.####";
    case '1': return ".#.##..#..#.###";
    case '2': return "###..#####..###";
    case '3': return "###..####..####";
    case '4': return "#.##.####..#..#";
    case '5': return "####..###..####";
    case '6': return "####..####.####";
    case '7': return "###..#..#..#..#";
    case '8': return "####.#####.####";
    case '9': return "####.####..####";
    case 'A': return ".#.#.#####.##.#";
    case 'B': return "##.#.###.#.###.";
    case 'C': return "####..#..#..###";
    case 'D': return "##.#.##.##.###.";
    case 'E': return "####..####..###";
    case 'F': return "####..####..#..";
    case 'G': return "####..#.##.####";
    case 'H': return "#.##.#####.##.#";
    case 'I': return "###.#..#..#.###";
    case 'J': return "..#..#..##.####";
    case 'K': return "#.##.###.#.##.#";
    case 'L': return "#..#..#..#..###";
    case 'M': return "#.#####.##.##.#";
    case 'N': return "##.#.##.##.##.#";
    case 'O': return "####.##.##.####";
    case 'P': return "####.#####..#..";
    case 'Q': return "####.##.####..#";
    case 'R': return "####.###.#.##.#";
    case 'S': return "####...#...####";
    case 'T': return "###.#..#..#..#.";
    case 'U': return "#.##.##.##.####";
    case 'V': return "#.##.##.##.#.#.";
    case 'W': return "#.##.##.#####.#";
    case 'X': return "#.##.#.#.#.##.#";
    case 'Y': return "#.##.#.#..#..#.";
    case 'Z': return "###..#.#.#..###";
    case '.': return ".............#.";
    case '-': return "......###......";
    case '+': return "....#.###.#....";
    case ':': return "....#.....#....";
    case '/': return "..#..#.#.#..#..";
    case '_': return "............###";
    case '%': return "#.#..#.#.#..#.#";
    case '(': return ".#.#..#..#...#.";
    case ')': return ".#...#..#..#.#.";
    case '=': return "...###...###...";
    default: return "...............";
  }
}

const Rgb kGt{31, 119, 180}, kPred{255, 127, 14}, kAxis{80, 80, 80}, kGrid{225, 225, 225}, kText{20, 20, 20};

}  // namespace

Canvas::Canvas(int width, int height, Rgb bg) : w_(width), h_(height), rgba_(static_cast<size_t>(width) * height * 4) {
  for (size_t i = 0; i < rgba_.size(); i += 4)
    rgba_[i] = bg.r, rgba_[i + 1] = bg.g, rgba_[i + 2] = bg.b, rgba_[i + 3] = 255;
}

void Canvas::pixel(int x, int y, Rgb c) {
  if (x < 0 || y < 0 || x >= w_ || y >= h_) return;
  auto* p = &rgba_[(static_cast<size_t>(y) * w_ + x) * 4];
  p[0] = c.r, p[1] = c.g, p[2] = c.b;
}

Rgb Canvas::at(int x, int y) const {
  const auto* p = &rgba_[(static_cast<size_t>(y) * w_ + x) * 4];
  return {p[0], p[1], p[2]};
}

void Canvas::fill_rect(int x0, int y0, int x1, int y1, Rgb c) {
  if (x0 > x1) std::swap(x0, x1);
  if (y0 > y1) std::swap(y0, y1);
  x0 = std::max(x0, 0), y0 = std::max(y0, 0), x1 = std::min(x1, w_ - 1), y1 = std::min(y1, h_ - 1);
  for (int y = y0; y <= y1; ++y)
    for (int x = x0; x <= x1; ++x) pixel(x, y, c);
}

void Canvas::line(int x0, int y0, int x1, int y1, Rgb c) {
  const int dx = std::abs(x1 - x0), dy = -std::abs(y1 - y0), sx = x0 < x1 ? 1 : -1, sy = y0 < y1 ? 1 : -1;
  int err = dx + dy;
  for (int guard = 0; guard < 100000; ++guard) {
    pixel(x0, y0, c);
    if (x0 == x1 && y0 == y1) break;
    const int e2 = 2 * err;
    if (e2 >= dy) err += dy, x0 += sx;
    if (e2 <= dx) err += dx, y0 += sy;
  }
}

void Canvas::text(int x, int y, const std::string& s, Rgb c, int scale) {
  for (char ch : s) {
    const char* g = glyph(ch);
    for (int r = 0; r < 5; ++r)
      for (int col = 0; col < 3; ++col)
        if (g[r * 3 + col] == '#')
          fill_rect(x + col * scale, y + r * scale, x + col * scale + scale - 1, y + r * scale + scale - 1, c);
    x += 4 * scale;
  }
}

void Canvas::write_png(const std::string& path) const {
  owa::Image img;
  img.width = w_, img.height = h_, img.channels = 4, img.pixels = rgba_;
  auto bytes = owa::encode_png(img);
  std::FILE* f = std::fopen(path.c_str(), "wb");
  if (!f) throw std::runtime_error(path + ": cannot write");
  const bool ok = std::fwrite(bytes.data(), 1, bytes.size(), f) == bytes.size();
  if (std::fclose(f) != 0 || !ok) throw std::runtime_error(path + ": write failed");
}

namespace {

struct Panel {
  int x0, y0, x1, y1;  // plot area
  double t0, t1, v0, v1;
  int px(double t) const { return x0 + static_cast<int>(std::lround((t - t0) / (t1 - t0) * (x1 - x0))); }
  int py(double v) const { return y1 - static_cast<int>(std::lround((v - v0) / (v1 - v0) * (y1 - y0))); }
};

std::string tick_label(double v) {
  if (std::abs(v) >= 100 || v == std::floor(v)) return fmt::format("{:.0f}", v);
  return fmt::format("{:.1f}", v);
}

void frame(Canvas& c, const Panel& p, const std::string& title) {
  // time grid: about 10 ticks at a round step
  const double span = p.t1 - p.t0;
  double step = std::pow(10.0, std::floor(std::log10(std::max(span, 1e-3) / 10)));
  while (span / step > 12) step *= (span / step > 30 ? 5 : 2);
  for (double t = std::ceil(p.t0 / step) * step; t <= p.t1 + 1e-9; t += step) {
    const int x = p.px(t);
    c.line(x, p.y0, x, p.y1, kGrid);
    auto lab = tick_label(t);
    c.text(x - Canvas::text_width(lab, 1) / 2, p.y1 + 4, lab, kText, 1);
  }
  c.line(p.x0, p.y0, p.x0, p.y1, kAxis);
  c.line(p.x0, p.y1, p.x1, p.y1, kAxis);
  c.text(p.x0, p.y0 - 14, title, kText, 2);
}

void series_panel(Canvas& c, Panel p, const std::vector<double>& t, const std::vector<double>& g,
                  const std::vector<double>& pr, const std::string& title) {
  double lo = 0, hi = 0;
  for (size_t i = 0; i < g.size(); ++i) lo = std::min({lo, g[i], pr[i]}), hi = std::max({hi, g[i], pr[i]});
  if (hi == lo) hi = lo + 1;
  const double pad = (hi - lo) * 0.05;
  p.v0 = lo - pad, p.v1 = hi + pad;
  frame(c, p, title);
  // value ticks: min, 0, max
  for (double v : {lo, 0.0, hi}) {
    const int y = p.py(v);
    c.line(p.x0 - 3, y, p.x0, y, kAxis);
    auto lab = tick_label(v);
    c.text(p.x0 - 6 - Canvas::text_width(lab, 1), y - 2, lab, kText, 1);
  }
  c.line(p.x0, p.py(0), p.x1, p.py(0), Rgb{190, 190, 190});
  auto draw = [&](const std::vector<double>& v, Rgb col) {
    for (size_t i = 1; i < v.size(); ++i) c.line(p.px(t[i - 1]), p.py(v[i - 1]), p.px(t[i]), p.py(v[i]), col);
  };
  draw(g, kGt);
  draw(pr, kPred);
}

struct Hold {
  double a, b;
};

std::map<int, std::vector<Hold>> holds(const EvalTrack& tr, int64_t start, int64_t end) {
  std::map<int, std::vector<Hold>> out;
  std::map<int, double> down;
  const double s = static_cast<double>(start), e = static_cast<double>(end);
  for (auto& ev : tr.events) {
    if (ev.kind != 1 || ev.t < start || ev.t >= end) continue;
    const double t = (static_cast<double>(ev.t) - s) / 1e9;
    if (ev.press) {
      if (!down.count(ev.vk)) down[ev.vk] = t;
      out[ev.vk];
    } else {
      auto it = down.find(ev.vk);
      out[ev.vk].push_back({it != down.end() ? it->second : t, t});
      if (it != down.end()) down.erase(it);
    }
  }
  for (auto& [vk, t] : down) out[vk].push_back({t, (e - s) / 1e9});
  return out;
}

}  // namespace

void plot_pair(const EvalTrack& gt, const EvalTrack& pred, const PairResult& r, const EvalOptions& opt,
               const std::string& png_path, const std::string& title) {
  const double dur = static_cast<double>(r.end - r.start) / 1e9;
  auto hg = holds(gt, r.start, r.end), hp = holds(pred, r.start, r.end);
  std::vector<int> keys;
  for (auto* h : {&hg, &hp})
    for (auto& [vk, _] : *h)
      if (std::find(keys.begin(), keys.end(), vk) == keys.end()) keys.push_back(vk);
  std::sort(keys.begin(), keys.end());
  const int W = 1400, left = 90, right = W - 20, row_h = 16;
  const int kb_h = std::max(1, static_cast<int>(keys.size())) * row_h;
  const int H = 60 + 2 * (200 + 50) + kb_h + 60;
  Canvas c(W, H);
  c.text(left, 8, title, kText, 2);
  // legend
  c.fill_rect(right - 260, 8, right - 240, 18, kGt);
  c.text(right - 234, 8, "ground truth", kText, 2);
  c.fill_rect(right - 80, 8, right - 60, 18, kPred);
  c.text(right - 54, 8, "pred", kText, 2);

  const size_t n = r.samples.ax_gt.size();
  std::vector<double> t(n);
  for (size_t i = 0; i < n; ++i) t[i] = (static_cast<double>(i) + 0.5) * opt.bin_ms / 1000.0;
  auto pct = [](const std::optional<double>& v) { return v ? fmt::format("{:.3f}", *v) : std::string("null"); };
  Panel px{left, 60, right, 260, 0, std::max(dur, 1e-3), 0, 1};
  series_panel(c, px, t, r.samples.ax_gt, r.samples.ax_pred,
               fmt::format("dx per {} ms bin   pearson {}  scale {}", opt.bin_ms, pct(r.metrics.pearson_x),
                           pct(r.metrics.scale_ratio_x)));
  Panel py{left, 310, right, 510, 0, std::max(dur, 1e-3), 0, 1};
  series_panel(c, py, t, r.samples.ay_gt, r.samples.ay_pred,
               fmt::format("dy per {} ms bin   pearson {}  scale {}", opt.bin_ms, pct(r.metrics.pearson_y),
                           pct(r.metrics.scale_ratio_y)));
  Panel pk{left, 560, right, 560 + kb_h, 0, std::max(dur, 1e-3), 0, 1};
  frame(c, pk, fmt::format("keys held (time s)   key accuracy {}", pct(r.metrics.key_accuracy)));
  for (size_t k = 0; k < keys.size(); ++k) {
    const int y0 = pk.y0 + static_cast<int>(k) * row_h;
    std::string lab = owa::vk_label(keys[k]);
    if (lab.size() > 10) lab.resize(10);
    c.text(left - 6 - Canvas::text_width(lab, 1), y0 + 5, lab, kText, 1);
    c.line(pk.x0, y0 + row_h - 1, pk.x1, y0 + row_h - 1, kGrid);
    for (auto& h : hg[keys[k]])
      c.fill_rect(pk.px(h.a), y0 + 1, std::max(pk.px(h.b), pk.px(h.a) + 1), y0 + row_h / 2 - 1, kGt);
    for (auto& h : hp[keys[k]])
      c.fill_rect(pk.px(h.a), y0 + row_h / 2, std::max(pk.px(h.b), pk.px(h.a) + 1), y0 + row_h - 2, kPred);
  }
  c.write_png(png_path);
}

}  // namespace d2e::idm
