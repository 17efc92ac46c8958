#include "view/video.hpp"

#include "media/errors.hpp"
#include "media/ffmpeg.hpp"  // libavcodec, libavformat (loaded on first use)
#include "util/error.hpp"

extern "C" {
#include <libavutil/opt.h>
#include <libswscale/swscale.h>
}

#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <functional>
#include <map>
#include <unistd.h>
#include <vector>

namespace fs = std::filesystem;

namespace d2e::view {

namespace {

std::string av_err(int e) {
  char buf[AV_ERROR_MAX_STRING_SIZE] = {};
  av_strerror(e, buf, sizeof buf);
  return buf;
}

struct InCtx {
  AVFormatContext* f = nullptr;
  ~InCtx() { avformat_close_input(&f); }
};
struct OutCtx {
  AVFormatContext* f = nullptr;
  ~OutCtx() {
    if (f && f->pb) avio_closep(&f->pb);
    avformat_free_context(f);
  }
};
struct Codec {
  AVCodecContext* c = nullptr;
  ~Codec() { avcodec_free_context(&c); }
};
struct Frame {
  AVFrame* f = av_frame_alloc();
  ~Frame() { av_frame_free(&f); }
};
struct Packet {
  AVPacket* p = av_packet_alloc();
  ~Packet() { av_packet_free(&p); }
};
struct Sws {
  SwsContext* s = nullptr;
  ~Sws() { sws_freeContext(s); }
};

bool browser_plays_in_mp4(AVCodecID id) {
  return id == AV_CODEC_ID_H264 || id == AV_CODEC_ID_VP9 || id == AV_CODEC_ID_AV1;
}

class Converter {
 public:
  Converter(const std::string& in, const std::string& out) : in_(in), out_(out) {}

  PlayableVideo run() {
    media::quiet_ffmpeg_logs();
    check(avformat_open_input(&ic_.f, in_.c_str(), nullptr, nullptr), "cannot open");
    check(avformat_find_stream_info(ic_.f, nullptr), "cannot read stream info");
    si_ = av_find_best_stream(ic_.f, AVMEDIA_TYPE_VIDEO, -1, -1, nullptr, 0);
    if (si_ < 0) throw media::MediaError(in_, "no video stream");
    ist_ = ic_.f->streams[si_];
    for (unsigned i = 0; i < ic_.f->nb_streams; ++i)
      if (static_cast<int>(i) != si_) ic_.f->streams[i]->discard = AVDISCARD_ALL;
    result_.path = out_;
    result_.source_codec = avcodec_get_name(ist_->codecpar->codec_id);
    // Remuxing needs decode timestamps; Matroska has none, so reordered (B-frame) streams are
    // re-encoded.
    const bool remux = browser_plays_in_mp4(ist_->codecpar->codec_id) && ist_->codecpar->video_delay == 0;
    check(avformat_alloc_output_context2(&oc_.f, nullptr, "mp4", out_.c_str()), "cannot create the MP4 muxer");
    ost_ = avformat_new_stream(oc_.f, nullptr);
    if (!ost_) throw media::MediaError(in_, "cannot add the output stream");
    if (remux) open_remux();
    else open_transcode();
    check(avio_open(&oc_.f->pb, out_.c_str(), AVIO_FLAG_WRITE), "cannot write " + out_);
    AVDictionary* opts = nullptr;
    av_dict_set(&opts, "movflags", "frag_keyframe+empty_moov+default_base_moof", 0);
    av_dict_set(&opts, "use_editlist", "0", 0);  // output time = our timestamps, nothing shifted
    int e = avformat_write_header(oc_.f, &opts);
    av_dict_free(&opts);
    check(e, "cannot write the MP4 header");

    Packet pkt;
    while ((e = av_read_frame(ic_.f, pkt.p)) >= 0) {
      if (pkt.p->stream_index == si_) {
        if (remux) copy_packet(pkt.p);
        else decode_packet(pkt.p);
      }
      av_packet_unref(pkt.p);
    }
    if (e != AVERROR_EOF) throw media::MediaError(in_, "cannot read: " + av_err(e));
    if (!remux) {
      decode_packet(nullptr);
      encode(nullptr);
    }
    check(av_write_trailer(oc_.f), "cannot finish " + out_);
    avio_closep(&oc_.f->pb);
    result_.transcoded = !remux;
    result_.start_ns = offset_ == AV_NOPTS_VALUE ? 0 : av_rescale_q(offset_, ist_->time_base, {1, 1000000000});
    result_.size = fs::file_size(out_);
    return result_;
  }

 private:
  void check(int e, const std::string& what) {
    if (e < 0) throw media::MediaError(in_, what + ": " + av_err(e));
  }

  void open_remux() {
    check(avcodec_parameters_copy(ost_->codecpar, ist_->codecpar), "cannot copy codec parameters");
    ost_->codecpar->codec_tag = 0;
    ost_->time_base = ist_->time_base;
    result_.width = ist_->codecpar->width;
    result_.height = ist_->codecpar->height;
  }

