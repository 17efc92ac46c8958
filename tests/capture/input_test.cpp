// Real Xvfb + xdotool: keys and mouse produce the right capture events, and every batch of
// events also goes through an OWAMcap file (OwaMcapSink) and back (owa reader), where each message
// must equal to_owa_message() of its event, so the checks below hold for the OWAMcap messages too.
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <filesystem>
#include <thread>
#include <unistd.h>

// owa/mcap headers before the X11 ones (Xlib defines None, which mcap uses as a name)
#include "capture/errors.hpp"
#include "capture/input_listener.hpp"
#include "capture/owamcap_sink.hpp"
#include "capture/x11.hpp"
#include "owamcap_read.hpp"
#include "temp_folder.hpp"
#include "xvfb.hpp"

#include <X11/XKBlib.h>
#include <X11/Xatom.h>
#include <X11/keysym.h>

using namespace d2e::capture;
using d2e::testing::Xvfb;

namespace {

void sleep_ms(int ms) { std::this_thread::sleep_for(std::chrono::milliseconds(ms)); }

template <class T>
std::vector<T> only(const std::vector<Event>& ev) {
  std::vector<T> out;
  for (const auto& e : ev)
    if (auto* p = std::get_if<T>(&e.body)) out.push_back(*p);
  return out;
}

struct Recorded {
  std::vector<Event> events;
};

class InputTest : public ::testing::Test {
 protected:
  void SetUp() override {
    x_ = std::make_unique<Xvfb>(640, 480);
    InputOptions o;
    o.display = x_->display();
    listener_ = std::make_unique<InputListener>(q_, o);
    listener_->start();
    sleep_ms(100);
    q_.drain();
  }
  void TearDown() override {
    listener_.reset();
    x_.reset();
  }
  std::vector<Event> run_and_collect(const std::string& xdotool_args, int settle_ms = 250) {
    EXPECT_EQ(x_->run("xdotool " + xdotool_args), 0) << xdotool_args;
    sleep_ms(settle_ms);
    auto ev = q_.drain();
    check_owamcap_round_trip(ev);
    return ev;
  }
  static void check_owamcap_round_trip(const std::vector<Event>& ev) {
    const std::string path = (d2e::testing::process_temp_folder("d2e_input_test") / "round_trip.mcap").string();
    {
      OwaMcapSink sink(path);
      for (const auto& e : ev) sink.write(e);
      sink.close();
    }
    const auto f = d2e::testing::read_owamcap(path);
    std::filesystem::remove(path);
    EXPECT_EQ(f.profile, "owa");
    ASSERT_EQ(f.messages.size(), ev.size());
    for (size_t i = 0; i < ev.size(); ++i) {
      EXPECT_EQ(f.messages[i].topic, topic_of(ev[i].body)) << i;
      EXPECT_EQ(f.messages[i].log_time, static_cast<uint64_t>(ev[i].log_time_ns)) << i;
      EXPECT_TRUE(f.messages[i].message == to_owa_message(ev[i].body)) << i << " on " << f.messages[i].topic;
    }
  }
  EventQueue q_;
  std::unique_ptr<Xvfb> x_;
  std::unique_ptr<InputListener> listener_;
};

}  // namespace

namespace {
std::string describe(const std::vector<KeyboardEvent>& kb) {
  std::string seen;
  for (auto& k : kb) seen += (k.press ? "+" : "-") + std::to_string(k.vk) + "/kc" + std::to_string(k.keycode) + " ";
  return seen;
}
}  // namespace

