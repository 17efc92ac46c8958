// Test helper: a private Xvfb on a free display in :80..:89, killed when the helper goes out of
// scope and, through PR_SET_PDEATHSIG, also when the test process dies.
#pragma once

#include "capture/x11.hpp"  // Xlib.h, with its None macro replaced by capture::kXNone

#include <sys/prctl.h>
#include <sys/stat.h>
#include <sys/wait.h>

#include <cerrno>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <signal.h>
#include <stdexcept>
#include <string>
#include <thread>
#include <unistd.h>

namespace d2e::testing {

class Xvfb {
 public:
  explicit Xvfb(int width = 640, int height = 480) {
    for (int n = 80; n <= 89 && pid_ <= 0; ++n) {
      if (in_use(n)) continue;
      start(n, width, height);
    }
    if (pid_ <= 0) throw std::runtime_error("could not start Xvfb on any display :80..:89");
  }
  ~Xvfb() { stop(); }
  Xvfb(const Xvfb&) = delete;
  Xvfb& operator=(const Xvfb&) = delete;

  const std::string& display() const { return name_; }

  // Runs a shell command with DISPLAY set to this server; returns its exit status.
  int run(const std::string& cmd) const {
    const std::string full = "DISPLAY=" + name_ + " " + cmd;
    const int r = std::system(full.c_str());
    return WIFEXITED(r) ? WEXITSTATUS(r) : -1;
  }

  void stop() {
    if (pid_ <= 0) return;
    kill(pid_, SIGTERM);
    for (int i = 0; i < 50; ++i) {
      if (waitpid(pid_, nullptr, WNOHANG) == pid_) {
        pid_ = -1;
        return;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    kill(pid_, SIGKILL);
    waitpid(pid_, nullptr, 0);
    pid_ = -1;
  }

 private:
  void start(int n, int w, int h) {
    const std::string disp = ":" + std::to_string(n);
    const std::string screen = std::to_string(w) + "x" + std::to_string(h) + "x24";
    pid_t pid = fork();
    if (pid < 0) return;
    if (pid == 0) {
      prctl(PR_SET_PDEATHSIG, SIGKILL);
      const char* argv[] = {"Xvfb",      disp.c_str(), "-screen",  "0",    screen.c_str(),
                            "-nolisten", "tcp",        "-noreset", nullptr};
      freopen("/dev/null", "w", stderr);
      execvp("Xvfb", const_cast<char* const*>(argv));
      _exit(127);
    }
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(10);
    while (std::chrono::steady_clock::now() < deadline) {
      if (waitpid(pid, nullptr, WNOHANG) == pid) return;  // display taken or failed: try the next
      if (Display* d = XOpenDisplay(disp.c_str())) {
        XCloseDisplay(d);
        pid_ = pid;
        name_ = disp;
        return;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    kill(pid, SIGKILL);
    waitpid(pid, nullptr, 0);
  }

  // A display is taken when its lock file names a live process (Xvfb clears stale locks itself).
  static bool in_use(int n) {
    std::FILE* f = std::fopen(("/tmp/.X" + std::to_string(n) + "-lock").c_str(), "r");
    if (!f) return false;
    long pid = 0;
    const bool read = std::fscanf(f, "%ld", &pid) == 1;
    std::fclose(f);
    return !read || pid <= 0 || kill(static_cast<pid_t>(pid), 0) == 0 || errno != ESRCH;
  }

  pid_t pid_ = -1;
  std::string name_;
};

}  // namespace d2e::testing
