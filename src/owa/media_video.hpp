// Video frames for MediaRef through d2e_media's frame lookup (playback semantics,
// owamcap.md §3.4). Header-only, so that d2e_owa itself does not depend on
// d2e_media: a program that links both (d2e_owa and d2e_media) calls
// owa::install_media_video_decoder() once, after which owa::load_image() and
// owa::load_frame() return video frames as well.
#pragma once

#include "media/video_reader.hpp"
#include "owa/media_ref.hpp"

namespace d2e::owa {

inline void install_media_video_decoder() {
  set_video_frame_decoder([](const std::string& path, int64_t pts_ns) {
    d2e::media::Image frame;
    try {
      frame = d2e::media::decode_frame(path, pts_ns, {d2e::media::PixelFormat::BGRA, 0, 0});
    } catch (const std::exception& e) {
      throw Error(std::string("MediaRef video frame: ") + e.what());
    }
    Image out;
    out.width = frame.width;
    out.height = frame.height;
    out.channels = 4;
    out.pixels.resize(frame.data.size());
    for (size_t i = 0; i + 3 < frame.data.size(); i += 4) {  // BGRA -> RGBA
      out.pixels[i] = frame.data[i + 2];
      out.pixels[i + 1] = frame.data[i + 1];
      out.pixels[i + 2] = frame.data[i];
      out.pixels[i + 3] = frame.data[i + 3];
    }
    return out;
  });
}

}  // namespace d2e::owa
