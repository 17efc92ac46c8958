// Game profiles: one JSON file per game (corpus/profiles/*.json, schema in docs/corpus.md) that
// says how to install, launch and play a game under a private Xvfb, without writing code.
//
// Usage:
//   auto p = d2e::corpus::load_profile("corpus/profiles/freedoom.json");  // throws ProfileError
//   auto all = d2e::corpus::load_profiles("corpus/profiles");             // every *.json, sorted
//   // p.command has placeholders expanded by expand(): {home} {width} {height} {seed} {display} {port}
//
// Validation is strict: unknown fields, wrong types and out-of-range values are errors that name
// the file and the field path ("freedoom.json: actions.keys[2].hold_s: min 0.3 > max 0.2"), so
// an unusable profile is rejected before any episode starts.
#pragma once

#include "util/error.hpp"

#include <cstdint>
#include <map>
#include <stdexcept>
#include <string>
#include <vector>

namespace d2e::corpus {

class ProfileError : public d2e::Error {  // the reason alone
 public:
  explicit ProfileError(const std::string& what) : d2e::Error(what) {}
};

struct Range {
  double min = 0, max = 0;
};

// A key the player may press: X keysym name ("w", "Up", "space", "Control_L").
struct KeySpec {
  std::string key;
  double weight = 1;
  Range hold_s{0.05, 2.0};
};

// Keys that may be held together (forward + strafe); chosen with this weight instead of one key.
struct ChordSpec {
  std::vector<std::string> keys;
  double weight = 1;
  Range hold_s{0.2, 2.0};
};

struct ButtonSpec {
  int button = 1;  // X button: 1 left, 2 middle, 3 right
  double weight = 1;
  Range hold_s{0.05, 0.3};
  double drag = 0;  // absolute mode: probability that the cursor moves while the button is held
};

enum class MouseMode { Off, RelativeMotion, AbsoluteCursor };

struct MouseSpec {
  MouseMode mode = MouseMode::Off;
  Range speed{100, 600};         // px/s of a steady movement
  Range smoothness{0.85, 0.95};  // momentum per 10 ms tick (0 = jumps, 1 = never turns)
  double move_fraction = 0.6;    // fraction of active time the mouse is moving
  double flick_rate = 0.1;       // per second: short fast movements
  Range flick_px{80, 300};       // total distance of a flick
  // Relative mode: the player keeps its vertical look within +-pitch_range raw units of where it started,
  // drawn back towards level as a person keeps the horizon in view (0 = no bound: the game has no pitch).
  double pitch_range = 0;
  double click_rate = 0.3;  // per second
  std::vector<ButtonSpec> buttons;
  double wheel_rate = 0.05;  // per second: scroll bursts of 1-3 notches
  std::vector<int> region;   // absolute mode: x0, y0, x1, y1 the cursor stays in (empty = window)
};

// A start-up step: press a key, click at a position, or wait.
struct StartStep {
  std::string key;         // keysym name, or
  std::vector<int> click;  // {x, y} (left click), or
  double wait_s = 0;       // only wait
};

struct Profile {
  std::string file;  // path it was loaded from
  std::string hash;  // 16 hex digits over the file's bytes (manifest: which profile made an episode)
  std::string name;  // id used in episode names ([a-z0-9_-]+)
  std::string kind;  // "mouse_look", "keyboard" or "cursor"
  std::string description;
  std::string package;               // Debian package providing the binary
  std::vector<std::string> command;  // argv; command[0] looked up in PATH and /usr/games
  std::map<std::string, std::string> env;
  std::map<std::string, std::string> files;  // written below the episode's HOME before launch
  int width = 640, height = 480;
  double fps = 20;  // capture rate
  // Bound on the fraction of repeated consecutive frames (check "repeated"): low for 3D games
  // whose picture changes all the time, high for 2D/strategy games with static scenes.
  double max_repeated = 0.5;

  struct Ready {
    double window_timeout_s = 30;  // a mapped window of at least half the screen must appear
    double change_timeout_s = 30;  // then the screen must stop being uniform / start changing
    double settle_s = 1;           // extra wait before the start-up keys
  } ready;
  std::vector<StartStep> start;

  struct Actions {
    double key_rate = 1.5;  // key presses (or chords) started per second of active play
    int max_held = 2;       // keys held at once
    std::vector<KeySpec> keys;
    std::vector<ChordSpec> chords;
  } actions;
  MouseSpec mouse;

  struct Idle {
    double pause_rate = 0.1;  // short pauses (no new actions, held keys run out) per second
    Range pause_s{0.3, 1.5};
    double spell_rate = 0.02;  // idle spells (everything released) per second
    Range spell_s{5.5, 9.0};   // > the data pipeline's 5 s input gap, so the inactivity filter cuts there
  } idle;

  struct OnExit {
    // The game process exiting before the episode ends: "fail" (episode failed, game log kept)
    // or "restart" (relaunch it and keep recording).
    std::string action = "fail";
    // Keys pressed every `every_s` seconds to get out of death/level-end screens (empty = none).
    std::vector<std::string> respawn_keys;
    double every_s = 0;
  } on_exit;
};

// Loads and validates one profile. Throws ProfileError "FILE: FIELD: problem".
Profile load_profile(const std::string& path);
// Parses a profile from text (file is only used in messages and for hash).
Profile parse_profile(const std::string& text, const std::string& file);
// Every *.json in dir, sorted by name; throws on the first bad one (names the file).
std::vector<Profile> load_profiles(const std::string& dir);
// Validates every *.json in dir; returns one message per problem (empty = all good).
std::vector<std::string> validate_profiles(const std::string& dir);

// The profile directory: $D2E_CORPUS_PROFILES, else corpus/profiles beside the binary's source
// tree (compiled in), else ./corpus/profiles.
std::string default_profile_dir();

// Finds a profile by name (or path to a .json file).
Profile find_profile(const std::string& name_or_path, const std::string& dir);

// Replaces {home} {width} {height} {seed} {display} {port} in s.
std::string expand(const std::string& s, const std::map<std::string, std::string>& vars);

// Resolves a program name like execvp would (PATH, plus /usr/games); empty if not found.
std::string find_program(const std::string& name);

const char* to_string(MouseMode m);

}  // namespace d2e::corpus