TEST_F(InputTest, KeyGroupsGiveWindowsVirtualKeys) {
  struct K {
    const char* keysym;
    int vk;
  };
  const std::vector<K> keys = {
      {"a", 'A'},           {"q", 'Q'},
      {"z", 'Z'},           {"m", 'M'},  // letters
      {"1", '1'},           {"0", '0'},  // digits
      {"F1", 0x70},         {"F10", 0x79},
      {"F11", 0x7A},        {"F12", 0x7B},  // F-keys
      {"Left", 0x25},       {"Up", 0x26},
      {"Right", 0x27},      {"Down", 0x28},  // arrows
      {"semicolon", 0xBA},  {"equal", 0xBB},
      {"comma", 0xBC},      {"minus", 0xBD},
      {"period", 0xBE},     {"slash", 0xBF},
      {"grave", 0xC0},      {"bracketleft", 0xDB},
      {"backslash", 0xDC},  {"bracketright", 0xDD},
      {"apostrophe", 0xDE},  // punctuation
      {"Home", 0x24},       {"End", 0x23},
      {"Prior", 0x21},      {"Next", 0x22},
      {"Insert", 0x2D},     {"Delete", 0x2E},
      {"Escape", 0x1B},     {"Tab", 0x09},
      {"Return", 0x0D},     {"BackSpace", 0x08},
      {"space", 0x20},  // navigation/editing
      {"KP_Add", 0x6B},     {"KP_Multiply", 0x6A},
      {"KP_End", 0x23},     {"KP_Begin", 0x0C},  // numpad, NumLock off
  };
  std::string args = "key --delay 5";
  for (const auto& k : keys) args += std::string(" ") + k.keysym;
  auto kb = only<KeyboardEvent>(run_and_collect(args, 300));
  ASSERT_EQ(kb.size(), keys.size() * 2) << describe(kb);
  for (size_t i = 0; i < keys.size(); ++i) {
    EXPECT_TRUE(kb[2 * i].press) << keys[i].keysym;
    EXPECT_EQ(kb[2 * i].vk, keys[i].vk) << keys[i].keysym;
    EXPECT_FALSE(kb[2 * i + 1].press) << keys[i].keysym;
    EXPECT_EQ(kb[2 * i + 1].vk, keys[i].vk) << keys[i].keysym;
  }
  // NumLock on: keypad digits become VK_NUMPADn. xdotool wraps keypad keysyms in NumLock
  // presses of its own, so lock NumLock here and send the keypad keys by keycode.
  Display* d = XOpenDisplay(x_->display().c_str());
  ASSERT_NE(d, nullptr);
  const unsigned nl = XkbKeysymToModifiers(d, XK_Num_Lock);
  ASSERT_NE(nl, 0u);
  XkbLockModifiers(d, XkbUseCoreKbd, nl, nl);
  XSync(d, False);
  kb = only<KeyboardEvent>(run_and_collect("key --delay 5 87 84 90 91 81", 300));
  ASSERT_EQ(kb.size(), 10u) << describe(kb);
  const int numpad_on[] = {0x61, 0x65, 0x60, 0x6E, 0x69};
  for (size_t i = 0; i < 5; ++i) {
    EXPECT_EQ(kb[2 * i].vk, numpad_on[i]) << describe(kb);
    EXPECT_EQ(kb[2 * i + 1].vk, numpad_on[i]) << describe(kb);
  }
  XkbLockModifiers(d, XkbUseCoreKbd, nl, 0);
  XSync(d, False);
  kb = only<KeyboardEvent>(run_and_collect("key --delay 5 87 84", 300));
  ASSERT_EQ(kb.size(), 4u) << describe(kb);
  EXPECT_EQ(kb[0].vk, 0x23);  // VK_END
  EXPECT_EQ(kb[2].vk, 0x0C);  // VK_CLEAR
  XCloseDisplay(d);
}

TEST_F(InputTest, LeftAndRightModifiersAreDistinct) {
  // xdotool adds its own modifier presses/releases around modifier keys (they are real X events
  // and are recorded as such), so check that the key's own press and release are there and that
  // nothing but modifier VKs appears.
  struct K {
    const char* keysym;
    int vk;
    unsigned keycode;
  };
  const K mods[] = {{"Shift_L", 0xA0, 50}, {"Shift_R", 0xA1, 62},  {"Control_L", 0xA2, 37}, {"Control_R", 0xA3, 105},
                    {"Alt_L", 0xA4, 64},   {"Super_L", 0x5B, 133}, {"Super_R", 0x5C, 134}};
  for (const auto& m : mods) {
    auto kb = only<KeyboardEvent>(run_and_collect(std::string("key ") + m.keysym, 150));
    bool pressed = false, released = false;
    for (auto& k : kb) {
      if (k.keycode == m.keycode) {
        EXPECT_EQ(k.vk, m.vk) << m.keysym;
        (k.press ? pressed : released) = true;
      } else {
        EXPECT_TRUE(k.vk == 0xA0 || k.vk == 0xA1 || k.vk == 0xA2 || k.vk == 0xA3 || k.vk == 0xA4 || k.vk == 0xA5 ||
                    k.vk == 0x5B || k.vk == 0x5C)
            << m.keysym << ": " << describe(kb);
      }
    }
    EXPECT_TRUE(pressed && released) << m.keysym << ": " << describe(kb);
  }
}

