// The synthetic "pan" scene (issue 25 item 1: a task with a known answer): each frame shows the
// world shifted by exactly the mouse delta between it and the previous frame, the key blocks light
// exactly while a key is held, and Stage 1 keeps every 20 Hz screen and every mouse event.
#include "data/owa_events.hpp"
#include "data/synthetic_recording.hpp"
#include "media/video_reader.hpp"
#include "owa/reader.hpp"
#include "temp_folder.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <filesystem>
#include <limits>
#include <map>

using namespace d2e;
namespace fs = std::filesystem;

namespace {

struct Recording {
  std::vector<int64_t> screen_ts, screen_pts;
  std::map<size_t, std::pair<int64_t, int64_t>> mouse;  // gap index (after screen k) -> (dx, dy)
  std::vector<std::tuple<int64_t, int, bool>> keys;     // time, vk, press
};

Recording read(const std::string& mcap) {
  Recording r;
  owa::Reader rd(mcap);
  auto cur = rd.messages(owa::ReadFilter::only({"screen", "mouse/raw", "keyboard"}));
  owa::McapMessage m;
  while (cur.next(m)) {
    const auto t = static_cast<int64_t>(m.log_time);
    if (m.topic == "screen") {
      r.screen_ts.push_back(t);
      r.screen_pts.push_back(*m.as<owa::ScreenCaptured>().media_ref->pts_ns);
    } else if (m.topic == "mouse/raw") {
      auto e = m.as<owa::RawMouseEvent>();
      EXPECT_FALSE(r.screen_ts.empty());
      EXPECT_EQ(r.mouse.count(r.screen_ts.size() - 1), 0u) << "two mouse events in one gap";
      r.mouse[r.screen_ts.size() - 1] = {e.last_x, e.last_y};
    } else {
      auto e = m.as<owa::KeyboardEvent>();
      r.keys.emplace_back(t, static_cast<int>(e.vk), e.event_type == owa::KeyEventType::Press);
    }
  }
  return r;
}

// The shift (sx, sy) with b(i, j) = a(i + sx, j + sy) over the picture above the key row.
std::pair<int, int> best_shift(const media::Image& a, const media::Image& b, int max_shift, int rows) {
  const int S = a.width;
  double best = std::numeric_limits<double>::max();
  std::pair<int, int> arg{0, 0};
  for (int sy = -max_shift; sy <= max_shift; ++sy)
    for (int sx = -max_shift; sx <= max_shift; ++sx) {
      double ssd = 0;
      int n = 0;
      for (int j = std::max(0, -sy); j < std::min(rows, rows - sy); ++j)
        for (int i = std::max(0, -sx); i < std::min(S, S - sx); ++i) {
          const uint8_t* pa = &a.data[(static_cast<size_t>(j + sy) * S + (i + sx)) * 3];
          const uint8_t* pb = &b.data[(static_cast<size_t>(j) * S + i) * 3];
          for (int c = 0; c < 3; ++c) ssd += (pa[c] - pb[c]) * (pa[c] - pb[c]);
          ++n;
        }
      if (ssd / n < best) best = ssd / n, arg = {sx, sy};
    }
  return arg;
}

}  // namespace

TEST(PanScene, ThePictureMovesExactlyWithTheMouseAndShowsTheHeldKeys) {
  const fs::path dir = d2e::testing::process_temp_folder("d2e_pan_scene") / "a";
  fs::remove_all(dir);
  data::PanSceneOptions o;
  o.size = 64, o.seconds = 4, o.max_delta = 6, o.seed = 3;
  auto st = data::write_pan_episode(dir.string(), "pan-000", o, 0);
  EXPECT_EQ(st.screens, 80u);
  auto rec = read(st.mcap);
  ASSERT_EQ(rec.screen_ts.size(), 80u);
  for (size_t k = 1; k < rec.screen_ts.size(); ++k) ASSERT_EQ(rec.screen_ts[k] - rec.screen_ts[k - 1], 50'000'000);
  ASSERT_GT(rec.mouse.size(), 10u);
  ASSERT_LT(rec.mouse.size(), 75u);  // idle spells: gaps without a mouse event

  media::VideoReader vr(st.mkv);
  auto frames = vr.frames_at(rec.screen_pts);
  ASSERT_EQ(frames.size(), 80u);
  const int block_h = std::max(4, o.size / 10), rows = o.size - block_h - 2;
  size_t checked = 0;
  for (size_t k = 0; k + 1 < frames.size(); ++k) {
    auto it = rec.mouse.find(k);
    const std::pair<int, int> want = it == rec.mouse.end() ? std::pair<int, int>{0, 0}
                                                           : std::pair<int, int>{static_cast<int>(it->second.first),
                                                                                 static_cast<int>(it->second.second)};
    EXPECT_EQ(best_shift(frames[k], frames[k + 1], o.max_delta, rows), want) << "gap after screen " << k;
    ++checked;
  }
  EXPECT_EQ(checked, 79u);

  // Key blocks: block b is white exactly while its key is held (press before the frame, release after).
  const auto& keys = data::pan_scene_keys();
  std::map<int, int> block_of;
  for (size_t b = 0; b < keys.size(); ++b) block_of[keys[b]] = static_cast<int>(b);
  ASSERT_FALSE(rec.keys.empty());
  for (size_t k = 0; k < frames.size(); ++k) {
    std::vector<bool> held(keys.size(), false);
    for (auto& [t, vk, press] : rec.keys)
      if (t < rec.screen_ts[k]) held[static_cast<size_t>(block_of.at(vk))] = press;
    for (size_t b = 0; b < keys.size(); ++b) {
      const int cx = static_cast<int>(b) * (o.size / 4) + o.size / 8, cy = o.size - 2 - block_h / 2;
      const uint8_t v = frames[k].data[(static_cast<size_t>(cy) * o.size + cx) * 3 + 1];
      if (held[b]) {
        EXPECT_GT(v, 200) << "frame " << k << " key block " << b;
      } else {
        EXPECT_LT(v, 55) << "frame " << k << " key block " << b;
      }
    }
  }

  // Stage 1 keeps every screen (20 Hz) and every mouse event with its delta.
  data::Stage1Config cfg;
  cfg.intervals = data::IntervalMode::All;
  auto r = data::convert_recording(st.mcap, "pan-000.mcap", cfg);
  size_t screens = 0, moves = 0;
  for (const auto& e : r.episode.events) {
    screens += e.kind == data::EventKind::Screen;
    moves += e.kind == data::EventKind::MouseRaw;
  }
  EXPECT_EQ(screens, 80u);
  EXPECT_EQ(moves, rec.mouse.size());
}

