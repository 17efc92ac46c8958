// Probe values of the real OCAP recordings in the shared test data (owamcap.md §4).
#include "media/probe.hpp"

#include "media/errors.hpp"
#include "media/video_reader.hpp"
#include "test_videos.hpp"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <fstream>

using namespace d2e::media;

static const std::string kDir = D2E_SHARED_DIR "/testdata/owamcap/";

TEST(MediaProbe, Ocap042) {
  VideoProbe p = probe_video(kDir + "0.4.2.mkv");
  EXPECT_EQ(p.container, "matroska,webm");
  EXPECT_EQ(p.codec, "hevc");
  EXPECT_EQ(p.width, 906);
  EXPECT_EQ(p.height, 578);
  EXPECT_EQ(p.frame_count, 34);
  EXPECT_EQ(p.i_frames, 2);
  EXPECT_EQ(p.p_frames, 32);
  EXPECT_EQ(p.b_frames, 0);
  EXPECT_FALSE(p.constant_frame_rate);
  EXPECT_DOUBLE_EQ(p.nominal_fps, 60.0);
  EXPECT_NEAR(p.duration_s, 7.7767, 1e-3);
  ASSERT_EQ(p.frames.size(), 34u);
  EXPECT_EQ(p.frames[0].pts_ns, 20'000'000);
  EXPECT_EQ(p.frames[1].pts_ns, 33'000'000);
  EXPECT_EQ(p.frames[33].pts_ns, 7'780'000'000);  // trailing frame no message refers to
  EXPECT_EQ(p.frames[30].type, 'I');
  EXPECT_EQ(p.keyframe_interval_frames.count, 1u);
  EXPECT_EQ(p.keyframe_interval_frames.min, 30);
  EXPECT_EQ(p.keyframe_interval_frames.max, 30);
  EXPECT_NEAR(p.keyframe_interval_seconds.median, 2.340, 1e-9);
  EXPECT_TRUE(p.pts_monotonic);
  EXPECT_EQ(p.file_size, 88745);
}

TEST(MediaProbe, Ocap051PaddedSizeOneKeyframe) {
  VideoProbe p = probe_video(kDir + "0.5.1.mkv");
  EXPECT_EQ(p.width, 1026);
  EXPECT_EQ(p.height, 1018);
  EXPECT_EQ(p.frame_count, 18);
  EXPECT_EQ(p.i_frames, 1);
  EXPECT_EQ(p.keyframe_interval_frames.count, 0u);
  EXPECT_FALSE(p.constant_frame_rate);
  EXPECT_EQ(p.frames.front().pts_ns, 0);
  EXPECT_EQ(p.frames.back().pts_ns, 7'440'000'000);
  // (18 - 1) frames over 7.44 s
  EXPECT_NEAR(p.average_fps, 17 / 7.44, 1e-9);
}

TEST(MediaProbe, JsonHasTheFields) {
  auto j = nlohmann::json::parse(to_json(probe_video(kDir + "0.4.2.mkv"), true));
  EXPECT_EQ(j["frame_types"]["I"], 2);
  EXPECT_EQ(j["keyframe_interval_frames"]["median"], 30.0);
  EXPECT_EQ(j["constant_frame_rate"], false);
  EXPECT_EQ(j["frames"].size(), 34u);
  EXPECT_EQ(j["frames"][30]["type"], "I");
  std::string text = to_text(probe_video(kDir + "0.4.2.mkv"));
  EXPECT_NE(text.find("variable (VFR)"), std::string::npos);
  EXPECT_NE(text.find("I 2"), std::string::npos);
}

TEST(MediaProbe, MissingFileNamesTheFile) {
  try {
    probe_video(kDir + "no-such.mkv");
    FAIL() << "expected MediaError";
  } catch (const MediaError& e) {
    EXPECT_NE(std::string(e.what()).find("no-such.mkv"), std::string::npos);
  }
}

TEST(MediaProbe, ASubtitleCueEndingAfterTheVideoIsNotTheVideosLength) {
  // As ocap writes under --stop-after: 2 s of video, a UTC subtitle cue that ends at 3.5 s. The
  // container's duration (3.5 s) spans the subtitle track; the video's own length is its track's
  // DURATION tag (2 s), and the file is not "cut short".
  const std::string srt = media_test::dir() + "/late_cue.srt";
  {
    std::ofstream f(srt);
    f << "1\n00:00:00,000 --> 00:00:03,500\n2026-12-23T00:00:00Z\n";
  }
  const std::string path = media_test::ffmpeg_video(
      "late_subtitle.mkv", "-f lavfi -i testsrc=s=64x48:r=20:d=2 -i '" + srt + "'", "-c:v libx264 -c:s srt");
  VideoProbe p = probe_video(path);
  EXPECT_EQ(p.frame_count, 40);
  EXPECT_NEAR(p.duration_s, 2.0, 1e-3);
  EXPECT_NEAR(p.header_duration_s, 2.0, 1e-3);
  const std::string text = to_text(p);
  EXPECT_EQ(text.find("cut short"), std::string::npos) << text;
  EXPECT_EQ(text.find("the header says"), std::string::npos) << text;
  VideoReader r(path);
  EXPECT_NEAR(r.info().end_ns / 1e9, 2.0, 1e-3);
}
