// The ocap program end to end under Xvfb: NAME.mcap (read back with the owa reader) agrees with
// NAME.mkv and with what xdotool did; clean stop on SIGTERM; kill -9 loses at most about a second
// (`owl mcap recover` restores the file, the .mkv stays decodable); full disk and a vanishing X
// server stop cleanly.
// gtest before any X11 header: Xlib defines a Bool macro that gtest's Bool() would clash with.
// clang-format off
#include <gtest/gtest.h>
// clang-format on

#include "mkv_probe.hpp"
#include "owa/media_video.hpp"
#include "owa/screen.hpp"
#include "owamcap_read.hpp"
#include "xvfb.hpp"

#include <nlohmann/json.hpp>
#include <sys/prctl.h>
#include <sys/resource.h>
#include <sys/wait.h>

#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <set>
#include <signal.h>
#include <thread>
#include <unistd.h>

using namespace d2e;

using d2e::testing::probe_mkv;
using d2e::testing::read_owamcap;
using d2e::testing::Xvfb;
namespace fs = std::filesystem;

namespace {

const std::string kOcap = D2E_BINARY_DIR "/apps/ocap/ocap";
const std::string kOwl = D2E_BINARY_DIR "/apps/owl/owl";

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
      struct rlimit rl {
        static_cast<rlim_t>(file_size_limit), static_cast<rlim_t>(file_size_limit)
      };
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

struct Run {
  int rc = -1;
  std::string out;
};
Run run(const std::string& cmd) {
  Run r;
  FILE* p = popen((cmd + " 2>&1").c_str(), "r");
  if (!p) return r;
  char buf[4096];
  size_t n;
  while ((n = fread(buf, 1, sizeof buf, p)) > 0) r.out.append(buf, n);
  const int st = pclose(p);
  r.rc = WIFEXITED(st) ? WEXITSTATUS(st) : -1;
  return r;
}

int64_t now_ns() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::system_clock::now().time_since_epoch())
      .count();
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

