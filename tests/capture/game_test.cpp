// slow: a 20 s ocap recording of a real game (Freedoom demo in chocolate-doom) under Xvfb; the
// .mcap opens with `owl mcap info`, and every screen message's MediaRef resolves (owa MediaRef +
// d2e_media) to a decodable frame of the .mkv.
// gtest before any X11 header: Xlib defines a Bool macro that gtest's Bool() would clash with.
// clang-format off
#include <gtest/gtest.h>
// clang-format on

#include "mkv_probe.hpp"
#include "owa/media_video.hpp"
#include "owa/screen.hpp"
#include "owamcap_read.hpp"
#include "xvfb.hpp"

#include <sys/prctl.h>
#include <sys/wait.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <set>
#include <signal.h>
#include <thread>
#include <unistd.h>

using namespace d2e;

using d2e::testing::probe_mkv;
using d2e::testing::Xvfb;
namespace fs = std::filesystem;

namespace {
pid_t spawn(std::vector<std::string> args, const std::string& display, const std::string& cwd) {
  pid_t pid = fork();
  if (pid == 0) {
    prctl(PR_SET_PDEATHSIG, SIGKILL);
    setenv("DISPLAY", display.c_str(), 1);
    setenv("SDL_AUDIODRIVER", "dummy", 1);
    setenv("HOME", cwd.c_str(), 1);
    if (chdir(cwd.c_str()) != 0) _exit(126);
    freopen("/dev/null", "w", stdout);
    freopen((cwd + "/" + fs::path(args[0]).filename().string() + ".log").c_str(), "w", stderr);
    std::vector<char*> argv;
    for (auto& a : args) argv.push_back(a.data());
    argv.push_back(nullptr);
    execv(argv[0], argv.data());
    _exit(127);
  }
  return pid;
}
}  // namespace

TEST(GameRecording, TwentySecondsOfFreedoomEveryScreenMessageResolves) {
  const std::string doom = "/usr/games/chocolate-doom", wad = "/usr/share/games/doom/freedoom1.wad";
  if (!fs::exists(doom) || !fs::exists(wad)) GTEST_SKIP() << "needs chocolate-doom and freedoom";
  Xvfb x(640, 480);
  const fs::path dir = fs::temp_directory_path() / ("d2e_game_test_" + std::to_string(getpid()));
  fs::create_directories(dir);
  pid_t game = spawn(
      {doom, "-iwad", wad, "-nosound", "-nomusic", "-window", "-geometry", "640x480", "-playdemo", "demo1"},
      x.display(), dir.string());
  std::this_thread::sleep_for(std::chrono::seconds(2));
  pid_t rec = spawn({D2E_BINARY_DIR "/apps/ocap/ocap", (dir / "game").string(), "--fps", "30", "--encoder", "libx264",
                     "--no-audio", "-q", "--stop-after", "20"},
                    x.display(), dir.string());
  int st = 0;
  waitpid(rec, &st, 0);
  kill(game, SIGTERM);
  waitpid(game, nullptr, 0);
  ASSERT_TRUE(WIFEXITED(st) && WEXITSTATUS(st) == 0);

  const std::string mcap = (dir / "game.mcap").string();
  FILE* info = popen((D2E_BINARY_DIR "/apps/owl/owl mcap info " + mcap + " 2>&1").c_str(), "r");
  ASSERT_NE(info, nullptr);
  std::string info_out;
  char buf[4096];
  for (size_t n; (n = fread(buf, 1, sizeof buf, info)) > 0;) info_out.append(buf, n);
  EXPECT_EQ(pclose(info), 0) << info_out;
  EXPECT_NE(info_out.find("desktop/ScreenCaptured"), std::string::npos) << info_out;

  const auto f = d2e::testing::read_owamcap(mcap);
  EXPECT_TRUE(f.has_summary);
  EXPECT_TRUE(f.metadata.at("video_stats").count("dropped_frames")) << "drops are counted";
  owa::install_media_video_decoder();
  std::vector<int64_t> pts;
  for (auto sc : f.all<owa::ScreenCaptured>("screen")) {
    EXPECT_EQ(sc.media_ref->uri, "game.mkv");
    pts.push_back(*sc.media_ref->pts_ns);
    owa::Image img = owa::load_frame(sc, mcap);
    EXPECT_EQ(img.width, 640);
    EXPECT_EQ(img.height, 480);
  }
  ASSERT_GE(pts.size(), 300u) << "20 s at 30 fps";
  auto v = probe_mkv((dir / "game.mkv").string());
  ASSERT_TRUE(v.opened) << v.error;
  std::set<int64_t> decoded;
  for (auto& [p, y] : v.frame_centre_y) decoded.insert(p);
  for (int64_t p : pts) EXPECT_TRUE(decoded.count(p)) << "pts_ns " << p << " has no decodable frame";
  EXPECT_EQ(decoded.size(), pts.size());
  std::set<int> lumas;
  for (auto& [p, y] : v.frame_centre_y) lumas.insert(y);
  EXPECT_GT(lumas.size(), 5u) << "the game is moving";
  fs::remove_all(dir);
}
