// End to end on the real recordings: `owl data events` -> `owl data fsl` -> FrameLoader, with
// thread-count independence, shard + merge equality and the frame loader checked against direct
// decoding of the same pts.
#include "data/event_dataset.hpp"
#include "data/frame_loader.hpp"
#include "data/fsl_dataset.hpp"
#include "media/video_reader.hpp"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <sys/wait.h>

#include <array>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>

using namespace d2e;

namespace fs = std::filesystem;

namespace {

const std::string kOwl = std::string(D2E_BINARY_DIR) + "/apps/owl/owl";
const std::string kSamples = std::string(D2E_SHARED_DIR) + "/testdata/owamcap";

struct Result {
  int rc;
  std::string out;
};
Result run(const std::string& args) {
  std::string cmd = kOwl + " " + args + " 2>&1";
  FILE* p = popen(cmd.c_str(), "r");
  if (!p) return {-1, "popen failed"};
  std::string out;
  std::array<char, 4096> buf;
  size_t n;
  while ((n = fread(buf.data(), 1, buf.size(), p)) > 0) out.append(buf.data(), n);
  int status = pclose(p);
  return {WIFEXITED(status) ? WEXITSTATUS(status) : -1, out};
}
std::string slurp(const fs::path& p) {
  std::ifstream f(p, std::ios::binary);
  std::stringstream s;
  s << f.rdbuf();
  return s.str();
}

class Pipeline : public ::testing::Test {
 protected:
  static fs::path dir;
  static void SetUpTestSuite() {
    dir = fs::temp_directory_path() / ("d2e_pipeline_" + std::to_string(::getpid()));
    fs::remove_all(dir);
    fs::create_directories(dir);
  }
  static void TearDownTestSuite() { fs::remove_all(dir); }
};
fs::path Pipeline::dir;

}  // namespace

TEST_F(Pipeline, EventsAreIndependentOfThreadsAndShardsMergeToTheWhole) {
  std::string common = kSamples + " --mouse-from-absolute --test-fraction 0.5 --seed 3";
  auto a = run("data events " + common + " -j 1 -o " + (dir / "e1").string());
  ASSERT_EQ(a.rc, 0) << a.out;
  EXPECT_NE(a.out.find("0.4.2.mcap ["), std::string::npos) << a.out;  // per-episode summary
  EXPECT_NE(a.out.find("2 episodes"), std::string::npos) << a.out;
  auto b = run("data events " + common + " -j 2 -o " + (dir / "e2").string());
  ASSERT_EQ(b.rc, 0) << b.out;
  for (auto f : {"meta.json", "episodes.jsonl", "train/events.jsonl", "test/events.jsonl"})
    EXPECT_EQ(slurp(dir / "e1" / f), slurp(dir / "e2" / f)) << f;
  auto s0 = run("data events " + common + " --shard 0/2 -o " + (dir / "s0").string());
  auto s1 = run("data events " + common + " --shard 1/2 -o " + (dir / "s1").string());
  ASSERT_EQ(s0.rc, 0) << s0.out;
  ASSERT_EQ(s1.rc, 0) << s1.out;
  EXPECT_NE(slurp(dir / "s0/episodes.jsonl"), slurp(dir / "e1/episodes.jsonl"));
  auto m = run("data merge " + (dir / "s1").string() + " " + (dir / "s0").string() + " -o " + (dir / "m").string());
  ASSERT_EQ(m.rc, 0) << m.out;
  for (auto f : {"episodes.jsonl", "train/events.jsonl", "test/events.jsonl"})
    EXPECT_EQ(slurp(dir / "e1" / f), slurp(dir / "m" / f)) << f;
  auto me = nlohmann::json::parse(slurp(dir / "e1/meta.json")), mm = nlohmann::json::parse(slurp(dir / "m/meta.json"));
  EXPECT_EQ(me, mm);
  auto ms0 = nlohmann::json::parse(slurp(dir / "s0/meta.json"));
  EXPECT_EQ(ms0["shard"]["count"], 2);
  // Merging a shard twice is refused.
  auto dup = run("data merge " + (dir / "s0").string() + " " + (dir / "s0").string() + " -o " + (dir / "bad").string());
  EXPECT_EQ(dup.rc, 1) << dup.out;
  EXPECT_NE(dup.out.find("more than one shard"), std::string::npos) << dup.out;
  // An unreadable recording: error by default, recorded and skipped with --on-bad skip.
  fs::create_directories(dir / "broken");
  std::ofstream(dir / "broken/bad.mcap") << "not an mcap file";
  auto err = run("data events " + (dir / "broken").string() + " -o " + (dir / "bx").string());
  EXPECT_EQ(err.rc, 1) << err.out;
  EXPECT_NE(err.out.find("bad.mcap"), std::string::npos) << err.out;
  EXPECT_FALSE(fs::exists(dir / "bx/meta.json"));
  auto skip = run("data events " + (dir / "broken").string() + " --on-bad skip -o " + (dir / "bs").string());
  EXPECT_EQ(skip.rc, 0) << skip.out;
  EXPECT_NE(skip.out.find("SKIPPED"), std::string::npos) << skip.out;
  EXPECT_NE(slurp(dir / "bs/episodes.jsonl").find("\"error\""), std::string::npos);
  // Bad usage.
  EXPECT_EQ(run("data events " + kSamples + " --topics window -o " + (dir / "x").string()).rc, 2);
  EXPECT_EQ(run("data events " + kSamples + " --shard 2/2 -o " + (dir / "x").string()).rc, 2);
}

