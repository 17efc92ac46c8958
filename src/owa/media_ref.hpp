// MediaRef: a reference to an image or a video frame (MediaRef spec 1.0).
//
//   {"uri": "...", "pts_ns": <int64>}   pts_ns absent: a still image; set: a video frame
//
// uri forms: a POSIX path (relative paths are resolved against the folder of the
// .mcap that holds the message), a file:// URI, a data: URI (RFC 2397, e.g.
// data:image/png;base64,...), or a remote/cloud URI (http(s)://, s3://, ...).
//
// load_image() returns the pixels of any MediaRef as RGBA8. Still images (PNG,
// JPEG; embedded or in files) are decoded with libpng/libjpeg. Video frames go
// through a decoder hook (set_video_frame_decoder); a program that links
// d2e_media installs d2e_media's frame lookup with install_media_video_decoder()
// from owa/media_video.hpp. Without a decoder, loading a video frame throws
// NotSupportedError. Remote URIs are not fetched (NotSupportedError).
#pragma once

#include "owa/errors.hpp"

#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace d2e::owa {

struct MediaRef {
  std::string uri;
  std::optional<int64_t> pts_ns;

  bool is_video() const { return pts_ns.has_value(); }
  bool is_embedded() const;       // data: URI
  bool is_remote() const;         // http:// or https://
  bool is_cloud() const;          // any scheme "x://" other than file:// (includes http(s))
  bool is_file_uri() const;       // file://...
  bool is_relative_path() const;  // a plain relative path
  // Local file path of a file:// URI or plain path (not resolved); empty for others.
  std::string local_path() const;
  // A copy whose relative path is made absolute against base_dir (posix join).
  // Embedded and cloud URIs are returned unchanged.
  MediaRef resolved(const std::string& base_dir) const;

  bool operator==(const MediaRef&) const = default;
};

// The folder that relative media paths of an .mcap resolve against.
std::string media_base_dir(const std::string& mcap_path);

// Pixels, row-major, tightly packed.
struct Image {
  int width = 0, height = 0;
  int channels = 4;  // 4: RGBA, 3: RGB, 1: gray
  std::vector<uint8_t> pixels;
};

enum class ImageFormat { Png, Jpeg };

// Decoders/encoders for still images (libpng, libjpeg). decode_* return RGBA.
Image decode_image(const uint8_t* data, size_t size, const std::string& what = "image");
std::vector<uint8_t> encode_png(const Image& image);
std::vector<uint8_t> encode_jpeg(const Image& image, int quality = 85);

std::string base64_encode(const uint8_t* data, size_t size);
std::vector<uint8_t> base64_decode(std::string_view text);  // throws DecodeError

// data:image/png;base64,... from an image (PNG keeps alpha; JPEG drops it).
std::string make_data_uri(const Image& image, ImageFormat format = ImageFormat::Png, int jpeg_quality = 85);
// The bytes and media type of a data: URI (base64 or percent-encoded).
struct DataUri {
  std::string media_type;
  std::vector<uint8_t> data;
};
DataUri parse_data_uri(std::string_view uri);

// Video frame hook: given a local video path and pts_ns (container PTS in ns),
// return the frame played at that time as RGBA (the "playback semantics":
// frame i with pts[i] <= t < pts[i+1]).
using VideoFrameDecoder = std::function<Image(const std::string& path, int64_t pts_ns)>;
void set_video_frame_decoder(VideoFrameDecoder decoder);
bool has_video_frame_decoder();

// Pixels of any MediaRef (RGBA). Relative paths resolve against base_dir.
Image load_image(const MediaRef& ref, const std::string& base_dir = ".");

}  // namespace d2e::owa
