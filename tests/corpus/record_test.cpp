// owl corpus record end to end, with real games under private Xvfb servers: two games of
// different kinds (SuperTux: keyboard, OpenTTD: cursor) as two shards, merged, checked and
// turned into an event dataset; a game that crashes mid-episode; Ctrl-C; bad profiles and
// missing games rejected before anything starts.
#include "owa/reader.hpp"
#include "run_program.hpp"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <sys/wait.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <set>
#include <signal.h>
#include <thread>
#include <unistd.h>

namespace d2e {}
using namespace d2e;
using d2e_test::run_owl;
namespace fs = std::filesystem;
using nlohmann::json;

namespace {

fs::path temp_dir(const std::string& name) {
  const fs::path d = fs::temp_directory_path() / ("d2e_corpus_" + name + "_" + std::to_string(getpid()));
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

json manifest(const fs::path& dir) {
  std::ifstream in(dir / "manifest.json");
  return json::parse(in);
}

bool have(const char* path) { return fs::exists(path); }

// The shared 2-core test machine may be loaded: the tests check the pipeline, not the machine's
// speed, so drops and repeated frames are allowed here (the real corpus bounds them).
const std::string kLenient = " --max-drops 1 --max-repeated 1 --retries 0 -q";

}  // namespace

TEST(CorpusRecord, TwoGamesTwoShardsMergedCheckedAndConverted) {
  if (!have("/usr/games/supertux2") || !have("/usr/games/openttd")) GTEST_SKIP() << "needs supertux and openttd";
  const fs::path d = temp_dir("record");
  for (int shard = 0; shard < 2; ++shard) {
    auto r = run_owl("corpus record supertux openttd --seconds 6 --seed 5 --shard " + std::to_string(shard) + "/2 -o " +
                     (d / ("s" + std::to_string(shard))).string() + kLenient);
    ASSERT_EQ(r.rc, 0) << r.out;
  }
  // Shard 0 holds the first episode in order (supertux), shard 1 the second (openttd).
  auto m0 = manifest(d / "s0"), m1 = manifest(d / "s1");
  ASSERT_EQ(m0["episodes"].size(), 1u);
  ASSERT_EQ(m1["episodes"].size(), 1u);
  const auto& tux = m0["episodes"][0];
  const auto& paint = m1["episodes"][0];
  EXPECT_EQ(tux["game"], "supertux");
  EXPECT_EQ(paint["game"], "openttd");
  for (const auto* e : {&tux, &paint}) {
    EXPECT_EQ((*e)["status"], "ok") << e->dump(1);
    EXPECT_GE((*e)["duration_s"].get<double>(), 5.4);
    EXPECT_GE((*e)["frames"].get<int>(), 100);
    EXPECT_TRUE((*e)["checks"]["rendered"]["ok"].get<bool>()) << e->dump(1);
    EXPECT_EQ((*e)["profile_hash"].get<std::string>().size(), 16u);
    EXPECT_TRUE((*e)["split"] == "train" || (*e)["split"] == "test");
  }
  EXPECT_GT(tux["events"]["keyboard"].get<int>(), 0);
  EXPECT_GT(paint["events"]["mouse"].get<int>(), 20);
  EXPECT_GT(paint["cpu_s"]["recorder"].get<double>(), 0);

  auto merged = run_owl("corpus merge " + (d / "s0").string() + " " + (d / "s1").string() + " -o " +
                        (d / "all").string());
  ASSERT_EQ(merged.rc, 0) << merged.out;
  auto m = manifest(d / "all");
  ASSERT_EQ(m["episodes"].size(), 2u);
  EXPECT_TRUE(fs::exists(d / "all" / m["episodes"][0]["files"]["mcap"].get<std::string>()));

  auto check = run_owl("corpus check " + (d / "all").string());
  EXPECT_EQ(check.rc, 0) << check.out;
  EXPECT_NE(check.out.find("every episode passes"), std::string::npos) << check.out;

  auto ev = run_owl("data events " + (d / "all").string() + " -o " + (d / "events").string());
  EXPECT_EQ(ev.rc, 0) << ev.out;
  EXPECT_NE(ev.out.find("2 usable episode(s)"), std::string::npos) << ev.out;
  EXPECT_NE(ev.out.find("2 episodes"), std::string::npos) << ev.out;
  fs::remove_all(d);
}

TEST(CorpusRecord, AGameThatStarvesIsCappedAloneAndRecordedAgain) {
  if (!have("/usr/games/supertux2") || !have("/usr/games/openttd")) GTEST_SKIP() << "needs supertux and openttd";
  const fs::path d = temp_dir("cap");
  // --max-repeated 0 makes every episode "starved"; both start together at -j 2, so each game is capped at 1
  // episode at once and its second attempt runs alone.
  auto r = run_owl("corpus record supertux openttd --seconds 3 -j 2 --max-repeated 0 --max-drops 1 --retries 1 -o " +
                   (d / "out").string() + " -q");
  EXPECT_EQ(r.rc, 1) << r.out;
  EXPECT_NE(r.out.find("supertux: lowered to 1 episode(s) at once"), std::string::npos) << r.out;
  auto m = manifest(d / "out");
  EXPECT_EQ(m["parallel_by_game"], json({{"openttd", 1}, {"supertux", 1}})) << m.dump(1);
  ASSERT_EQ(m["episodes"].size(), 2u);
  for (const auto& e : m["episodes"]) {
    EXPECT_EQ(e["attempt"], 2) << e.dump(1);
    EXPECT_EQ(e["parallel"], 1) << "the retry ran alone: " << e.dump(1);
    EXPECT_EQ(e["failed_attempts"].size(), 1u);
  }
  fs::remove_all(d);
}

TEST(CorpusRecord, TwoMinetestEpisodesAtOnceGetTheirOwnServerPorts) {
  if (!have("/usr/games/minetest")) GTEST_SKIP() << "needs minetest";
  const fs::path d = temp_dir("ports");
  auto r = run_owl("corpus record minetest -n 2 -j 2 --seconds 4 -o " + (d / "out").string() + kLenient);
  auto m = manifest(d / "out");
  ASSERT_EQ(m["episodes"].size(), 2u) << r.out;
  std::set<std::string> ports;
  for (const auto& e : m["episodes"]) {
    EXPECT_EQ(e["parallel"], 2) << e.dump(1);
    EXPECT_EQ(e.value("error", "").find("exited"), std::string::npos) << e.dump(1);
    std::ifstream log(d / "out" / e["files"]["log"].get<std::string>());
    const std::string text((std::istreambuf_iterator<char>(log)), std::istreambuf_iterator<char>());
    const size_t at = text.find("listening on 0.0.0.0:");
    ASSERT_NE(at, std::string::npos) << text.substr(0, 2000);
    ports.insert(text.substr(at + 21, 5));
  }
  EXPECT_EQ(ports.size(), 2u) << "each episode's singleplayer server has its own port";
  fs::remove_all(d);
}

TEST(CorpusRecord, CrashMidEpisodeLeavesAFinalizedRecordingMarkedFailed) {
  if (!have("/usr/games/chocolate-doom")) GTEST_SKIP() << "needs chocolate-doom";
  const fs::path d = temp_dir("crash");
  // Freedoom, killed with SIGSEGV 6 s after it started (while the episode records).
  std::string prof = R"({"name": "crashdoom", "kind": "keyboard", "package": "chocolate-doom",
    "command": ["sh", "-c", "/usr/games/chocolate-doom -iwad /usr/share/games/doom/freedoom1.wad -window -geometry 640x480 -nosound -nomusic -warp 1 1 & p=$!; sleep 6; echo crashing the game now; kill -SEGV $p; wait $p"],
    "window": [640, 480], "ready": {"settle_s": 0.5},
    "actions": {"keys": [{"key": "Up"}, {"key": "Left"}]}})";
  std::ofstream(d / "crashdoom.json") << prof;
  auto r = run_owl("corpus record " + (d / "crashdoom.json").string() + " --seconds 30 -o " + (d / "out").string() +
                   kLenient);
  EXPECT_EQ(r.rc, 1) << r.out;
  auto m = manifest(d / "out");
  ASSERT_EQ(m["episodes"].size(), 1u);
  const auto& e = m["episodes"][0];
  EXPECT_EQ(e["status"], "failed");
  const std::string err = e["error"];
  EXPECT_NE(err.find("mid-episode"), std::string::npos) << err;
  EXPECT_NE(err.find("crashing the game now"), std::string::npos) << "the game's log: " << err;
  EXPECT_TRUE(e["checks"]["readable"]["ok"].get<bool>()) << e.dump(1);
  const fs::path mcap = d / "out" / e["files"]["mcap"].get<std::string>();
  owa::Reader reader(mcap.string());
  EXPECT_TRUE(reader.has_summary());
  EXPECT_GT(reader.message_count(), 10u);
  EXPECT_TRUE(fs::exists(d / "out" / e["files"]["log"].get<std::string>()));
  auto check = run_owl("corpus check " + (d / "out").string());
  EXPECT_EQ(check.rc, 1) << "a failed episode is reported, never kept: " << check.out;
  fs::remove_all(d);
}

