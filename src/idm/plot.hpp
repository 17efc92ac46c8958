// A small raster plotting helper (no external plotting library): an RGB canvas with lines,
// rectangles and a 3x5 pixel font, written as PNG through owa::encode_png; and the evaluation plot.
#pragma once

#include "idm/eval.hpp"

#include <cstdint>
#include <string>
#include <vector>

namespace d2e::idm {

struct Rgb {
  uint8_t r = 0, g = 0, b = 0;
};

class Canvas {
 public:
  Canvas(int width, int height, Rgb background = {255, 255, 255});
  int width() const { return w_; }
  int height() const { return h_; }
  void pixel(int x, int y, Rgb c);
  Rgb at(int x, int y) const;
  void fill_rect(int x0, int y0, int x1, int y1, Rgb c);  // inclusive corners, clipped
  void line(int x0, int y0, int x1, int y1, Rgb c);
  // Text in the built-in 3x5 font (digits, letters case-insensitive, . - + : / _ % space), scaled.
  void text(int x, int y, const std::string& s, Rgb c, int scale = 2);
  static int text_width(const std::string& s, int scale = 2) { return static_cast<int>(s.size()) * 4 * scale; }
  void write_png(const std::string& path) const;

 private:
  int w_, h_;
  std::vector<uint8_t> rgba_;
};

// One PNG for a scored pair: per-bin movement sums dx and dy over time (ground truth blue, prediction
// orange) and a keyboard timeline (one row per key; held intervals, ground truth in the upper half of
// a row, prediction in the lower half; presses without a release extend to the end).
void plot_pair(const EvalTrack& gt, const EvalTrack& pred, const PairResult& r, const EvalOptions& opt,
               const std::string& png_path, const std::string& title);

}  // namespace d2e::idm
