#include "media/image.hpp"

#include <stdexcept>

namespace d2e::media {

int bytes_per_pixel(PixelFormat f) { return f == PixelFormat::BGRA ? 4 : 3; }

const char* to_string(PixelFormat f) { return f == PixelFormat::BGRA ? "bgra" : "rgb24"; }

PixelFormat parse_pixel_format(const std::string& s) {
  if (s == "rgb24" || s == "rgb") return PixelFormat::RGB24;
  if (s == "bgra") return PixelFormat::BGRA;
  throw std::invalid_argument("unknown pixel format '" + s + "' (expected rgb24 or bgra)");
}

}  // namespace d2e::media