TEST(CorpusRecord, CtrlCStopsCleanly) {
  if (!have("/usr/games/supertux2")) GTEST_SKIP() << "needs supertux";
  const fs::path d = temp_dir("sigint");
  const std::string out = (d / "out").string();
  pid_t pid = fork();
  if (pid == 0) {
    const std::string owl = d2e_test::owl_program();
    freopen("/dev/null", "w", stderr);
    execl(owl.c_str(), owl.c_str(), "corpus", "record", "supertux", "--seconds", "60", "-o", out.c_str(), "-q",
          nullptr);
    _exit(127);
  }
  const fs::path mcap = d / "out" / "supertux-000" / "supertux-000.mcap";
  const auto t0 = std::chrono::steady_clock::now();
  while (!fs::exists(mcap) && std::chrono::steady_clock::now() - t0 < std::chrono::seconds(60))
    std::this_thread::sleep_for(std::chrono::milliseconds(200));
  ASSERT_TRUE(fs::exists(mcap)) << "the recording never started";
  std::this_thread::sleep_for(std::chrono::seconds(2));
  kill(pid, SIGINT);
  int st = 0;
  const auto t1 = std::chrono::steady_clock::now();
  while (waitpid(pid, &st, WNOHANG) == 0 && std::chrono::steady_clock::now() - t1 < std::chrono::seconds(30))
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  if (waitpid(pid, &st, WNOHANG) == 0) {
    kill(pid, SIGKILL);
    waitpid(pid, &st, 0);
    FAIL() << "owl corpus record did not stop within 30 s of Ctrl-C";
  }
  EXPECT_TRUE(WIFEXITED(st) && WEXITSTATUS(st) == 130) << st;
  auto m = manifest(d / "out");
  ASSERT_EQ(m["episodes"].size(), 1u);
  EXPECT_EQ(m["episodes"][0]["status"], "interrupted");
  owa::Reader reader(mcap.string());
  EXPECT_TRUE(reader.has_summary()) << "finalized";
  fs::remove_all(d);
}

