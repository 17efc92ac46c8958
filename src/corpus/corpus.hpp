// A corpus: many episodes of many games recorded in parallel into one folder with a manifest.
//
//   d2e::corpus::RecordOptions o;
//   o.profiles = d2e::corpus::load_profiles(d2e::corpus::default_profile_dir());
//   o.episodes = 10; o.seconds = 60; o.parallel = 2; o.out = "corpus";
//   auto summary = d2e::corpus::record_corpus(o, stop_flag, print_line);
//
// Layout: OUT/manifest.json, OUT/<game>-<nnn>/{<id>.mcap, <id>.mkv, game.log, script.txt,
// episode.json}; failed attempts that were re-recorded move to OUT/failed/<id>.attempt<k>/.
//
// Episodes are numbered per game (0..n-1); the episode's seed is a hash of (seed, game, index),
// so a shard (I/N: every episode whose global index % N == I) records exactly what the
// unsharded run records for those episodes, and `merge` joins shard folders. The train/test
// split is by episode: a seeded hash of the episode id, test when below test_fraction.
//
// Scheduler: up to `parallel` episodes at once; an episode that dropped frames or repeated too
// many frames with c episodes running caps its game at c - 1 episodes running (its own included,
// down to 1: alone) and is recorded again (attempt limit `retries`), so the rate the machine
// sustains is measured per game, not guessed: a heavy game stops starving itself without
// holding the light ones back. Other failures are
// re-recorded once as well and then reported as failed in the manifest, never kept as ok.
#pragma once

#include "corpus/episode.hpp"
#include "corpus/profile.hpp"

#include <atomic>
#include <cstdint>
#include <functional>
#include <map>
#include <string>
#include <vector>

namespace d2e::corpus {

struct Preset {
  std::string name;
  int episodes = 1;
  double seconds = 60;
  std::vector<std::string> games;  // empty = every profile
};
// "default": every profile x 10 episodes x 60 s; "quick": every profile x 1 x 12 s.
Preset preset(const std::string& name);  // throws std::invalid_argument

struct RecordOptions {
  std::vector<Profile> profiles;
  int episodes = 1;
  double seconds = 60;
  uint64_t seed = 1;
  int parallel = 1;
  int shard_index = 0, shard_count = 1;
  std::string out;
  int retries = 2;  // extra attempts per episode
  double test_fraction = 0.2;
  std::string encoder = "libx264", preset = "ultrafast";
  double max_repeated = -1;      // < 0: each profile's max_repeated
  double max_drop_fraction = 0;  // dropped frames allowed per episode (fraction; 0 = none)
  bool keep_home = false;
  std::string preset_name;  // written to the manifest
};

struct RecordSummary {
  int ok = 0, failed = 0, interrupted = 0, attempts = 0;
  double gameplay_s = 0, wall_s = 0;
  int final_parallel = 1;
  std::map<std::string, int> parallel_by_game;  // games whose parallelism was lowered
};

uint64_t episode_seed(uint64_t seed, const std::string& game, int index);
std::string split_of(const std::string& episode_id, uint64_t seed, double test_fraction);
// The held-out episodes per game: round(episodes x fraction), at least one and at most episodes - 1 for a
// game with two or more (fraction > 0 and < 1); all for fraction >= 1; a lone episode is trained on below
// a fraction of 0.5.
int test_episodes(int episodes, double test_fraction);
// The split `owl corpus record` gives episode `index` of `game`'s `episodes`: exactly test_episodes() of
// each game's episodes are "test", chosen by a seeded hash of their ids (the same in every shard).
std::string split_of(const std::string& game, int index, int episodes, uint64_t seed, double test_fraction);

// Parses "I/N"; empty text reads SLURM_ARRAY_TASK_ID/SLURM_ARRAY_TASK_COUNT (minus
// SLURM_ARRAY_TASK_MIN) or JOB_COMPLETION_INDEX with D2E_SHARD_COUNT (Kubernetes indexed job);
// neither: 0/1. Throws std::invalid_argument.
std::pair<int, int> parse_shard(const std::string& text);

RecordSummary record_corpus(const RecordOptions& options, const std::atomic<bool>& stop,
                            const std::function<void(const std::string&)>& log);

// Re-checks every episode of a corpus folder (manifest.json) from its files; rewrites the
// manifest's check results when update is true. Returns the number of episodes that fail.
// recheck_failed: episodes that failed a check when recorded are checked again from their files (after the
// checks changed); with update, one that passes now becomes ok (marked "rechecked").
int check_corpus(const std::string& dir, bool update, const std::function<void(const std::string&)>& log,
                 bool recheck_failed = false);

// Joins shard folders into one manifest in out (episodes stay where they are; paths are
// rewritten relative to out). Throws on duplicate episode ids or differing profile hashes.
void merge_corpora(const std::vector<std::string>& dirs, const std::string& out);

}  // namespace d2e::corpus