TEST_F(OcapTest, SigtermStopsCleanlyAndMcapMatchesInputAndVideo) {
  Xvfb x(320, 240);
  const std::string log = (dir_ / "log.txt").string();
  auto p = spawn({kOcap, (dir_ / "rec.mcap").string(), "--display", x.display(), "--fps", "20", "--encoder", "libx264",
                  "--no-audio"},
                 log);
  std::this_thread::sleep_for(std::chrono::milliseconds(1200));
  // one key of each group, relative motion, each button, each wheel direction
  ASSERT_EQ(x.run("xdotool mousemove 100 80"), 0);
  ASSERT_EQ(x.run("xdotool key --delay 20 b 7 F5 Left comma Home KP_Add Shift_R space"), 0);
  ASSERT_EQ(x.run("xdotool mousemove_relative -- 7 -3"), 0);
  ASSERT_EQ(x.run("xdotool click 1 click 3 click 2 click 4 click 5 click 6 click 7"), 0);
  std::this_thread::sleep_for(std::chrono::milliseconds(600));
  kill(p.pid, SIGTERM);
  ASSERT_EQ(p.wait_exit(20), 0) << slurp(log);
  EXPECT_NE(slurp(log).find("stopping (SIGTERM)"), std::string::npos) << slurp(log);

  const std::string mcap = (dir_ / "rec.mcap").string();
  const auto f = read_owamcap(mcap);
  EXPECT_EQ(f.profile, "owa");
  EXPECT_TRUE(f.has_summary) << "closed cleanly";
  for (const char* m : {"keyboard_repeat_timing", "pointer_ballistics_config", "video_stats", "x11_pointer_control"})
    EXPECT_TRUE(f.metadata.count(m)) << m;
  auto md = f.metadata;
  EXPECT_EQ(md["keyboard_repeat_timing"]["keyboard_delay"], "2");   // Xvfb: 660 ms
  EXPECT_EQ(md["keyboard_repeat_timing"]["keyboard_speed"], "25");  // Xvfb: 25/s
  EXPECT_EQ(md["video_stats"]["dropped_frames"], "0");
  EXPECT_EQ(md["pointer_ballistics_config"]["MouseSpeed"], "1");  // Xvfb: acceleration 2/1
  EXPECT_EQ(owa::PointerBallisticsConfig::from_metadata(md["pointer_ballistics_config"]).mouse_threshold1,
            std::stoi(md["x11_pointer_control"]["threshold"]));

  std::set<std::string> topics;
  uint64_t last_log = 0;
  for (const auto& m : f.messages) {
    topics.insert(m.topic);
    EXPECT_GE(m.log_time, last_log) << "log times in order";
    last_log = m.log_time;
  }
  for (const char* t : {"screen", "keyboard", "mouse", "mouse/raw", "keyboard/state", "mouse/state", "window"})
    EXPECT_TRUE(topics.count(t)) << t;

  // keyboard: the press/release VKs of each key group, in order
  std::vector<int64_t> pressed;
  for (const auto& k : f.all<owa::KeyboardEvent>("keyboard"))
    if (k.event_type == owa::KeyEventType::Press) pressed.push_back(k.vk);
  const std::vector<int64_t> want_vks = {'B', '7', 0x74, 0x25, 0xBC, 0x24, 0x6B, 0xA1, 0x20};
  std::vector<int64_t> got;  // xdotool's own modifier presses around Shift_R are real events: skip
  for (auto vk : pressed)
    if (vk != 0xA0 && vk != 0xA2 && vk != 0xA4) got.push_back(vk);
  EXPECT_EQ(got, want_vks);

  // mouse/raw: the relative motion, the button flags, the wheel in units of 120
  std::vector<int64_t> flags, data;
  bool saw_delta = false;
  for (const auto& r : f.all<owa::RawMouseEvent>("mouse/raw")) {
    EXPECT_TRUE(r.is_relative());
    if (r.dx() == 7 && r.dy() == -3) saw_delta = true;
    if (r.button_flags != 0) {
      flags.push_back(r.button_flags);
      data.push_back(r.button_data);
    }
  }
  EXPECT_TRUE(saw_delta);
  using namespace owa::raw_mouse;
  EXPECT_EQ(flags, (std::vector<int64_t>{kLeftDown, kLeftUp, kRightDown, kRightUp, kMiddleDown, kMiddleUp, kWheel,
                                         kWheel, kHWheel, kHWheel}));
  EXPECT_EQ(data, (std::vector<int64_t>{0, 0, 0, 0, 0, 0, 120, 65416, 65416, 120}));
  // mouse: clicks with button names, scrolls with notches
  std::vector<std::string> clicks;
  std::vector<std::pair<int64_t, int64_t>> scrolls;
  for (const auto& m : f.all<owa::MouseEvent>("mouse")) {
    if (m.event_type == owa::MouseEventType::Click)
      clicks.push_back(std::string(owa::to_string(*m.button)) + (*m.pressed ? "+" : "-"));
    if (m.event_type == owa::MouseEventType::Scroll) {
      scrolls.emplace_back(*m.dx, *m.dy);
      EXPECT_EQ(m.x, 107);
      EXPECT_EQ(m.y, 77);
    }
  }
  EXPECT_EQ(clicks, (std::vector<std::string>{"left+", "left-", "right+", "right-", "middle+", "middle-"}));
  EXPECT_EQ(scrolls, (std::vector<std::pair<int64_t, int64_t>>{{0, 1}, {0, -1}, {-1, 0}, {1, 0}}));

  // screen: pts_ns is the container timestamp of a frame, and each MediaRef resolves to it
  std::vector<int64_t> pts;
  owa::install_media_video_decoder();
  for (auto sc : f.all<owa::ScreenCaptured>("screen")) {
    ASSERT_TRUE(sc.media_ref && sc.media_ref->pts_ns);
    EXPECT_EQ(sc.media_ref->uri, "rec.mkv");
    EXPECT_TRUE(sc.source_shape == (owa::Shape{320, 240}));
    EXPECT_TRUE(sc.shape == (owa::Shape{320, 240}));
    EXPECT_GT(*sc.utc_ns, 0);
    pts.push_back(*sc.media_ref->pts_ns);
    owa::Image img = owa::load_frame(sc, mcap);
    EXPECT_EQ(img.width, 320);
    EXPECT_EQ(img.height, 240);
  }
  auto v = probe_mkv((dir_ / "rec.mkv").string());
  ASSERT_TRUE(v.opened) << v.error;
  EXPECT_EQ(v.video_pts_ns, pts);
  EXPECT_EQ(v.decoded_frames, static_cast<int>(pts.size()));
  EXPECT_GE(pts.size(), 20u);
  EXPECT_FALSE(v.subtitles.empty());

  // the OWA-aware tools open it
  auto info = run(kOwl + " mcap info " + mcap);
  EXPECT_EQ(info.rc, 0) << info.out;
  for (const char* t : {"owa", "desktop/ScreenCaptured", "mouse/raw", "keyboard/state"})
    EXPECT_NE(info.out.find(t), std::string::npos) << t << "\n" << info.out;
  auto doctor = run(kOwl + " mcap doctor " + mcap);
  EXPECT_EQ(doctor.rc, 0) << doctor.out;
}

