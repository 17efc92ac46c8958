// Test helper: reads a Matroska file back with libavformat/libavcodec.
#pragma once

extern "C" {
#include <libavcodec/avcodec.h>
#include <libavformat/avformat.h>
}

#include <algorithm>
#include <cstdint>
#include <string>
#include <vector>

namespace d2e::testing {

struct ProbedVideo {
  bool opened = false;
  std::string error;
  std::vector<int64_t> video_pts_ns;  // packet pts of the video stream, in ns
  int decoded_frames = 0;
  int width = 0, height = 0;
  std::string codec;
  std::vector<std::pair<int64_t, std::string>> subtitles;  // (pts ns, text)
  std::string audio_codec;
  int audio_packets = 0, audio_sample_rate = 0;
  int64_t audio_first_pts_ns = -1;
  std::vector<uint8_t> first_frame_rgb;  // luma+chroma-free check: Y/U/V at the centre of frame 0
  int centre_y = -1, centre_u = -1, centre_v = -1;
  int first_frame_max_y = -1;                           // brightest luma sample of frame 0
  std::vector<std::pair<int64_t, int>> frame_centre_y;  // (frame pts ns, luma at the centre), every frame
};

inline ProbedVideo probe_mkv(const std::string& path) {
  ProbedVideo out;
  AVFormatContext* fmt = nullptr;
  if (avformat_open_input(&fmt, path.c_str(), nullptr, nullptr) < 0) {
    out.error = "cannot open " + path;
    return out;
  }
  if (avformat_find_stream_info(fmt, nullptr) < 0) {
    out.error = "no stream info";
    avformat_close_input(&fmt);
    return out;
  }
  out.opened = true;
  int vi = av_find_best_stream(fmt, AVMEDIA_TYPE_VIDEO, -1, -1, nullptr, 0);
  AVCodecContext* dec = nullptr;
  if (vi >= 0) {
    const AVCodecParameters* par = fmt->streams[vi]->codecpar;
    out.width = par->width;
    out.height = par->height;
    out.codec = avcodec_get_name(par->codec_id);
    const AVCodec* c = avcodec_find_decoder(par->codec_id);
    dec = avcodec_alloc_context3(c);
    avcodec_parameters_to_context(dec, par);
    avcodec_open2(dec, c, nullptr);
  }
  AVPacket* pkt = av_packet_alloc();
  AVFrame* fr = av_frame_alloc();
  auto take_frames = [&] {
    while (avcodec_receive_frame(dec, fr) >= 0) {
      if (out.decoded_frames == 0 && fr->format == AV_PIX_FMT_YUV420P) {
        const int cx = fr->width / 2, cy = fr->height / 2;
        out.centre_y = fr->data[0][cy * fr->linesize[0] + cx];
        out.centre_u = fr->data[1][(cy / 2) * fr->linesize[1] + cx / 2];
        out.centre_v = fr->data[2][(cy / 2) * fr->linesize[2] + cx / 2];
        for (int y = 0; y < fr->height; ++y)
          for (int x = 0; x < fr->width; ++x)
            out.first_frame_max_y = std::max<int>(out.first_frame_max_y, fr->data[0][y * fr->linesize[0] + x]);
      }
      ++out.decoded_frames;
      out.frame_centre_y.emplace_back(
          av_rescale_q(fr->best_effort_timestamp, fmt->streams[vi]->time_base, AVRational{1, 1'000'000'000}),
          fr->data[0][(fr->height / 2) * fr->linesize[0] + fr->width / 2]);
    }
  };
  while (av_read_frame(fmt, pkt) >= 0) {
    AVStream* st = fmt->streams[pkt->stream_index];
    const int64_t ns = av_rescale_q(pkt->pts, st->time_base, AVRational{1, 1'000'000'000});
    if (pkt->stream_index == vi) {
      out.video_pts_ns.push_back(ns);
      if (avcodec_send_packet(dec, pkt) >= 0) take_frames();
    } else if (st->codecpar->codec_type == AVMEDIA_TYPE_AUDIO) {
      out.audio_codec = avcodec_get_name(st->codecpar->codec_id);
      out.audio_sample_rate = st->codecpar->sample_rate;
      if (out.audio_packets++ == 0) out.audio_first_pts_ns = ns;
    } else if (st->codecpar->codec_type == AVMEDIA_TYPE_SUBTITLE) {
      out.subtitles.emplace_back(ns, std::string(reinterpret_cast<char*>(pkt->data), static_cast<size_t>(pkt->size)));
    }
    av_packet_unref(pkt);
  }
  if (dec) {
    avcodec_send_packet(dec, nullptr);
    take_frames();
    avcodec_free_context(&dec);
  }
  av_frame_free(&fr);
  av_packet_free(&pkt);
  avformat_close_input(&fmt);
  return out;
}

}  // namespace d2e::testing
