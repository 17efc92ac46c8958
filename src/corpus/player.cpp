#include "corpus/player.hpp"

#include <X11/Xlib.h>
#include <X11/extensions/XTest.h>
#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <set>
#include <stdexcept>
#include <thread>

namespace d2e::corpus {

namespace {

constexpr double kTick = 0.01;  // s
constexpr double kPi = 3.14159265358979323846;

// Own generator and distributions (std:: distributions differ between standard libraries, and
// the script must be the same everywhere for a seed).
class Rng {
 public:
  explicit Rng(uint64_t seed) : s_(seed ^ 0x9E3779B97F4A7C15ull) {}
  uint64_t next() {  // splitmix64
    uint64_t z = (s_ += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
  }
  double uniform() { return static_cast<double>(next() >> 11) * 0x1.0p-53; }
  double uniform(double a, double b) { return a + (b - a) * uniform(); }
  double uniform(Range r) { return uniform(r.min, r.max); }
  double log_uniform(Range r) {
    if (r.min <= 0) return uniform(r);
    return std::exp(uniform(std::log(r.min), std::log(r.max)));
  }
  bool chance(double p) { return uniform() < p; }
  int below(int n) { return static_cast<int>(next() % static_cast<uint64_t>(n)); }
  template <class W>
  int pick(const std::vector<W>& items) {  // by .weight
    double total = 0;
    for (const auto& i : items) total += i.weight;
    if (total <= 0) return below(static_cast<int>(items.size()));
    double r = uniform() * total;
    for (size_t i = 0; i < items.size(); ++i) {
      r -= items[i].weight;
      if (r < 0) return static_cast<int>(i);
    }
    return static_cast<int>(items.size()) - 1;
  }

 private:
  uint64_t s_;
};

int64_t ms_of(int64_t tick) { return tick * 10; }

struct Gen {
  const Profile& p;
  Rng rng;
  int64_t ticks;
  std::vector<Action> out;
  std::map<std::string, int64_t> held;  // key -> release tick
  int held_button = 0;
  int64_t button_release = 0;
  bool dragging = false;

  // Relative mouse state.
  double vx = 0, vy = 0, tvx = 0, tvy = 0, fx = 0, fy = 0, smooth = 0.9;
  int64_t seg_end = 0;
  int flick_left = 0;
  double flick_dx = 0, flick_dy = 0;
  double pitch = 0;  // vertical raw units emitted so far (the look's height, where the game has one)
  // Absolute mouse state.
  double px = 0, py = 0, ax = 0, ay = 0;
  int lastx = -1, lasty = -1;
  int64_t dwell_until = 0;
  bool has_target = false;
  double speed = 300;

  double intensity = 1;
  int64_t intensity_end = 0, pause_end = -1, spell_end = -1, next_respawn = 0;

  Gen(const Profile& prof, uint64_t seed, double seconds)
      : p(prof), rng(seed), ticks(static_cast<int64_t>(std::llround(seconds / kTick))) {
    const auto r = region();
    px = (r[0] + r[2]) / 2.0, py = (r[1] + r[3]) / 2.0;
    if (p.on_exit.every_s > 0) next_respawn = static_cast<int64_t>(p.on_exit.every_s / kTick);
  }

  std::array<int, 4> region() const {
    if (p.mouse.region.size() == 4) return {p.mouse.region[0], p.mouse.region[1], p.mouse.region[2], p.mouse.region[3]};
    return {0, 0, p.width, p.height};
  }

  void emit(int64_t tick, Action a) {
    a.t_ms = ms_of(tick);
    out.push_back(std::move(a));
  }
  void key_down(int64_t t, const std::string& k, double hold) {
    emit(t, {Action::Type::KeyDown, 0, k});
    held[k] = t + std::max<int64_t>(1, std::llround(hold / kTick));
  }
  void release_keys(int64_t t, bool all) {
    for (auto it = held.begin(); it != held.end();) {
      if (all || it->second <= t) {
        emit(t, {Action::Type::KeyUp, 0, it->first});
        it = held.erase(it);
      } else {
        ++it;
      }
    }
  }
  void release_button(int64_t t, bool all) {
    if (held_button && (all || button_release <= t)) {
      emit(t, {Action::Type::ButtonUp, 0, "", 0, 0, held_button});
      held_button = 0;
      dragging = false;
    }
  }

