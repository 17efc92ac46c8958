#include "media/video_reader.hpp"

#include "media/av_common.hpp"
#include "media/frame_converter.hpp"

extern "C" {
#include <libavutil/mathematics.h>
}

#include <algorithm>
#include <climits>
#include <numeric>

namespace d2e::media {

using namespace detail;

namespace {

struct Query {
  int64_t ticks;   // request time in stream time-base ticks (rounded to nearest)
  int64_t pts_ns;  // as asked
  size_t index;    // position in the request list
};

}  // namespace

struct VideoReader::Impl {
  ReaderOptions opts;
  std::unique_ptr<Input> input;
  AVStream* st = nullptr;
  int si = -1;
  CodecPtr dec;
  VideoInfo info;
  int64_t begin_ticks = 0, end_ticks = INT64_MAX;
  FrameConverter conv;
  FramePtr frame = make_frame();
  PacketPtr pkt = make_packet();
  bool draining = false, eof = false;
  std::string read_error;  // set when the demuxer failed with something other than EOF
  uint64_t frames_decoded = 0, seeks = 0, frames_since_seek = 0;
  int64_t stop_after = INT64_MAX;  // ticks; see next_frame
  bool stopped_early = false;

  int64_t ns_to_ticks(int64_t ns) const {
    return av_rescale_q_rnd(ns, AVRational{1, 1000000000}, st->time_base,
                            static_cast<AVRounding>(AV_ROUND_NEAR_INF | AV_ROUND_PASS_MINMAX));
  }
  int64_t ticks_to_ns(int64_t t) const {
    if (t == INT64_MAX) return INT64_MAX;
    return av_rescale_q(t, st->time_base, AVRational{1, 1000000000});
  }

  void open(const std::string& path) {
    input = std::make_unique<Input>(path, opts.io_buffer);
    AVFormatContext* fmt = input->fmt();
    si = av_find_best_stream(fmt, AVMEDIA_TYPE_VIDEO, -1, -1, nullptr, 0);
    bool need_info = si < 0;
    if (!need_info) {
      AVCodecParameters* par = fmt->streams[si]->codecpar;
      need_info = par->codec_id == AV_CODEC_ID_NONE || par->width <= 0 || par->height <= 0;
    }
    if (need_info) {
      int err = avformat_find_stream_info(fmt, nullptr);
      if (err < 0) throw MediaError(path, "cannot read stream information: " + av_error(err));
      si = av_find_best_stream(fmt, AVMEDIA_TYPE_VIDEO, -1, -1, nullptr, 0);
    }
    if (si < 0) throw MediaError(path, "no video stream in file");
    st = fmt->streams[si];
    for (unsigned i = 0; i < fmt->nb_streams; ++i)
      if (static_cast<int>(i) != si) fmt->streams[i]->discard = AVDISCARD_ALL;
    dec = open_decoder(path, st, opts.threads);

    info.path = path;
    info.container = fmt->iformat ? fmt->iformat->name : "";
    info.codec = avcodec_get_name(st->codecpar->codec_id);
    info.width = st->codecpar->width;
    info.height = st->codecpar->height;
    info.time_base_num = st->time_base.num;
    info.time_base_den = st->time_base.den;
    AVRational r = st->avg_frame_rate.num > 0 ? st->avg_frame_rate : st->r_frame_rate;
    info.nominal_fps = r.num > 0 && r.den > 0 ? av_q2d(r) : 0.0;
    info.file_size = input->file_size();

    // begin = pts of the first decoded frame (as MediaRef does). The demuxer is at the start.
    reset_decoding();
    if (!next_frame())
      throw MediaError(path, read_error.empty() ? "no decodable video frame in file"
                                                : "no decodable video frame in file (" + read_error + ")");
    begin_ticks = frame_pts();
    int64_t start = st->start_time != AV_NOPTS_VALUE ? st->start_time : begin_ticks;
    // The stream's own duration, else Matroska's per-track tag, else the container's.
    const std::optional<int64_t> own = header_stream_duration(st);
    int64_t dur = own ? *own : AV_NOPTS_VALUE;
    if (!own && fmt->duration != AV_NOPTS_VALUE && fmt->duration > 0)
      dur = av_rescale_q(fmt->duration, AVRational{1, AV_TIME_BASE}, st->time_base);
    end_ticks = dur == AV_NOPTS_VALUE ? INT64_MAX : start + dur;
    info.begin_ns = ticks_to_ns(begin_ticks);
    if (dur == AV_NOPTS_VALUE) info.end_ns = INT64_MAX;
    else if (own) info.end_ns = ticks_to_ns(end_ticks);
    else info.end_ns = ticks_to_ns(start) + fmt->duration * 1000;  // container duration is in microseconds
    // The header may claim more than the file holds (cut short) or nothing (unfinished): the
    // real end is that of the last packet. A header within two frames (at least 50 ms) of it is
    // kept (it may add the last frame's display time).
    const int64_t frame_ticks = std::max<int64_t>(
        1, info.nominal_fps > 0 ? av_rescale_q(1, av_inv_q(av_d2q(info.nominal_fps, 100000)), st->time_base) : 1);
    if (auto real = last_packet_end(fmt, si, info.file_size, frame_ticks)) {
      const int64_t tol = std::max(2 * frame_ticks, ns_to_ticks(50'000'000));
      const bool header_agrees = end_ticks != INT64_MAX && end_ticks <= *real + tol && end_ticks >= *real - tol;
      if (!header_agrees) {
        end_ticks = *real;
        info.end_ns = ticks_to_ns(*real);
      }
    }
    // The decoder's size (e.g. 1026x1018 for a 1025x1017 capture padded by the encoder) is what
    // every decoded frame has, so report that rather than the container's display size.
    info.width = frame->width;
    info.height = frame->height;
    av_frame_unref(frame.get());
    // No seek back here: every decode starts with its own seek.
  }

