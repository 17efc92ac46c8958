#include "media/transcode.hpp"

#include "media/av_common.hpp"
#include "media/errors.hpp"
#include "util/progress.hpp"
#include "util/same_file.hpp"

extern "C" {
#include <libavutil/opt.h>
}

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <map>
#include <optional>

namespace d2e::media {

using namespace detail;

namespace {

struct OutputFile {
  std::string path;
  AVFormatContext* fmt = nullptr;
  bool opened = false, header = false;
  ~OutputFile() {
    if (fmt) {
      if (opened) avio_closep(&fmt->pb);
      avformat_free_context(fmt);
    }
  }
};

int even(int v) { return v < 2 ? 2 : v & ~1; }

}  // namespace

TranscodeResult transcode(const std::string& input, const std::string& output, const TranscodeOptions& o) {
  if (o.keyint < 1) throw MediaError(output, "keyframe interval must be at least 1");
  if (o.crf < 0 || o.crf > 51) throw MediaError(output, "CRF must be in 0..51");
  if (o.fps < 0 || !std::isfinite(o.fps)) throw MediaError(output, "fps must be positive");
  for (auto [v, name] : {std::pair{o.width, "width"}, std::pair{o.height, "height"}}) {
    if (v < -1)
      throw MediaError(output, std::string(name) + " " + std::to_string(v) +
                                   ": must be positive, 0 (keep) or -1 (keep aspect ratio)");
    if (v > 0 && (v % 2 != 0 || v > 16384))
      throw MediaError(output,
                       std::string(name) + " " + std::to_string(v) + ": must be even (4:2:0 video) and at most 16384");
  }
  if (o.width < 0 && o.height < 0) throw MediaError(output, "width and height cannot both be -1");
  d2e::ensure_output_distinct(output, {input}, "output");
  quiet_ffmpeg_logs();
  Input in(input);
  AVFormatContext* ifmt = in.fmt();
  int err = avformat_find_stream_info(ifmt, nullptr);
  if (err < 0) throw MediaError(input, "cannot read stream information: " + av_error(err));
  int vi = av_find_best_stream(ifmt, AVMEDIA_TYPE_VIDEO, -1, -1, nullptr, 0);
  if (vi < 0) throw MediaError(input, "no video stream in file");
  AVStream* ist = ifmt->streams[vi];
  CodecPtr dec = open_decoder(input, ist, 0);

  OutputFile out;
  out.path = output;
  err = avformat_alloc_output_context2(&out.fmt, nullptr, nullptr, output.c_str());
  if (err < 0 || !out.fmt)
    throw MediaError(output, "cannot choose an output container from the file name: " + av_error(err));

  const AVCodec* codec = avcodec_find_encoder_by_name(o.codec.c_str());
  if (!codec) throw MediaError(output, "encoder '" + o.codec + "' is not available in this FFmpeg build");
  bool x265 = o.codec == "libx265";
  CodecPtr enc(avcodec_alloc_context3(codec));

  int sw = ist->codecpar->width, sh = ist->codecpar->height;
  if (sw <= 0 || sh <= 0) throw MediaError(input, "video stream has no size");
  int w = o.width > 0 ? o.width : sw, h = o.height > 0 ? o.height : sh;
  if (o.width < 0 && o.height > 0) w = static_cast<int>(std::lround(double(sw) * o.height / sh));
  if (o.height < 0 && o.width > 0) h = static_cast<int>(std::lround(double(sh) * o.width / sw));
  w = even(w);
  h = even(h);
  enc->width = w;
  enc->height = h;
  enc->pix_fmt = AV_PIX_FMT_YUV420P;
  enc->sample_aspect_ratio = AVRational{1, 1};
  AVRational in_rate = ist->avg_frame_rate.num > 0 ? ist->avg_frame_rate : ist->r_frame_rate;
  AVRational out_rate = o.fps > 0 ? av_d2q(o.fps, 100000) : in_rate;
  enc->time_base = o.fps > 0 ? av_inv_q(out_rate) : ist->time_base;
  if (out_rate.num > 0) enc->framerate = out_rate;
  enc->gop_size = o.keyint;
  enc->keyint_min = o.keyint;
  enc->max_b_frames = 0;
  enc->thread_count = o.threads;
  if (out.fmt->oformat->flags & AVFMT_GLOBALHEADER) enc->flags |= AV_CODEC_FLAG_GLOBAL_HEADER;
  std::string params = "keyint=" + std::to_string(o.keyint) + ":min-keyint=" + std::to_string(o.keyint) +
                       ":scenecut=0:bframes=0";
  if (x265) params += ":open-gop=0:log-level=error";
  if (!o.codec_params.empty()) params += ":" + o.codec_params;
  av_opt_set(enc->priv_data, "preset", o.preset.c_str(), 0);
  if (!o.tune.empty()) {
    err = av_opt_set(enc->priv_data, "tune", o.tune.c_str(), 0);
    if (err < 0) throw MediaError(output, "cannot set " + o.codec + " tune '" + o.tune + "': " + av_error(err));
  }
  av_opt_set_double(enc->priv_data, "crf", o.crf, 0);
  err = av_opt_set(enc->priv_data, x265 ? "x265-params" : "x264-params", params.c_str(), 0);
  if (err < 0 && (x265 || o.codec == "libx264"))
    throw MediaError(output, "cannot set " + o.codec + " parameters: " + av_error(err));
  err = avcodec_open2(enc.get(), codec, nullptr);
  if (err < 0) throw MediaError(output, "cannot open encoder " + o.codec + ": " + av_error(err));

  AVStream* ost = avformat_new_stream(out.fmt, nullptr);
  avcodec_parameters_from_context(ost->codecpar, enc.get());
  ost->time_base = enc->time_base;
  if (out_rate.num > 0) ost->avg_frame_rate = out_rate;

  std::map<int, AVStream*> copied;  // input stream index -> output stream
  for (unsigned i = 0; i < ifmt->nb_streams; ++i) {
    AVStream* s = ifmt->streams[i];
    auto type = s->codecpar->codec_type;
    bool keep = (type == AVMEDIA_TYPE_AUDIO && o.keep_audio) || (type == AVMEDIA_TYPE_SUBTITLE && o.keep_subtitles);
    if (!keep || static_cast<int>(i) == vi) {
      if (static_cast<int>(i) != vi) s->discard = AVDISCARD_ALL;
      continue;
    }
    if (avformat_query_codec(out.fmt->oformat, s->codecpar->codec_id, FF_COMPLIANCE_NORMAL) != 1) {
      std::fprintf(stderr, "note: %s stream %u (%s) cannot be stored in '%s'; dropped\n",
                   av_get_media_type_string(type), i, avcodec_get_name(s->codecpar->codec_id), output.c_str());
      s->discard = AVDISCARD_ALL;
      continue;
    }
    AVStream* os = avformat_new_stream(out.fmt, nullptr);
    avcodec_parameters_copy(os->codecpar, s->codecpar);
    os->codecpar->codec_tag = 0;
    os->time_base = s->time_base;
    copied[static_cast<int>(i)] = os;
  }

  auto cleanup_output = [&] {
    if (out.opened) avio_closep(&out.fmt->pb);
    out.opened = false;
    std::error_code ec;
    std::filesystem::remove(output, ec);
  };
  if (!(out.fmt->oformat->flags & AVFMT_NOFILE)) {
    err = avio_open(&out.fmt->pb, output.c_str(), AVIO_FLAG_WRITE);
    if (err < 0) throw MediaError(output, "cannot create output file: " + av_error(err));
    out.opened = true;
  }
  err = avformat_write_header(out.fmt, nullptr);
  if (err < 0) {
    cleanup_output();
    throw MediaError(output, "cannot write container header: " + av_error(err));
  }

  TranscodeResult res;
  res.width = w;
  res.height = h;
  PacketPtr pkt = make_packet(), opkt = make_packet();
  FramePtr frame = make_frame(), yuv = make_frame(), held = make_frame();
  yuv->format = AV_PIX_FMT_YUV420P;
  yuv->width = w;
  yuv->height = h;
  std::unique_ptr<SwsContext, SwsFree> sws;
  int sws_w = 0, sws_h = 0, sws_f = -1;
  int64_t last_pts = INT64_MIN;  // last output pts (encoder time base)
  bool have_held = false;
  int64_t held_pts = 0;  // held frame's input pts
  int64_t slot = 0;      // next CFR output slot (in 1/fps units)
  bool slot_started = false;

  double total_s = ifmt->duration > 0 ? ifmt->duration / double(AV_TIME_BASE) : 0;
  double rate = in_rate.num > 0 ? av_q2d(in_rate) : 30;
  d2e::Progress progress("transcode " + std::filesystem::path(input).filename().string(),
                         static_cast<uint64_t>(total_s * rate), "frames");
  progress.set_enabled(o.progress);

  auto write_packets = [&]() {
    for (;;) {
      int e = avcodec_receive_packet(enc.get(), opkt.get());
      if (e == AVERROR(EAGAIN) || e == AVERROR_EOF) return;
      if (e < 0) throw MediaError(output, "encoder failed: " + av_error(e));
      av_packet_rescale_ts(opkt.get(), enc->time_base, ost->time_base);
      opkt->stream_index = ost->index;
      e = av_interleaved_write_frame(out.fmt, opkt.get());
      if (e < 0) throw MediaError(output, "cannot write packet: " + av_error(e));
    }
  };
  auto encode = [&](AVFrame* src, int64_t pts) {
    if (!sws || src->width != sws_w || src->height != sws_h || src->format != sws_f) {
      sws.reset(sws_getContext(src->width, src->height, static_cast<AVPixelFormat>(src->format), w, h,
                               AV_PIX_FMT_YUV420P, SWS_BICUBIC, nullptr, nullptr, nullptr));
      if (!sws) throw MediaError(input, "cannot convert the decoded pixel format");
      sws_w = src->width;
      sws_h = src->height;
      sws_f = src->format;
    }
    if (av_frame_make_writable(yuv.get()) < 0 && av_frame_get_buffer(yuv.get(), 0) < 0) throw std::bad_alloc();
    if (!yuv->data[0] && av_frame_get_buffer(yuv.get(), 0) < 0) throw std::bad_alloc();
    sws_scale(sws.get(), src->data, src->linesize, 0, src->height, yuv->data, yuv->linesize);
    if (pts <= last_pts) pts = last_pts + 1;  // strictly increasing
    last_pts = pts;
    yuv->pts = pts;
    yuv->pict_type = AV_PICTURE_TYPE_NONE;
    int e = avcodec_send_frame(enc.get(), yuv.get());
    if (e < 0) throw MediaError(output, "encoder rejected a frame: " + av_error(e));
    ++res.frames_out;
    write_packets();
  };
  // CFR: slot n shows the last input frame at or before its time.
  auto slot_ticks_in = [&](int64_t n) {  // slot time in input time base
    return av_rescale_q(n, enc->time_base, ist->time_base);
  };
  auto on_frame = [&](AVFrame* f) {
    int64_t p = f->best_effort_timestamp != AV_NOPTS_VALUE ? f->best_effort_timestamp : f->pts;
    if (p == AV_NOPTS_VALUE) p = have_held ? held_pts + 1 : 0;
    ++res.frames_in;
    progress.update(static_cast<uint64_t>(res.frames_in));
    if (o.fps <= 0) {
      encode(f, av_rescale_q(p, ist->time_base, enc->time_base));
      return;
    }
    if (!slot_started) {
      slot = av_rescale_q_rnd(p, ist->time_base, enc->time_base, AV_ROUND_DOWN);
      slot_started = true;
    }
    if (have_held) {
      while (slot_ticks_in(slot) < p) encode(held.get(), slot++);
    }
    av_frame_unref(held.get());
    av_frame_move_ref(held.get(), f);
    held_pts = p;
    have_held = true;
  };

  FramePtr dframe = make_frame();
  auto drain_decoder = [&] {
    for (;;) {
      int e = avcodec_receive_frame(dec.get(), dframe.get());
      if (e == AVERROR(EAGAIN) || e == AVERROR_EOF) return;
      if (e < 0) continue;
      on_frame(dframe.get());
      av_frame_unref(dframe.get());
    }
  };
  try {
    for (;;) {
      err = av_read_frame(ifmt, pkt.get());
      if (err < 0) {
        if (err != AVERROR_EOF && !avio_feof(ifmt->pb))
          throw MediaError(input,
                           "read error at byte offset " + std::to_string(avio_tell(ifmt->pb)) + ": " + av_error(err));
        break;
      }
      if (pkt->stream_index == vi) {
        avcodec_send_packet(dec.get(), pkt.get());  // undecodable packets are skipped
        drain_decoder();
      } else if (auto it = copied.find(pkt->stream_index); it != copied.end()) {
        av_packet_rescale_ts(pkt.get(), ifmt->streams[pkt->stream_index]->time_base, it->second->time_base);
        pkt->stream_index = it->second->index;
        pkt->pos = -1;
        int e = av_interleaved_write_frame(out.fmt, pkt.get());
        if (e < 0) throw MediaError(output, "cannot write packet: " + av_error(e));
      }
      av_packet_unref(pkt.get());
    }
    avcodec_send_packet(dec.get(), nullptr);
    drain_decoder();
    if (o.fps > 0 && have_held) {
      // The last input frame lasts one input frame duration (nominal rate), as in ffmpeg's CFR mode.
      AVRational frame_dur = in_rate.num > 0 ? av_inv_q(in_rate) : av_inv_q(out_rate);
      int64_t end = held_pts + std::max<int64_t>(1, av_rescale_q(1, frame_dur, ist->time_base));
      while (slot_ticks_in(slot) < end || res.frames_out == 0) encode(held.get(), slot++);
    }
    if (res.frames_in == 0) throw MediaError(input, "no decodable video frame");
    avcodec_send_frame(enc.get(), nullptr);
    write_packets();
    err = av_write_trailer(out.fmt);
    if (err < 0) throw MediaError(output, "cannot finish the container: " + av_error(err));
  } catch (...) {
    cleanup_output();
    throw;
  }
  progress.finish();
  return res;
}

}  // namespace d2e::media