  void start_key(int64_t t) {
    const auto& a = p.actions;
    double wk = 0, wc = 0;
    for (auto& k : a.keys) wk += k.weight;
    for (auto& c : a.chords) wc += c.weight;
    if (wk + wc <= 0) return;
    if (!a.chords.empty() && rng.uniform() * (wk + wc) >= wk) {
      const auto& c = a.chords[rng.pick(a.chords)];
      std::vector<std::string> add;
      for (auto& k : c.keys)
        if (!held.count(k)) add.push_back(k);
      if (add.empty() || held.size() + add.size() > static_cast<size_t>(a.max_held)) return;
      const double hold = rng.log_uniform(c.hold_s);
      // Chord keys go down a few ticks apart, like fingers do; they come up at slightly different times.
      int64_t tt = t;
      for (auto& k : add) {
        key_down(tt, k, hold + rng.uniform(0, 0.08));
        tt += rng.below(4);
      }
      return;
    }
    if (a.keys.empty()) return;
    const auto& k = a.keys[rng.pick(a.keys)];
    if (held.count(k.key)) return;
    key_down(t, k.key, rng.log_uniform(k.hold_s));
  }

  void relative_mouse(int64_t t, bool active) {
    const auto& m = p.mouse;
    if (active && flick_left == 0 && rng.chance(m.flick_rate * kTick)) {
      const double ang = rng.chance(0.5) ? 0 : kPi;
      const double dist = rng.uniform(m.flick_px) * (rng.chance(0.85) ? 1 : 0.5);
      flick_left = 6 + rng.below(10);
      const double tilt = rng.uniform(-0.25, 0.25);
      flick_dx = std::cos(ang + tilt) * dist / flick_left;
      flick_dy = std::sin(ang + tilt) * dist / flick_left;
    }
    if (t >= seg_end) {
      seg_end = t + static_cast<int64_t>(rng.uniform(0.1, 0.8) / kTick);
      smooth = rng.uniform(m.smoothness);
      if (active && rng.chance(m.move_fraction)) {
        const double sp = rng.uniform(m.speed) * std::sqrt(intensity);
        const double ang = rng.uniform(0, 2 * kPi);
        tvx = std::cos(ang) * sp;
        tvy = std::sin(ang) * sp * 0.35;  // looking around is mostly horizontal
      } else {
        tvx = tvy = 0;
      }
    }
    if (!active) tvx = tvy = 0;
    // A bounded pitch is drawn back towards level (2 units/s per unit off it) while looking around.
    const double pull = m.pitch_range > 0 && active ? -2.0 * pitch : 0;
    vx = smooth * vx + (1 - smooth) * tvx;
    vy = smooth * vy + (1 - smooth) * (tvy + pull);
    if (std::abs(vx) < 1 && std::abs(vy) < 1 && tvx == 0 && tvy == 0) vx = vy = 0;
    fx += vx * kTick, fy += vy * kTick;
    if (flick_left > 0) {
      fx += flick_dx, fy += flick_dy;
      --flick_left;
    }
    const double ix = std::trunc(fx);
    double iy = std::trunc(fy);
    fx -= ix, fy -= iy;
    if (m.pitch_range > 0) {  // never past the bound: the rest of the move is dropped, as a game's clamp does
      iy = std::clamp(iy, -m.pitch_range - pitch, m.pitch_range - pitch);
      pitch += iy;
    }
    if (ix != 0 || iy != 0) emit(t, {Action::Type::Move, 0, "", static_cast<int>(ix), static_cast<int>(iy)});
  }

