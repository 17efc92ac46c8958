// The ocap program end to end under Xvfb: clean stop on SIGTERM, playable .mkv after kill -9,
// and the interim events file agreeing with the video.
#include <gtest/gtest.h>

#include <signal.h>
#include <sys/prctl.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <set>
#include <thread>

#include "mkv_probe.hpp"
#include "xvfb.hpp"

using d2e::testing::probe_mkv;
using d2e::testing::Xvfb;
namespace fs = std::filesystem;

namespace {

const std::string kOcap = D2E_BINARY_DIR "/apps/ocap/ocap";

struct Proc {
  pid_t pid = -1;
  Proc() = default;
  Proc(const Proc&) = delete;
  Proc(Proc&& o) noexcept : pid(o.pid) { o.pid = -1; }
  Proc& operator=(Proc&& o) noexcept {
    reap();
    pid = o.pid;
    o.pid = -1;
    return *this;
  }
  ~Proc() { reap(); }
  void reap() {
    if (pid > 0) {
      kill(pid, SIGKILL);
      waitpid(pid, nullptr, 0);
    }
    pid = -1;
  }
  int wait_exit(int timeout_s) {
    for (int i = 0; i < timeout_s * 50; ++i) {
      int st = 0;
      if (waitpid(pid, &st, WNOHANG) == pid) {
        pid = -1;
        return WIFEXITED(st) ? WEXITSTATUS(st) : 128 + WTERMSIG(st);
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    return -1;
  }
};

Proc spawn(const std::vector<std::string>& args, const std::string& log, long file_size_limit = 0) {
  Proc p;
  p.pid = fork();
  if (p.pid == 0) {
    prctl(PR_SET_PDEATHSIG, SIGKILL);
    if (file_size_limit > 0) {  // stands in for a full disk: writes past the limit fail with EFBIG
      struct rlimit rl {static_cast<rlim_t>(file_size_limit), static_cast<rlim_t>(file_size_limit)};
      setrlimit(RLIMIT_FSIZE, &rl);
      signal(SIGXFSZ, SIG_IGN);
    }
    freopen(log.c_str(), "w", stderr);
    std::vector<char*> argv;
    for (auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
    argv.push_back(nullptr);
    execv(argv[0], argv.data());
    _exit(127);
  }
  return p;
}

struct Lines {
  std::vector<nlohmann::json> events;
  std::map<std::string, nlohmann::json> metadata;
  int bad_lines = 0;
  bool last_line_incomplete = false;
};

Lines read_events(const std::string& path) {
  Lines out;
  std::ifstream f(path);
  std::string line;
  while (std::getline(f, line)) {
    try {
      auto j = nlohmann::json::parse(line);
      if (j.contains("metadata"))
        out.metadata[j["metadata"]] = j["values"];
      else
        out.events.push_back(j);
    } catch (...) {
      ++out.bad_lines;
      out.last_line_incomplete = f.peek() == EOF;
    }
  }
  return out;
}

std::string slurp(const std::string& p) {
  std::ifstream f(p);
  return std::string(std::istreambuf_iterator<char>(f), {});
}

class OcapTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("d2e_ocap_test_" + std::to_string(getpid()));
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  fs::path dir_;
};

}  // namespace

TEST_F(OcapTest, SigtermStopsCleanlyAndEventsMatchVideo) {
  Xvfb x(320, 240);
  const std::string log = (dir_ / "log.txt").string();
  auto p = spawn({kOcap, (dir_ / "rec.mcap").string(), "--display", x.display(), "--fps", "20", "--encoder",
                  "libx264", "--no-audio"},
                 log);
  std::this_thread::sleep_for(std::chrono::milliseconds(1200));
  x.run("xdotool mousemove_relative -- 7 -3 click 1 key b");
  std::this_thread::sleep_for(std::chrono::milliseconds(600));
  kill(p.pid, SIGTERM);
  ASSERT_EQ(p.wait_exit(20), 0) << slurp(log);
  EXPECT_NE(slurp(log).find("stopping (SIGTERM)"), std::string::npos) << slurp(log);

  auto ev = read_events((dir_ / "rec.events.jsonl").string());
  EXPECT_EQ(ev.bad_lines, 0);
  ASSERT_TRUE(ev.metadata.count("keyboard_repeat_timing"));
  ASSERT_TRUE(ev.metadata.count("video_stats"));
  ASSERT_TRUE(ev.metadata.count("x11_pointer_control"));
  EXPECT_EQ(ev.metadata["keyboard_repeat_timing"]["keyboard_delay"], "2");  // Xvfb: 660 ms
  EXPECT_EQ(ev.metadata["keyboard_repeat_timing"]["keyboard_speed"], "25");  // Xvfb: 25/s
  EXPECT_EQ(ev.metadata["video_stats"]["dropped_frames"], "0");
  std::vector<int64_t> pts;
  std::set<std::string> topics;
  int64_t last_log = 0;
  bool saw_b = false, saw_raw = false, saw_click = false;
  for (auto& e : ev.events) {
    topics.insert(e["topic"].get<std::string>());
    EXPECT_GE(e["log_time"].get<int64_t>(), last_log);
    last_log = e["log_time"].get<int64_t>();
    const auto& m = e["message"];
    if (e["topic"] == "screen") {
      pts.push_back(m["media_ref"]["pts_ns"].get<int64_t>());
      EXPECT_EQ(m["media_ref"]["uri"], "rec.mkv");
    }
    if (e["topic"] == "keyboard" && m["vk"] == 'B') saw_b = true;
    if (e["topic"] == "mouse/raw" && m["last_x"] == 7 && m["last_y"] == -3) saw_raw = true;
    if (e["topic"] == "mouse/raw" && m["button_flags"] == 1) saw_click = true;
  }
  EXPECT_TRUE(saw_b && saw_raw && saw_click);
  for (const char* t : {"screen", "keyboard", "mouse", "mouse/raw", "keyboard/state", "mouse/state", "window"})
    EXPECT_TRUE(topics.count(t)) << t;
  auto v = probe_mkv((dir_ / "rec.mkv").string());
  ASSERT_TRUE(v.opened) << v.error;
  EXPECT_EQ(v.video_pts_ns, pts);
  EXPECT_EQ(v.decoded_frames, static_cast<int>(pts.size()));
  EXPECT_GE(pts.size(), 20u);
  EXPECT_FALSE(v.subtitles.empty());
}

TEST_F(OcapTest, Kill9LeavesPlayableVideoAndParsableEvents) {
  Xvfb x(320, 240);
  const std::string log = (dir_ / "log.txt").string();
  auto p = spawn({kOcap, (dir_ / "crash").string(), "--display", x.display(), "--fps", "20", "--encoder",
                  "libx264", "--no-audio", "-q"},
                 log);
  std::this_thread::sleep_for(std::chrono::milliseconds(3300));
  kill(p.pid, SIGKILL);
  p.wait_exit(5);
  auto v = probe_mkv((dir_ / "crash.mkv").string());
  ASSERT_TRUE(v.opened) << v.error << "\n" << slurp(log);
  // clusters close every second: at most ~1 s of the 3 s is lost
  ASSERT_FALSE(v.video_pts_ns.empty());
  EXPECT_GE(v.video_pts_ns.back(), 1'500'000'000) << v.video_pts_ns.size() << " packets";
  EXPECT_EQ(v.decoded_frames, static_cast<int>(v.video_pts_ns.size()));
  auto ev = read_events((dir_ / "crash.events.jsonl").string());
  EXPECT_LE(ev.bad_lines, 1);
  if (ev.bad_lines == 1) {
    EXPECT_TRUE(ev.last_line_incomplete);
  }
  // events flushed at least once a second: screen messages cover the video that survived
  int64_t max_pts = 0;
  for (auto& e : ev.events)
    if (e["topic"] == "screen") max_pts = std::max<int64_t>(max_pts, e["message"]["media_ref"]["pts_ns"]);
  EXPECT_GE(max_pts, 1'500'000'000);
}

TEST_F(OcapTest, UsageAndSetupErrors) {
  Xvfb x(64, 64);
  setenv("PULSE_SERVER", "unix:/nonexistent/d2e-no-pulse", 1);  // no audio server, even on a desktop
  const std::string log = (dir_ / "log.txt").string();
  auto p = spawn({kOcap, (dir_ / "a").string(), "--display", x.display(), "--region", "10x10", "--monitor", "0"}, log);
  EXPECT_EQ(p.wait_exit(10), 2) << slurp(log);
  p = spawn({kOcap, (dir_ / "a").string(), "--display", x.display(), "--region", "100x100+0+0", "--no-audio"}, log);
  EXPECT_EQ(p.wait_exit(10), 1);
  EXPECT_NE(slurp(log).find("outside"), std::string::npos) << slurp(log);
  EXPECT_FALSE(fs::exists(dir_ / "a.events.jsonl")) << "a failed setup leaves no files behind";
  EXPECT_FALSE(fs::exists(dir_ / "a.mkv"));
  p = spawn({kOcap, (dir_ / "b").string(), "--display", x.display(), "--stop-after", "0.5", "--fps", "10", "--encoder", "libx264"}, log);
  EXPECT_EQ(p.wait_exit(20), 0) << slurp(log);
  const std::string out = slurp(log);
  // no audio server here: said once, recording goes on
  const auto first = out.find("recording without audio");
  EXPECT_NE(first, std::string::npos) << out;
  EXPECT_EQ(out.find("recording without audio", first + 1), std::string::npos) << out;
  // existing output is not overwritten without --overwrite
  p = spawn({kOcap, (dir_ / "b").string(), "--display", x.display(), "--stop-after", "0.2"}, log);
  EXPECT_EQ(p.wait_exit(10), 1);
  EXPECT_NE(slurp(log).find("already exists"), std::string::npos) << slurp(log);
}

TEST_F(OcapTest, FullDiskStopsCleanlyWithWhatWasWrittenValid) {
  Xvfb x(320, 240);
  const std::string log = (dir_ / "log.txt").string();
  auto p = spawn({kOcap, (dir_ / "full").string(), "--display", x.display(), "--fps", "30", "--encoder",
                  "libx264", "--no-audio", "-q", "--stop-after", "15"},
                 log, 48 * 1024);
  ASSERT_EQ(p.wait_exit(30), 1) << slurp(log);
  const std::string out = slurp(log);
  EXPECT_NE(out.find("recording stopped early"), std::string::npos) << out;
  auto v = probe_mkv((dir_ / "full.mkv").string());
  ASSERT_TRUE(v.opened) << v.error;
  EXPECT_GT(v.decoded_frames, 0);
  EXPECT_EQ(v.decoded_frames, static_cast<int>(v.video_pts_ns.size()));
  auto ev = read_events((dir_ / "full.events.jsonl").string());
  EXPECT_LE(ev.bad_lines, 1);
  EXPECT_FALSE(ev.events.empty());
}

TEST_F(OcapTest, XServerGoingAwayStopsCleanly) {
  auto x = std::make_unique<Xvfb>(320, 240);
  const std::string log = (dir_ / "log.txt").string();
  auto p = spawn({kOcap, (dir_ / "gone").string(), "--display", x->display(), "--fps", "20", "--encoder", "libx264",
                  "--no-audio", "-q"},
                 log);
  std::this_thread::sleep_for(std::chrono::milliseconds(1500));
  x->stop();
  ASSERT_EQ(p.wait_exit(20), 1) << slurp(log);
  EXPECT_NE(slurp(log).find("lost the connection to the X display"), std::string::npos) << slurp(log);
  auto v = probe_mkv((dir_ / "gone.mkv").string());
  ASSERT_TRUE(v.opened) << v.error;
  EXPECT_GE(v.decoded_frames, 10);
  auto ev = read_events((dir_ / "gone.events.jsonl").string());
  EXPECT_EQ(ev.bad_lines, 0);
  EXPECT_TRUE(ev.metadata.count("video_stats")) << "the end metadata was written";
}
