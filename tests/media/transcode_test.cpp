// Transcoding for training, verified by probing the output.
#include "media/transcode.hpp"

#include "media/ffmpeg.hpp"
#include "media/probe.hpp"
#include "media/video_reader.hpp"
#include "test_videos.hpp"

#include <gtest/gtest.h>

using namespace d2e::media;

static TranscodeOptions fast() {
  TranscodeOptions o;
  o.preset = "veryfast";
  o.progress = false;
  return o;
}

static void expect_training_layout(const VideoProbe& p, int keyint) {
  EXPECT_EQ(p.b_frames, 0);
  EXPECT_EQ(p.has_b_frames, 0);
  ASSERT_GE(p.keyframe_interval_frames.count, 1u);
  EXPECT_EQ(p.keyframe_interval_frames.min, keyint);
  EXPECT_EQ(p.keyframe_interval_frames.max, keyint);
  EXPECT_EQ(p.i_frames, (p.frame_count + keyint - 1) / keyint);
  EXPECT_TRUE(p.pts_monotonic);
  for (size_t i = 0; i < p.frames.size(); ++i) EXPECT_EQ(p.frames[i].type == 'I', i % keyint == 0) << i;
}

TEST(MediaTranscode, DefaultsGiveKeyframeEvery30AndNoBFrames) {
  std::string in = media_test::pattern_default_x264(10);
  VideoProbe src = probe_video(in);
  ASSERT_GT(src.b_frames, 0) << "the input should have B-frames so the test means something";
  ASSERT_EQ(src.i_frames, 1);
  std::string out = media_test::dir() + "/t_default.mkv";
  auto r = transcode(in, out, fast());
  EXPECT_EQ(r.frames_in, 200);
  EXPECT_EQ(r.frames_out, 200);
  VideoProbe p = probe_video(out);
  EXPECT_EQ(p.codec, "h264");
  EXPECT_EQ(p.width, 320);
  EXPECT_EQ(p.height, 180);
  EXPECT_EQ(p.frame_count, 200);
  EXPECT_TRUE(p.constant_frame_rate);
  EXPECT_NEAR(p.average_fps, 20.0, 1e-6);
  expect_training_layout(p, 30);
  // timestamps kept: same presentation times as the input
  for (size_t i = 0; i < p.frames.size(); ++i) EXPECT_EQ(p.frames[i].pts_ns, src.frames[i].pts_ns);
}

TEST(MediaTranscode, FpsScaleAndKeyint) {
  std::string in = media_test::pattern_default_x264(10);
  std::string out = media_test::dir() + "/t_scaled.mp4";
  auto o = fast();
  o.fps = 10;
  o.width = 160;
  o.height = -1;
  o.keyint = 20;
  o.crf = 30;
  auto r = transcode(in, out, o);
  EXPECT_EQ(r.width, 160);
  EXPECT_EQ(r.height, 90);
  VideoProbe p = probe_video(out);
  EXPECT_EQ(p.container.find("mp4") != std::string::npos, true) << p.container;
  EXPECT_EQ(p.width, 160);
  EXPECT_EQ(p.height, 90);
  EXPECT_EQ(p.frame_count, 100);
  EXPECT_TRUE(p.constant_frame_rate);
  EXPECT_NEAR(p.average_fps, 10.0, 1e-6);
  expect_training_layout(p, 20);
}

TEST(MediaTranscode, H265Option) {
  std::string in = media_test::pattern_default_x264(4);
  std::string out = media_test::dir() + "/t_h265.mkv";
  auto o = fast();
  o.codec = "libx265";
  o.preset = "ultrafast";
  transcode(in, out, o);
  VideoProbe p = probe_video(out);
  EXPECT_EQ(p.codec, "hevc");
  EXPECT_EQ(p.frame_count, 80);
  expect_training_layout(p, 30);
}

static int count_streams(const std::string& path, AVMediaType type) {
  AVFormatContext* f = nullptr;
  if (avformat_open_input(&f, path.c_str(), nullptr, nullptr) < 0) return -1;
  int n = 0;
  for (unsigned i = 0; i < f->nb_streams; ++i) n += f->streams[i]->codecpar->codec_type == type;
  avformat_close_input(&f);
  return n;
}

