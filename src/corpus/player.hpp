// The scripted player: a seeded stochastic policy that turns a profile's action space into a
// timed action script with the temporal structure of real play, and an XTest injector that plays
// the script into an X display as if from a device (XInput2 raw events fire).
//
// Usage:
//   auto script = d2e::corpus::make_script(profile, seed, 60.0);   // pure: same seed, same script
//   d2e::corpus::Injector inj(":101");                            // XTest on that display
//   d2e::corpus::play(script, inj, stop_flag);                    // real time, from now
//
// Structure of the script (10 ms ticks): an intensity that drifts every 1-4 s (bursts and calm),
// key presses started at key_rate x intensity, each held 50 ms-2 s (log-uniform in the key's
// hold range), chords from the profile, at most max_held keys down; short pauses (no new
// actions) and idle spells (everything released for spell_s, long enough for the data
// pipeline's inactivity filter); relative mouse: velocity segments with momentum (smoothness),
// mostly horizontal, plus flicks; absolute mouse: smooth pursuit of targets inside the region,
// dwell, clicks and drags; wheel bursts of 1-3 notches; respawn keys at a fixed period.
#pragma once

#include "corpus/profile.hpp"

#include <atomic>
#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <vector>

namespace d2e::corpus {

struct Action {
  enum class Type : uint8_t { KeyDown, KeyUp, Move, MoveTo, ButtonDown, ButtonUp } type = Type::KeyDown;
  int64_t t_ms = 0;  // from the start of play
  std::string key;   // KeyDown/KeyUp: keysym name
  int x = 0, y = 0;  // Move: delta; MoveTo: position in the window
  int button = 0;    // ButtonDown/Up: 1..5 (4/5: wheel up/down)
  bool operator==(const Action&) const = default;
};

struct Script {
  double duration_s = 0;
  std::vector<Action> actions;  // sorted by time, stable
  // One line per action ("120 key_down w"); equal scripts have equal text.
  std::string to_text() const;
  // Totals, for checks and tests.
  int64_t sum_dx() const;
  int64_t sum_dy() const;
  size_t count(Action::Type t) const;
};

Script make_script(const Profile& profile, uint64_t seed, double seconds);

// Start-up steps as a script (keys 80 ms each, clicks 60 ms, waits).
Script startup_script(const Profile& profile);

// XTest input into one display. Keys by keysym name, motion relative (raw deltas) or absolute
// (screen coordinates: the game window sits at 0,0 on its own Xvfb).
class Injector {
 public:
  explicit Injector(const std::string& display);
  ~Injector();
  Injector(const Injector&) = delete;
  Injector& operator=(const Injector&) = delete;
  void apply(const Action& a);
  void flush();
  void release_all();  // every key and button still down goes up
  int screen_width() const;
  int screen_height() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// Plays the script in real time from now; returns the number of actions injected (all of them
// unless stop became true). Releases everything held before returning.
size_t play(const Script& script, Injector& injector, const std::atomic<bool>& stop);

}  // namespace d2e::corpus