  void absolute_mouse(int64_t t, bool active) {
    const auto& m = p.mouse;
    const auto r = region();
    const bool frozen = held_button && !dragging;  // a plain click keeps the cursor still
    if (active && !frozen) {
      if (!has_target && t >= dwell_until) {
        ax = rng.uniform(r[0], r[2] - 1), ay = rng.uniform(r[1], r[3] - 1);
        if (rng.chance(0.6)) {  // mostly nearby targets, sometimes across the window
          ax = std::clamp(px + rng.uniform(-120, 120), double(r[0]), double(r[2] - 1));
          ay = std::clamp(py + rng.uniform(-90, 90), double(r[1]), double(r[3] - 1));
        }
        speed = rng.uniform(m.speed) * std::sqrt(intensity);
        smooth = rng.uniform(m.smoothness);
        has_target = true;
      }
      double tvx2 = 0, tvy2 = 0;
      if (has_target) {
        const double dx = ax - px, dy = ay - py, d = std::hypot(dx, dy);
        if (d < 2.5) {
          has_target = false;
          dwell_until = t + static_cast<int64_t>(rng.uniform(0.05, 0.8) / kTick);
        } else {
          const double sp = std::min(speed, d * 6);  // slow down on arrival
          tvx2 = dx / d * sp, tvy2 = dy / d * sp;
        }
      }
      vx = smooth * vx + (1 - smooth) * tvx2;
      vy = smooth * vy + (1 - smooth) * tvy2;
    } else {
      vx = vy = 0;
    }
    px = std::clamp(px + vx * kTick, double(r[0]), double(r[2] - 1));
    py = std::clamp(py + vy * kTick, double(r[1]), double(r[3] - 1));
    const int ix = static_cast<int>(std::lround(px)), iy = static_cast<int>(std::lround(py));
    if (ix != lastx || iy != lasty) {
      emit(t, {Action::Type::MoveTo, 0, "", ix, iy});
      lastx = ix, lasty = iy;
    }
  }