TEST_F(InputTest, HeldKeyGivesOnePressAndShowsInKeyboardState) {
  // Raw events carry no auto-repeat: holding a key is one press, one release.
  auto ev = run_and_collect("keydown d", 1300);  // longer than the repeat delay and a state interval
  auto kb = only<KeyboardEvent>(ev);
  ASSERT_EQ(kb.size(), 1u) << describe(kb);
  EXPECT_TRUE(kb[0].press);
  auto states = only<KeyboardState>(ev);
  ASSERT_FALSE(states.empty());
  auto has = [](const std::vector<int>& b, int vk) { return std::find(b.begin(), b.end(), vk) != b.end(); };
  EXPECT_TRUE(has(states.back().buttons, 'D'));
  kb = only<KeyboardEvent>(run_and_collect("keyup d", 100));
  ASSERT_EQ(kb.size(), 1u) << describe(kb);
  EXPECT_FALSE(kb[0].press);
  EXPECT_EQ(kb[0].vk, 'D');

  ev = run_and_collect("keydown Shift_L", 100);  // state also on change, not only once a second
  states = only<KeyboardState>(ev);
  ASSERT_FALSE(states.empty());
  EXPECT_TRUE(has(states.back().buttons, 0xA0));
  EXPECT_TRUE(has(states.back().buttons, 0x10));  // VK_SHIFT alongside VK_LSHIFT
  EXPECT_FALSE(has(states.back().buttons, 'D'));
  run_and_collect("keyup Shift_L", 50);
}

TEST_F(InputTest, KeyboardEventsAreTransitionsOnly) {
  // xdotool releases a modifier it typed twice (the server delivers both raw releases, 0.13 ms
  // apart): one press and one release each, alternating, as in scripts/demo.sh.
  auto kb = only<KeyboardEvent>(run_and_collect("key --delay 80 Control_L Control_L", 300));
  ASSERT_EQ(kb.size(), 4u) << describe(kb);
  for (size_t i = 0; i < kb.size(); ++i) {
    EXPECT_EQ(kb[i].press, i % 2 == 0) << describe(kb);
    EXPECT_EQ(kb[i].vk, 0xA2) << describe(kb);  // VK_LCONTROL
  }
}

TEST_F(InputTest, RelativeMotionGivesRawDeltas) {
  auto ev = run_and_collect("mousemove 100 100", 150);
  auto moves = only<MouseEvent>(ev);
  ASSERT_FALSE(moves.empty());
  EXPECT_EQ(moves.back().type, MouseEvent::Type::Move);
  EXPECT_EQ(moves.back().x, 100);
  EXPECT_EQ(moves.back().y, 100);
  EXPECT_TRUE(only<RawMouseEvent>(ev).empty()) << "a warp is not device motion";

  ev = run_and_collect("mousemove_relative -- 10 -5", 150);
  auto raw = only<RawMouseEvent>(ev);
  ASSERT_EQ(raw.size(), 1u);
  EXPECT_EQ(raw[0].last_x, 10);
  EXPECT_EQ(raw[0].last_y, -5);
  EXPECT_EQ(raw[0].button_flags, 0);
  EXPECT_EQ(raw[0].button_data, 0);
  EXPECT_GT(raw[0].device_handle, 0);
  EXPECT_GT(raw[0].timestamp, 0);
  moves = only<MouseEvent>(ev);
  ASSERT_FALSE(moves.empty());
  EXPECT_EQ(moves.back().x, 110);
  EXPECT_EQ(moves.back().y, 95);

  ev = run_and_collect("mousemove_relative -- -37 24", 150);
  raw = only<RawMouseEvent>(ev);
  ASSERT_EQ(raw.size(), 1u);
  EXPECT_EQ(raw[0].last_x, -37);
  EXPECT_EQ(raw[0].last_y, 24);
}