  static int64_t pts_of(const AVFrame* f) {
    return f->best_effort_timestamp != AV_NOPTS_VALUE ? f->best_effort_timestamp : f->pts;
  }
  int64_t frame_pts() const { return pts_of(frame.get()); }

  void reset_decoding() {
    avcodec_flush_buffers(dec.get());
    draining = false;
    eof = false;
    stopped_early = false;
    frames_since_seek = 0;
    read_error.clear();
  }

  // Seek to the keyframe at or before target (INT64_MIN or at most begin: the start of the file).
  void seek_ticks(int64_t target) {
    ++seeks;
    int err;
    if (target == INT64_MIN || target <= begin_ticks) {
      err = seek_to_start(input->fmt(), si);
    } else {
      err = av_seek_frame(input->fmt(), si, target, AVSEEK_FLAG_BACKWARD);
      if (err < 0) err = avformat_seek_file(input->fmt(), si, INT64_MIN, target, target, 0);
    }
    reset_decoding();
    if (err < 0) read_error = "seek failed: " + av_error(err);
  }

  // Decodes the next video frame into `frame`; false at end of stream (or on a read error,
  // then read_error says what happened).
  bool next_frame() {
    int decoder_errors = 0;
    for (;;) {
      int err = avcodec_receive_frame(dec.get(), frame.get());
      if (err == 0) {
        if (frame_pts() == AV_NOPTS_VALUE) {
          av_frame_unref(frame.get());
          continue;
        }
        ++frames_decoded;
        ++frames_since_seek;
        return true;
      }
      if (err == AVERROR_EOF) {
        eof = true;
        return false;
      }
      if (err != AVERROR(EAGAIN)) {  // a broken frame: skip it, unless the decoder is stuck
        if (++decoder_errors > 1000) {
          read_error = "decoder keeps failing: " + av_error(err);
          eof = true;
          return false;
        }
        continue;
      }
      if (draining) {
        eof = true;
        return false;
      }
      err = av_read_frame(input->fmt(), pkt.get());
      if (err < 0) {
        if (err != AVERROR_EOF && !(input->fmt()->pb && avio_feof(input->fmt()->pb)))
          read_error = "read error at byte offset " + std::to_string(avio_tell(input->fmt()->pb)) + ": " +
                       av_error(err);
        draining = true;
        avcodec_send_packet(dec.get(), nullptr);
        continue;
      }
      if (pkt->stream_index == si) {
        // Without frame reordering, a packet later than every wanted time ends the stretch:
        // drain the decoder instead of reading and decoding one more frame.
        if (stop_after != INT64_MAX && frames_since_seek > 0 && pkt->pts != AV_NOPTS_VALUE && pkt->pts > stop_after &&
            st->codecpar->video_delay == 0 && dec->has_b_frames == 0) {
          stopped_early = true;
          draining = true;
          av_packet_unref(pkt.get());
          avcodec_send_packet(dec.get(), nullptr);
          continue;
        }
        avcodec_send_packet(dec.get(), pkt.get());  // bad data: skipped by the decoder
      }
      av_packet_unref(pkt.get());
    }
  }

  // Keyframe at or before ticks according to the demuxer's index, or INT64_MIN if unknown.
  int64_t index_keyframe_before(int64_t ticks) const {
    int i = av_index_search_timestamp(st, ticks, AVSEEK_FLAG_BACKWARD);
    if (i < 0) return INT64_MIN;
    const AVIndexEntry* e = avformat_index_get_entry(st, i);
    return e ? e->timestamp : INT64_MIN;
  }

