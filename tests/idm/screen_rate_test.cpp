// Training and labeling see the same screen spacing (issue 25, item 0): Stage 1 (`owl data events`)
// and `owl idm label` on a recording drop screens by one rule (data::screen_min_gap_ns). A 20 fps
// capture whose frames arrive slightly under 50 ms apart (ocap at --fps 20: ~49.9 ms) must keep
// every frame (20 Hz training screens), not every other one (12.5 Hz, the reference's exact 50 ms
// rule); a 60 fps capture is still dropped to 20 Hz.
#include "data/owa_events.hpp"
#include "idm/labeler.hpp"
#include "owa/writer.hpp"
#include "temp_folder.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <vector>

using namespace d2e;
namespace fs = std::filesystem;

namespace {

constexpr int64_t kT0 = 1'700'000'000'000'000'000ll;

// A recording of `frames` screens at the given offsets (ns from kT0) and a key press per second.
void write_recording(const fs::path& path, const std::vector<int64_t>& offsets) {
  owa::Writer w(path.string());
  for (size_t i = 0; i < offsets.size(); ++i) {
    owa::ScreenCaptured s;
    s.media_ref = owa::MediaRef{"v.mkv", offsets[i]};
    w.write("screen", static_cast<uint64_t>(kT0 + offsets[i]), s);
    if (i % 20 == 10) {
      owa::KeyboardEvent k;
      k.vk = 65, k.event_type = owa::KeyEventType::Press;
      w.write("keyboard", static_cast<uint64_t>(kT0 + offsets[i] + 1'000'000), k);
    }
  }
  w.close();
}

std::vector<int64_t> stage1_screens(const fs::path& path) {
  data::Stage1Config cfg;
  cfg.intervals = data::IntervalMode::All;
  cfg.check_media = false;
  auto r = data::convert_recording(path.string(), path.filename().string(), cfg);
  std::vector<int64_t> ts;
  for (const auto& e : r.episode.events)
    if (e.kind == data::EventKind::Screen) ts.push_back(e.timestamp_ns);
  return ts;
}

std::vector<int64_t> label_screens(const fs::path& path) {
  idm::LabelConfig cfg;  // the default: 20 Hz
  auto in = idm::open_mcap_input(path.string(), 32, cfg);
  std::vector<int64_t> ts;
  for (const auto& s : in.screens) ts.push_back(s.timestamp_ns);
  return ts;
}

int64_t median_gap(const std::vector<int64_t>& ts) {
  std::vector<int64_t> g;
  for (size_t i = 1; i < ts.size(); ++i) g.push_back(ts[i] - ts[i - 1]);
  std::nth_element(g.begin(), g.begin() + static_cast<long>(g.size() / 2), g.end());
  return g[g.size() / 2];
}

fs::path temp(const std::string& name) {
  fs::path p = d2e::testing::process_temp_folder("d2e_screen_rate") / name;
  fs::remove_all(p);
  fs::create_directories(p);
  return p;
}

}  // namespace

TEST(ScreenRate, A20FpsCaptureKeepsEveryFrameForTrainingAndLabeling) {
  // 10 s at 20 fps as ocap delivers it: 49.9 ms apart on average, +-1.5 ms of jitter.
  std::vector<int64_t> off;
  for (int i = 0; i <= 200; ++i) off.push_back(i * 49'900'000ll + (i % 2 ? 1'500'000 : -1'500'000) + 2'000'000);
  auto dir = temp("fps20");
  write_recording(dir / "rec.mcap", off);
  auto train = stage1_screens(dir / "rec.mcap");
  EXPECT_EQ(train.size(), off.size()) << "Stage 1 dropped frames of a capture at the target rate";
  EXPECT_GE(median_gap(train), 45'000'000);
  EXPECT_LE(median_gap(train), 55'000'000);
  // Labeling a recording sees exactly the screens training saw.
  EXPECT_EQ(label_screens(dir / "rec.mcap"), train);
}

TEST(ScreenRate, A60FpsCaptureIsStillDroppedTo20Hz) {
  std::vector<int64_t> off;
  for (int i = 0; i <= 600; ++i) off.push_back(i * 16'666'667ll + (i % 3 == 1 ? 400'000 : 0));
  auto dir = temp("fps60");
  write_recording(dir / "rec.mcap", off);
  auto train = stage1_screens(dir / "rec.mcap");
  // 10 s at 20 Hz: 201 screens (every 3rd frame, 50 ms apart), never two closer than 40 ms.
  EXPECT_GE(train.size(), 195u);
  EXPECT_LE(train.size(), 202u);
  for (size_t i = 1; i < train.size(); ++i) EXPECT_GE(train[i] - train[i - 1], data::screen_min_gap_ns(20));
  EXPECT_EQ(median_gap(train), 50'000'001);
  EXPECT_EQ(label_screens(dir / "rec.mcap"), train);
}

TEST(ScreenRate, TheMinimumGapIsTheIntervalLessTheTolerance) {
  EXPECT_EQ(data::screen_min_gap_ns(20), 40'000'000);
  EXPECT_EQ(data::screen_min_gap_ns(10), 80'000'000);
  EXPECT_EQ(data::screen_min_gap_ns(0), 0);
  EXPECT_EQ(data::screen_min_gap_ns(-5), 0);
}
