// One episode: a private Xvfb on a free display, the game (own process group, HOME inside the
// episode folder, log in game.log), readiness, start-up keys, an in-process ocap recording
// (screen, keyboard, mouse/raw, mouse, window; no audio) while the player plays its script,
// then a clean stop and the checks of check.hpp on the files written.
//
//   d2e::corpus::EpisodeSpec spec{profile, "freedoom-000", 1234, 60.0, "out/freedoom-000"};
//   auto res = d2e::corpus::run_episode(spec, stop_flag, [](const std::string& line) { ... });
//   // res.status: "ok" | "failed" | "interrupted"; res.error says why
#pragma once

#include "corpus/check.hpp"
#include "corpus/player.hpp"
#include "corpus/profile.hpp"

#include <atomic>
#include <functional>
#include <map>
#include <string>

namespace d2e::corpus {

struct EpisodeSpec {
  Profile profile;
  std::string id;
  uint64_t seed = 0;
  double seconds = 60;
  std::string dir;  // created; holds ID.mcap, ID.mkv, game.log, episode.json
  std::string encoder = "libx264";
  std::string preset = "ultrafast";
  double max_repeated = 0.5;
  double max_drop_fraction = 0;
  bool keep_home = false;  // keep the game's HOME (configs, worlds) after the episode
};

struct EpisodeResult {
  std::string id, game, profile_hash, kind;
  uint64_t seed = 0;
  double seconds = 0;  // asked
  std::string status;  // ok | failed | interrupted
  std::string error;   // why it failed (with the game log's tail when the game died)
  CheckResult check;
  std::map<std::string, double> cpu_s;  // game, xvfb, recorder (encoder + listener + writer), player
  double wall_s = 0;
  size_t actions = 0, actions_injected = 0, key_presses = 0;
  std::string display;
  std::string dir, mcap, mkv, log;  // paths as given
};

// Throws ProfileError (naming the Debian package) when the game or Xvfb cannot be started here.
void preflight(const Profile& profile);

// Never throws for problems of the game or the recording: they end up in status/error.
EpisodeResult run_episode(const EpisodeSpec& spec, const std::atomic<bool>& stop,
                          const std::function<void(const std::string&)>& progress = {});

// The episode's result as JSON text (one manifest entry; paths relative to relative_to).
std::string episode_json(const EpisodeResult& r, const std::string& relative_to);

}  // namespace d2e::corpus
