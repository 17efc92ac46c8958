// The scripted player's action scripts: same seed -> same script; the temporal structure the
// profile asks for (hold ranges, chords, max held keys, idle spells, region, smooth motion).
#include "corpus/player.hpp"

#include "corpus/profile.hpp"

#include <gtest/gtest.h>

#include <map>

using namespace d2e;
using T = corpus::Action::Type;

namespace {
corpus::Profile shipped(const std::string& name) {
  return corpus::load_profile(D2E_SOURCE_DIR "/corpus/profiles/" + name + ".json");
}
}  // namespace

TEST(CorpusPlayer, SameSeedSameScript) {
  for (const char* g : {"freedoom", "supertux", "mtpaint"}) {
    auto p = shipped(g);
    auto a = corpus::make_script(p, 42, 30), b = corpus::make_script(p, 42, 30), c = corpus::make_script(p, 43, 30);
    EXPECT_EQ(a.actions, b.actions) << g;
    EXPECT_EQ(a.to_text(), b.to_text()) << g;
    EXPECT_NE(a.to_text(), c.to_text()) << g;
    EXPECT_GT(a.actions.size(), 20u) << g;
  }
}

TEST(CorpusPlayer, KeysFollowTheProfile) {
  auto p = shipped("freedoom");
  auto s = corpus::make_script(p, 7, 300);
  std::map<std::string, std::pair<double, double>> range;
  for (auto& k : p.actions.keys) range[k.key] = {k.hold_s.min, k.hold_s.max};
  std::map<std::string, int64_t> down;
  int max_down = 0, chords = 0;
  int64_t last_t = 0;
  for (const auto& a : s.actions) {
    ASSERT_GE(a.t_ms, last_t) << "sorted by time";
    last_t = a.t_ms;
    if (a.type == T::KeyDown) {
      ASSERT_FALSE(down.count(a.key)) << "pressed twice: " << a.key << " at " << a.t_ms;
      down[a.key] = a.t_ms;
      max_down = std::max<int>(max_down, static_cast<int>(down.size()));
      chords += down.size() >= 2;
    } else if (a.type == T::KeyUp) {
      ASSERT_TRUE(down.count(a.key)) << "released without a press: " << a.key;
      const double held = (a.t_ms - down[a.key]) / 1000.0;
      down.erase(a.key);
      EXPECT_GE(held, 0.01);
      EXPECT_LE(held, 2.2) << a.key;  // longest hold range 2 s (+ chord jitter)
    }
  }
  EXPECT_TRUE(down.empty()) << "everything released at the end";
  EXPECT_LE(max_down, p.actions.max_held + 1);  // + respawn key
  EXPECT_GT(chords, 10) << "keys held together";
  EXPECT_GT(s.count(T::KeyDown), 200u);
}

TEST(CorpusPlayer, IdleSpellsAndPauses) {
  auto p = shipped("supertux");
  p.idle.spell_rate = 0.05;
  auto s = corpus::make_script(p, 3, 300);
  int spells = 0;
  for (size_t i = 1; i < s.actions.size(); ++i)
    if (s.actions[i].t_ms - s.actions[i - 1].t_ms >= 5500) ++spells;
  EXPECT_GE(spells, 3) << "gaps longer than the data pipeline's 5 s input gap";
}

TEST(CorpusPlayer, RelativeMouseIsSmoothWithFlicks) {
  auto p = shipped("minetest");
  auto s = corpus::make_script(p, 11, 120);
  int64_t sum_abs = 0, big = 0, moves = 0;
  for (const auto& a : s.actions)
    if (a.type == T::Move) {
      ++moves;
      sum_abs += std::abs(a.x) + std::abs(a.y);
      big += std::abs(a.x) > 15;
    }
  EXPECT_GT(moves, 1000);
  EXPECT_GT(sum_abs / moves, 0);
  EXPECT_GT(big, 0) << "flicks";
  EXPECT_LT(big, moves / 5) << "mostly small steps";
  EXPECT_EQ(s.count(T::MoveTo), 0u);
  EXPECT_GT(s.count(T::ButtonDown), 10u);
}

// A mouse-look player whose vertical motion random-walks ends up staring at the sky or the ground
// (minetest's corpus before pitch_range: the summed dy of a 600 s script reached +1493 units, 300
// degrees past the game's clamp, and two thirds of the frames were plain sky). The look must stay
// within the profile's bound and mostly near level, while still looking up and down.
TEST(CorpusPlayer, MouseLookKeepsTheHorizonInView) {
  auto p = shipped("minetest");
  ASSERT_GT(p.mouse.pitch_range, 0);
  const double r = p.mouse.pitch_range;
  for (uint64_t seed : {11u, 12u, 13u}) {
    auto s = corpus::make_script(p, seed, 600);
    int64_t pitch = 0, lo = 0, hi = 0, moves = 0, near_level = 0;
    for (const auto& a : s.actions)
      if (a.type == T::Move) {
        pitch += a.y;
        lo = std::min(lo, pitch), hi = std::max(hi, pitch);
        ++moves;
        near_level += std::abs(pitch) <= r / 2;
      }
    ASSERT_GT(moves, 1000);
    EXPECT_GE(lo, -r) << "seed " << seed;
    EXPECT_LE(hi, r) << "seed " << seed;
    EXPECT_LT(lo, -r / 2) << "it still looks down, seed " << seed;
    EXPECT_GT(hi, r / 2) << "it still looks up, seed " << seed;
    EXPECT_GT(near_level, moves * 6 / 10) << "mostly near level, seed " << seed;
  }
  // A game without pitch (freedoom: novert) has no bound.
  EXPECT_EQ(shipped("freedoom").mouse.pitch_range, 0);
}

TEST(CorpusPlayer, AbsoluteMouseStaysInTheRegionAndDrags) {
  auto p = shipped("mtpaint");
  auto s = corpus::make_script(p, 5, 120);
  const auto& r = p.mouse.region;
  bool pressed = false;
  int drag_moves = 0;
  for (const auto& a : s.actions) {
    if (a.type == T::MoveTo) {
      EXPECT_GE(a.x, r[0]);
      EXPECT_LT(a.x, r[2]);
      EXPECT_GE(a.y, r[1]);
      EXPECT_LT(a.y, r[3]);
      drag_moves += pressed;
    }
    if (a.type == T::ButtonDown && a.button <= 3) pressed = true;
    if (a.type == T::ButtonUp && a.button <= 3) pressed = false;
  }
  EXPECT_GT(drag_moves, 100) << "strokes: the cursor moves with a button held";
  EXPECT_EQ(s.count(T::Move), 0u);
}

TEST(CorpusPlayer, StartupScript) {
  auto p = shipped("neverball");
  auto s = corpus::startup_script(p);
  ASSERT_EQ(s.actions.size(), 2u);
  EXPECT_EQ(s.actions[0].key, "Return");
  EXPECT_GE(s.duration_s, 1.0);
}
