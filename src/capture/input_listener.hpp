// Keyboard, mouse and active-window listener on one X connection (own thread).
//  - XInput2 raw events on the root window (all master devices): XI_RawKeyPress/Release ->
//    KeyboardEvent (VK via keymap.hpp), XI_RawMotion -> RawMouseEvent (relative dx/dy, fractional
//    remainders accumulated per device), XI_RawButtonPress/Release -> RawMouseEvent with RI_*
//    flags (wheel: button_data +-120) and MouseEvent click/scroll at the pointer position.
//  - Absolute pointer position (XQueryPointer after raw motion and polled at pointer_poll_hz, so
//    warps are seen too) -> MouseEvent move when it changed.
//  - Active window (EWMH) on _NET_ACTIVE_WINDOW changes and every state interval; keyboard
//    state (XQueryKeymap + pointer buttons, GetAsyncKeyState-like) and mouse state every state
//    interval and after each key/button transition.
// Auto-repeat: X raw events carry no repeats, so only real press/release transitions are
// recorded; the server's repeat timing is available through repeat_timing() for the metadata.
#pragma once

#include "capture/events.hpp"
#include "capture/types.hpp"

#include <atomic>
#include <cstdint>
#include <string>
#include <thread>

struct _XDisplay;

namespace d2e::capture {

struct InputOptions {
  std::string display;           // empty = $DISPLAY
  int pointer_poll_hz = 125;     // absolute position polling (0 = only after raw motion)
  int state_interval_ms = 1000;  // keyboard/state, mouse/state, window
  bool keyboard = true, mouse = true, window = true;
};

class InputListener {
 public:
  // Opens the display and checks XInput 2.1+; throws CaptureError otherwise.
  InputListener(EventQueue& queue, InputOptions options);
  ~InputListener();
  InputListener(const InputListener&) = delete;
  InputListener& operator=(const InputListener&) = delete;

  void start();  // selects events and starts the thread; returns once events are selected
  void stop();   // idempotent

  KeyboardRepeatTiming repeat_timing() const { return repeat_; }
  PointerControl pointer_control() const { return pointer_; }
  uint64_t events() const { return events_.load(); }
  // The X server went away (the listener stopped by itself).
  bool display_lost() const { return lost_.load(); }

 private:
  void run();
  void handle_raw(int evtype, const void* raw_event);
  void poll_pointer(bool force);
  void emit_states();
  void emit_keyboard_state();
  void emit_mouse_state();
  void emit_window(bool only_if_changed);
  bool numlock_on();
  int vk_of(unsigned keycode);
  void push(EventBody b);

  EventQueue& queue_;
  InputOptions opt_;
  _XDisplay* dpy_ = nullptr;  // this listener's own connection
  int xi_opcode_ = 0;
  unsigned long numlock_mask_ = 0;
  unsigned long active_window_atom_ = 0;
  KeyboardRepeatTiming repeat_{};
  PointerControl pointer_{};
  std::thread thread_;
  int stop_pipe_[2] = {-1, -1};
  std::atomic<bool> running_{false};
  std::atomic<uint64_t> events_{0};
  std::atomic<bool> lost_{false};

  // listener-thread state
  int last_x_ = -1, last_y_ = -1;
  int press_vk_[256] = {};   // VK reported at each held key's press
  bool key_down_[256] = {};  // tracked from raw key events, re-synced every state interval
  // The last transition reported per keycode (0 none yet, 1 press, 2 release), never re-synced: raw
  // events also come for a key that does not change (xdotool releases Control_L twice, 0.13 ms
  // apart), and keyboard messages are transitions only.
  uint8_t reported_[256] = {};
  bool button_down_[10] = {};  // X buttons 1..9, same
  WindowInfo last_window_;
  bool have_window_ = false;
  struct Remainder {
    int device = -1;
    double x = 0, y = 0;
  } rem_[8];
};

}  // namespace d2e::capture
