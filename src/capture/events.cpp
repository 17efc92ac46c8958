#include "capture/events.hpp"

#include "capture/overload.hpp"

#include <algorithm>
#include <chrono>
#include <time.h>

namespace d2e::capture {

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
    cv_.wait_for(lk, std::chrono::milliseconds(timeout_ms), [&] { return !q_.empty() || !meta_.empty(); });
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
