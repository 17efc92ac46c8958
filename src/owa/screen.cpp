#include "owa/screen.hpp"

namespace d2e::owa {

ScreenCaptured embed_image(const Image& image, ImageFormat format, int jpeg_quality, std::optional<int64_t> utc_ns) {
  ScreenCaptured s;
  s.utc_ns = utc_ns;
  s.shape = Shape{image.width, image.height};
  s.source_shape = s.shape;
  s.media_ref = MediaRef{make_data_uri(image, format, jpeg_quality), std::nullopt};
  return s;
}

Image load_frame(ScreenCaptured& screen, const std::string& mcap_path) {
  if (!screen.media_ref) throw ValidationError("ScreenCaptured: media_ref must be provided to load a frame");
  Image im = load_image(*screen.media_ref, media_base_dir(mcap_path));
  screen.shape = Shape{im.width, im.height};
  if (!screen.source_shape) screen.source_shape = screen.shape;
  return im;
}

}  // namespace d2e::owa
