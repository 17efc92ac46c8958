// Small X11 helpers shared by the input listener and the screen recorder.
#pragma once

#include <X11/Xlib.h>

#include <memory>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "capture/events.hpp"

namespace d2e::capture {

struct CaptureError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

struct Rect {
  int x = 0, y = 0, width = 0, height = 0;
  bool operator==(const Rect&) const = default;
};

// "WxH+X+Y" (X11 geometry; +X+Y optional) -> Rect. Throws CaptureError with the text on bad input.
Rect parse_geometry(const std::string& text);

struct DisplayCloser {
  void operator()(Display* d) const;
};
using DisplayPtr = std::unique_ptr<Display, DisplayCloser>;

// Opens a connection (name empty = $DISPLAY) and installs a process-wide X error handler that
// records errors instead of exiting (windows can vanish between two requests).
DisplayPtr open_display(const std::string& name);

// Keyboard auto-repeat settings of the X server (XKB) and their Windows equivalents as ocap's
// keyboard_repeat_timing metadata stores them (SPI_GETKEYBOARDDELAY 0..3, SPI_GETKEYBOARDSPEED 0..31).
struct KeyboardRepeatTiming {
  unsigned delay_ms = 0, interval_ms = 0;
  bool enabled = true;
  int keyboard_delay = 0;  // delay = 250 ms * (1 + keyboard_delay)
  int keyboard_speed = 0;  // rate = 2.5 + keyboard_speed * 27.5 / 31 per second
};
KeyboardRepeatTiming query_keyboard_repeat(Display* dpy);

// Active window through EWMH _NET_ACTIVE_WINDOW: title (_NET_WM_NAME, else WM_NAME), outer rect in
// root coordinates (frame extents included when the WM publishes _NET_FRAME_EXTENTS), window id.
// Without a window manager (no property or None): {"", {0,0,0,0}, -1}.
WindowInfo query_active_window(Display* dpy);
std::string window_title(Display* dpy, Window w);
std::optional<Rect> window_rect(Display* dpy, Window w);  // client area in root coordinates
// First mapped window (depth-first from the root) whose title contains `needle`.
std::optional<Window> find_window_by_name(Display* dpy, const std::string& needle);

// Monitors from XRandR (XRRGetMonitors), in the server's order; empty if RandR is missing.
std::vector<Rect> list_monitors(Display* dpy);

}  // namespace d2e::capture