TEST(CorpusRecord, BadProfileAndMissingGameRejectedBeforeAnythingStarts) {
  const fs::path d = temp_dir("bad");
  std::ofstream(d / "bad.json") << R"({"name": "bad", "kind": "keyboard", "package": "p", "command": ["x"],
    "window": [640, 480], "actions": {"keys": [{"key": "Up", "hold_s": [2, 1]}]}})";
  auto r = run_owl("corpus record " + (d / "bad.json").string() + " -o " + (d / "out1").string());
  EXPECT_EQ(r.rc, 1);
  EXPECT_NE(r.out.find("bad.json: actions.keys[0].hold_s: min 2 > max 1"), std::string::npos) << r.out;
  EXPECT_FALSE(fs::exists(d / "out1"));

  std::ofstream(d / "gone.json") << R"({"name": "gone", "kind": "keyboard", "package": "gone-game-data",
    "command": ["gone-game-d2e"], "window": [640, 480], "actions": {"keys": [{"key": "Up"}]}})";
  r = run_owl("corpus record " + (d / "gone.json").string() + " -o " + (d / "out2").string());
  EXPECT_EQ(r.rc, 1);
  EXPECT_NE(r.out.find("install the Debian package 'gone-game-data'"), std::string::npos) << r.out;
  EXPECT_FALSE(fs::exists(d / "out2"));

  r = run_owl("corpus validate " + d.string());
  EXPECT_EQ(r.rc, 1);
  EXPECT_NE(r.out.find("bad.json: actions.keys[0].hold_s"), std::string::npos) << r.out;
  r = run_owl("corpus record -o " + (d / "out3").string());
  EXPECT_EQ(r.rc, 2) << r.out;
  fs::remove_all(d);
}
