#include "media/av_common.hpp"

#include "media/errors.hpp"

#include <sys/stat.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fcntl.h>
#include <unistd.h>

namespace d2e::media::detail {

std::string av_error(int err) {
  char buf[AV_ERROR_MAX_STRING_SIZE] = {};
  av_strerror(err, buf, sizeof buf);
  return buf;
}

FramePtr make_frame() {
  FramePtr f(av_frame_alloc());
  if (!f) throw std::bad_alloc();
  return f;
}

PacketPtr make_packet() {
  PacketPtr p(av_packet_alloc());
  if (!p) throw std::bad_alloc();
  return p;
}

int64_t rescale_to_ns(int64_t ts, AVRational tb) { return av_rescale_q(ts, tb, AVRational{1, 1000000000}); }

int seek_to_start(AVFormatContext* fmt, int si) {
  AVStream* st = fmt->streams[si];
  int64_t ts = st->start_time != AV_NOPTS_VALUE ? st->start_time : 0;
  if (avformat_index_get_entries_count(st) > 0) ts = std::min(ts, avformat_index_get_entry(st, 0)->timestamp);
  int err = av_seek_frame(fmt, si, ts, AVSEEK_FLAG_BACKWARD);
  if (err < 0) err = avformat_seek_file(fmt, si, INT64_MIN, ts, ts, 0);
  return err;
}

Input::Input(const std::string& path, int io_buffer) : path_(path) {
  quiet_ffmpeg_logs();
  fd_ = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd_ < 0) throw MediaError(path, std::string("cannot open file: ") + std::strerror(errno));
  struct stat stbuf {};
  if (fstat(fd_, &stbuf) != 0 || !S_ISREG(stbuf.st_mode)) {
    ::close(fd_);
    throw MediaError(path, "not a regular file");
  }
  size_ = stbuf.st_size;
  auto* buf = static_cast<uint8_t*>(av_malloc(io_buffer));
  io_ = avio_alloc_context(buf, io_buffer, 0, this, &Input::read_cb, nullptr, &Input::seek_cb);
  if (!io_) {
    av_free(buf);
    ::close(fd_);
    throw std::bad_alloc();
  }
  fmt_ = avformat_alloc_context();
  fmt_->pb = io_;
  fmt_->flags |= AVFMT_FLAG_CUSTOM_IO;
  int err = avformat_open_input(&fmt_, path.c_str(), nullptr, nullptr);
  if (err < 0) {
    fmt_ = nullptr;  // freed by avformat_open_input on failure
    av_freep(&io_->buffer);
    avio_context_free(&io_);
    ::close(fd_);
    throw MediaError(path, "not a readable media file: " + av_error(err));
  }
}

Input::~Input() {
  avformat_close_input(&fmt_);
  if (io_) {
    av_freep(&io_->buffer);
    avio_context_free(&io_);
  }
  if (fd_ >= 0) ::close(fd_);
}

int Input::read_cb(void* opaque, uint8_t* buf, int size) {
  auto* self = static_cast<Input*>(opaque);
  ssize_t n;
  do {
    n = ::pread(self->fd_, buf, size, self->pos_);
  } while (n < 0 && errno == EINTR);
  if (n < 0) return AVERROR(errno);
  if (n == 0) return AVERROR_EOF;
  self->pos_ += n;
  self->bytes_read_ += static_cast<uint64_t>(n);
  return static_cast<int>(n);
}

int64_t Input::seek_cb(void* opaque, int64_t offset, int whence) {
  auto* self = static_cast<Input*>(opaque);
  switch (whence & ~AVSEEK_FORCE) {
    case AVSEEK_SIZE: return self->size_;
    case SEEK_SET: self->pos_ = offset; break;
    case SEEK_CUR: self->pos_ += offset; break;
    case SEEK_END: self->pos_ = self->size_ + offset; break;
    default: return AVERROR(EINVAL);
  }
  return self->pos_;
}

CodecPtr open_decoder(const std::string& path, AVStream* st, int threads) {
  const AVCodec* codec = avcodec_find_decoder(st->codecpar->codec_id);
  if (!codec)
    throw MediaError(path, std::string("unsupported codec '") + avcodec_get_name(st->codecpar->codec_id) +
                               "': no decoder in this FFmpeg build");
  CodecPtr ctx(avcodec_alloc_context3(codec));
  if (!ctx) throw std::bad_alloc();
  int err = avcodec_parameters_to_context(ctx.get(), st->codecpar);
  if (err < 0) throw MediaError(path, "bad codec parameters: " + av_error(err));
  ctx->pkt_timebase = st->time_base;
  ctx->thread_count = threads;
  if (threads != 1) ctx->thread_type = FF_THREAD_FRAME | FF_THREAD_SLICE;
  err = avcodec_open2(ctx.get(), codec, nullptr);
  if (err < 0) throw MediaError(path, std::string("cannot open ") + codec->name + " decoder: " + av_error(err));
  return ctx;
}

std::optional<int64_t> header_stream_duration(const AVStream* st) {
  if (st->duration != AV_NOPTS_VALUE && st->duration > 0) return st->duration;
  if (const AVDictionaryEntry* tag = av_dict_get(st->metadata, "DURATION", nullptr, 0)) {
    // "HH:MM:SS.fffffffff"
    unsigned h = 0, m = 0;
    double sec = 0;
    if (std::sscanf(tag->value, "%u:%u:%lf", &h, &m, &sec) == 3 && m < 60 && sec >= 0 && sec < 60) {
      const double total = h * 3600.0 + m * 60.0 + sec;
      if (total > 0 && total < 1e9)
        return av_rescale_q(std::llround(total * 1e6), AVRational{1, 1'000'000}, st->time_base);
    }
  }
  return std::nullopt;
}

std::optional<int64_t> last_packet_end(AVFormatContext* fmt, int si, int64_t file_size, int64_t frame_ticks,
                                       int64_t tail_bytes) {
  PacketPtr pkt = make_packet();
  frame_ticks = std::max<int64_t>(frame_ticks, 1);
  auto scan = [&](int64_t from) -> std::optional<int64_t> {
    int err = from > 0 ? av_seek_frame(fmt, -1, from, AVSEEK_FLAG_BYTE | AVSEEK_FLAG_ANY) : seek_to_start(fmt, si);
    if (err < 0 && from == 0) err = avio_seek(fmt->pb, 0, SEEK_SET) < 0 ? -1 : 0;
    if (err < 0) return std::nullopt;
    std::optional<int64_t> end;
    while (av_read_frame(fmt, pkt.get()) >= 0) {
      if (pkt->stream_index == si && !(pkt->flags & AV_PKT_FLAG_DISCARD)) {  // not cut off by an edit list
        const int64_t t = pkt->pts != AV_NOPTS_VALUE ? pkt->pts : pkt->dts;
        if (t != AV_NOPTS_VALUE) {
          const int64_t e = t + (pkt->duration > 0 ? pkt->duration : frame_ticks);
          if (!end || e > *end) end = e;
        }
      }
      av_packet_unref(pkt.get());
    }
    return end;
  };
  if (tail_bytes > 0 && file_size > tail_bytes) {
    if (auto e = scan(file_size - tail_bytes)) return e;
  }
  return scan(0);
}

}  // namespace d2e::media::detail