TEST_F(OcapTest, Kill9LosesAtMostASecondAndRecovers) {
  Xvfb x(320, 240);
  const std::string log = (dir_ / "log.txt").string();
  auto p = spawn({kOcap, (dir_ / "crash").string(), "--display", x.display(), "--fps", "20", "--encoder", "libx264",
                  "--no-audio", "-q"},
                 log);
  std::this_thread::sleep_for(std::chrono::milliseconds(1200));
  // a letter every ~100 ms, with the time xdotool had delivered it
  std::vector<std::pair<int64_t, int64_t>> sent;  // (time, vk)
  const auto until = std::chrono::steady_clock::now() + std::chrono::milliseconds(2600);
  for (int i = 0; std::chrono::steady_clock::now() < until; ++i) {
    const char c = static_cast<char>('a' + i % 26);
    ASSERT_EQ(x.run(std::string("xdotool key ") + c), 0);
    sent.emplace_back(now_ns(), 'A' + i % 26);
    std::this_thread::sleep_for(std::chrono::milliseconds(60));
  }
  const int64_t kill_ns = now_ns();
  kill(p.pid, SIGKILL);
  p.wait_exit(5);

  auto v = probe_mkv((dir_ / "crash.mkv").string());
  ASSERT_TRUE(v.opened) << v.error << "\n" << slurp(log);
  // clusters close every second: at most ~1 s of the ~3.8 s is lost
  ASSERT_FALSE(v.video_pts_ns.empty());
  EXPECT_GE(v.video_pts_ns.back(), 2'000'000'000) << v.video_pts_ns.size() << " packets";
  EXPECT_EQ(v.decoded_frames, static_cast<int>(v.video_pts_ns.size()));

  const std::string fixed = (dir_ / "fixed.mcap").string();
  auto rec = run(kOwl + " mcap recover " + (dir_ / "crash.mcap").string() + " " + fixed);
  ASSERT_EQ(rec.rc, 0) << rec.out;
  auto doctor = run(kOwl + " mcap doctor " + fixed);
  EXPECT_EQ(doctor.rc, 0) << doctor.out;
  const auto f = read_owamcap(fixed);
  EXPECT_TRUE(f.has_summary);
  EXPECT_TRUE(f.metadata.count("keyboard_repeat_timing"));
  // every key delivered more than ~1 s before the kill is there, in order
  std::vector<int64_t> presses;
  for (const auto& k : f.all<owa::KeyboardEvent>("keyboard"))
    if (k.event_type == owa::KeyEventType::Press) presses.push_back(k.vk);
  size_t must = 0;
  for (const auto& [t, vk] : sent)
    if (t < kill_ns - 1'100'000'000) ++must;
  ASSERT_GE(must, 10u);
  ASSERT_GE(presses.size(), must) << "lost more than ~1 s before the kill";
  for (size_t i = 0; i < presses.size() && i < sent.size(); ++i) EXPECT_EQ(presses[i], sent[i].second) << i;
  // screen messages up to ~1 s before the kill are there too
  uint64_t last_screen = 0;
  for (const auto& m : f.messages)
    if (m.topic == "screen") last_screen = std::max(last_screen, m.log_time);
  EXPECT_GE(static_cast<int64_t>(last_screen), kill_ns - 1'100'000'000);

  // The unfinished .mkv has no duration in its header: probe reports the real one (its last
  // packet), and the screen messages that point past the video's last frame (written after the
  // last cluster reached the disk) count as out of range in `owl data events`.
  auto probe = run(kOwl + " video probe --json " + (dir_ / "crash.mkv").string() + " 2>/dev/null");
  ASSERT_EQ(probe.rc, 0) << probe.out;
  const auto pj = nlohmann::json::parse(probe.out);
  EXPECT_NEAR(pj["duration_s"].get<double>(), v.video_pts_ns.back() / 1e9 + 0.05, 0.06) << probe.out;
  const int64_t end_ns = std::llround(pj["duration_s"].get<double>() * 1e9);  // the video starts at pts 0
  size_t past_end = 0;
  for (const auto& sc : f.all<owa::ScreenCaptured>("screen"))
    if (*sc.media_ref->pts_ns >= end_ns) ++past_end;
  auto ev = run(kOwl + " data events " + fixed + " -o " + (dir_ / "ev").string() +
                " --on-bad skip --intervals all -j 1 2>/dev/null");
  ASSERT_EQ(ev.rc, 0) << ev.out;
  EXPECT_NE(ev.out.find("out of range " + std::to_string(past_end) + ","), std::string::npos)
      << past_end << " screen messages past the last frame\n"
      << ev.out;
}

TEST_F(OcapTest, CtrlCClosesTheMcapWithEverythingInIt) {
  Xvfb x(160, 120);
  const std::string log = (dir_ / "log.txt").string();
  auto p = spawn({kOcap, (dir_ / "int").string(), "--display", x.display(), "--fps", "10", "--encoder", "libx264",
                  "--no-audio", "-q"},
                 log);
  std::this_thread::sleep_for(std::chrono::milliseconds(1000));
  ASSERT_EQ(x.run("xdotool key --delay 10 x y z"), 0);
  std::this_thread::sleep_for(std::chrono::milliseconds(150));
  kill(p.pid, SIGINT);  // right after the keys: they must still be written
  ASSERT_EQ(p.wait_exit(20), 0) << slurp(log);
  EXPECT_NE(slurp(log).find("stopping (Ctrl-C)"), std::string::npos) << slurp(log);
  const auto f = read_owamcap((dir_ / "int.mcap").string());
  EXPECT_TRUE(f.has_summary);
  std::vector<int64_t> vks;
  for (const auto& k : f.all<owa::KeyboardEvent>("keyboard")) vks.push_back(k.vk);
  EXPECT_EQ(vks, (std::vector<int64_t>{'X', 'X', 'Y', 'Y', 'Z', 'Z'}));
  EXPECT_TRUE(f.metadata.count("video_stats"));
  auto v = probe_mkv((dir_ / "int.mkv").string());
  ASSERT_TRUE(v.opened) << v.error;
  EXPECT_EQ(v.video_pts_ns.size(), f.all<owa::ScreenCaptured>("screen").size());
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
  EXPECT_FALSE(fs::exists(dir_ / "a.mcap")) << "a failed setup leaves no files behind";
  EXPECT_FALSE(fs::exists(dir_ / "a.mkv"));
  p = spawn({kOcap, (dir_ / "b").string(), "--display", x.display(), "--stop-after", "0.5", "--fps", "10", "--encoder",
             "libx264"},
            log);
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
  // A 16 KiB file size limit, and after 1.5 s a flood of mouse motion: the .mcap reaches the
  // limit, long before the .mkv of a still screen does.
  Xvfb x(320, 240);
  const std::string log = (dir_ / "log.txt").string();
  auto p = spawn({kOcap, (dir_ / "full").string(), "--display", x.display(), "--fps", "30", "--encoder", "libx264",
                  "--no-audio", "-q", "--stop-after", "15"},
                 log, 16 * 1024);
  std::this_thread::sleep_for(std::chrono::milliseconds(1500));  // the first chunk is on disk
  x.run(
      "sh -c 'for i in $(seq 1500); do echo \"mousemove_relative -- 5 1\"; echo \"mousemove_relative -- -5 -1\"; "
      "done | xdotool - >/dev/null 2>&1' &");
  ASSERT_EQ(p.wait_exit(30), 1) << slurp(log);
  const std::string out = slurp(log);
  EXPECT_NE(out.find("recording stopped early: writing events"), std::string::npos) << out;
  EXPECT_NE(out.find("owl mcap recover"), std::string::npos) << out;
  // the video is finalised and decodable
  auto v = probe_mkv((dir_ / "full.mkv").string());
  ASSERT_TRUE(v.opened) << v.error;
  EXPECT_GT(v.decoded_frames, 0);
  EXPECT_EQ(v.decoded_frames, static_cast<int>(v.video_pts_ns.size()));
  // every chunk that reached the disk is valid: recover keeps them all
  const std::string fixed = (dir_ / "fixed.mcap").string();
  auto rec = run(kOwl + " mcap recover " + (dir_ / "full.mcap").string() + " " + fixed);
  ASSERT_EQ(rec.rc, 0) << rec.out;
  EXPECT_EQ(run(kOwl + " mcap doctor " + fixed).rc, 0);
  const auto f = read_owamcap(fixed);
  const auto screens = f.all<owa::ScreenCaptured>("screen");
  ASSERT_GE(screens.size(), 15u) << "at least the first half second";
  std::set<int64_t> video(v.video_pts_ns.begin(), v.video_pts_ns.end());
  for (const auto& sc : screens) EXPECT_TRUE(video.count(*sc.media_ref->pts_ns)) << *sc.media_ref->pts_ns;
  EXPECT_TRUE(f.metadata.count("keyboard_repeat_timing"));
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
  const auto f = read_owamcap((dir_ / "gone.mcap").string());
  EXPECT_TRUE(f.has_summary);
  EXPECT_TRUE(f.metadata.count("video_stats")) << "the end metadata was written";
}

// One exit-code contract (0 ok, 1 bad input or failure, 2 bad usage): every usage error is 2,
// CLI11's own codes included (106 no NAME, 109 unknown flag, 105 out of range, 114 repeated).
TEST_F(OcapTest, EveryUsageErrorExits2) {
  const std::string n = (dir_ / "u").string(), log = (dir_ / "log.txt").string();
  const std::vector<std::vector<std::string>> usage = {
      {},
      {n, "--no-such-flag"},
      {n, "--fps", "0"},
      {n, "--fps", "nan"},
      {n, "--crf", "99"},
      {n, "--monitor", "-1"},
      {n, "--display", ":1", "--display", ":2"},
      {n, "--region", "abc"},
      {n, "--stop-after", "0"},
      {n, "--stop-after", "-1"},
      {n, "--start-after", "nan"},
  };
  for (const auto& args : usage) {
    std::vector<std::string> full{kOcap};
    full.insert(full.end(), args.begin(), args.end());
    std::string shown;
    for (const auto& a : args) shown += a + " ";
    auto p = spawn(full, log);
    EXPECT_EQ(p.wait_exit(10), 2) << shown << "\n" << slurp(log);
  }
  EXPECT_FALSE(fs::exists(dir_ / "u.mcap"));
}

TEST_F(OcapTest, SighupAndSigquitFinishTheRecordingLikeSigterm) {
  Xvfb x(160, 120);
  const std::string log = (dir_ / "log.txt").string();
  for (int sig : {SIGHUP, SIGQUIT}) {
    const std::string name = sig == SIGHUP ? "hup" : "quit";
    auto p = spawn({kOcap, (dir_ / name).string(), "--display", x.display(), "--fps", "10", "--encoder", "libx264",
                    "--no-audio", "-q"},
                   log);
    std::this_thread::sleep_for(std::chrono::milliseconds(1200));
    ASSERT_EQ(x.run("xdotool key --delay 10 q"), 0);
    std::this_thread::sleep_for(std::chrono::milliseconds(150));
    kill(p.pid, sig);
    ASSERT_EQ(p.wait_exit(20), 0) << name << ": " << slurp(log);
    EXPECT_NE(slurp(log).find(sig == SIGHUP ? "stopping (SIGHUP)" : "stopping (SIGQUIT)"), std::string::npos)
        << slurp(log);
    const auto f = read_owamcap((dir_ / (name + ".mcap")).string());
    EXPECT_TRUE(f.has_summary) << name;
    EXPECT_TRUE(f.metadata.count("video_stats")) << name;
    EXPECT_EQ(f.all<owa::KeyboardEvent>("keyboard").size(), 2u) << name;
    auto v = probe_mkv((dir_ / (name + ".mkv")).string());
    ASSERT_TRUE(v.opened) << v.error;
    EXPECT_EQ(v.video_pts_ns.size(), f.all<owa::ScreenCaptured>("screen").size());
  }
}

TEST_F(OcapTest, SecondOcapOnTheSameNameRefusesAndSymlinksAreRefused) {
  Xvfb x(160, 120);
  const std::string log = (dir_ / "log.txt").string(), log2 = (dir_ / "log2.txt").string();
  const std::string name = (dir_ / "same").string();
  auto first = spawn(
      {kOcap, name, "--display", x.display(), "--fps", "10", "--encoder", "libx264", "--no-audio", "-q", "-y"}, log);
  std::this_thread::sleep_for(std::chrono::milliseconds(1200));
  auto second = spawn({kOcap, name, "--display", x.display(), "--fps", "10", "--encoder", "libx264", "--no-audio", "-q",
                       "-y", "--stop-after", "1"},
                      log2);
  EXPECT_EQ(second.wait_exit(20), 1) << slurp(log2);
  EXPECT_NE(slurp(log2).find("being written by another ocap"), std::string::npos) << slurp(log2);
  ASSERT_EQ(x.run("xdotool key --delay 10 w"), 0);
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  kill(first.pid, SIGTERM);
  ASSERT_EQ(first.wait_exit(20), 0) << slurp(log);
  // the first recording is whole: its summary, its key and frames from its first second
  const auto f = read_owamcap(name + ".mcap");
  EXPECT_TRUE(f.has_summary);
  EXPECT_EQ(f.all<owa::KeyboardEvent>("keyboard").size(), 2u);
  const auto screens = f.all<owa::ScreenCaptured>("screen");
  ASSERT_GE(screens.size(), 10u);
  auto v = probe_mkv(name + ".mkv");
  ASSERT_TRUE(v.opened) << v.error;
  EXPECT_EQ(v.video_pts_ns.size(), screens.size());

  // NAME.mcap a symlink: refused (even with -y), the target untouched; --follow-symlinks writes through
  { std::ofstream(dir_ / "target.bin") << "keep me"; }
  fs::create_symlink(dir_ / "target.bin", dir_ / "link.mcap");
  auto p = spawn(
      {kOcap, (dir_ / "link").string(), "--display", x.display(), "--no-video", "-q", "-y", "--stop-after", "0.3"},
      log2);
  EXPECT_EQ(p.wait_exit(20), 1) << slurp(log2);
  EXPECT_NE(slurp(log2).find("symbolic link"), std::string::npos) << slurp(log2);
  EXPECT_EQ(slurp((dir_ / "target.bin").string()), "keep me");
  p = spawn({kOcap, (dir_ / "link").string(), "--display", x.display(), "--no-video", "-q", "-y", "--stop-after", "0.3",
             "--follow-symlinks"},
            log2);
  EXPECT_EQ(p.wait_exit(20), 0) << slurp(log2);
  EXPECT_TRUE(read_owamcap((dir_ / "target.bin").string()).has_summary);
}

// --window-name: when the followed window goes away, the video stops (no frame of what lies
// where it was), ocap warns and says so in the metadata; the recording stays valid.
TEST_F(OcapTest, FollowedWindowClosedStopsTheVideo) {
  Xvfb x(320, 240);
  const std::string log = (dir_ / "log.txt").string();
  pid_t win = fork();
  if (win == 0) {
    prctl(PR_SET_PDEATHSIG, SIGKILL);
    setenv("DISPLAY", x.display().c_str(), 1);
    freopen("/dev/null", "w", stderr);
    execlp("xmessage", "xmessage", "-title", "follow-me", "-geometry", "120x80+30+20", "hello", nullptr);
    _exit(127);
  }
  bool mapped = false;
  for (int i = 0; i < 100 && !mapped; ++i) {
    mapped = x.run("xdotool search --name follow-me >/dev/null 2>&1") == 0;
    if (!mapped) std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  if (!mapped) {
    kill(win, SIGKILL);
    waitpid(win, nullptr, 0);
    GTEST_SKIP() << "xmessage did not show a window";
  }
  auto p = spawn({kOcap, (dir_ / "win").string(), "--display", x.display(), "--fps", "20", "--encoder", "libx264",
                  "--no-audio", "-q", "--window-name", "follow-me", "--stop-after", "20"},
                 log);
  std::this_thread::sleep_for(std::chrono::milliseconds(1500));
  kill(win, SIGKILL);  // the window disappears
  waitpid(win, nullptr, 0);
  const auto killed = std::chrono::steady_clock::now();
  ASSERT_EQ(p.wait_exit(20), 0) << slurp(log);
  EXPECT_LT(std::chrono::steady_clock::now() - killed, std::chrono::seconds(8))
      << "stopped by itself, not by --stop-after";
  const std::string out = slurp(log);
  EXPECT_NE(out.find("warning: the followed window 'follow-me'"), std::string::npos) << out;
  EXPECT_NE(out.find("recording stopped"), std::string::npos) << out;
  const auto f = read_owamcap((dir_ / "win.mcap").string());
  EXPECT_TRUE(f.has_summary);
  ASSERT_TRUE(f.metadata.count("video_stats"));
  auto md = f.metadata.at("video_stats");
  EXPECT_EQ(md["capture_target"], "window 'follow-me'");
  EXPECT_EQ(md["target_lost"].rfind("stopped: the followed window 'follow-me'", 0), 0u) << md["target_lost"];
  auto v = probe_mkv((dir_ / "win.mkv").string());
  ASSERT_TRUE(v.opened) << v.error;
  ASSERT_FALSE(v.video_pts_ns.empty());
  EXPECT_LT(v.video_pts_ns.back(), 3'000'000'000) << "no frames long after the window was gone";
  EXPECT_EQ(v.video_pts_ns.size(), f.all<owa::ScreenCaptured>("screen").size());
}
