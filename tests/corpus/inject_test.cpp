// Injected == recorded: the player's XTest input into a private Xvfb, recorded by the capture
// library in process, read back from the OWAMcap file: every injected key appears as the right
// VK with press/release order kept, the sum of injected relative motion equals the sum of the
// recorded mouse/raw deltas, and absolute moves end where the script ends.
#include "capture/owamcap_sink.hpp"
#include "capture/recording.hpp"
#include "corpus/player.hpp"
#include "corpus/profile.hpp"
#include "owa/messages.hpp"
#include "owa/reader.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <thread>
#include <unistd.h>
// Xlib (through the helper) last.
#include "capture/xvfb.hpp"

using namespace d2e;
namespace fs = std::filesystem;
using T = corpus::Action::Type;

namespace {

const std::map<std::string, int> kVk = {{"Up", 0x26},    {"Down", 0x28},   {"Left", 0x25},    {"Right", 0x27},
                                        {"comma", 0xBC}, {"period", 0xBE}, {"space", 0x20},   {"Control_L", 0xA2},
                                        {"2", 0x32},     {"3", 0x33},      {"w", 0x57},       {"a", 0x41},
                                        {"s", 0x53},     {"d", 0x44},      {"Shift_L", 0xA0}, {"1", 0x31}};

struct Recorded {
  std::vector<std::pair<bool, int>> keys;
  int64_t dx = 0, dy = 0;
  int64_t raw_events = 0, largest_raw = 0;  // mouse/raw moves, and the largest |last_x| or |last_y| of one
  int last_x = -1, last_y = -1;
};

Recorded record_script(const corpus::Script& script, const std::string& name) {
  d2e::testing::Xvfb x(640, 480);
  const fs::path dir = fs::temp_directory_path() / ("d2e_corpus_inject_" + std::to_string(getpid()));
  fs::create_directories(dir);
  const std::string mcap = (dir / (name + ".mcap")).string();
  {
    capture::RecordingOptions ro;
    ro.display = x.display();
    ro.video = false;
    ro.audio = false;
    capture::Recording rec(ro, std::make_unique<capture::OwaMcapSink>(mcap));
    rec.start();
    std::this_thread::sleep_for(std::chrono::milliseconds(200));
    corpus::Injector inj(x.display());
    std::atomic<bool> stop{false};
    EXPECT_EQ(corpus::play(script, inj, stop), script.actions.size());
    std::this_thread::sleep_for(std::chrono::milliseconds(400));
    rec.stop();
  }
  Recorded r;
  owa::Reader reader(mcap);
  owa::McapMessage m;
  auto cur = reader.messages();
  while (cur.next(m)) {
    if (m.topic == "keyboard") {
      auto e = m.as<owa::KeyboardEvent>();
      r.keys.emplace_back(e.event_type == owa::KeyEventType::Press, static_cast<int>(e.vk));
    } else if (m.topic == "mouse/raw") {
      auto e = m.as<owa::RawMouseEvent>();
      r.dx += e.last_x, r.dy += e.last_y;
      if (e.last_x || e.last_y) ++r.raw_events;
      r.largest_raw = std::max<int64_t>({r.largest_raw, std::abs(e.last_x), std::abs(e.last_y)});
    } else if (m.topic == "mouse") {
      auto e = m.as<owa::MouseEvent>();
      r.last_x = static_cast<int>(e.x), r.last_y = static_cast<int>(e.y);
    }
  }
  fs::remove_all(dir);
  return r;
}

std::vector<std::pair<bool, int>> expected_keys(const corpus::Script& s) {
  std::vector<std::pair<bool, int>> out;
  for (const auto& a : s.actions)
    if (a.type == T::KeyDown || a.type == T::KeyUp) {
      EXPECT_TRUE(kVk.count(a.key)) << a.key;
      out.emplace_back(a.type == T::KeyDown, kVk.at(a.key));
    }
  return out;
}

}  // namespace

TEST(CorpusInject, KeysAndRelativeMotionArriveAsInjected) {
  auto p = corpus::load_profile(D2E_SOURCE_DIR "/corpus/profiles/freedoom.json");
  p.idle.spell_rate = 0;
  p.actions.key_rate = 6;  // many keys in a short script
  auto s = corpus::make_script(p, 99, 4.0);
  ASSERT_GT(s.count(T::KeyDown), 8u);
  ASSERT_GT(s.count(T::Move), 50u);
  auto r = record_script(s, "doom");
  EXPECT_EQ(r.keys, expected_keys(s)) << "every key, right VK, order kept";
  EXPECT_EQ(r.dx, s.sum_dx());
  EXPECT_EQ(r.dy, s.sum_dy());
}

TEST(CorpusInject, AbsoluteCursorEndsWhereTheScriptEnds) {
  auto p = corpus::load_profile(D2E_SOURCE_DIR "/corpus/profiles/mtpaint.json");
  p.idle.spell_rate = 0;
  auto s = corpus::make_script(p, 5, 3.0);
  int ex = -1, ey = -1;
  for (const auto& a : s.actions)
    if (a.type == T::MoveTo) ex = a.x, ey = a.y;
  ASSERT_GE(ex, 0);
  auto r = record_script(s, "paint");
  EXPECT_EQ(r.last_x, ex);
  EXPECT_EQ(r.last_y, ey);
  // mouse/raw holds the cursor's moves as deltas (a mouse's report), not its positions: they sum to the
  // displacement from where Xvfb starts the pointer (the screen's centre), and no report jumps further
  // than the screen is wide (absolute XTest motion reported each target position as a raw "delta")
  EXPECT_GT(r.raw_events, 20);
  EXPECT_LE(r.largest_raw, 640);
  EXPECT_EQ(r.dx, ex - 320);
  EXPECT_EQ(r.dy, ey - 240);
}
