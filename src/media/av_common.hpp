// Internal to d2e_media: not part of its API.
// RAII holders for libav objects, error strings, opening an input through a byte-counting
// AVIOContext, the start and real end of a stream.
#pragma once

#include "media/ffmpeg.hpp"  // libavcodec, libavformat (loaded on first use)

extern "C" {
#include <libavutil/avutil.h>
#include <libswscale/swscale.h>
}

#include <cstdint>
#include <memory>
#include <optional>
#include <string>

namespace d2e::media::detail {

std::string av_error(int err);

struct FormatCloser {
  void operator()(AVFormatContext* f) const { avformat_close_input(&f); }
};
struct CodecCloser {
  void operator()(AVCodecContext* c) const { avcodec_free_context(&c); }
};
struct FrameFree {
  void operator()(AVFrame* f) const { av_frame_free(&f); }
};
struct PacketFree {
  void operator()(AVPacket* p) const { av_packet_free(&p); }
};
struct SwsFree {
  void operator()(SwsContext* s) const { sws_freeContext(s); }
};

using FramePtr = std::unique_ptr<AVFrame, FrameFree>;
using PacketPtr = std::unique_ptr<AVPacket, PacketFree>;
using CodecPtr = std::unique_ptr<AVCodecContext, CodecCloser>;

FramePtr make_frame();
PacketPtr make_packet();

// A demuxer reading a file through our own AVIOContext, which counts the bytes
// actually read from the file (reads are issued with pread, buffer of io_buffer bytes).
class Input {
 public:
  Input(const std::string& path, int io_buffer = 32768);
  ~Input();
  Input(const Input&) = delete;
  Input& operator=(const Input&) = delete;

  AVFormatContext* fmt() const { return fmt_; }
  const std::string& path() const { return path_; }
  uint64_t bytes_read() const { return bytes_read_; }
  int64_t file_size() const { return size_; }

 private:
  static int read_cb(void* opaque, uint8_t* buf, int size);
  static int64_t seek_cb(void* opaque, int64_t offset, int whence);
  std::string path_;
  int fd_ = -1;
  int64_t pos_ = 0, size_ = 0;
  uint64_t bytes_read_ = 0;
  AVIOContext* io_ = nullptr;
  AVFormatContext* fmt_ = nullptr;
};

// Opens a decoder for a stream; threads = 0 lets libavcodec choose.
CodecPtr open_decoder(const std::string& path, AVStream* st, int threads);

int64_t rescale_to_ns(int64_t ts, AVRational tb);

// Seeks the demuxer to the first packet of stream `si` (its first keyframe); returns 0 or an
// AVERROR. Never seeks to INT64_MIN: the MP4 demuxer subtracts the stream's pts shift (the
// B-frame delay an edit list removes) from the target, so INT64_MIN wraps around to the largest
// timestamp and lands on the *last* keyframe, and avformat_seek_file(INT64_MIN, INT64_MIN,
// INT64_MIN) reports success without moving. The target is a real time at or before the first
// packet (the first index entry, else the stream's start time, else 0).
int seek_to_start(AVFormatContext* fmt, int si);

// The video stream's own length as the header claims it, in stream ticks: the stream's duration,
// else the per-track DURATION tag that libavformat's Matroska muxer writes (ocap's files have
// one); nullopt when neither is there (callers then take the container's duration). The
// container's duration spans every stream: a subtitle cue that ends after the last frame (ocap's
// UTC subtitles under --stop-after) is not the video's, so the per-track figure comes first.
std::optional<int64_t> header_stream_duration(const AVStream* st);

// Where the video really ends: the largest pts + duration (stream ticks) of stream `si`'s
// packets, found by demuxing (no decoding) the last `tail_bytes` of the file, and the whole file
// when the tail holds no packet of the stream. nullopt when no packet has a pts. Needed because
// a container's header may claim more than is there (a file cut short keeps its header) or
// nothing (an unfinished recording). A packet without a duration lasts one frame of
// `frame_ticks` (>= 1). Leaves the read position anywhere: seek before reading again.
std::optional<int64_t> last_packet_end(AVFormatContext* fmt, int si, int64_t file_size, int64_t frame_ticks,
                                       int64_t tail_bytes = int64_t(2) << 20);

}  // namespace d2e::media::detail
