// The episode check on real recordings of a private Xvfb: a frozen screen and a black screen are
// rejected; a screen that changes passes the rendered/repeated checks.
#include "corpus/check.hpp"

#include "capture/owamcap_sink.hpp"
#include "capture/recording.hpp"
#include "media/errors.hpp"

#include <gtest/gtest.h>

#include <chrono>
#include <filesystem>
#include <thread>
#include <unistd.h>
// Xlib (through the helper) last.
#include "capture/xvfb.hpp"
#include "temp_folder.hpp"

#include <X11/extensions/XTest.h>

using namespace d2e;
namespace fs = std::filesystem;

namespace {

// Records 3 s of the display; paint(i) is called every 50 ms (i = step).
std::string record(d2e::testing::Xvfb& x, const std::string& name, const std::function<void(int)>& paint) {
  const fs::path dir = d2e::testing::process_temp_folder("d2e_corpus_check");
  const std::string base = (dir / name).string();
  media::quiet_ffmpeg_logs();
  capture::RecordingOptions ro;
  ro.display = x.display();
  ro.audio = false;
  ro.video_options.path = base + ".mkv";
  ro.video_options.uri = name + ".mkv";
  ro.video_options.fps = 20;
  ro.video_options.encoder = "libx264";
  ro.video_options.preset = "ultrafast";
  capture::Recording rec(ro, std::make_unique<capture::OwaMcapSink>(base + ".mcap"));
  rec.start();
  for (int i = 0; i < 60; ++i) {
    paint(i);
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  rec.stop();
  return base + ".mcap";
}

const corpus::CheckItem& item(const corpus::CheckResult& r, const std::string& name) {
  for (const auto& c : r.items)
    if (c.name == name) return c;
  throw std::runtime_error("no check " + name);
}

corpus::CheckSpec spec(double max_repeated) {
  corpus::CheckSpec s;
  s.kind = "keyboard";
  s.fps = 20;
  s.max_repeated = max_repeated;
  s.max_drop_fraction = 1;  // the shared test machine may be loaded; drops are not what is tested here
  s.expect_keys = false;
  return s;
}

struct Win {
  Display* d;
  Window w;
  explicit Win(const std::string& disp) {
    d = XOpenDisplay(disp.c_str());
    w = XCreateSimpleWindow(d, DefaultRootWindow(d), 0, 0, 640, 480, 0, 0, BlackPixel(d, 0));
    XMapRaised(d, w);
    XSync(d, False);
  }
  void fill(unsigned long colour) {
    XSetWindowBackground(d, w, colour);
    XClearWindow(d, w);
    XSync(d, False);
  }
  ~Win() { XCloseDisplay(d); }
};

}  // namespace

TEST(CorpusCheck, FrozenScreenIsRejected) {
  d2e::testing::Xvfb x(640, 480);
  Win w(x.display());
  w.fill(0x808080);  // grey, never changing
  auto r = corpus::check_episode(record(x, "frozen", [](int) {}), spec(0.5));
  EXPECT_FALSE(r.ok());
  EXPECT_TRUE(item(r, "readable").ok);
  EXPECT_FALSE(item(r, "rendered").ok) << item(r, "rendered").detail;
  EXPECT_FALSE(item(r, "repeated").ok);
  EXPECT_GT(r.stats.repeated_fraction, 0.95);
  EXPECT_LT(r.stats.black_fraction, 0.01);
}

TEST(CorpusCheck, BlackScreenIsRejected) {
  d2e::testing::Xvfb x(640, 480);
  Win w(x.display());
  auto r = corpus::check_episode(record(x, "black", [](int) {}), spec(0.5));
  EXPECT_FALSE(item(r, "rendered").ok);
  EXPECT_GT(r.stats.black_fraction, 0.99);
}

TEST(CorpusCheck, ChangingScreenPasses) {
  d2e::testing::Xvfb x(640, 480);
  Win w(x.display());
  auto r = corpus::check_episode(record(x, "changing", [&](int i) { w.fill((i * 37 % 200 + 40) * 0x010101ul); }),
                                 spec(1.0));
  EXPECT_TRUE(item(r, "rendered").ok) << item(r, "rendered").detail;
  EXPECT_LT(r.stats.repeated_fraction, 0.8);
  EXPECT_GT(r.stats.frames, 40u);
}

// Mouse-look games: the bound is on frame pairs with the view turning (mouse/raw motion in between). A view that
// stands still while the player does not move repeats legitimately; one that repeats while turning is starved.
namespace {
corpus::CheckResult turning_episode(const std::string& name, int change_every) {
  d2e::testing::Xvfb x(640, 480);
  Win w(x.display());
  w.fill(0x404040);
  Display* in = XOpenDisplay(x.display().c_str());
  auto mcap = record(x, name, [&](int i) {
    if (i < 12 || i >= 52) return;  // still: no motion, no change
    // there and back: raw motion as a turning view makes, with the (drawn) cursor back where it was, as a game
    // that grabs and hides it
    for (int k = 0; k < 3; ++k) {
      XTestFakeRelativeMotionEvent(in, 6, 0, CurrentTime);
      XTestFakeRelativeMotionEvent(in, -6, 0, CurrentTime);
    }
    XFlush(in);
    if (i % change_every == 0) w.fill(((i * 37) % 200 + 40) * 0x010101ul);
  });
  XCloseDisplay(in);
  auto sp = spec(0.5);
  sp.kind = "mouse_look";
  return corpus::check_episode(mcap, sp);
}
}  // namespace

TEST(CorpusCheck, AStillViewMayRepeatButATurningOneMustChange) {
  auto still = turning_episode("still", 1);
  EXPECT_GT(still.stats.repeated_fraction, 0.3) << "the still stretches repeat";
  ASSERT_GE(still.stats.repeated_turning_fraction, 0) << item(still, "repeated").detail;
  EXPECT_GE(still.stats.turning_pairs, 20u);
  EXPECT_LT(still.stats.repeated_turning_fraction, 0.3) << item(still, "repeated").detail;
  EXPECT_TRUE(item(still, "repeated").ok) << item(still, "repeated").detail;

  auto starved = turning_episode("starved", 4);  // the picture moves on only every 4th step while turning
  ASSERT_GE(starved.stats.repeated_turning_fraction, 0) << item(starved, "repeated").detail;
  EXPECT_GT(starved.stats.repeated_turning_fraction, 0.5) << item(starved, "repeated").detail;
  EXPECT_FALSE(item(starved, "repeated").ok) << item(starved, "repeated").detail;
  EXPECT_NE(item(starved, "repeated").detail.find("with the view turning"), std::string::npos);
}
