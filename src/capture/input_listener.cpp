#include "capture/input_listener.hpp"

#include "capture/errors.hpp"
#include "capture/keymap.hpp"
#include "capture/x11.hpp"

#include <X11/XKBlib.h>
#include <X11/extensions/XInput2.h>
#include <X11/keysym.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <poll.h>
#include <unistd.h>

namespace d2e::capture {

InputListener::InputListener(EventQueue& queue, InputOptions options)
    : queue_(queue), opt_(std::move(options)), dpy_(open_display(opt_.display).release()) {
  Display* d = dpy_;
  try {
    int ev = 0, err = 0;
    if (!XQueryExtension(d, "XInputExtension", &xi_opcode_, &ev, &err))
      throw CaptureError("X server has no XInput extension (needed for raw keyboard/mouse events)");
    int major = 2, minor = 1;
    if (XIQueryVersion(d, &major, &minor) != Success || major < 2 || (major == 2 && minor < 1))
      throw CaptureError("X server's XInput is " + std::to_string(major) + "." + std::to_string(minor) +
                         ", raw events need 2.1 or newer");
    numlock_mask_ = XkbKeysymToModifiers(d, XK_Num_Lock);
    active_window_atom_ = XInternAtom(d, "_NET_ACTIVE_WINDOW", False);
    repeat_ = query_keyboard_repeat(d);
    pointer_ = query_pointer_control(d);
  } catch (...) {
    DisplayCloser{}(d);
    throw;
  }
}

InputListener::~InputListener() {
  stop();
  if (dpy_) DisplayCloser{}(dpy_);
}

void InputListener::start() {
  if (running_) return;
  Display* d = dpy_;
  Window root = DefaultRootWindow(d);
  unsigned char bits[XIMaskLen(XI_LASTEVENT)] = {};
  if (opt_.keyboard) {
    XISetMask(bits, XI_RawKeyPress);
    XISetMask(bits, XI_RawKeyRelease);
  }
  if (opt_.mouse) {
    XISetMask(bits, XI_RawMotion);
    XISetMask(bits, XI_RawButtonPress);
    XISetMask(bits, XI_RawButtonRelease);
  }
  XIEventMask mask{XIAllMasterDevices, static_cast<int>(sizeof bits), bits};
  XISelectEvents(d, root, &mask, 1);
  if (opt_.window) XSelectInput(d, root, PropertyChangeMask);
  XSync(d, False);
  if (pipe(stop_pipe_) != 0) throw CaptureError("pipe() failed");
  running_ = true;
  thread_ = std::thread([this] { run(); });
}

void InputListener::stop() {
  if (!running_.exchange(false)) return;
  char c = 1;
  (void)!write(stop_pipe_[1], &c, 1);
  if (thread_.joinable()) thread_.join();
  close(stop_pipe_[0]);
  close(stop_pipe_[1]);
  stop_pipe_[0] = stop_pipe_[1] = -1;
}

void InputListener::push(EventBody b) {
  queue_.push(std::move(b));
  events_.fetch_add(1, std::memory_order_relaxed);
}

bool InputListener::numlock_on() {
  if (numlock_mask_ == 0) return false;
  XkbStateRec st{};
  if (XkbGetState(dpy_, XkbUseCoreKbd, &st) != Success) return false;
  return (st.locked_mods & numlock_mask_) != 0;
}

int InputListener::vk_of(unsigned keycode) {
  const KeySym ks = XkbKeycodeToKeysym(dpy_, static_cast<KeyCode>(keycode), 0, 0);
  const bool numpad = keycode >= 79 && keycode <= 91;
  return vk_for_key(keycode, static_cast<uint32_t>(ks), numpad && numlock_on());
}

void InputListener::poll_pointer(bool force) {
  if (!opt_.mouse) return;
  Window root_ret = 0, child = 0;
  int rx = 0, ry = 0, wx = 0, wy = 0;
  unsigned mask = 0;
  if (!XQueryPointer(dpy_, DefaultRootWindow(dpy_), &root_ret, &child, &rx, &ry, &wx, &wy, &mask)) return;
  if (force || rx != last_x_ || ry != last_y_) {
    if (last_x_ != -1 || force) push(MouseEvent{MouseEvent::Type::Move, rx, ry, {}, false, 0, 0});
    last_x_ = rx;
    last_y_ = ry;
  }
}

void InputListener::emit_window(bool only_if_changed) {
  WindowInfo w = query_active_window(dpy_);
  if (only_if_changed && have_window_ && w == last_window_) return;
  last_window_ = w;
  have_window_ = true;
  push(std::move(w));
}

void InputListener::emit_states() {
  // Re-sync the tracked state with the server once per interval (self-healing if a release
  // was missed), then report it.
  Display* d = dpy_;
  char keys[32] = {};
  XQueryKeymap(d, keys);
  for (unsigned kc = 8; kc < 256; ++kc) key_down_[kc] = (keys[kc / 8] & (1 << (kc % 8))) != 0;
  Window root_ret = 0, child = 0;
  int rx = -1, ry = -1, wx = 0, wy = 0;
  unsigned mask = 0;
  if (XQueryPointer(d, DefaultRootWindow(d), &root_ret, &child, &rx, &ry, &wx, &wy, &mask)) {
    button_down_[1] = mask & Button1Mask;
    button_down_[2] = mask & Button2Mask;
    button_down_[3] = mask & Button3Mask;
  }
  emit_keyboard_state();
  emit_mouse_state();
}

// From the tracked state (updated by every raw event), not from a server query: a query made
// after reading a press can already see the release that followed it.
void InputListener::emit_keyboard_state() {
  if (!opt_.keyboard) return;
  std::vector<int> vks;
  bool numlock_known = false, numlock = false;
  for (unsigned kc = 8; kc < 256; ++kc) {
    if (!key_down_[kc]) continue;
    int vk = press_vk_[kc];
    if (vk == 0) {
      if (!numlock_known) {
        numlock = numlock_on();
        numlock_known = true;
      }
      const KeySym ks = XkbKeycodeToKeysym(dpy_, static_cast<KeyCode>(kc), 0, 0);
      vk = vk_for_key(kc, static_cast<uint32_t>(ks), kc >= 79 && kc <= 91 && numlock);
    }
    if (vk < 0 || vk > 255) continue;
    vks.push_back(vk);
    if (vk == 0xA0 || vk == 0xA1) vks.push_back(0x10);  // VK_SHIFT
    if (vk == 0xA2 || vk == 0xA3) vks.push_back(0x11);  // VK_CONTROL
    if (vk == 0xA4 || vk == 0xA5) vks.push_back(0x12);  // VK_MENU
  }
  if (button_down_[1]) vks.push_back(0x01);
  if (button_down_[3]) vks.push_back(0x02);
  if (button_down_[2]) vks.push_back(0x04);
  if (button_down_[8]) vks.push_back(0x05);
  if (button_down_[9]) vks.push_back(0x06);
  std::sort(vks.begin(), vks.end());
  vks.erase(std::unique(vks.begin(), vks.end()), vks.end());
  push(KeyboardState{std::move(vks)});
}

void InputListener::emit_mouse_state() {
  if (!opt_.mouse) return;
  MouseState ms;
  ms.x = last_x_;
  ms.y = last_y_;
  if (button_down_[1]) ms.buttons.push_back("left");
  if (button_down_[2]) ms.buttons.push_back("middle");
  if (button_down_[3]) ms.buttons.push_back("right");
  if (button_down_[8]) ms.buttons.push_back("x1");
  if (button_down_[9]) ms.buttons.push_back("x2");
  push(std::move(ms));
}

void InputListener::handle_raw(int evtype, const void* data) {
  const auto* re = static_cast<const XIRawEvent*>(data);
  switch (evtype) {
    case XI_RawKeyPress:
    case XI_RawKeyRelease: {
      const unsigned kc = static_cast<unsigned>(re->detail) & 0xff;
      const bool press = evtype == XI_RawKeyPress;
      // Transitions only: a second press of a held key or a second release of a released key is
      // not a message (raw events carry no auto-repeat, so this never hides a real one). The first
      // event of a key is always kept (it may have been held before the recording began).
      const uint8_t now = press ? 1 : 2;
      if (reported_[kc] == now) break;
      reported_[kc] = now;
      // A release reports the VK of its press (NumLock may have changed in between), so that
      // consumers never see a key stuck down.
      int vk = press || press_vk_[kc] == 0 ? vk_of(kc) : press_vk_[kc];
      press_vk_[kc] = press ? vk : 0;
      key_down_[kc] = press;
      push(KeyboardEvent{press, vk, kc});
      emit_keyboard_state();  // the state changed
      break;
    }
    case XI_RawMotion: {
      double v[2] = {0, 0};
      bool have[2] = {false, false};
      int idx = 0;
      for (int i = 0; i < re->valuators.mask_len * 8; ++i) {
        if (!XIMaskIsSet(re->valuators.mask, i)) continue;
        if (i < 2) {
          v[i] = re->raw_values[idx];
          have[i] = true;
        }
        ++idx;
      }
      if (!have[0] && !have[1]) break;  // scroll-valuator-only motion: wheel comes from buttons
      Remainder* r = nullptr;
      for (auto& slot : rem_)
        if (slot.device == re->sourceid) r = &slot;
      if (!r)
        for (auto& slot : rem_)
          if (slot.device == -1) {
            slot.device = re->sourceid;
            r = &slot;
            break;
          }
      if (!r) r = &rem_[0];
      r->x += v[0];
      r->y += v[1];
      const double ix = std::trunc(r->x), iy = std::trunc(r->y);
      r->x -= ix;
      r->y -= iy;
      if (ix == 0 && iy == 0) break;
      RawMouseEvent e;
      e.last_x = static_cast<int>(ix);
      e.last_y = static_cast<int>(iy);
      e.device_handle = re->sourceid;
      e.timestamp = realtime_ns();
      push(e);
      poll_pointer(false);
      break;
    }
    case XI_RawButtonPress:
    case XI_RawButtonRelease: {
      const bool press = evtype == XI_RawButtonPress;
      const int b = re->detail;
      RawMouseEvent e;
      e.device_handle = re->sourceid;
      e.timestamp = realtime_ns();
      std::string name;
      int sdx = 0, sdy = 0;
      switch (b) {
        case 1:
          e.button_flags = press ? kRiLeftDown : kRiLeftUp;
          name = "left";
          break;
        case 2:
          e.button_flags = press ? kRiMiddleDown : kRiMiddleUp;
          name = "middle";
          break;
        case 3:
          e.button_flags = press ? kRiRightDown : kRiRightUp;
          name = "right";
          break;
        case 4: sdy = 1; break;
        case 5: sdy = -1; break;
        case 6: sdx = -1; break;
        case 7: sdx = 1; break;
        case 8:
          e.button_flags = press ? kRiButton4Down : kRiButton4Up;
          name = "x1";
          break;
        case 9:
          e.button_flags = press ? kRiButton5Down : kRiButton5Up;
          name = "x2";
          break;
        default: name = "unknown"; break;
      }
      const bool wheel = b >= 4 && b <= 7;
      if (!wheel && b >= 1 && b <= 9) button_down_[b] = press;
      if (wheel) {
        if (!press) break;  // a wheel notch is one event, like WM_INPUT
        e.button_flags = (b <= 5) ? kRiWheel : kRiHWheel;
        const int delta = (sdy != 0 ? sdy : sdx) * kWheelDelta;
        e.button_data = static_cast<uint16_t>(static_cast<int16_t>(delta));
      }
      if (e.button_flags != 0) push(e);
      poll_pointer(false);
      if (wheel) {
        push(MouseEvent{MouseEvent::Type::Scroll, last_x_, last_y_, {}, false, sdx, sdy});
      } else {
        push(MouseEvent{MouseEvent::Type::Click, last_x_, last_y_, name, press, 0, 0});
        emit_mouse_state();  // the button set changed
        emit_keyboard_state();
      }
      break;
    }
    default: break;
  }
}

void InputListener::run() {
  Display* d = dpy_;
  const int64_t poll_ns = opt_.pointer_poll_hz > 0 ? 1'000'000'000 / opt_.pointer_poll_hz : 0;
  const int64_t state_ns = int64_t{opt_.state_interval_ms} * 1'000'000;
  poll_pointer(true);
  if (opt_.window) emit_window(false);
  emit_states();
  int64_t next_poll = monotonic_ns() + poll_ns, next_state = monotonic_ns() + state_ns;
  pollfd fds[2] = {{ConnectionNumber(d), POLLIN, 0}, {stop_pipe_[0], POLLIN, 0}};
  while (true) {
    if (d2e::capture::display_lost(d)) {
      lost_ = true;
      break;
    }
    while (XPending(d) > 0) {
      XEvent ev;
      XNextEvent(d, &ev);
      if (ev.type == GenericEvent && ev.xcookie.extension == xi_opcode_ && XGetEventData(d, &ev.xcookie)) {
        handle_raw(ev.xcookie.evtype, ev.xcookie.data);
        XFreeEventData(d, &ev.xcookie);
      } else if (ev.type == PropertyNotify && opt_.window && ev.xproperty.atom == active_window_atom_) {
        emit_window(true);
      }
    }
    const int64_t now = monotonic_ns();
    if (poll_ns > 0 && now >= next_poll) {
      poll_pointer(false);
      next_poll = now + poll_ns;
    }
    if (now >= next_state) {
      if (opt_.window) emit_window(false);
      emit_states();
      next_state += state_ns;
      if (next_state < now) next_state = now + state_ns;
    }
    int64_t wait_ns = next_state - monotonic_ns();
    if (poll_ns > 0) wait_ns = std::min(wait_ns, next_poll - monotonic_ns());
    const int timeout_ms = static_cast<int>(std::max<int64_t>(0, (wait_ns + 999'999) / 1'000'000));
    XFlush(d);
    if (XPending(d) > 0) continue;
    const int r = poll(fds, 2, timeout_ms);
    if (r > 0 && (fds[1].revents & POLLIN)) break;
    if (r > 0 && (fds[0].revents & (POLLHUP | POLLERR))) break;  // server went away
  }
}

}  // namespace d2e::capture
