// Plain event structs produced by the capture side. They mirror the OWA desktop messages
// (owamcap.md section 2) field by field; capture/owamcap_sink.hpp's to_owa_message() turns each
// into its owa message type, whose JSON encoding is the owa library's.
#pragma once

#include <array>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <map>
#include <mutex>
#include <optional>
#include <string>
#include <variant>
#include <vector>

namespace d2e::capture {

// Windows RAWMOUSE usButtonFlags (RI_MOUSE_*).
enum RawButtonFlag : uint16_t {
  kRiLeftDown = 0x0001,
  kRiLeftUp = 0x0002,
  kRiRightDown = 0x0004,
  kRiRightUp = 0x0008,
  kRiMiddleDown = 0x0010,
  kRiMiddleUp = 0x0020,
  kRiButton4Down = 0x0040,
  kRiButton4Up = 0x0080,
  kRiButton5Down = 0x0100,
  kRiButton5Up = 0x0200,
  kRiWheel = 0x0400,
  kRiHWheel = 0x0800,
};
inline constexpr int kWheelDelta = 120;

// topic "keyboard", desktop/KeyboardEvent
struct KeyboardEvent {
  bool press = true;
  int vk = -1;
  unsigned keycode = 0;  // X keycode (not part of the OWA message)
};

// topic "mouse/raw", desktop/RawMouseEvent (relative motion only: us_flags = 0)
struct RawMouseEvent {
  int last_x = 0, last_y = 0;
  uint16_t button_flags = 0;
  uint16_t button_data = 0;  // USHORT as Windows stores it: -120 -> 65416
  int device_handle = -1;    // XI2 source device id
  int64_t timestamp = 0;     // CLOCK_REALTIME ns when read
};

// topic "mouse", desktop/MouseEvent
struct MouseEvent {
  enum class Type { Move, Click, Scroll } type = Type::Move;
  int x = 0, y = 0;
  std::string button;  // click: "left", "middle", "right", "x1", "x2", "unknown"
  bool pressed = false;
  int dx = 0, dy = 0;  // scroll notches
};

// topic "keyboard/state", desktop/KeyboardState
struct KeyboardState {
  std::vector<int> buttons;  // VKs currently down (sorted, unique, 0..255)
};

// topic "mouse/state", desktop/MouseState
struct MouseState {
  int x = -1, y = -1;
  std::vector<std::string> buttons;
};

// topic "window", desktop/WindowInfo
struct WindowInfo {
  std::string title;
  std::array<int, 4> rect{0, 0, 0, 0};  // left, top, right, bottom
  int64_t hwnd = -1;                    // X window id, -1 = no active window
  bool operator==(const WindowInfo&) const = default;
};

// topic "screen", desktop/ScreenCaptured
struct ScreenFrame {
  int64_t utc_ns = 0;                       // CLOCK_REALTIME when the frame was grabbed
  int64_t pts_ns = 0;                       // the frame's container timestamp (after time-base rounding), in ns
  int source_width = 0, source_height = 0;  // captured area
  int width = 0, height = 0;                // encoded frame
  std::string uri;                          // video path relative to the events file
};

using EventBody =
    std::variant<KeyboardEvent, RawMouseEvent, MouseEvent, KeyboardState, MouseState, WindowInfo, ScreenFrame>;

struct Event {
  int64_t log_time_ns = 0;  // CLOCK_REALTIME ns
  EventBody body;
};

// OWA topic name of an event ("keyboard", "mouse/raw", "screen", ...).
const char* topic_of(const EventBody& body);

int64_t realtime_ns();   // CLOCK_REALTIME
int64_t monotonic_ns();  // CLOCK_MONOTONIC

// Thread-safe FIFO shared by all producers. push() stamps log_time with CLOCK_REALTIME under the
// queue lock, so log times are non-decreasing in queue order across all producer threads;
// producers push right after reading an event, which makes log_time the time it was read.
class EventQueue {
 public:
  int64_t push(EventBody body);
  void push_metadata(std::string name, std::map<std::string, std::string> values);
  // Moves everything queued so far out; waits up to timeout_ms for the first event.
  std::vector<Event> drain(int timeout_ms = 0);
  std::vector<std::pair<std::string, std::map<std::string, std::string>>> drain_metadata();
  uint64_t pushed() const;

 private:
  mutable std::mutex mu_;
  std::condition_variable cv_;
  std::deque<Event> q_;
  std::vector<std::pair<std::string, std::map<std::string, std::string>>> meta_;
  int64_t last_ = 0;
  uint64_t pushed_ = 0;
};

// Where recorded events go (OwaMcapSink). write/poll/flush/close are called from one thread only
// (the recording's writer thread); bytes_written() from any thread.
class EventSink {
 public:
  virtual ~EventSink() = default;
  virtual void write(const Event& event) = 0;
  virtual void write_metadata(const std::string& name, const std::map<std::string, std::string>& values) = 0;
  virtual void poll() {}  // called at least every 100 ms: flush by age
  virtual void flush() = 0;
  virtual void close() {}  // after the last write: complete the file
  virtual uint64_t bytes_written() const = 0;
};

}  // namespace d2e::capture
