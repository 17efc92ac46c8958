#include "media/probe.hpp"

#include "media/av_common.hpp"
#include "media/errors.hpp"

extern "C" {
#include <libavutil/pixdesc.h>
}

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>

namespace d2e::media {

using namespace detail;

static IntervalStats stats_of(std::vector<double> v) {
  IntervalStats s;
  s.count = v.size();
  if (v.empty()) return s;
  std::sort(v.begin(), v.end());
  s.min = v.front();
  s.max = v.back();
  double sum = 0;
  for (double x : v) sum += x;
  s.mean = sum / v.size();
  s.median = v.size() % 2 ? v[v.size() / 2] : (v[v.size() / 2 - 1] + v[v.size() / 2]) / 2;
  return s;
}

VideoProbe probe_video(const std::string& path, int threads) {
  Input in(path);
  AVFormatContext* fmt = in.fmt();
  int err = avformat_find_stream_info(fmt, nullptr);
  if (err < 0) throw MediaError(path, "cannot read stream information: " + av_error(err));
  int si = av_find_best_stream(fmt, AVMEDIA_TYPE_VIDEO, -1, -1, nullptr, 0);
  if (si < 0) throw MediaError(path, "no video stream in file");
  AVStream* st = fmt->streams[si];
  for (unsigned i = 0; i < fmt->nb_streams; ++i)
    if (static_cast<int>(i) != si) fmt->streams[i]->discard = AVDISCARD_ALL;
  CodecPtr dec = open_decoder(path, st, threads);

  VideoProbe p;
  p.path = path;
  p.container = fmt->iformat->name;
  p.codec = avcodec_get_name(st->codecpar->codec_id);
  const char* prof = avcodec_profile_name(st->codecpar->codec_id, st->codecpar->profile);
  p.profile = prof ? prof : "";
  p.width = st->codecpar->width;
  p.height = st->codecpar->height;
  const char* pf = av_get_pix_fmt_name(static_cast<AVPixelFormat>(st->codecpar->format));
  p.pixel_format = pf ? pf : "";
  p.nominal_fps = st->r_frame_rate.den > 0 ? av_q2d(st->r_frame_rate) : 0;
  // The stream's own duration where the container has one (as VideoReader does): an MP4 whose edit
  // list starts with an empty edit counts that delay in the container's duration.
  // Matroska's per-track DURATION tag next (the container's spans the subtitle track too).
  if (auto d = header_stream_duration(st)) p.header_duration_s = static_cast<double>(*d) * av_q2d(st->time_base);
  else p.header_duration_s = fmt->duration != AV_NOPTS_VALUE ? fmt->duration / double(AV_TIME_BASE) : 0;
  const int64_t frame_ticks = std::max<int64_t>(
      1, p.nominal_fps > 0 ? av_rescale_q(1, av_inv_q(av_d2q(p.nominal_fps, 100000)), st->time_base) : 1);
  int64_t first_ticks = INT64_MAX, end_ticks = INT64_MIN;
  p.has_b_frames = st->codecpar->video_delay;
  p.file_size = in.file_size();

  FramePtr frame = make_frame();
  PacketPtr pkt = make_packet();
  std::string read_error;
  auto drain = [&] {
    for (;;) {
      int e = avcodec_receive_frame(dec.get(), frame.get());
      if (e == AVERROR(EAGAIN) || e == AVERROR_EOF) return;
      if (e < 0) continue;
      ProbedFrame f;
      int64_t ts = frame->best_effort_timestamp != AV_NOPTS_VALUE ? frame->best_effort_timestamp : frame->pts;
      f.pts_ns = ts == AV_NOPTS_VALUE ? INT64_MIN : rescale_to_ns(ts, st->time_base);
      switch (frame->pict_type) {
        case AV_PICTURE_TYPE_I: f.type = 'I'; break;
        case AV_PICTURE_TYPE_P: f.type = 'P'; break;
        case AV_PICTURE_TYPE_B: f.type = 'B'; break;
        default: f.type = '?'; break;
      }
      f.key = frame->key_frame != 0;
      f.size = frame->pkt_size;
      p.frames.push_back(f);
      av_frame_unref(frame.get());
    }
  };
  for (;;) {
    err = av_read_frame(fmt, pkt.get());
    if (err < 0) {
      if (err != AVERROR_EOF) read_error = av_error(err);
      break;
    }
    if (pkt->stream_index == si) {
      p.video_bytes += pkt->size;
      const int64_t t = pkt->pts != AV_NOPTS_VALUE ? pkt->pts : pkt->dts;
      // Packets an edit list cuts off (AV_PKT_FLAG_DISCARD: decoded as references, never shown)
      // are not part of the video's time span.
      if (t != AV_NOPTS_VALUE && !(pkt->flags & AV_PKT_FLAG_DISCARD)) {
        first_ticks = std::min(first_ticks, t);
        end_ticks = std::max(end_ticks, t + (pkt->duration > 0 ? pkt->duration : frame_ticks));
      }
      avcodec_send_packet(dec.get(), pkt.get());
      drain();
    }
    av_packet_unref(pkt.get());
  }
  avcodec_send_packet(dec.get(), nullptr);
  drain();
  if (p.frames.empty())
    throw MediaError(path, "no decodable video frame" + (read_error.empty() ? "" : " (" + read_error + ")"));
  if (p.pixel_format.empty() && dec->pix_fmt != AV_PIX_FMT_NONE) p.pixel_format = av_get_pix_fmt_name(dec->pix_fmt);

  p.frame_count = static_cast<int64_t>(p.frames.size());
  if (end_ticks != INT64_MIN) {
    const int64_t start = st->start_time != AV_NOPTS_VALUE ? std::min(st->start_time, first_ticks) : first_ticks;
    p.duration_s = static_cast<double>(rescale_to_ns(end_ticks - start, st->time_base)) / 1e9;
  }
  std::vector<double> kf_frames, kf_secs;
  int64_t last_i = -1;
  for (size_t i = 0; i < p.frames.size(); ++i) {
    const auto& f = p.frames[i];
    if (f.type == 'I') {
      ++p.i_frames;
      if (last_i >= 0) {
        kf_frames.push_back(double(i - last_i));
        kf_secs.push_back((f.pts_ns - p.frames[last_i].pts_ns) / 1e9);
      }
      last_i = static_cast<int64_t>(i);
    } else if (f.type == 'P') ++p.p_frames;
    else if (f.type == 'B') ++p.b_frames;
    else ++p.other_frames;
    if (i > 0 && f.pts_ns <= p.frames[i - 1].pts_ns) p.pts_monotonic = false;
  }
  p.keyframe_interval_frames = stats_of(kf_frames);
  p.keyframe_interval_seconds = stats_of(kf_secs);

  // Frame rate: measured from presentation times.
  std::vector<int64_t> pts;
  for (const auto& f : p.frames) pts.push_back(f.pts_ns);
  std::sort(pts.begin(), pts.end());
  if (pts.size() >= 2) {
    double span = (pts.back() - pts.front()) / 1e9;
    p.average_fps = span > 0 ? (pts.size() - 1) / span : 0;
    std::vector<int64_t> steps;
    for (size_t i = 1; i < pts.size(); ++i) steps.push_back(pts[i] - pts[i - 1]);
    std::vector<int64_t> sorted = steps;
    std::nth_element(sorted.begin(), sorted.begin() + sorted.size() / 2, sorted.end());
    int64_t med = sorted[sorted.size() / 2];
    int64_t tick = rescale_to_ns(1, st->time_base);
    int64_t tol = std::max<int64_t>(tick, med / 100);
    p.constant_frame_rate = med > 0;
    for (int64_t s : steps)
      if (std::llabs(s - med) > tol) p.constant_frame_rate = false;
  } else {
    p.constant_frame_rate = true;
  }
  return p;
}

std::vector<PacketInfo> list_video_packets(const std::string& path, std::string* damage) {
  if (damage) damage->clear();
  Input in(path);
  AVFormatContext* fmt = in.fmt();
  int si = av_find_best_stream(fmt, AVMEDIA_TYPE_VIDEO, -1, -1, nullptr, 0);
  if (si < 0) {
    int err = avformat_find_stream_info(fmt, nullptr);
    if (err < 0) throw MediaError(path, "cannot read stream information: " + av_error(err));
    si = av_find_best_stream(fmt, AVMEDIA_TYPE_VIDEO, -1, -1, nullptr, 0);
  }
  if (si < 0) throw MediaError(path, "no video stream in file");
  AVStream* st = fmt->streams[si];
  for (unsigned i = 0; i < fmt->nb_streams; ++i)
    if (static_cast<int>(i) != si) fmt->streams[i]->discard = AVDISCARD_ALL;
  std::vector<PacketInfo> out;
  PacketPtr pkt = make_packet();
  for (;;) {
    int err = av_read_frame(fmt, pkt.get());
    if (err == AVERROR_EOF) break;
    if (err < 0) {
      std::string what = "read error at byte offset " + std::to_string(avio_tell(fmt->pb)) + ": " + av_error(err);
      if (!damage) throw MediaError(path, what);
      *damage = std::move(what);
      break;
    }
    if (pkt->stream_index == si) {
      if (damage) {
        // A packet cut short by the end of the file (the MP4 demuxer returns what is there): the
        // damage, not a frame. Its index entry (MP4) or the file size tells.
        bool partial = (pkt->flags & AV_PKT_FLAG_CORRUPT) != 0 ||
                       (pkt->pos >= 0 && pkt->pos + pkt->size > in.file_size());
        if (!partial && pkt->pos >= 0 && pkt->dts != AV_NOPTS_VALUE) {
          int idx = av_index_search_timestamp(st, pkt->dts, AVSEEK_FLAG_ANY | AVSEEK_FLAG_BACKWARD);
          const AVIndexEntry* e = idx >= 0 ? avformat_index_get_entry(st, idx) : nullptr;
          partial = e && e->pos == pkt->pos && e->size > pkt->size;
        }
        if (partial) {
          *damage = "packet at byte offset " + std::to_string(pkt->pos) + " is cut short (" +
                    std::to_string(pkt->size) + " bytes left of it at the end of the file)";
          av_packet_unref(pkt.get());
          break;
        }
      }
      int64_t ts = pkt->pts != AV_NOPTS_VALUE ? pkt->pts : pkt->dts;
      out.push_back({ts == AV_NOPTS_VALUE ? INT64_MIN : rescale_to_ns(ts, st->time_base), pkt->size,
                     (pkt->flags & AV_PKT_FLAG_KEY) != 0});
    }
    av_packet_unref(pkt.get());
  }
  if (damage && damage->empty() && st->nb_frames > static_cast<int64_t>(out.size()))
    *damage = "the container lists " + std::to_string(st->nb_frames) + " frames but only " +
              std::to_string(out.size()) + " could be read (file cut short?)";
  else if (damage && !damage->empty() && st->nb_frames > static_cast<int64_t>(out.size()))
    *damage += "; the container lists " + std::to_string(st->nb_frames) + " frames, " + std::to_string(out.size()) +
               " were read";
  return out;
}

static nlohmann::json stats_json(const IntervalStats& s) {
  return {{"count", s.count}, {"min", s.min}, {"max", s.max}, {"mean", s.mean}, {"median", s.median}};
}

std::string to_json(const VideoProbe& p, bool include_frames) {
  nlohmann::json j = {
      {"path", p.path},
      {"container", p.container},
      {"codec", p.codec},
      {"profile", p.profile},
      {"pixel_format", p.pixel_format},
      {"width", p.width},
      {"height", p.height},
      {"nominal_fps", p.nominal_fps},
      {"average_fps", p.average_fps},
      {"constant_frame_rate", p.constant_frame_rate},
      {"duration_s", p.duration_s},
      {"header_duration_s", p.header_duration_s},
      {"frame_count", p.frame_count},
      {"frame_types", {{"I", p.i_frames}, {"P", p.p_frames}, {"B", p.b_frames}, {"other", p.other_frames}}},
      {"has_b_frames", p.has_b_frames},
      {"keyframe_interval_frames", stats_json(p.keyframe_interval_frames)},
      {"keyframe_interval_seconds", stats_json(p.keyframe_interval_seconds)},
      {"video_bytes", p.video_bytes},
      {"file_size", p.file_size},
      {"pts_monotonic", p.pts_monotonic},
  };
  if (include_frames) {
    auto arr = nlohmann::json::array();
    for (const auto& f : p.frames)
      arr.push_back({{"pts_ns", f.pts_ns}, {"type", std::string(1, f.type)}, {"key", f.key}, {"size", f.size}});
    j["frames"] = arr;
  }
  // A path (or codec string) that is not UTF-8 must not make the JSON library throw: bytes that are
  // not valid UTF-8 become U+FFFD.
  return j.dump(2, ' ', false, nlohmann::json::error_handler_t::replace);
}

std::string to_text(const VideoProbe& p) {
  std::string s;
  char b[512];
  auto pct = [&](int64_t n) { return p.frame_count ? 100.0 * n / p.frame_count : 0.0; };
  std::snprintf(b, sizeof b, "File:        %s (%lld bytes)\n", p.path.c_str(), static_cast<long long>(p.file_size));
  s += b;
  std::snprintf(b, sizeof b, "Container:   %s\nCodec:       %s %s, %s\nResolution:  %dx%d\n", p.container.c_str(),
                p.codec.c_str(), p.profile.c_str(), p.pixel_format.c_str(), p.width, p.height);
  s += b;
  std::snprintf(b, sizeof b, "Frame rate:  %.2f fps measured, %.2f fps nominal, %s\n", p.average_fps, p.nominal_fps,
                p.constant_frame_rate ? "constant (CFR)" : "variable (VFR)");
  s += b;
  std::string header_note;
  if (std::fabs(p.header_duration_s - p.duration_s) > std::max(0.05, p.nominal_fps > 0 ? 2.0 / p.nominal_fps : 0.0)) {
    char hb[96];
    std::snprintf(hb, sizeof hb, " (the header says %.3f s%s)", p.header_duration_s,
                  p.header_duration_s > p.duration_s ? ": the file is cut short" : "");
    header_note = hb;
  }
  std::snprintf(b, sizeof b, "Duration:    %.3f s%s\nFrames:      %lld (%lld video bytes, %.1f KB/frame)\n",
                p.duration_s, header_note.c_str(), static_cast<long long>(p.frame_count),
                static_cast<long long>(p.video_bytes), p.frame_count ? p.video_bytes / 1024.0 / p.frame_count : 0.0);
  s += b;
  std::snprintf(b, sizeof b, "Frame types: I %lld (%.1f%%), P %lld (%.1f%%), B %lld (%.1f%%)%s\n",
                static_cast<long long>(p.i_frames), pct(p.i_frames), static_cast<long long>(p.p_frames),
                pct(p.p_frames), static_cast<long long>(p.b_frames), pct(p.b_frames),
                p.other_frames ? (", other " + std::to_string(p.other_frames)).c_str() : "");
  s += b;
  const auto& f = p.keyframe_interval_frames;
  const auto& t = p.keyframe_interval_seconds;
  if (f.count == 0) {
    s += "Keyframe interval: n/a (fewer than two I-frames)\n";
  } else {
    std::snprintf(b, sizeof b,
                  "Keyframe interval (%zu intervals):\n  frames:  min %.0f  max %.0f  mean %.2f  median %.1f\n"
                  "  seconds: min %.3f  max %.3f  mean %.3f  median %.3f\n",
                  f.count, f.min, f.max, f.mean, f.median, t.min, t.max, t.mean, t.median);
    s += b;
    s += f.max == f.min ? "  fixed GOP size\n" : "  variable GOP size\n";
  }
  if (!p.pts_monotonic) s += "Warning: presentation timestamps are not strictly increasing\n";
  return s;
}

}  // namespace d2e::media
