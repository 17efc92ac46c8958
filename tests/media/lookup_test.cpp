// Frame lookup with MediaRef playback semantics on the real OCAP recordings:
// VFR, 1/1000 time base, a trailing unreferenced frame (owamcap.md §1.7, §3.4).
#include "media/probe.hpp"
#include "media/video_reader.hpp"
#include "run_program.hpp"
#include "test_videos.hpp"

#include <gtest/gtest.h>

#include <cstdio>
#include <cstdlib>
#include <map>

using namespace d2e::media;

static const std::string kDir = D2E_SHARED_DIR "/testdata/owamcap/";
static constexpr int64_t ms = 1'000'000;

TEST(MediaLookup, BoundsOfRealFiles) {
  VideoReader r(kDir + "0.4.2.mkv");
  EXPECT_EQ(r.info().begin_ns, 20 * ms);
  // end = stream start (20 ms) + container duration (7.776666 s)
  EXPECT_EQ(r.info().end_ns, 20 * ms + 7'776'666'000);
  EXPECT_EQ(r.info().width, 906);
  EXPECT_EQ(r.info().time_base_den, 1000);
}

TEST(MediaLookup, EveryFrameFindsItselfAndTimesBetweenFindThePrevious) {
  for (const char* name : {"0.4.2.mkv", "0.5.1.mkv"}) {
    SCOPED_TRACE(name);
    VideoProbe p = probe_video(kDir + name);
    VideoReader r(kDir + name);
    for (size_t i = 0; i < p.frames.size(); ++i) {
      int64_t t = p.frames[i].pts_ns;
      EXPECT_EQ(r.frame_at(t).pts_ns, t);
      // just before the next frame (beyond rounding distance): still this frame
      if (i + 1 < p.frames.size()) {
        EXPECT_EQ(r.frame_at(p.frames[i + 1].pts_ns - 600'000).pts_ns, t);
      }
    }
  }
}

TEST(MediaLookup, PlaybackRuleAcrossGapsAndTheTrailingFrame) {
  VideoReader r(kDir + "0.4.2.mkv");
  EXPECT_EQ(r.frame_at(1'100 * ms).pts_ns, 1'000 * ms);
  EXPECT_EQ(r.frame_at(5'000 * ms).pts_ns, 2'400 * ms);  // long gap before the trailing frame
  EXPECT_EQ(r.frame_at(7'780 * ms).pts_ns, 7'780 * ms);  // the trailing frame itself
  EXPECT_EQ(r.frame_at(7'796 * ms).pts_ns, 7'780 * ms);  // last frame until end of stream
}

TEST(MediaLookup, MillisecondRoundingFindsTheRecordersFrame) {
  // A recorder writes 16666666-style pts_ns; Matroska stores them rounded to ms.
  VideoReader r(kDir + "0.5.1.mkv");
  EXPECT_EQ(r.frame_at(19'666'667).pts_ns, 20 * ms);  // rounds to 20 ms: its own frame
  EXPECT_EQ(r.frame_at(20'499'999).pts_ns, 20 * ms);
  EXPECT_EQ(r.frame_at(19'400'000).pts_ns, 0);  // rounds to 19 ms: previous frame
  VideoReader r2(kDir + "0.4.2.mkv");
  EXPECT_EQ(r2.frame_at(33'333'333).pts_ns, 33 * ms);  // the value the 0.4.2 MCAP holds
  EXPECT_EQ(r2.frame_at(19'500'000).pts_ns, 20 * ms);  // rounds onto the first frame
}

TEST(MediaLookup, OutsideTheVideoIsAClearError) {
  VideoReader r(kDir + "0.4.2.mkv");
  for (int64_t t : {int64_t{-1}, 19 * ms, 7'797 * ms, 100'000 * ms}) {
    try {
      r.frame_at(t);
      FAIL() << "expected an error at " << t;
    } catch (const MediaError& e) {
      std::string w = e.what();
      EXPECT_NE(w.find("0.4.2.mkv"), std::string::npos) << w;
      EXPECT_NE(w.find(std::to_string(t)), std::string::npos) << w;
      EXPECT_NE(w.find("outside the video"), std::string::npos) << w;
      EXPECT_EQ(e.pts_ns(), t);
    }
  }
  EXPECT_EQ(r.frame_at(20 * ms).pts_ns, 20 * ms);  // the reader still works afterwards
}

TEST(MediaLookup, SeekedFramesEqualSequentiallyDecodedFrames) {
  for (const char* name : {"0.4.2.mkv", "0.5.1.mkv"}) {
    SCOPED_TRACE(name);
    VideoReader r(kDir + name);
    std::map<int64_t, PixelBuffer> seq;
    int64_t n = r.decode_all({}, [&](const Image& img) {
      EXPECT_EQ(img.data.size(), size_t(img.width) * img.height * 3);
      seq[img.pts_ns] = img.data;
    });
    EXPECT_EQ(n, static_cast<int64_t>(seq.size()));
    // Backwards, so each lookup seeks.
    for (auto it = seq.rbegin(); it != seq.rend(); ++it) {
      Image img = r.frame_at(it->first);
      EXPECT_EQ(img.width, r.info().width);
      EXPECT_TRUE(img.data == it->second) << "frame at " << it->first;
    }
  }
}

TEST(MediaLookup, PixelsLookLikeTheScreen) {
  // Not garbage: a desktop screenshot has a broad mix of values but is mostly light.
  Image img = decode_frame(kDir + "0.5.1.mkv", 0);
  ASSERT_EQ(img.data.size(), 1026u * 1018u * 3u);
  double sum = 0;
  for (uint8_t v : img.data) sum += v;
  double mean = sum / img.data.size();
  EXPECT_GT(mean, 60);
  EXPECT_LT(mean, 250);
  Image bgra = decode_frame(kDir + "0.5.1.mkv", 0, {PixelFormat::BGRA, 224, 224});
  ASSERT_EQ(bgra.data.size(), 224u * 224u * 4u);
  for (size_t i = 3; i < bgra.data.size(); i += 4) ASSERT_EQ(bgra.data[i], 255);
}

// Cross-check against the ffmpeg program as an independent decoder: frame n, RGB24, native size.
static std::vector<uint8_t> ffmpeg_frame(const std::string& path, int n) {
  std::string cmd = "ffmpeg -nostdin -v error -i '" + path + "' -vf 'select=eq(n\\," + std::to_string(n) +
                    ")' -vsync 0 -frames:v 1 -pix_fmt rgb24 -f rawvideo -";
  auto r = d2e_test::run_program(cmd);
  return std::vector<uint8_t>(r.out.begin(), r.out.end());
}

TEST(MediaLookup, PixelsMatchTheFfmpegProgram) {
  struct Case {
    std::string path;
    int n;
    int64_t pts;
  };
  for (const Case& c : {Case{kDir + "0.4.2.mkv", 31, 2'380 * ms}, Case{kDir + "0.5.1.mkv", 5, 420 * ms},
                        Case{media_test::pattern_training(30), 100, 5'000 * ms}}) {
    SCOPED_TRACE(c.path);
    std::vector<uint8_t> want = ffmpeg_frame(c.path, c.n);
    Image got = decode_frame(c.path, c.pts);
    ASSERT_EQ(got.data.size(), want.size());
    size_t big = 0;
    double sum = 0;
    for (size_t i = 0; i < want.size(); ++i) {
      int d = std::abs(int(got.data[i]) - int(want[i]));
      sum += d;
      big += d > 3;
    }
    // Same frame, same colour conversion up to rounding in libswscale's paths.
    EXPECT_LT(sum / want.size(), 1.0);
    EXPECT_LT(double(big) / want.size(), 0.01);
  }
}

// A video cut short keeps a header that claims the whole length: the real end is that of the
// last packet, so times past it are out of range (and probe reports the real duration).
TEST(MediaLookup, RealEndOfAVideoCutShort) {
  const std::string src = kDir + "0.5.1.mkv", cut = std::string(D2E_BINARY_DIR) + "/tests/media/cut_half_0.5.1.mkv";
  {
    std::FILE* in = std::fopen(src.c_str(), "rb");
    ASSERT_NE(in, nullptr);
    std::vector<char> bytes(1 << 20);
    const size_t n = std::fread(bytes.data(), 1, bytes.size(), in);
    std::fclose(in);
    std::FILE* out = std::fopen(cut.c_str(), "wb");
    ASSERT_NE(out, nullptr);
    std::fwrite(bytes.data(), 1, n / 2, out);
    std::fclose(out);
  }
  VideoProbe full = probe_video(src), half = probe_video(cut);
  EXPECT_NEAR(full.duration_s, 7.4567, 2e-3);         // intact: header and packets agree
  EXPECT_NEAR(half.header_duration_s, 7.4567, 2e-3);  // the header still says the whole length
  ASSERT_LT(half.frames.size(), full.frames.size());
  const int64_t last = half.frames.back().pts_ns;
  EXPECT_LT(half.duration_s, 7.0);
  EXPECT_NEAR(half.duration_s, (last + 16 * ms) / 1e9, 0.02) << "last frame at " << last;

  VideoReader r(cut);
  EXPECT_GT(r.info().end_ns, last);
  EXPECT_LE(r.info().end_ns, last + 20 * ms);
  EXPECT_EQ(r.frame_at(last).pts_ns, last);
  EXPECT_THROW(r.frame_at(last + 200 * ms), MediaError);  // past the real end
  EXPECT_THROW(r.frame_at(7'000 * ms), MediaError);       // inside the header's claim, not in the file
  // intact files keep the header's end (the last frame is shown until then)
  VideoReader whole(src);
  EXPECT_EQ(whole.info().end_ns, 7'456 * ms + 666'000);
}
