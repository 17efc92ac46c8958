// Profile validation: every shipped profile is valid; bad ones are rejected with the file and the
// field named; presets, shards and the train/test split are deterministic.
#include "corpus/profile.hpp"

#include "corpus/corpus.hpp"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <set>
#include <stdlib.h>

using namespace d2e;
namespace fs = std::filesystem;

namespace {

const char* kGood = R"({
  "name": "toy", "kind": "keyboard", "package": "toy-pkg", "command": ["toy"], "window": [640, 480],
  "actions": {"keys": [{"key": "Left", "hold_s": [0.05, 1.0]}, {"key": "space"}],
              "chords": [{"keys": ["Left", "space"]}]}
})";

std::string error_of(const std::string& text, const std::string& file = "toy.json") {
  try {
    corpus::parse_profile(text, file);
  } catch (const corpus::ProfileError& e) {
    return e.what();
  }
  return "";
}

std::string replace(std::string s, const std::string& a, const std::string& b) {
  const auto i = s.find(a);
  EXPECT_NE(i, std::string::npos) << a;
  return s.replace(i, a.size(), b);
}

}  // namespace

TEST(CorpusProfile, ShippedProfilesAreValidAndCoverThreeKinds) {
  const std::string dir = D2E_SOURCE_DIR "/corpus/profiles";
  EXPECT_TRUE(corpus::validate_profiles(dir).empty());
  auto all = corpus::load_profiles(dir);
  ASSERT_GE(all.size(), 6u);
  std::set<std::string> kinds;
  for (auto& p : all) {
    kinds.insert(p.kind);
    EXPECT_EQ(p.hash.size(), 16u);
    EXPECT_GE(p.fps, 20) << p.name << ": the data pipeline samples the screen at 20 Hz";
  }
  EXPECT_EQ(kinds, (std::set<std::string>{"mouse_look", "keyboard", "cursor"}));
}

TEST(CorpusProfile, GoodProfileParses) {
  auto p = corpus::parse_profile(kGood, "toy.json");
  EXPECT_EQ(p.name, "toy");
  EXPECT_EQ(p.actions.keys.size(), 2u);
  EXPECT_EQ(p.actions.keys[0].hold_s.max, 1.0);
  EXPECT_EQ(p.mouse.mode, corpus::MouseMode::Off);
}

TEST(CorpusProfile, ErrorsNameFileAndField) {
  struct Case {
    std::string text, expect;
  };
  const std::vector<Case> cases = {
      {"{ not json", "toy.json: not valid JSON"},
      {replace(kGood, R"("package": "toy-pkg", )", ""), "toy.json: package: missing"},
      {replace(kGood, R"("window": [640, 480])", R"("window": [641, 480])"), "toy.json: window: 641x480"},
      {replace(kGood, R"("hold_s": [0.05, 1.0])", R"("hold_s": [0.5, 0.2])"),
       "toy.json: actions.keys[0].hold_s: min 0.5 > max 0.2"},
      {replace(kGood, R"({"key": "space"})", R"({"key": "spaec"})"),
       "toy.json: actions.keys[1].key: 'spaec' is not an X keysym"},
      {replace(kGood, R"("kind": "keyboard")", R"("kind": "keyboard", "colour": 1)"),
       "toy.json: colour: unknown field"},
      {replace(kGood, R"("kind": "keyboard")", R"("kind": "mouse_look")"),
       "toy.json: mouse.mode: kind mouse_look needs"},
      {replace(kGood, R"("kind": "keyboard")", R"("kind": "racing")"), "toy.json: kind: 'racing'"},
      {replace(kGood, R"(["Left", "space"])", R"(["Left"])"), "toy.json: actions.chords[0].keys: a chord needs"},
      {replace(kGood, R"("command": ["toy"])", R"("command": [])"), "toy.json: command: missing or empty"},
      {replace(kGood, R"("window": [640, 480])",
               R"("window": [640, 480], "mouse": {"mode": "absolute", "region": [0, 0, 700, 10]})"),
       "toy.json: mouse.region"},
      // Issue 28 item 20: integers beyond int's range are out of range, not wrapped into it.
      {replace(kGood, R"("window": [640, 480])", R"("window": [4294967936, 480])"),
       "toy.json: window: 4294967936x480: need even sizes"},
      {replace(kGood, R"("window": [640, 480])",
               R"("window": [640, 480], "mouse": {"mode": "absolute", "region": [4294967296, 0, 100, 100]})"),
       "toy.json: mouse.region: [4294967296,0,100,100] must be a non-empty rectangle"},
      {replace(kGood, R"("window": [640, 480])", R"("window": [640, 480], "start": [{"click": [4294967396, 10]}])"),
       "toy.json: start[0].click: [4294967396, 10] is outside the 640x480 window"},
      {replace(kGood, R"("actions": {)", R"("actions": {"max_held": 18446744073709551615, )"),
       "toy.json: actions.max_held: 18446744073709551615 is outside [1, 6]"},
      {replace(kGood, R"("actions": {)", R"("actions": {"max_held": 4294967298, )"),
       "toy.json: actions.max_held: 4294967298 is outside [1, 6]"},
  };
  for (const auto& c : cases) {
    const std::string e = error_of(c.text);
    EXPECT_NE(e.find(c.expect), std::string::npos) << "got: '" << e << "'\nwanted: " << c.expect;
  }
}