  void decode_group(std::span<const Query> group, const FrameFormat& fmt, const PlaybackOptions& pb,
                    std::vector<FrameResult>& out) {
    size_t k = 0;
    int64_t target = group[0].ticks;
    int64_t backoff = std::max<int64_t>(1, av_rescale_q(1, AVRational{1, 1}, st->time_base));
    int64_t step = backoff;
    // Seeking costs about as much as decoding a few frames: only jump over more than that.
    int64_t min_skip = av_rescale_q(info.nominal_fps > 0 ? static_cast<int64_t>(4e6 / info.nominal_fps) : 100000,
                                    AVRational{1, 1000000}, st->time_base);
    bool from_start = target <= begin_ticks;
    seek_ticks(from_start ? INT64_MIN : target);
    FramePtr prev = make_frame();
    bool have_prev = false;
    int64_t jumped_to = INT64_MIN;  // keyframe of the last adaptive seek (never jump there twice)
    // Gives `prev` to queries [from, to): converted once, copied for duplicates, moved into the last.
    auto assign_run = [&](size_t from, size_t to) {
      if (from == to) return;
      std::optional<Image> img;
      try {
        img = conv.convert(prev.get(), fmt, ticks_to_ns(pts_of(prev.get())));
      } catch (const std::exception& e) {
        for (size_t i = from; i < to; ++i) {
          out[group[i].index].reason = e.what();
          out[group[i].index].error = MediaError(info.path, e.what(), group[i].pts_ns).what();
        }
        return;
      }
      for (size_t i = from; i + 1 < to; ++i) out[group[i].index].image = *img;
      out[group[to - 1].index].image = std::move(img);
    };
    auto fail = [&](const Query& q, const std::string& why) {
      out[q.index].reason = why;
      out[q.index].error = MediaError(info.path, why, q.pts_ns).what();
    };
    while (k < group.size()) {
      if (!next_frame()) {
        if (!have_prev && !from_start) {
          // Nothing decodable after the seek: demuxers that seek by file position (MPEG-TS, FLV)
          // can land past the last keyframe before the wanted time. Back off like below.
          target -= step;
          step *= 2;
          from_start = target <= begin_ticks;
          seek_ticks(from_start ? INT64_MIN : target);
          continue;
        }
        int64_t last = have_prev ? pts_of(prev.get()) : INT64_MIN;
        size_t run_from = k, run_to = k;
        for (; k < group.size(); ++k) {
          const Query& q = group[k];
          if (!have_prev) {
            fail(q, read_error.empty() ? "no frame decoded at or before this time" : read_error);
          } else if (!read_error.empty()) {
            fail(q, read_error + " (last frame decoded at " + format_ns(ticks_to_ns(last)) + ")");
          } else if (!stopped_early && end_ticks != INT64_MAX && q.ticks - last > backoff &&
                     end_ticks - last > backoff) {
            // The header promises frames up to end, but the data stops long before: truncated.
            fail(q, "file ends at " + format_ns(ticks_to_ns(last)) + " but its header says " +
                        format_ns(ticks_to_ns(end_ticks)) + " (truncated?)");
          } else {
            if (run_to != k) run_from = k;  // sorted: the valid ones form one run at the front
            run_to = k + 1;
          }
        }
        assign_run(run_from, run_to);
        break;
      }
      int64_t p = frame_pts();
      if (!have_prev && group[k].ticks < p) {
        // The seek landed after the wanted time (sparse or misplaced keyframes): back off.
        if (from_start) {
          for (; k < group.size() && group[k].ticks < p; ++k)
            fail(group[k], "first decodable frame is at " + format_ns(ticks_to_ns(p)));
          if (k == group.size()) break;
        } else {
          target -= step;
          step *= 2;
          from_start = target <= begin_ticks;
          seek_ticks(from_start ? INT64_MIN : target);
          continue;
        }
      }
      size_t run_from = k;
      while (k < group.size() && group[k].ticks < p) ++k;
      assign_run(run_from, k);
      av_frame_unref(prev.get());
      av_frame_move_ref(prev.get(), frame.get());
      have_prev = true;
      // A frame exactly at the last wanted time ends the stretch: without frame reordering no
      // later frame can come before it, so the packet after it is neither read nor decoded.
      if (pb.stop_at_exact_time && k < group.size() && group.back().ticks == p && st->codecpar->video_delay == 0 &&
          dec->has_b_frames == 0) {
        assign_run(k, group.size());
        break;
      }
      if (pb.adaptive_seek && k < group.size()) {
        // A keyframe between here and the next wanted time: jump over the frames before it. The
        // index holds presentation times in some containers (Matroska's cues) and decoding times
        // in others (MP4, where a keyframe's pts can be a few frames later than its index entry),
        // so the seek asks for the wanted time itself: it lands on the last keyframe presented at
        // or before it, which is this one or, in the MP4 case, possibly the one before.
        int64_t kf = index_keyframe_before(group[k].ticks);
        if (kf != INT64_MIN && kf > p + min_skip && kf <= group[k].ticks && kf != jumped_to) {
          jumped_to = kf;
          target = group[k].ticks;
          seek_ticks(target);
          have_prev = false;
          from_start = false;
          step = backoff;
        }
      }
    }
  }

