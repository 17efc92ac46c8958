// ScreenCaptured helpers: embed pixels as a data: URI, and load a frame's pixels
// (the reference's embed_as_data_uri / load_frame_array).
#pragma once

#include "owa/media_ref.hpp"
#include "owa/messages.hpp"

#include <optional>

namespace d2e::owa {

// A ScreenCaptured holding `image` as a data: URI (PNG keeps alpha; JPEG quality 85
// by default), with shape and source_shape set to the image size.
ScreenCaptured embed_image(const Image& image, ImageFormat format = ImageFormat::Png, int jpeg_quality = 85,
                           std::optional<int64_t> utc_ns = std::nullopt);

// Pixels of the frame (RGBA); relative paths resolve against the folder of
// `mcap_path` (a .mcap file or a folder). Sets shape, and source_shape if unset.
Image load_frame(ScreenCaptured& screen, const std::string& mcap_path = ".");

}  // namespace d2e::owa