TEST(CorpusProfile, MissingBinaryNamesThePackage) {
  auto p = corpus::parse_profile(replace(kGood, R"(["toy"])", R"(["no-such-game-d2e"])"), "toy.json");
  try {
    corpus::preflight(p);
    FAIL() << "preflight accepted a missing binary";
  } catch (const corpus::ProfileError& e) {
    EXPECT_NE(std::string(e.what()).find("apt-get install toy-pkg"), std::string::npos) << e.what();
  }
}

TEST(CorpusProfile, ExpandPlaceholders) {
  EXPECT_EQ(corpus::expand("{width}x{height} {home}/a {x}", {{"width", "640"}, {"height", "480"}, {"home", "/h"}}),
            "640x480 /h/a {x}");
}

TEST(CorpusProfile, PresetsShardsAndSplit) {
  auto d = corpus::preset("default");
  EXPECT_GE(d.episodes, 10);
  EXPECT_GE(d.seconds, 60);
  EXPECT_THROW(corpus::preset("huge"), std::invalid_argument);
  EXPECT_EQ(corpus::parse_shard("2/5"), std::make_pair(2, 5));
  EXPECT_THROW(corpus::parse_shard("5/5"), std::invalid_argument);
  EXPECT_THROW(corpus::parse_shard("x"), std::invalid_argument);
  setenv("SLURM_ARRAY_TASK_ID", "4", 1);
  setenv("SLURM_ARRAY_TASK_MIN", "1", 1);
  setenv("SLURM_ARRAY_TASK_COUNT", "4", 1);
  EXPECT_EQ(corpus::parse_shard(""), std::make_pair(3, 4));
  unsetenv("SLURM_ARRAY_TASK_ID");
  setenv("JOB_COMPLETION_INDEX", "1", 1);
  EXPECT_THROW(corpus::parse_shard(""), std::invalid_argument);  // count missing
  setenv("D2E_SHARD_COUNT", "3", 1);
  EXPECT_EQ(corpus::parse_shard(""), std::make_pair(1, 3));
  unsetenv("JOB_COMPLETION_INDEX");
  EXPECT_EQ(corpus::parse_shard(""), std::make_pair(0, 1));

  EXPECT_EQ(corpus::episode_seed(1, "freedoom", 3), corpus::episode_seed(1, "freedoom", 3));
  EXPECT_NE(corpus::episode_seed(1, "freedoom", 3), corpus::episode_seed(1, "freedoom", 4));
  EXPECT_NE(corpus::episode_seed(1, "freedoom", 3), corpus::episode_seed(2, "freedoom", 3));
  int test = 0;
  for (int i = 0; i < 1000; ++i) test += corpus::split_of("g-" + std::to_string(i), 7, 0.2) == "test";
  EXPECT_NEAR(test, 200, 50);
  EXPECT_EQ(corpus::split_of("g-1", 7, 0.2), corpus::split_of("g-1", 7, 0.2));
  // owl corpus record's split is per game: 6 episodes per game at 0.2 left freedoom and openttd without a
  // held-out episode under the per-episode hash; every game gets round(n x f), at least 1, at most n - 1
  EXPECT_EQ(corpus::test_episodes(6, 0.2), 1);
  EXPECT_EQ(corpus::test_episodes(10, 0.2), 2);
  EXPECT_EQ(corpus::test_episodes(2, 0.2), 1);
  EXPECT_EQ(corpus::test_episodes(2, 0.9), 1);
  EXPECT_EQ(corpus::test_episodes(1, 0.2), 0);  // --preset quick: one episode per game, trained on
  EXPECT_EQ(corpus::test_episodes(1, 0.5), 1);
  EXPECT_EQ(corpus::test_episodes(1, 1.0), 1);
  EXPECT_EQ(corpus::test_episodes(5, 0), 0);
  for (const char* game : {"freedoom", "minetest", "mtpaint", "neverball", "openttd", "supertux"})
    for (int n : {1, 2, 6, 10})
      for (uint64_t seed : {1, 2, 3}) {
        int held = 0;
        for (int i = 0; i < n; ++i) held += corpus::split_of(game, i, n, seed, 0.2) == "test";
        EXPECT_EQ(held, corpus::test_episodes(n, 0.2)) << game << " " << n << " " << seed;
      }
  // the chosen episodes follow the seed
  std::set<std::string> chosen;
  for (uint64_t seed = 1; seed <= 20; ++seed)
    for (int i = 0; i < 10; ++i)
      if (corpus::split_of("freedoom", i, 10, seed, 0.1) == "test") chosen.insert(std::to_string(i));
  EXPECT_GT(chosen.size(), 4u);
}
