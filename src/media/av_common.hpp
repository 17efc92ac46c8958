// Internal helpers of d2e_media: RAII holders for libav objects, error strings,
// opening an input through a byte-counting AVIOContext. Not part of the public API.
#pragma once

extern "C" {
#include <libavcodec/avcodec.h>
#include <libavformat/avformat.h>
#include <libavutil/avutil.h>
#include <libswscale/swscale.h>
}

#include <cstdint>
#include <memory>
#include <string>

namespace d2e::media::detail {

std::string av_error(int err);

struct FormatCloser { void operator()(AVFormatContext* f) const { avformat_close_input(&f); } };
struct CodecCloser { void operator()(AVCodecContext* c) const { avcodec_free_context(&c); } };
struct FrameFree { void operator()(AVFrame* f) const { av_frame_free(&f); } };
struct PacketFree { void operator()(AVPacket* p) const { av_packet_free(&p); } };
struct SwsFree { void operator()(SwsContext* s) const { sws_freeContext(s); } };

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

}  // namespace d2e::media::detail