TEST_F(InputTest, ButtonsGiveRawFlagsAndClicks) {
  run_and_collect("mousemove 200 150", 100);
  struct B {
    int button;
    uint16_t down, up;
    const char* name;
  };
  const B buttons[] = {{1, 0x1, 0x2, "left"},
                       {3, 0x4, 0x8, "right"},
                       {2, 0x10, 0x20, "middle"},
                       {8, 0x40, 0x80, "x1"},
                       {9, 0x100, 0x200, "x2"}};
  for (const auto& b : buttons) {
    auto ev = run_and_collect("click " + std::to_string(b.button), 120);
    auto raw = only<RawMouseEvent>(ev);
    ASSERT_EQ(raw.size(), 2u) << b.name;
    EXPECT_EQ(raw[0].button_flags, b.down) << b.name;
    EXPECT_EQ(raw[1].button_flags, b.up) << b.name;
    EXPECT_EQ(raw[0].last_x, 0);
    auto clicks = only<MouseEvent>(ev);
    ASSERT_EQ(clicks.size(), 2u) << b.name;
    EXPECT_EQ(clicks[0].type, MouseEvent::Type::Click);
    EXPECT_EQ(clicks[0].button, b.name);
    EXPECT_TRUE(clicks[0].pressed);
    EXPECT_FALSE(clicks[1].pressed);
    EXPECT_EQ(clicks[0].x, 200);
    EXPECT_EQ(clicks[0].y, 150);
    auto ms = only<MouseState>(ev);
    ASSERT_GE(ms.size(), 2u) << "mouse/state on each button change";
    // the once-a-second state may come before the press's: the press's state is the first with a
    // button, and the release's follows it
    auto held = std::find_if(ms.begin(), ms.end(), [](const MouseState& m) { return !m.buttons.empty(); });
    ASSERT_NE(held, ms.end()) << b.name;
    ASSERT_EQ(held->buttons.size(), 1u) << b.name;
    EXPECT_EQ(held->buttons[0], b.name);
    ASSERT_NE(held + 1, ms.end()) << b.name;
    EXPECT_TRUE((held + 1)->buttons.empty());
  }
}

TEST_F(InputTest, WheelGivesButtonDataInUnitsOf120) {
  run_and_collect("mousemove 20 30", 100);
  struct W {
    int button;
    uint16_t flag, data;
    int dx, dy;
  };
  const W wheels[] = {{4, 0x400, 120, 0, 1}, {5, 0x400, 65416, 0, -1}, {6, 0x800, 65416, -1, 0}, {7, 0x800, 120, 1, 0}};
  for (const auto& w : wheels) {
    auto ev = run_and_collect("click " + std::to_string(w.button), 120);
    auto raw = only<RawMouseEvent>(ev);
    ASSERT_EQ(raw.size(), 1u) << "button " << w.button;
    EXPECT_EQ(raw[0].button_flags, w.flag);
    EXPECT_EQ(raw[0].button_data, w.data);
    auto sc = only<MouseEvent>(ev);
    ASSERT_EQ(sc.size(), 1u);
    EXPECT_EQ(sc[0].type, MouseEvent::Type::Scroll);
    EXPECT_EQ(sc[0].dx, w.dx);
    EXPECT_EQ(sc[0].dy, w.dy);
    EXPECT_EQ(sc[0].x, 20);
    EXPECT_EQ(sc[0].y, 30);
  }
  // three notches down in one go
  auto raw = only<RawMouseEvent>(run_and_collect("click --repeat 3 --delay 10 5", 150));
  ASSERT_EQ(raw.size(), 3u);
  int total = 0;
  for (auto& r : raw) total += static_cast<int16_t>(r.button_data);
  EXPECT_EQ(total, -360);
}