  std::vector<FrameResult> run(std::span<const int64_t> pts_ns, const FrameFormat& fmt, const PlaybackOptions& pb) {
    std::vector<FrameResult> out(pts_ns.size());
    std::vector<Query> qs;
    qs.reserve(pts_ns.size());
    for (size_t i = 0; i < pts_ns.size(); ++i) {
      std::string bad = check(pts_ns[i]);
      if (!bad.empty()) {
        out[i].reason = bad;
        out[i].error = MediaError(info.path, bad, pts_ns[i]).what();
      } else qs.push_back({ns_to_ticks(pts_ns[i]), pts_ns[i], i});
    }
    std::stable_sort(qs.begin(), qs.end(), [](const Query& a, const Query& b) { return a.ticks < b.ticks; });
    struct ResetStop {
      int64_t& v;
      ~ResetStop() { v = INT64_MAX; }
    } reset{stop_after};
    int64_t gap = av_rescale_q(static_cast<int64_t>(pb.gap_threshold_s * 1e6), AVRational{1, 1000000}, st->time_base);
    size_t start = 0;
    for (size_t i = 1; i <= qs.size(); ++i) {
      if (i == qs.size() || qs[i].ticks - qs[i - 1].ticks > gap) {
        stop_after = qs[i - 1].ticks;
        decode_group(std::span<const Query>(qs).subspan(start, i - start), fmt, pb, out);
        start = i;
      }
    }
    return out;
  }

  std::string check(int64_t pts_ns) const {
    int64_t t = ns_to_ticks(pts_ns);
    if (t < begin_ticks || pts_ns >= info.end_ns) {
      std::string msg = "time outside the video: valid frame times are [";
      msg.append(format_ns(info.begin_ns)).append(", ");
      msg.append(info.end_ns == INT64_MAX ? std::string("end of file") : format_ns(info.end_ns)).append(")");
      return msg;
    }
    return {};
  }
};

VideoReader::VideoReader(const std::string& path, ReaderOptions options) : impl_(std::make_unique<Impl>()) {
  impl_->opts = options;
  impl_->open(path);
}

VideoReader::~VideoReader() = default;

const VideoInfo& VideoReader::info() const { return impl_->info; }

std::string VideoReader::check_range(int64_t pts_ns) const { return impl_->check(pts_ns); }

Image VideoReader::frame_at(int64_t pts_ns, const FrameFormat& format) {
  int64_t one[1] = {pts_ns};
  auto r = impl_->run(one, format, {});
  if (!r[0].ok()) throw MediaError(impl_->info.path, r[0].reason, pts_ns);
  return std::move(*r[0].image);
}

std::vector<FrameResult> VideoReader::try_frames_at(std::span<const int64_t> pts_ns, const FrameFormat& format,
                                                    const PlaybackOptions& playback) {
  return impl_->run(pts_ns, format, playback);
}

std::vector<Image> VideoReader::frames_at(std::span<const int64_t> pts_ns, const FrameFormat& format,
                                          const PlaybackOptions& playback) {
  auto r = impl_->run(pts_ns, format, playback);
  std::vector<Image> out;
  out.reserve(r.size());
  for (size_t i = 0; i < r.size(); ++i) {
    if (!r[i].ok()) throw MediaError(impl_->info.path, r[i].reason, pts_ns[i]);
    out.push_back(std::move(*r[i].image));
  }
  return out;
}

int64_t VideoReader::decode_all(const FrameFormat& format, const std::function<void(const Image&)>& on_frame) {
  impl_->seek_ticks(INT64_MIN);
  int64_t n = 0;
  while (impl_->next_frame()) {
    const int64_t pts_ns = impl_->ticks_to_ns(impl_->frame_pts());
    Image img;
    try {
      img = impl_->conv.convert(impl_->frame.get(), format, pts_ns);
    } catch (const d2e::Error& e) {  // FrameConverter does not know the file
      throw MediaError(impl_->info.path, e.reason(), pts_ns);
    }
    av_frame_unref(impl_->frame.get());
    on_frame(img);
    ++n;
  }
  if (!impl_->read_error.empty()) throw MediaError(impl_->info.path, impl_->read_error);
  return n;
}

DecodeStats VideoReader::stats() const { return {impl_->input->bytes_read(), impl_->frames_decoded, impl_->seeks}; }

Image decode_frame(const std::string& path, int64_t pts_ns, const FrameFormat& format) {
  VideoReader r(path);
  return r.frame_at(pts_ns, format);
}

}  // namespace d2e::media