TEST_F(Pipeline, EventsToTokensToFslToFrames) {
  auto ev = run("data events " + kSamples + " --mouse-from-absolute -o " + (dir / "ev").string());
  ASSERT_EQ(ev.rc, 0) << ev.out;
  auto fsl = run("data fsl " + (dir / "ev").string() + " -o " + (dir / "fsl").string() + " --seq-len 1024 -j 2");
  ASSERT_EQ(fsl.rc, 0) << fsl.out;
  data::FslDataset ds((dir / "fsl").string());
  ASSERT_GT(ds.size(), 2u);
  EXPECT_EQ(ds.meta()["media_root"], fs::weakly_canonical(kSamples).generic_string());
  size_t total_frames = 0;
  for (size_t i = 0; i < ds.size(); ++i) total_frames += ds.sequence(i).frames.size();
  ASSERT_GT(total_frames, 10u);
  auto insp = run("data inspect " + (dir / "fsl").string());
  ASSERT_EQ(insp.rc, 0) << insp.out;

  // Frames through the loader: all of them, right size, equal to decoding each pts alone.
  data::FrameLoaderOptions opt;
  opt.batch_size = 3, opt.workers = 2, opt.prefetch = 2;
  std::vector<data::FrameBatch> batches;
  {
    data::FrameLoader loader(ds, opt);
    while (auto b = loader.next()) batches.push_back(std::move(*b));
    EXPECT_EQ(loader.stats().frames, total_frames);
    EXPECT_EQ(loader.stats().missing_frames, 0u);
  }
  ASSERT_EQ(batches.size(), (ds.size() + 2) / 3);
  size_t checked = 0;
  std::map<std::string, std::unique_ptr<d2e::media::VideoReader>> readers;
  data::FrameLoaderOptions one_opt;
  one_opt.batch_size = 3, one_opt.workers = 1, one_opt.prefetch = 1;
  data::FrameLoader resolver(ds, one_opt, {0});
  for (const auto& b : batches) {
    EXPECT_EQ(b.width, 224);
    EXPECT_EQ(b.height, 224);
    EXPECT_EQ(b.pixels.size(), b.num_frames() * 224 * 224 * 3);
    for (size_t s = 0; s < b.sequences.size(); ++s) {
      const auto& seq = ds.sequence(b.sequences[s]);
      ASSERT_EQ(b.num_frames(s), seq.frames.size());
      for (size_t j = 0; j < seq.frames.size(); ++j) {
        std::string path = resolver.resolve(seq.frames[j], seq.episode);
        EXPECT_EQ(path.rfind(fs::weakly_canonical(kSamples).generic_string(), 0), 0u) << path;
        auto& r = readers[path];
        if (!r) r = std::make_unique<d2e::media::VideoReader>(path);
        auto img = r->frame_at(seq.frames[j].pts_ns, {d2e::media::PixelFormat::RGB24, 224, 224});
        auto got = b.frame(s, j);
        ASSERT_EQ(img.data.size(), got.size());
        EXPECT_TRUE(std::equal(got.begin(), got.end(), img.data.begin()))
            << "sequence " << b.sequences[s] << " frame " << j;
        ++checked;
      }
    }
  }
  EXPECT_EQ(checked, total_frames);

  // One worker gives the same pixels.
  {
    data::FrameLoader one(ds, one_opt);
    for (const auto& b : batches) {
      auto o = one.next();
      ASSERT_TRUE(o);
      EXPECT_EQ(o->sequences, b.sequences);
      EXPECT_TRUE(o->pixels == b.pixels);
    }
    EXPECT_FALSE(one.next());
  }

  // Missing media: error by default, zero-filled and counted with skip.
  {
    data::FrameLoaderOptions o;
    o.media_root = (dir / "nowhere").string();
    data::FrameLoader bad(ds, o);
    EXPECT_THROW(
        {
          while (bad.next()) {
          }
        },
        std::exception);
  }
  {
    data::FrameLoaderOptions o;
    o.media_root = (dir / "nowhere").string();
    o.on_missing = data::BadEventPolicy::Skip;
    data::FrameLoader skip(ds, o);
    uint64_t missing = 0;
    while (auto b = skip.next()) {
      missing += b->missing_frames;
      EXPECT_EQ(b->errors.size(), b->missing_frames);
      for (uint8_t v : b->pixels) ASSERT_EQ(v, 0);
    }
    EXPECT_EQ(missing, total_frames);
  }
}