TEST_F(InputTest, ActiveWindowFollowsEwmhProperty) {
  Display* d = XOpenDisplay(x_->display().c_str());
  ASSERT_NE(d, nullptr);
  Window root = DefaultRootWindow(d);
  Window w = XCreateSimpleWindow(d, root, 50, 60, 200, 100, 0, 0, 0);
  const std::string title = "d2e test window \xc3\xbc";
  XChangeProperty(d, w, XInternAtom(d, "_NET_WM_NAME", False), XInternAtom(d, "UTF8_STRING", False), 8, PropModeReplace,
                  reinterpret_cast<const unsigned char*>(title.data()), static_cast<int>(title.size()));
  XMapWindow(d, w);
  XSync(d, False);
  q_.drain();
  Atom active = XInternAtom(d, "_NET_ACTIVE_WINDOW", False);
  unsigned long v = w;
  XChangeProperty(d, root, active, XA_WINDOW, 32, PropModeReplace, reinterpret_cast<unsigned char*>(&v), 1);
  XSync(d, False);
  const auto t_set = std::chrono::steady_clock::now();
  std::vector<WindowInfo> wins;
  while (wins.empty() && std::chrono::steady_clock::now() - t_set < std::chrono::seconds(2)) {
    for (auto& wi : only<WindowInfo>(q_.drain(50)))
      if (wi.hwnd == static_cast<int64_t>(w)) wins.push_back(wi);
  }
  ASSERT_FALSE(wins.empty());
  EXPECT_EQ(wins[0].title, title);
  EXPECT_EQ(wins[0].rect, (std::array<int, 4>{50, 60, 250, 160}));
  EXPECT_LT(std::chrono::steady_clock::now() - t_set, std::chrono::milliseconds(1100));

  // No active window any more -> the "none" form.
  v = d2e::capture::kXNone;
  XChangeProperty(d, root, active, XA_WINDOW, 32, PropModeReplace, reinterpret_cast<unsigned char*>(&v), 1);
  XSync(d, False);
  bool none = false;
  const auto t2 = std::chrono::steady_clock::now();
  while (!none && std::chrono::steady_clock::now() - t2 < std::chrono::seconds(2))
    for (auto& wi : only<WindowInfo>(q_.drain(50))) none |= wi == WindowInfo{};
  EXPECT_TRUE(none);
  XCloseDisplay(d);
}

TEST_F(InputTest, StatesAndWindowArePolledEverySecond) {
  sleep_ms(2100);
  auto ev = q_.drain();
  EXPECT_GE(only<KeyboardState>(ev).size(), 2u);
  EXPECT_GE(only<MouseState>(ev).size(), 2u);
  auto wins = only<WindowInfo>(ev);
  ASSERT_GE(wins.size(), 2u);
  EXPECT_EQ(wins[0], WindowInfo{}) << "bare Xvfb has no window manager";
  for (size_t i = 1; i < ev.size(); ++i) EXPECT_LE(ev[i - 1].log_time_ns, ev[i].log_time_ns);
}

TEST(InputRepeat, RepeatTimingAndPointerControlComeFromTheServer) {
  Xvfb x(64, 64);
  auto d = open_display(x.display());
  auto t = query_keyboard_repeat(d.get());
  EXPECT_EQ(t.delay_ms, 660u);  // XKB defaults in Xvfb
  EXPECT_EQ(t.interval_ms, 40u);
  EXPECT_EQ(t.keyboard_delay, 2);
  EXPECT_EQ(t.keyboard_speed, 25);
  auto pc = query_pointer_control(d.get());
  EXPECT_EQ(pc.accel_numerator, 2);  // X server defaults
  EXPECT_EQ(pc.accel_denominator, 1);
  EXPECT_EQ(pc.threshold, 4);
  ASSERT_TRUE(XkbSetAutoRepeatRate(d.get(), XkbUseCoreKbd, 250, 33));
  XSync(d.get(), False);
  t = query_keyboard_repeat(d.get());
  EXPECT_EQ(t.delay_ms, 250u);
  EXPECT_EQ(t.interval_ms, 33u);
  EXPECT_EQ(t.keyboard_delay, 0);
  EXPECT_EQ(t.keyboard_speed, 31);
}

TEST(InputErrors, NoDisplayIsAClearError) {
  EventQueue q;
  InputOptions o;
  o.display = ":79.7";  // no such screen/server
  try {
    InputListener l(q, o);
    FAIL() << "expected CaptureError";
  } catch (const CaptureError& e) {
    EXPECT_NE(std::string(e.what()).find(":79.7"), std::string::npos) << e.what();
  }
}
