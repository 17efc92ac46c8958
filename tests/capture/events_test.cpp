// The capture events as owa messages (to_owa_message + the owa library's encoder give the
// byte-exact forms of owamcap.md section 2) and the ordering guarantee of EventQueue.
#include "capture/events.hpp"

#include "capture/owamcap_sink.hpp"

#include <gtest/gtest.h>

#include <thread>

using namespace d2e;
using namespace d2e::capture;

namespace {
std::string to_owa_json(const EventBody& body) { return owa::to_json(to_owa_message(body)); }
}  // namespace

TEST(Events, OwaJsonPayloads) {
  EXPECT_EQ(to_owa_json(KeyboardEvent{true, 84, 28}), R"({"event_type":"press","vk":84})");
  EXPECT_EQ(to_owa_json(KeyboardEvent{false, 84, 28}), R"({"event_type":"release","vk":84})");
  RawMouseEvent r;
  r.last_x = 3;
  r.last_y = -2;
  r.device_handle = -1;
  EXPECT_EQ(to_owa_json(r), R"({"last_x":3,"last_y":-2,"us_flags":0,"button_flags":0,"button_data":0})");
  r.button_flags = 1025;
  r.button_data = 120;
  r.device_handle = 65539;
  r.timestamp = 1751017792129876000;
  EXPECT_EQ(
      to_owa_json(r),
      R"({"last_x":3,"last_y":-2,"us_flags":0,"button_flags":1025,"button_data":120,"device_handle":65539,"timestamp":1751017792129876000})");
  EXPECT_EQ(to_owa_json(MouseEvent{MouseEvent::Type::Move, 852, 613, {}, false, 0, 0}),
            R"({"event_type":"move","x":852,"y":613})");
  EXPECT_EQ(to_owa_json(MouseEvent{MouseEvent::Type::Click, 872, 579, "left", true, 0, 0}),
            R"({"event_type":"click","x":872,"y":579,"button":"left","pressed":true})");
  EXPECT_EQ(to_owa_json(MouseEvent{MouseEvent::Type::Scroll, 1, 2, {}, false, 0, -1}),
            R"({"event_type":"scroll","x":1,"y":2,"dx":0,"dy":-1})");
  EXPECT_EQ(to_owa_json(KeyboardState{{179, 84}}), R"({"buttons":[179,84]})");
  EXPECT_EQ(to_owa_json(KeyboardState{}), R"({"buttons":[]})");
  EXPECT_EQ(to_owa_json(MouseState{852, 614, {}}), R"({"x":852,"y":614,"buttons":[]})");
  EXPECT_EQ(to_owa_json(MouseState{1, 2, {"right", "left"}}), R"({"x":1,"y":2,"buttons":["right","left"]})");
  EXPECT_EQ(to_owa_json(WindowInfo{"ZType – Chromium", {642, 264, 1242, 1064}, 7800890}),
            R"({"title":"ZType – Chromium","rect":[642,264,1242,1064],"hWnd":7800890})");
  EXPECT_EQ(to_owa_json(WindowInfo{}), R"({"title":"","rect":[0,0,0,0],"hWnd":-1})");
  ScreenFrame f{1751017792293127800, 0, 584, 792, 584, 792, "example.mkv"};
  EXPECT_EQ(
      to_owa_json(f),
      R"({"utc_ns":1751017792293127800,"source_shape":[584,792],"shape":[584,792],"media_ref":{"uri":"example.mkv","pts_ns":0}})");
  // invalid UTF-8 in a window title must not throw
  EXPECT_NO_THROW(to_owa_json(WindowInfo{"bad \xff title", {0, 0, 1, 1}, 1}));
}

TEST(Events, TopicsAndSchemas) {
  EXPECT_STREQ(topic_of(KeyboardEvent{}), "keyboard");
  EXPECT_STREQ(topic_of(RawMouseEvent{}), "mouse/raw");
  EXPECT_STREQ(topic_of(MouseEvent{}), "mouse");
  EXPECT_STREQ(topic_of(KeyboardState{}), "keyboard/state");
  EXPECT_STREQ(topic_of(MouseState{}), "mouse/state");
  EXPECT_STREQ(topic_of(WindowInfo{}), "window");
  EXPECT_STREQ(topic_of(ScreenFrame{}), "screen");
  // each topic carries the type ocap records on it in the reference
  for (const EventBody& b : std::vector<EventBody>{KeyboardEvent{}, RawMouseEvent{}, MouseEvent{}, KeyboardState{},
                                                   MouseState{}, WindowInfo{}, ScreenFrame{}})
    EXPECT_EQ(owa::type_info(owa::type_of(to_owa_message(b))).topic, topic_of(b));
  auto click = std::get<owa::MouseEvent>(to_owa_message(MouseEvent{MouseEvent::Type::Click, 1, 2, "x2", true, 0, 0}));
  EXPECT_EQ(click.button, owa::MouseButton::X2);
}

TEST(Events, QueueLogTimesAreOrderedAcrossThreads) {
  EventQueue q;
  std::vector<std::thread> ts;
  for (int t = 0; t < 4; ++t)
    ts.emplace_back([&q, t] {
      for (int i = 0; i < 2000; ++i) q.push(KeyboardEvent{true, t, static_cast<unsigned>(i)});
    });
  for (auto& t : ts) t.join();
  auto ev = q.drain();
  ASSERT_EQ(ev.size(), 8000u);
  const int64_t now = realtime_ns();
  for (size_t i = 1; i < ev.size(); ++i) ASSERT_LE(ev[i - 1].log_time_ns, ev[i].log_time_ns) << i;
  EXPECT_LE(ev.back().log_time_ns, now);
  EXPECT_GT(ev.front().log_time_ns, now - 60'000'000'000);  // CLOCK_REALTIME, not monotonic
  // per-producer order is kept
  std::vector<int> last(4, -1);
  for (auto& e : ev) {
    auto& k = std::get<KeyboardEvent>(e.body);
    EXPECT_EQ(static_cast<int>(k.keycode), last[static_cast<size_t>(k.vk)] + 1);
    last[static_cast<size_t>(k.vk)] = static_cast<int>(k.keycode);
  }
  EXPECT_EQ(q.pushed(), 8000u);
  EXPECT_TRUE(q.drain(10).empty());
}