  Script run() {
    const auto& m = p.mouse;
    if (m.mode == MouseMode::AbsoluteCursor) {  // start at the region's centre
      lastx = static_cast<int>(std::lround(px)), lasty = static_cast<int>(std::lround(py));
      emit(0, {Action::Type::MoveTo, 0, "", lastx, lasty});
    }
    for (int64_t t = 0; t < ticks; ++t) {
      release_keys(t, false);
      release_button(t, false);
      if (t >= intensity_end) {
        intensity = rng.log_uniform({0.35, 2.5});
        intensity_end = t + static_cast<int64_t>(rng.uniform(1, 4) / kTick);
      }
      if (next_respawn > 0 && t >= next_respawn) {
        for (auto& k : p.on_exit.respawn_keys)
          if (!held.count(k)) key_down(t, k, 0.08);
        next_respawn = t + static_cast<int64_t>(p.on_exit.every_s / kTick);
      }
      bool active = true;
      if (t < spell_end) {
        active = false;
      } else if (rng.chance(p.idle.spell_rate * kTick) && t + 100 < ticks) {
        spell_end = t + static_cast<int64_t>(rng.uniform(p.idle.spell_s) / kTick);
        release_keys(t, true);
        release_button(t, true);
        vx = vy = tvx = tvy = 0, flick_left = 0, has_target = false;
        active = false;
      } else if (t < pause_end) {
        active = false;
      } else if (rng.chance(p.idle.pause_rate * kTick)) {
        pause_end = t + static_cast<int64_t>(rng.uniform(p.idle.pause_s) / kTick);
        active = false;
      }
      if (active && static_cast<int>(held.size()) < p.actions.max_held &&
          rng.chance(p.actions.key_rate * intensity * kTick))
        start_key(t);
      if (m.mode != MouseMode::Off) {
        if (active && !held_button && !m.buttons.empty() && rng.chance(m.click_rate * intensity * kTick)) {
          const auto& b = m.buttons[rng.pick(m.buttons)];
          held_button = b.button;
          dragging = m.mode == MouseMode::AbsoluteCursor && rng.chance(b.drag);
          button_release = t + std::max<int64_t>(1, std::llround(rng.log_uniform(b.hold_s) / kTick));
          if (dragging) has_target = false;  // draw a stroke to a fresh target
          emit(t, {Action::Type::ButtonDown, 0, "", 0, 0, held_button});
        }
        if (active && rng.chance(m.wheel_rate * kTick)) {
          const int b = rng.chance(0.5) ? 4 : 5, n = 1 + rng.below(3);
          int64_t tt = t;
          for (int i = 0; i < n && tt + 1 < ticks; ++i) {
            emit(tt, {Action::Type::ButtonDown, 0, "", 0, 0, b});
            emit(tt + 1, {Action::Type::ButtonUp, 0, "", 0, 0, b});
            tt += 3 + rng.below(6);
          }
        }
        if (m.mode == MouseMode::RelativeMotion) relative_mouse(t, active);
        else absolute_mouse(t, active);
      }
    }
    release_keys(ticks, true);
    release_button(ticks, true);
    Script s;
    s.duration_s = ticks * kTick;
    s.actions = std::move(out);
    std::stable_sort(s.actions.begin(), s.actions.end(),
                     [](const Action& a, const Action& b) { return a.t_ms < b.t_ms; });
    // Wheel presses scheduled ahead may interleave with a held wheel button of the same number;
    // keep each button's down/up strictly alternating.
    std::map<int, bool> down;
    std::vector<Action> clean;
    for (auto& a : s.actions) {
      if (a.type == Action::Type::ButtonDown) {
        if (down[a.button]) continue;
        down[a.button] = true;
      } else if (a.type == Action::Type::ButtonUp) {
        if (!down[a.button]) continue;
        down[a.button] = false;
      }
      clean.push_back(std::move(a));
    }
    s.actions = std::move(clean);
    return s;
  }
};

const char* type_name(Action::Type t) {
  switch (t) {
    case Action::Type::KeyDown: return "key_down";
    case Action::Type::KeyUp: return "key_up";
    case Action::Type::Move: return "move";
    case Action::Type::MoveTo: return "move_to";
    case Action::Type::ButtonDown: return "button_down";
    case Action::Type::ButtonUp: return "button_up";
  }
  return "?";
}

}  // namespace

std::string Script::to_text() const {
  std::string s;
  for (const auto& a : actions) {
    s += fmt::format("{} {}", a.t_ms, type_name(a.type));
    switch (a.type) {
      case Action::Type::KeyDown:
      case Action::Type::KeyUp: s += " " + a.key; break;
      case Action::Type::Move:
      case Action::Type::MoveTo: s += fmt::format(" {} {}", a.x, a.y); break;
      default: s += fmt::format(" {}", a.button); break;
    }
    s += '\n';
  }
  return s;
}

int64_t Script::sum_dx() const {
  int64_t s = 0;
  for (auto& a : actions)
    if (a.type == Action::Type::Move) s += a.x;
  return s;
}
int64_t Script::sum_dy() const {
  int64_t s = 0;
  for (auto& a : actions)
    if (a.type == Action::Type::Move) s += a.y;
  return s;
}
size_t Script::count(Action::Type t) const {
  return static_cast<size_t>(
      std::count_if(actions.begin(), actions.end(), [t](const Action& a) { return a.type == t; }));
}

Script make_script(const Profile& profile, uint64_t seed, double seconds) {
  Gen g(profile, seed, seconds);
  return g.run();
}

Script startup_script(const Profile& profile) {
  Script s;
  int64_t t = 0;
  for (const auto& st : profile.start) {
    if (!st.key.empty()) {
      s.actions.push_back({Action::Type::KeyDown, t, st.key});
      s.actions.push_back({Action::Type::KeyUp, t + 80, st.key});
      t += 200;
    } else if (!st.click.empty()) {
      s.actions.push_back({Action::Type::MoveTo, t, "", st.click[0], st.click[1]});
      s.actions.push_back({Action::Type::ButtonDown, t + 50, "", 0, 0, 1});
      s.actions.push_back({Action::Type::ButtonUp, t + 110, "", 0, 0, 1});
      t += 250;
    }
    t += static_cast<int64_t>(st.wait_s * 1000);
  }
  s.duration_s = t / 1000.0;
  return s;
}

struct Injector::Impl {
  Display* dpy = nullptr;
  std::map<std::string, KeyCode> codes;
  std::set<KeyCode> keys_down;
  std::set<int> buttons_down;
  bool accel_off = false;  // pointer acceleration turned off (before the first absolute move)
  KeyCode code(const std::string& k) {
    auto it = codes.find(k);
    if (it != codes.end()) return it->second;
    const KeySym ks = XStringToKeysym(k.c_str());
    const KeyCode kc = ks == NoSymbol ? 0 : XKeysymToKeycode(dpy, ks);
    if (kc == 0) throw std::runtime_error("key '" + k + "' has no keycode on this X display");
    codes[k] = kc;
    return kc;
  }
};

Injector::Injector(const std::string& display) : impl_(std::make_unique<Impl>()) {
  impl_->dpy = XOpenDisplay(display.empty() ? nullptr : display.c_str());
  if (!impl_->dpy) throw std::runtime_error("player: cannot open X display " + display);
  int ev, er, maj, min;
  if (!XTestQueryExtension(impl_->dpy, &ev, &er, &maj, &min)) {
    XCloseDisplay(impl_->dpy);
    throw std::runtime_error("player: X display " + display + " has no XTEST extension");
  }
}

Injector::~Injector() {
  if (impl_->dpy) {
    try {
      release_all();
    } catch (...) {
    }
    XCloseDisplay(impl_->dpy);
  }
}

int Injector::screen_width() const { return DisplayWidth(impl_->dpy, DefaultScreen(impl_->dpy)); }
int Injector::screen_height() const { return DisplayHeight(impl_->dpy, DefaultScreen(impl_->dpy)); }

void Injector::apply(const Action& a) {
  Display* d = impl_->dpy;
  switch (a.type) {
    case Action::Type::KeyDown:
    case Action::Type::KeyUp: {
      const KeyCode kc = impl_->code(a.key);
      const bool down = a.type == Action::Type::KeyDown;
      XTestFakeKeyEvent(d, kc, down, CurrentTime);
      if (down) impl_->keys_down.insert(kc);
      else impl_->keys_down.erase(kc);
      break;
    }
    case Action::Type::Move: XTestFakeRelativeMotionEvent(d, a.x, a.y, CurrentTime); break;
    case Action::Type::MoveTo: {
      // A relative move to the target, as a real mouse moves the cursor. XTest's absolute motion makes the
      // X server report the target's coordinates as the raw (XI_RawMotion) values, which a recorder reads
      // as deltas: mouse/raw of the cursor games then summed screen positions (hundreds to thousands per
      // 50 ms). Pointer acceleration is turned off first, so that the cursor lands on the target exactly.
      if (!impl_->accel_off) {
        XChangePointerControl(d, True, True, 1, 1, 0);
        impl_->accel_off = true;
      }
      Window root = 0, child = 0;
      int rx = 0, ry = 0, wx = 0, wy = 0;
      unsigned mask = 0;
      if (!XQueryPointer(d, DefaultRootWindow(d), &root, &child, &rx, &ry, &wx, &wy, &mask)) {
        XTestFakeMotionEvent(d, DefaultScreen(d), a.x, a.y, CurrentTime);  // another screen: place it there
        break;
      }
      if (a.x != rx || a.y != ry) XTestFakeRelativeMotionEvent(d, a.x - rx, a.y - ry, CurrentTime);
      break;
    }
    case Action::Type::ButtonDown:
    case Action::Type::ButtonUp: {
      const bool down = a.type == Action::Type::ButtonDown;
      XTestFakeButtonEvent(d, static_cast<unsigned>(a.button), down, CurrentTime);
      if (down) impl_->buttons_down.insert(a.button);
      else impl_->buttons_down.erase(a.button);
      break;
    }
  }
}

void Injector::flush() { XFlush(impl_->dpy); }

void Injector::release_all() {
  for (KeyCode kc : impl_->keys_down) XTestFakeKeyEvent(impl_->dpy, kc, False, CurrentTime);
  for (int b : impl_->buttons_down) XTestFakeButtonEvent(impl_->dpy, static_cast<unsigned>(b), False, CurrentTime);
  impl_->keys_down.clear();
  impl_->buttons_down.clear();
  XSync(impl_->dpy, False);
}

size_t play(const Script& script, Injector& injector, const std::atomic<bool>& stop) {
  using clock = std::chrono::steady_clock;
  const auto t0 = clock::now();
  size_t done = 0;
  const auto& acts = script.actions;
  while (done < acts.size() && !stop.load()) {
    const auto due = t0 + std::chrono::milliseconds(acts[done].t_ms);
    const auto now = clock::now();
    if (due > now) {
      std::this_thread::sleep_for(std::min<clock::duration>(due - now, std::chrono::milliseconds(50)));
      continue;
    }
    const int64_t t = acts[done].t_ms;
    while (done < acts.size() && acts[done].t_ms == t) injector.apply(acts[done++]);
    injector.flush();
  }
  // Wait out the script's tail (the last actions may end before its duration).
  const auto end = t0 + std::chrono::milliseconds(static_cast<int64_t>(script.duration_s * 1000));
  while (!stop.load() && clock::now() < end) std::this_thread::sleep_for(std::chrono::milliseconds(20));
  injector.release_all();
  return done;
}

}  // namespace d2e::corpus
