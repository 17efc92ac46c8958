// Decoded video frames as packed 8-bit pixels (RGB24 or BGRA), row-major, no padding.
#pragma once

#include "media/pixel_buffer.hpp"

#include <cstdint>
#include <string>
#include <vector>

namespace d2e::media {

enum class PixelFormat { RGB24, BGRA };

int bytes_per_pixel(PixelFormat f);
const char* to_string(PixelFormat f);
PixelFormat parse_pixel_format(const std::string& s);  // "rgb24" | "bgra"

struct Image {
  int width = 0;
  int height = 0;
  PixelFormat format = PixelFormat::RGB24;
  int64_t pts_ns = 0;  // presentation time of the decoded frame (container PTS in ns)
  PixelBuffer data;    // width * height * bytes_per_pixel(format) bytes (pooled memory)
};

// Output of decoding: pixel format and size (0 = native width/height of the video).
struct FrameFormat {
  PixelFormat pixel_format = PixelFormat::RGB24;
  int width = 0;
  int height = 0;
  bool operator==(const FrameFormat&) const = default;
};

}  // namespace d2e::media