TEST(MediaTranscode, VfrRecordingToCfrKeepsSubtitlesAndFrameTimes) {
  std::string in = media_test::kShared + "0.4.2.mkv";
  std::string out = media_test::dir() + "/t_cfr.mkv";
  auto o = fast();
  o.fps = 60;
  o.keep_audio = true;
  transcode(in, out, o);
  VideoProbe p = probe_video(out);
  EXPECT_TRUE(p.constant_frame_rate);
  EXPECT_NEAR(p.average_fps, 60.0, 0.1);
  expect_training_layout(p, 30);
  EXPECT_EQ(count_streams(out, AVMEDIA_TYPE_SUBTITLE), 1);  // OCAP's UTC track survives
  EXPECT_EQ(count_streams(out, AVMEDIA_TYPE_AUDIO), 1);
  // Every original frame time still finds a frame that starts at or before it, within one slot.
  VideoProbe src = probe_video(in);
  VideoReader r(out);
  for (const auto& f : src.frames) {
    Image img = r.frame_at(f.pts_ns);
    EXPECT_LE(img.pts_ns, f.pts_ns + 500'000);
    EXPECT_GT(img.pts_ns, f.pts_ns - 17'000'000);
  }
}

TEST(MediaTranscode, KeepingTimestampsOfAVfrRecording) {
  std::string in = media_test::kShared + "0.5.1.mkv";
  std::string out = media_test::dir() + "/t_vfr.mkv";
  transcode(in, out, fast());
  VideoProbe src = probe_video(in), p = probe_video(out);
  ASSERT_EQ(p.frame_count, src.frame_count);
  for (size_t i = 0; i < p.frames.size(); ++i) EXPECT_EQ(p.frames[i].pts_ns, src.frames[i].pts_ns);
  EXPECT_FALSE(p.constant_frame_rate);
  EXPECT_EQ(p.width, 1026);
  EXPECT_EQ(count_streams(out, AVMEDIA_TYPE_AUDIO), 0);  // audio dropped by default
}

TEST(MediaTranscode, BadArgumentsAndInputs) {
  std::string out = media_test::dir() + "/t_bad.mkv";
  EXPECT_THROW(transcode(media_test::kShared + "missing.mkv", out, fast()), MediaError);
  EXPECT_FALSE(std::filesystem::exists(out));
  auto o = fast();
  o.codec = "no-such-encoder";
  EXPECT_THROW(transcode(media_test::pattern_default_x264(4), out, o), MediaError);
  o = fast();
  o.crf = 99;
  EXPECT_THROW(transcode(media_test::pattern_default_x264(4), out, o), MediaError);
  EXPECT_THROW(transcode(media_test::pattern_default_x264(4), media_test::dir() + "/t_bad.unknownext", fast()),
               MediaError);
}

// x264 writes its settings as text ("x264 - core ... options: cabac=0 ref=1 ...") into an SEI of
// the first frame: the encoder settings the file really has.
static std::string x264_settings(const std::string& path) {
  AVFormatContext* fmt = nullptr;
  if (avformat_open_input(&fmt, path.c_str(), nullptr, nullptr) < 0) return {};
  std::string text;
  AVPacket* pkt = av_packet_alloc();
  while (av_read_frame(fmt, pkt) >= 0) {
    std::string data(reinterpret_cast<const char*>(pkt->data), static_cast<size_t>(pkt->size));
    av_packet_unref(pkt);
    auto at = data.find("options: ");
    if (at != std::string::npos) {
      text = data.substr(at, data.find('\0', at) - at);
      break;
    }
  }
  av_packet_free(&pkt);
  avformat_close_input(&fmt);
  return text;
}

TEST(MediaTranscode, TuneAndCodecParamsReachTheEncoder) {
  std::string in = media_test::pattern_default_x264(3);
  std::string plain = media_test::dir() + "/t_plain.mkv", out = media_test::dir() + "/t_fastdecode.mkv";
  auto o = fast();
  o.keyint = 10;
  transcode(in, plain, o);
  std::string s0 = x264_settings(plain);
  ASSERT_NE(s0.find("cabac=1"), std::string::npos) << s0;
  EXPECT_NE(s0.find("deblock=1"), std::string::npos) << s0;
  o.tune = "fastdecode";
  o.codec_params = "ref=1";
  transcode(in, out, o);
  std::string s = x264_settings(out);
  EXPECT_NE(s.find("cabac=0"), std::string::npos) << s;
  EXPECT_NE(s.find("deblock=0"), std::string::npos) << s;
  EXPECT_NE(s.find(" ref=1 "), std::string::npos) << s;
  EXPECT_NE(s.find("keyint=10 "), std::string::npos) << s;
  EXPECT_NE(s.find("bframes=0"), std::string::npos) << s;
  expect_training_layout(probe_video(out), 10);
  o.tune = "no-such-tune";
  EXPECT_THROW(transcode(in, out, o), MediaError);
}
