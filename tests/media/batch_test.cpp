// Batch decoding: results in request order, pixels identical to decoding one by one,
// each stretch decoded once, LRU reuse of open files.
#include "media/batch_decoder.hpp"
#include "media/probe.hpp"
#include "test_videos.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <random>

using namespace d2e::media;

namespace {

std::vector<FrameRequest> mixed_requests(const std::string& pattern, std::mt19937& rng) {
  const std::string rec = media_test::kShared + "0.4.2.mkv";
  std::vector<FrameRequest> reqs;
  // A contiguous window of the pattern (30 s at 20 fps), starting mid-GOP.
  for (int i = 0; i < 40; ++i) reqs.push_back({pattern, (95 + i) * 50'000'000LL});
  // Sparse single frames with long gaps (each needs its own seek) and times between frames.
  std::uniform_int_distribution<int64_t> any(0, 29'999'999'999LL);
  for (int i = 0; i < 25; ++i) reqs.push_back({pattern, any(rng)});
  // Duplicates.
  reqs.push_back({pattern, 100 * 50'000'000LL});
  reqs.push_back({pattern, 100 * 50'000'000LL});
  // A second file: the real VFR recording, including rounding cases and the trailing frame.
  for (int64_t t : {20'000'000LL, 33'333'333LL, 1'000'000'000LL, 2'359'600'000LL, 2'400'000'000LL, 7'780'000'000LL,
                    5'000'000'000LL, 33'333'333LL})
    reqs.push_back({rec, t});
  std::shuffle(reqs.begin(), reqs.end(), rng);
  return reqs;
}

void expect_same_as_one_by_one(const std::vector<FrameRequest>& reqs, const std::vector<FrameResult>& got,
                               const FrameFormat& fmt) {
  ASSERT_EQ(got.size(), reqs.size());
  for (size_t i = 0; i < reqs.size(); ++i) {
    ASSERT_TRUE(got[i].ok()) << got[i].error;
    VideoReader alone(reqs[i].uri);  // a fresh reader: nothing shared with the batch
    Image want = alone.frame_at(reqs[i].pts_ns, fmt);
    EXPECT_EQ(got[i].image->pts_ns, want.pts_ns) << "request " << i;
    EXPECT_EQ(got[i].image->width, want.width);
    EXPECT_EQ(got[i].image->height, want.height);
    EXPECT_TRUE(got[i].image->data == want.data)
        << "pixels differ for request " << i << " (" << reqs[i].uri << " @ " << reqs[i].pts_ns << ")";
  }
}

}  // namespace

TEST(MediaBatch, PixelsEqualOneByOneRgbNative) {
  std::mt19937 rng(7);
  auto reqs = mixed_requests(media_test::pattern_training(30), rng);
  BatchDecoder dec;
  auto got = dec.decode(reqs);
  expect_same_as_one_by_one(reqs, got, {});
  // Frame choice: the window requests get exactly their frames.
  for (size_t i = 0; i < reqs.size(); ++i) {
    if (reqs[i].pts_ns % 50'000'000 == 0 && reqs[i].uri.find("pattern") != std::string::npos) {
      EXPECT_EQ(got[i].image->pts_ns, reqs[i].pts_ns);
    }
  }
}

TEST(MediaBatch, PixelsEqualOneByOneBgraResized) {
  std::mt19937 rng(11);
  auto reqs = mixed_requests(media_test::pattern_training(30), rng);
  for (FrameFormat fmt : {FrameFormat{PixelFormat::BGRA, 224, 224}, FrameFormat{PixelFormat::RGB24, 448, 448}}) {
    BatchOptions o;
    o.format = fmt;
    BatchDecoder dec(o);
    auto got = dec.decode(reqs);
    expect_same_as_one_by_one(reqs, got, fmt);
    EXPECT_EQ(got[0].image->data.size(), size_t(fmt.width) * fmt.height * bytes_per_pixel(fmt.pixel_format));
  }
}

TEST(MediaBatch, DecodesEachStretchOnceAndSeeksOverGaps) {
  std::string v = media_test::pattern_training(30);
  // 64 contiguous frames starting at frame 100 (GOPs start at 90, 120, 150, 180).
  std::vector<FrameRequest> window;
  for (int i = 0; i < 64; ++i) window.push_back({v, (100 + i) * 50'000'000LL});
  std::reverse(window.begin(), window.end());
  BatchDecoder dec;
  dec.reader(v);  // open first, so only the batch's own decoding is counted
  auto before = dec.stats();
  auto got = dec.decode(window);
  auto after = dec.stats();
  for (size_t i = 0; i < window.size(); ++i) ASSERT_EQ(got[i].image->pts_ns, window[i].pts_ns);
  uint64_t decoded = after.frames_decoded - before.frames_decoded;
  EXPECT_GE(decoded, 74u);       // from the keyframe at 90 to frame 163
  EXPECT_LE(decoded, 74u + 2u);  // ... and not more (at most a frame or two of read-ahead)

  // Two frames 20 s apart in one batch: two stretches, the gap is not decoded.
  std::vector<FrameRequest> sparse = {{v, 1'000'000'000LL}, {v, 21'000'000'000LL}};
  before = dec.stats();
  got = dec.decode(sparse);
  after = dec.stats();
  EXPECT_EQ(got[1].image->pts_ns, 21'000'000'000LL);
  EXPECT_LE(after.frames_decoded - before.frames_decoded, 2u * 31u);

  // Adaptive: inside one stretch (gaps < 2 s) a keyframe between wanted frames is seeked to.
  std::vector<FrameRequest> hops;
  for (int k = 0; k < 10; ++k) hops.push_back({v, (k * 30 + 29) * 50'000'000LL});  // the frame before each keyframe
  hops.push_back({v, 0});
  before = dec.stats();
  got = dec.decode(hops);
  after = dec.stats();
  for (size_t i = 0; i < hops.size(); ++i) EXPECT_EQ(got[i].image->pts_ns, hops[i].pts_ns);
  // Every wanted frame is the last of its GOP, so the whole range is needed, but only once:
  EXPECT_LE(after.frames_decoded - before.frames_decoded, 302u);
  std::vector<FrameRequest> starts;
  for (int k = 0; k < 10; ++k) starts.push_back({v, (k * 30 + 1) * 50'000'000LL});  // just after each keyframe
  before = dec.stats();
  got = dec.decode(starts);
  after = dec.stats();
  for (size_t i = 0; i < starts.size(); ++i) EXPECT_EQ(got[i].image->pts_ns, starts[i].pts_ns);
  EXPECT_LE(after.frames_decoded - before.frames_decoded, 10u * 3u);  // 2 per GOP (+ read-ahead), not 300
  EXPECT_GT(after.seeks - before.seeks, 9u);
}

TEST(MediaBatch, LruCacheReusesAndEvicts) {
  std::string a = media_test::pattern_training(30), b = media_test::kShared + "0.4.2.mkv",
              c = media_test::kShared + "0.5.1.mkv";
  BatchOptions o;
  o.cache_size = 2;
  BatchDecoder dec(o);
  dec.decode(std::vector<FrameRequest>{{a, 0}, {b, 20'000'000}});
  dec.decode(std::vector<FrameRequest>{{a, 50'000'000}, {b, 33'000'000}});
  EXPECT_EQ(dec.stats().opens, 2u);
  EXPECT_EQ(dec.stats().cache_hits, 2u);
  dec.decode(std::vector<FrameRequest>{{c, 0}});  // evicts a (least recently used)
  dec.decode(std::vector<FrameRequest>{{b, 0 + 20'000'000}});
  EXPECT_EQ(dec.stats().opens, 3u);
  auto r = dec.decode(std::vector<FrameRequest>{{a, 100'000'000}});
  EXPECT_EQ(dec.stats().opens, 4u);
  ASSERT_TRUE(r[0].ok());
  EXPECT_EQ(r[0].image->pts_ns, 100'000'000);
  EXPECT_GT(dec.stats().bytes_read, 0u);
}

TEST(MediaBatch, EmptyBatchAndFileUris) {
  BatchDecoder dec;
  EXPECT_TRUE(dec.decode(std::vector<FrameRequest>{}).empty());
  auto r = dec.decode(std::vector<FrameRequest>{{"file://" + media_test::kShared + "0.5.1.mkv", 20'000'000}});
  ASSERT_TRUE(r[0].ok()) << r[0].error;
  EXPECT_EQ(r[0].image->pts_ns, 20'000'000);
}

TEST(MediaBatch, DecoderThreadsGiveTheSamePixels) {
  std::mt19937 rng(5);
  auto reqs = mixed_requests(media_test::pattern_training(30), rng);
  BatchOptions o;
  o.threads = 3;
  BatchDecoder threaded(o);
  BatchDecoder single;
  auto a = threaded.decode(reqs), b = single.decode(reqs);
  for (size_t i = 0; i < reqs.size(); ++i) {
    ASSERT_TRUE(a[i].ok()) << a[i].error;
    EXPECT_EQ(a[i].image->pts_ns, b[i].image->pts_ns);
    EXPECT_TRUE(a[i].image->data == b[i].image->data) << i;
  }
}

TEST(MediaBatch, WindowEndingAtAFrameStopsThereWithTheSamePixels) {
  std::string v = media_test::pattern_training(30);
  // FSL-like windows of 14 frames at exact frame times, one batch each.
  BatchOptions stop, read_on;
  read_on.stop_at_exact_time = false;
  stop.io_buffer = read_on.io_buffer = 1024;  // small reads, so that one packet more shows in the byte count
  BatchDecoder a(stop), b(read_on);
  a.reader(v);
  b.reader(v);
  auto a0 = a.stats(), b0 = b.stats();
  for (int start : {0, 17, 95, 286}) {
    std::vector<FrameRequest> w;
    for (int i = 0; i < 14; ++i) w.push_back({v, (start + i) * 50'000'000LL});
    auto ga = a.decode(w), gb = b.decode(w);
    for (size_t i = 0; i < w.size(); ++i) {
      ASSERT_TRUE(ga[i].ok() && gb[i].ok()) << ga[i].error << gb[i].error;
      EXPECT_EQ(ga[i].image->pts_ns, w[i].pts_ns);
      EXPECT_TRUE(ga[i].image->data == gb[i].image->data) << start << " " << i;
    }
  }
  auto a1 = a.stats(), b1 = b.stats();
  // From each window's keyframe (0, 0, 90, 270) to its last frame, and not one frame more.
  EXPECT_EQ(a1.frames_decoded - a0.frames_decoded, 14u + 31u + 19u + 30u);
  EXPECT_LT(a1.bytes_read - a0.bytes_read, b1.bytes_read - b0.bytes_read);
  // A time between frames still needs the next frame to know which is on screen.
  std::vector<FrameRequest> between = {{v, 100 * 50'000'000LL + 10'000'000LL}};
  EXPECT_EQ(a.decode(between)[0].image->pts_ns, 100 * 50'000'000LL);
}

TEST(MediaBatch, BuffersOfNearbySizesShareThePoolsBlocks) {
  // A frame loader's batches hold a varying number of frames: a batch a few frames larger or smaller than the one
  // freed before it must reuse its block (an exact-size pool missed every time and page-faulted ~34 MB per batch).
  const size_t frame = 224 * 224 * 3;
  { PixelBuffer warm(230 * frame); }
  auto before = pixel_pool_stats();
  for (size_t frames : {224, 219, 227, 212, 230, 225}) {
    PixelBuffer b(frames * frame);
    b[0] = 1, b[b.size() - 1] = 2;  // the whole size is usable
  }
  auto after = pixel_pool_stats();
  EXPECT_EQ(after.allocations - before.allocations, 6u);
  EXPECT_EQ(after.reused - before.reused, 6u);
  // Sizes far apart do not share a block (the pool does not hand out 8x the memory asked for).
  auto b2 = pixel_pool_stats();
  { PixelBuffer small(28 * frame); }
  EXPECT_EQ(pixel_pool_stats().reused - b2.reused, 0u);
}

TEST(MediaBatch, FrameMemoryComesFromThePoolOnceWarm) {
  // Decoding sample after sample must not allocate fresh frame memory (and so page-fault)
  // each time: once the first sample's buffers are freed, the next samples reuse them.
  std::vector<FrameRequest> reqs;
  const std::string file = media_test::pattern_training(30);
  for (int i = 0; i < 14; ++i) reqs.push_back({file, (95 + i) * 50'000'000LL});
  BatchDecoder dec({.format = {PixelFormat::RGB24, 0, 0}});
  { auto warm = dec.decode(reqs); }
  {
    auto again = dec.decode(reqs);  // in reused buffers
    // Pooled pixels are not stale: the frames equal their one-by-one decoding.
    expect_same_as_one_by_one(reqs, again, {});
  }
  auto before = pixel_pool_stats();
  for (int s = 0; s < 5; ++s) {
    auto got = dec.decode(reqs);
    ASSERT_TRUE(got.back().ok()) << got.back().error;
  }
  auto after = pixel_pool_stats();
  EXPECT_GE(after.allocations - before.allocations, 5u * 14u);
  EXPECT_EQ(after.reused - before.reused, after.allocations - before.allocations);
}