TEST(PanScene, BadOptionsAreClearErrors) {
  const fs::path dir = d2e::testing::process_temp_folder("d2e_pan_scene") / "bad";
  data::PanSceneOptions o;
  o.size = 63;
  EXPECT_THROW(data::write_pan_episode(dir.string(), "x", o, 0), d2e::Error);
  o.size = 64, o.max_delta = 40;
  EXPECT_THROW(data::write_pan_episode(dir.string(), "x", o, 0), d2e::Error);
  o.max_delta = 8, o.move_probability = 1.5;
  EXPECT_THROW(data::write_pan_episode(dir.string(), "x", o, 0), d2e::Error);
  o.move_probability = 0.5, o.key_presses_per_second = -1;
  EXPECT_THROW(data::write_pan_episode(dir.string(), "x", o, 0), d2e::Error);
}

// The default motion gives the history nothing to predict: a gap moves with the stated probability,
// and one gap's delta is uncorrelated with the previous gap's (the smooth motion's lag-1 correlation
// is about 0.85, a shortcut a model takes instead of reading the frames).
TEST(PanScene, IndependentMotionHasNoHistoryToCopy) {
  const fs::path dir = d2e::testing::process_temp_folder("d2e_pan_scene") / "iid";
  fs::remove_all(dir);
  auto lag1 = [](const Recording& r, size_t gaps) {
    std::vector<double> a, b;
    for (size_t k = 0; k + 1 < gaps; ++k) {
      auto i = r.mouse.find(k), j = r.mouse.find(k + 1);
      a.push_back(i == r.mouse.end() ? 0.0 : double(i->second.first));
      b.push_back(j == r.mouse.end() ? 0.0 : double(j->second.first));
    }
    double ma = 0, mb = 0;
    for (size_t k = 0; k < a.size(); ++k) ma += a[k], mb += b[k];
    ma /= double(a.size()), mb /= double(b.size());
    double sab = 0, saa = 0, sbb = 0;
    for (size_t k = 0; k < a.size(); ++k)
      sab += (a[k] - ma) * (b[k] - mb), saa += (a[k] - ma) * (a[k] - ma), sbb += (b[k] - mb) * (b[k] - mb);
    return sab / std::sqrt(saa * sbb);
  };
  data::PanSceneOptions o;
  o.size = 64, o.seconds = 60, o.max_delta = 8, o.seed = 5;
  ASSERT_EQ(o.motion, data::PanMotion::Independent);  // the default
  auto rec = read(data::write_pan_episode(dir.string(), "iid", o, 0).mcap);
  const size_t gaps = rec.screen_ts.size() - 1;
  EXPECT_NEAR(double(rec.mouse.size()) / double(gaps), o.move_probability, 0.05);
  EXPECT_LT(std::abs(lag1(rec, gaps)), 0.1);
  for (const auto& [k, d] : rec.mouse) {
    EXPECT_LE(std::abs(d.first), o.max_delta);
    EXPECT_LE(std::abs(d.second), o.max_delta);
    EXPECT_TRUE(d.first != 0 || d.second != 0);
  }
  o.motion = data::PanMotion::Smooth;
  auto smooth = read(data::write_pan_episode(dir.string(), "smooth", o, 0).mcap);
  EXPECT_GT(lag1(smooth, smooth.screen_ts.size() - 1), 0.6);
  // --key-rate: more presses (a held key is not pressed again, so fewer than 6x)
  auto presses = [](const Recording& r) {
    size_t n = 0;
    for (const auto& k : r.keys) n += std::get<2>(k);
    return n;
  };
  o.key_presses_per_second = 6;
  auto many = read(data::write_pan_episode(dir.string(), "keys", o, 0).mcap);
  EXPECT_GT(presses(many), 2 * presses(smooth)) << presses(smooth);
}