  void copy_packet(AVPacket* p) {
    if (p->pts == AV_NOPTS_VALUE) return;
    if (p->dts == AV_NOPTS_VALUE) p->dts = p->pts;
    if (offset_ == AV_NOPTS_VALUE) offset_ = p->dts;
    p->pts -= offset_;
    p->dts -= offset_;
    if (p->dts < 0) return;  // before the first packet (out of order at the start): not playable
    if (last_dts_ != AV_NOPTS_VALUE && p->dts <= last_dts_) p->dts = last_dts_ + 1;
    if (p->pts < p->dts) p->pts = p->dts;
    if (p->duration <= 0) p->duration = default_duration();  // see frame_duration()
    last_dts_ = p->dts;
    p->stream_index = 0;
    p->pos = -1;
    av_packet_rescale_ts(p, ist_->time_base, ost_->time_base);
    result_.frames++;
    check(av_interleaved_write_frame(oc_.f, p), "cannot write a packet");
  }

  void open_transcode() {
    const AVCodec* dec = avcodec_find_decoder(ist_->codecpar->codec_id);
    if (!dec) throw media::MediaError(in_, "no decoder for " + result_.source_codec);
    dec_.c = avcodec_alloc_context3(dec);
    check(avcodec_parameters_to_context(dec_.c, ist_->codecpar), "cannot set up the decoder");
    dec_.c->thread_count = 0;
    dec_.c->pkt_timebase = ist_->time_base;
    check(avcodec_open2(dec_.c, dec, nullptr), "cannot open the " + result_.source_codec + " decoder");

    const AVCodec* enc = avcodec_find_encoder_by_name("libx264");
    if (!enc) throw media::MediaError(in_, "needs transcoding to H.264, but FFmpeg has no libx264 encoder");
    enc_.c = avcodec_alloc_context3(enc);
    result_.width = std::max(2, ist_->codecpar->width & ~1);
    result_.height = std::max(2, ist_->codecpar->height & ~1);
    enc_.c->width = result_.width;
    enc_.c->height = result_.height;
    enc_.c->pix_fmt = AV_PIX_FMT_YUV420P;
    enc_.c->time_base = ist_->time_base;
    enc_.c->gop_size = 30;
    enc_.c->max_b_frames = 0;
    enc_.c->thread_count = 0;
    if (oc_.f->oformat->flags & AVFMT_GLOBALHEADER) enc_.c->flags |= AV_CODEC_FLAG_GLOBAL_HEADER;
    av_opt_set(enc_.c->priv_data, "preset", "veryfast", 0);
    av_opt_set(enc_.c->priv_data, "crf", "23", 0);
    check(avcodec_open2(enc_.c, enc, nullptr), "cannot open the libx264 encoder");
    check(avcodec_parameters_from_context(ost_->codecpar, enc_.c), "cannot set the output parameters");
    ost_->time_base = enc_.c->time_base;
  }

  void decode_packet(AVPacket* p) {
    int e = avcodec_send_packet(dec_.c, p);
    if (e < 0 && e != AVERROR_EOF) return;  // a damaged packet: skip it, as players do
    while ((e = avcodec_receive_frame(dec_.c, frame_.f)) >= 0) {
      int64_t ts = frame_.f->best_effort_timestamp;
      if (ts == AV_NOPTS_VALUE) ts = frame_.f->pts;
      if (ts != AV_NOPTS_VALUE) {
        if (offset_ == AV_NOPTS_VALUE) offset_ = ts;
        int64_t t = ts - offset_;
        if (last_pts_ == AV_NOPTS_VALUE || t > last_pts_) {
          last_pts_ = t;
          durations_[t] = frame_duration();
          convert_and_encode(t);
        }
      }
      av_frame_unref(frame_.f);
    }
  }

  // The decoded frame's duration (source time base): the packet's, else one frame period of the
  // stream's rate. The muxer gives a packet without a duration the length of the gap before it,
  // so the last frame of a VFR video after a pause (0.5.1.mkv: 2.06 s -> 7.44 s) lasted 5.4 s
  // and the browser showed 12.8 s for a 7.5 s video.
  int64_t frame_duration() const {
#if LIBAVUTIL_VERSION_INT >= AV_VERSION_INT(57, 30, 100)
    int64_t d = frame_.f->duration;
#else
    int64_t d = frame_.f->pkt_duration;
#endif
    if (d > 0) return d;
    return default_duration();
  }
  int64_t default_duration() const {
    AVRational rate = ist_->avg_frame_rate;
    if (rate.num <= 0 || rate.den <= 0) rate = ist_->r_frame_rate;
    if (rate.num <= 0 || rate.den <= 0) rate = {30, 1};
    return std::max<int64_t>(1, av_rescale_q(1, av_inv_q(rate), ist_->time_base));
  }

