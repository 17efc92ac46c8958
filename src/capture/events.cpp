#include "capture/events.hpp"

#include <time.h>

#include <algorithm>
#include <chrono>
#include <nlohmann/json.hpp>

namespace d2e::capture {

namespace {
template <class... Ts>
struct Overload : Ts... {
  using Ts::operator()...;
};
template <class... Ts>
Overload(Ts...) -> Overload<Ts...>;
}  // namespace

const char* topic_of(const EventBody& body) {
  return std::visit(Overload{
                        [](const KeyboardEvent&) { return "keyboard"; },
                        [](const RawMouseEvent&) { return "mouse/raw"; },
                        [](const MouseEvent&) { return "mouse"; },
                        [](const KeyboardState&) { return "keyboard/state"; },
                        [](const MouseState&) { return "mouse/state"; },
                        [](const WindowInfo&) { return "window"; },
                        [](const ScreenFrame&) { return "screen"; },
                    },
                    body);
}

const char* schema_of(const EventBody& body) {
  return std::visit(Overload{
                        [](const KeyboardEvent&) { return "desktop/KeyboardEvent"; },
                        [](const RawMouseEvent&) { return "desktop/RawMouseEvent"; },
                        [](const MouseEvent&) { return "desktop/MouseEvent"; },
                        [](const KeyboardState&) { return "desktop/KeyboardState"; },
                        [](const MouseState&) { return "desktop/MouseState"; },
                        [](const WindowInfo&) { return "desktop/WindowInfo"; },
                        [](const ScreenFrame&) { return "desktop/ScreenCaptured"; },
                    },
                    body);
}

std::string to_owa_json(const EventBody& body) {
  using J = nlohmann::ordered_json;
  J j = std::visit(
      Overload{
          [](const KeyboardEvent& e) {
            J o;
            o["event_type"] = e.press ? "press" : "release";
            o["vk"] = e.vk;
            return o;
          },
          [](const RawMouseEvent& e) {
            J o;
            o["last_x"] = e.last_x;
            o["last_y"] = e.last_y;
            o["us_flags"] = 0;
            o["button_flags"] = e.button_flags;
            o["button_data"] = e.button_data;
            if (e.device_handle >= 0) o["device_handle"] = e.device_handle;
            if (e.timestamp != 0) o["timestamp"] = e.timestamp;
            return o;
          },
          [](const MouseEvent& e) {
            J o;
            switch (e.type) {
              case MouseEvent::Type::Move: o["event_type"] = "move"; break;
              case MouseEvent::Type::Click: o["event_type"] = "click"; break;
              case MouseEvent::Type::Scroll: o["event_type"] = "scroll"; break;
            }
            o["x"] = e.x;
            o["y"] = e.y;
            if (e.type == MouseEvent::Type::Click) {
              o["button"] = e.button;
              o["pressed"] = e.pressed;
            } else if (e.type == MouseEvent::Type::Scroll) {
              o["dx"] = e.dx;
              o["dy"] = e.dy;
            }
            return o;
          },
          [](const KeyboardState& e) {
            J o;
            o["buttons"] = e.buttons;
            return o;
          },
          [](const MouseState& e) {
            J o;
            o["x"] = e.x;
            o["y"] = e.y;
            o["buttons"] = e.buttons;
            return o;
          },
          [](const WindowInfo& e) {
            J o;
            o["title"] = e.title;
            o["rect"] = e.rect;
            o["hWnd"] = e.hwnd;
            return o;
          },
          [](const ScreenFrame& e) {
            J o;
            o["utc_ns"] = e.utc_ns;
            o["source_shape"] = {e.source_width, e.source_height};
            o["shape"] = {e.width, e.height};
            o["media_ref"] = J{{"uri", e.uri}, {"pts_ns", e.pts_ns}};
            return o;
          },
      },
      body);
  return j.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
}

int64_t realtime_ns() {
  timespec ts{};
  clock_gettime(CLOCK_REALTIME, &ts);
  return int64_t{ts.tv_sec} * 1'000'000'000 + ts.tv_nsec;
}

int64_t monotonic_ns() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return int64_t{ts.tv_sec} * 1'000'000'000 + ts.tv_nsec;
}

int64_t EventQueue::push(EventBody body) {
  int64_t t;
  {
    std::lock_guard lk(mu_);
    t = std::max(realtime_ns(), last_);  // a clock step backwards must not reorder the log
    last_ = t;
    q_.push_back(Event{t, std::move(body)});
    ++pushed_;
  }
  cv_.notify_one();
  return t;
}

void EventQueue::push_metadata(std::string name, std::map<std::string, std::string> values) {
  {
    std::lock_guard lk(mu_);
    meta_.emplace_back(std::move(name), std::move(values));
  }
  cv_.notify_one();
}

std::vector<Event> EventQueue::drain(int timeout_ms) {
  std::unique_lock lk(mu_);
  if (q_.empty() && meta_.empty() && timeout_ms > 0)
    cv_.wait_for(lk, std::chrono::milliseconds(timeout_ms),
                 [&] { return !q_.empty() || !meta_.empty(); });
  std::vector<Event> out(std::make_move_iterator(q_.begin()), std::make_move_iterator(q_.end()));
  q_.clear();
  return out;
}

std::vector<std::pair<std::string, std::map<std::string, std::string>>> EventQueue::drain_metadata() {
  std::lock_guard lk(mu_);
  auto out = std::move(meta_);
  meta_.clear();
  return out;
}

uint64_t EventQueue::pushed() const {
  std::lock_guard lk(mu_);
  return pushed_;
}

}  // namespace d2e::capture
