// Frame lookup in one video file with MediaRef playback semantics.
//
// Usage:
//   d2e::media::VideoReader reader("episode.mkv");              // throws MediaError if unreadable
//   d2e::media::Image img = reader.frame_at(pts_ns);             // RGB24, native size
//   // img.width, img.height, img.data (width*height*3 bytes, row-major RGB)
//   auto imgs = reader.frames_at({t0, t1, t2}, {PixelFormat::BGRA, 224, 224});  // request order
//   // or, without keeping a reader: d2e::media::decode_frame("episode.mkv", pts_ns)
//
// Semantics (owamcap.md §3.4): the frame returned for time t is the last frame whose
// pts <= t, i.e. the frame on screen at t. pts_ns is an absolute container PTS. Before the
// comparison t is rounded to the nearest tick of the stream time base, so a pts_ns written
// by a recorder finds its own frame even when Matroska stored it rounded to milliseconds
// (16666666 ns -> 17 ms). t must lie in [begin, end): begin = pts of the first frame,
// end = stream start + duration (stream duration, else container duration) when that agrees
// with the end of the last packet (within two frames), else the end of the last packet (found
// by demuxing the file's tail: a file cut short keeps a header that claims too much, an
// unfinished recording has none); anything else is a MediaError naming the file, the time and the valid range.
//
// Several times at once are decoded in one pass per stretch: sorted, split where the gap
// between consecutive times exceeds gap_threshold_s (a fresh seek per stretch), and inside a
// stretch, when a keyframe lies between the current position and the next wanted time the
// reader seeks to it instead of decoding through (adaptive seeking). Not thread-safe.
#pragma once

#include "media/errors.hpp"
#include "media/image.hpp"

#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <vector>

namespace d2e::media {

struct VideoInfo {
  std::string path;
  std::string container;  // libavformat demuxer name, e.g. "matroska,webm"
  std::string codec;      // e.g. "h264", "hevc"
  int width = 0, height = 0;
  int time_base_num = 1, time_base_den = 1;
  double nominal_fps = 0;  // from the container (avg_frame_rate, else r_frame_rate); 0 if unknown
  int64_t begin_ns = 0;    // pts of the first frame
  int64_t end_ns = 0;      // the header's end if it agrees with the last packet's end, else that (see above)
  int64_t file_size = 0;
};

struct ReaderOptions {
  int threads = 1;        // decoder threads; 0 = let libavcodec choose
  int io_buffer = 32768;  // AVIOContext buffer (bytes per read from the file)
};

struct PlaybackOptions {
  double gap_threshold_s = 2.0;  // split sorted requests where consecutive times differ by more
  bool adaptive_seek = true;     // seek over keyframes instead of decoding through
  // End a stretch at a frame whose pts equals its last wanted time (when frames are not
  // reordered) instead of reading the next packet to see that it is later. Frames sharing one
  // pts (invalid in Matroska/MP4) then resolve to the first of them at a stretch's end.
  bool stop_at_exact_time = true;
};

// One request's outcome: an image, or an error message (MediaError text).
struct FrameResult {
  std::optional<Image> image;
  std::string error;   // full message: file, requested time, reason
  std::string reason;  // the reason alone
  bool ok() const { return image.has_value(); }
};

struct DecodeStats {
  uint64_t bytes_read = 0;  // bytes read from the file so far (counting AVIOContext)
  uint64_t frames_decoded = 0;
  uint64_t seeks = 0;
};

class VideoReader {
 public:
  explicit VideoReader(const std::string& path, ReaderOptions options = {});
  ~VideoReader();
  VideoReader(const VideoReader&) = delete;
  VideoReader& operator=(const VideoReader&) = delete;

  const VideoInfo& info() const;

  // The frame shown at pts_ns. Throws MediaError.
  Image frame_at(int64_t pts_ns, const FrameFormat& format = {});

  // The frames shown at each time (any order, duplicates allowed), in request order.
  // Throws MediaError for the first request that fails.
  std::vector<Image> frames_at(std::span<const int64_t> pts_ns, const FrameFormat& format = {},
                               const PlaybackOptions& playback = {});

  // Like frames_at, but every request gets its own result; a bad one does not stop the rest.
  std::vector<FrameResult> try_frames_at(std::span<const int64_t> pts_ns, const FrameFormat& format = {},
                                         const PlaybackOptions& playback = {});

  // Decodes every frame from the start in presentation order; returns the number of frames.
  int64_t decode_all(const FrameFormat& format, const std::function<void(const Image&)>& on_frame);

  // Checks that pts_ns is inside [begin, end); returns an error message or "" if valid.
  std::string check_range(int64_t pts_ns) const;

  DecodeStats stats() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// One frame without keeping a reader open (opens, decodes, closes). Throws MediaError.
Image decode_frame(const std::string& path, int64_t pts_ns, const FrameFormat& format = {});

}  // namespace d2e::media