  void convert_and_encode(int64_t pts) {
    sws_.s = sws_getCachedContext(sws_.s, frame_.f->width, frame_.f->height,
                                  static_cast<AVPixelFormat>(frame_.f->format), enc_.c->width, enc_.c->height,
                                  AV_PIX_FMT_YUV420P, SWS_BILINEAR, nullptr, nullptr, nullptr);
    if (!sws_.s) throw media::MediaError(in_, "cannot convert the frames' pixel format");
    Frame out;
    out.f->format = AV_PIX_FMT_YUV420P;
    out.f->width = enc_.c->width;
    out.f->height = enc_.c->height;
    check(av_frame_get_buffer(out.f, 0), "out of memory for a frame");
    sws_scale(sws_.s, frame_.f->data, frame_.f->linesize, 0, frame_.f->height, out.f->data, out.f->linesize);
    out.f->pts = pts;
    encode(out.f);
  }

  void encode(AVFrame* f) {
    check(avcodec_send_frame(enc_.c, f), "cannot encode a frame");
    Packet pkt;
    int e;
    while ((e = avcodec_receive_packet(enc_.c, pkt.p)) >= 0) {
      pkt.p->stream_index = 0;
      auto d = durations_.find(pkt.p->pts);
      if (d != durations_.end()) {
        pkt.p->duration = d->second;
        durations_.erase(durations_.begin(), std::next(d));
      } else if (pkt.p->duration <= 0) {
        pkt.p->duration = default_duration();
      }
      av_packet_rescale_ts(pkt.p, enc_.c->time_base, ost_->time_base);
      result_.frames++;
      check(av_interleaved_write_frame(oc_.f, pkt.p), "cannot write a packet");
    }
    if (e != AVERROR(EAGAIN) && e != AVERROR_EOF) check(e, "cannot encode a frame");
  }

  std::string in_, out_;
  InCtx ic_;
  OutCtx oc_;
  int si_ = -1;
  AVStream *ist_ = nullptr, *ost_ = nullptr;
  Codec dec_, enc_;
  Frame frame_;
  Sws sws_;
  std::map<int64_t, int64_t> durations_;  // pts -> duration of the frames sent to the encoder
  int64_t offset_ = AV_NOPTS_VALUE, last_dts_ = AV_NOPTS_VALUE, last_pts_ = AV_NOPTS_VALUE;
  PlayableVideo result_;
};

}  // namespace

PlayableVideo make_playable(const std::string& input, const std::string& output) {
  try {
    return Converter(input, output).run();
  } catch (...) {
    std::error_code ec;
    fs::remove(output, ec);
    throw;
  }
}

VideoCache::VideoCache(fs::path dir, uint64_t max_bytes) : dir_(std::move(dir)), max_bytes_(max_bytes) {
  if (dir_.empty()) {
    std::string tmpl = (fs::temp_directory_path() / "owl-view-XXXXXX").string();
    if (!mkdtemp(tmpl.data())) throw d2e::Error("cannot create a cache folder", tmpl);
    dir_ = tmpl;
    own_dir_ = true;
  } else {
    fs::create_directories(dir_);
  }
}

VideoCache::~VideoCache() {
  std::error_code ec;
  if (own_dir_) fs::remove_all(dir_, ec);
}

std::shared_ptr<const PlayableVideo> VideoCache::get(const std::string& source) {
  const auto size = fs::file_size(source);
  const auto mtime = fs::last_write_time(source).time_since_epoch().count();
  const std::string key = source + "|" + std::to_string(size) + "|" + std::to_string(mtime);
  std::promise<std::shared_ptr<const PlayableVideo>> promise;
  std::string out;
  {
    std::unique_lock<std::mutex> lock(mu_);
    auto it = entries_.find(key);
    if (it != entries_.end()) {
      it->second.serial = ++serial_;
      auto f = it->second.result;
      lock.unlock();
      return f.get();  // a failed conversion rethrows here (and is tried again next time)
    }
    entries_[key] = {promise.get_future().share(), ++serial_};
    out = (dir_ / (std::to_string(std::hash<std::string>{}(key)) + "-" + std::to_string(serial_) + ".mp4")).string();
  }
  try {
    auto v = std::make_shared<const PlayableVideo>(make_playable(source, out));
    promise.set_value(v);
    std::lock_guard<std::mutex> lock(mu_);
    evict_locked(key);
    return v;
  } catch (...) {
    promise.set_exception(std::current_exception());
    std::lock_guard<std::mutex> lock(mu_);
    entries_.erase(key);
    throw;
  }
}

void VideoCache::evict_locked(const std::string& keep) {
  for (;;) {
    uint64_t total = 0;
    std::map<std::string, Entry>::iterator oldest = entries_.end();
    for (auto it = entries_.begin(); it != entries_.end(); ++it) {
      if (it->second.result.wait_for(std::chrono::seconds(0)) != std::future_status::ready) continue;
      try {
        total += it->second.result.get()->size;
      } catch (...) {
        continue;
      }
      if (it->first == keep) continue;
      if (oldest == entries_.end() || it->second.serial < oldest->second.serial) oldest = it;
    }
    if (total <= max_bytes_ || oldest == entries_.end()) return;
    // A file being served stays readable after its name is removed (the server holds it open).
    std::error_code ec;
    fs::remove(oldest->second.result.get()->path, ec);
    entries_.erase(oldest);
  }
}

}  // namespace d2e::view
