// A headless Chromium for the view tests: Debian's chromium started by the test and driven over
// the DevTools protocol on a pipe (--remote-debugging-pipe: JSON messages separated by NUL bytes
// on fds 3 and 4). No npm packages.
#pragma once

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <sys/wait.h>

#include <chrono>
#include <cstdlib>
#include <fcntl.h>
#include <filesystem>
#include <fstream>
#include <optional>
#include <poll.h>
#include <signal.h>
#include <string>
#include <thread>
#include <unistd.h>
#include <vector>

namespace d2e::view_test {

using BrowserClock = std::chrono::steady_clock;

inline std::string find_chromium() {
  if (const char* e = std::getenv("D2E_CHROMIUM")) return e;
  for (const char* p : {"/usr/bin/chromium", "/usr/bin/chromium-browser", "/usr/bin/google-chrome"})
    if (access(p, X_OK) == 0) return p;
  return "";
}

inline std::string base64_decode(const std::string& in) {
  auto val = [](char c) -> int {
    if (c >= 'A' && c <= 'Z') return c - 'A';
    if (c >= 'a' && c <= 'z') return c - 'a' + 26;
    if (c >= '0' && c <= '9') return c - '0' + 52;
    if (c == '+') return 62;
    if (c == '/') return 63;
    return -1;
  };
  std::string out;
  int bits = 0, acc = 0;
  for (char c : in) {
    int v = val(c);
    if (v < 0) continue;
    acc = (acc << 6) | v;
    bits += 6;
    if (bits >= 8) {
      bits -= 8;
      out.push_back(static_cast<char>((acc >> bits) & 0xFF));
    }
  }
  return out;
}

// Chromium with the DevTools protocol on a pipe, one page attached.
class Browser {
 public:
  explicit Browser(const std::string& exe, const std::filesystem::path& profile) {
    int to_browser[2], from_browser[2];
    if (pipe(to_browser) != 0 || pipe(from_browser) != 0) throw std::runtime_error("pipe");
    pid_ = fork();
    if (pid_ == 0) {
      // child: fd 3 = what it reads, fd 4 = what it writes
      dup2(to_browser[0], 3);
      dup2(from_browser[1], 4);
      for (int fd = 5; fd < 1024; ++fd) close(fd);
      int devnull = open("/dev/null", O_WRONLY);
      dup2(devnull, 1);
      dup2(devnull, 2);
      const std::string prof = "--user-data-dir=" + profile.string();
      execl(exe.c_str(), exe.c_str(), "--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
            "--remote-debugging-pipe", "--no-first-run", "--no-default-browser-check", "--mute-audio",
            "--autoplay-policy=no-user-gesture-required", "--window-size=1400,1000", prof.c_str(), "about:blank",
            static_cast<char*>(nullptr));
      _exit(127);
    }
    close(to_browser[0]);
    close(from_browser[1]);
    out_ = to_browser[1];
    in_ = from_browser[0];
    signal(SIGPIPE, SIG_IGN);
    nlohmann::json targets = call("Target.getTargets", {}, "");
    std::string target;
    for (auto& t : targets["targetInfos"])
      if (t["type"] == "page") target = t["targetId"];
    if (target.empty()) target = call("Target.createTarget", {{"url", "about:blank"}}, "")["targetId"];
    session_ = call("Target.attachToTarget", {{"targetId", target}, {"flatten", true}}, "")["sessionId"];
    call("Runtime.enable");
    call("Log.enable");
    call("Page.enable");
  }
  ~Browser() {
    if (pid_ > 0) {
      try {
        send("Browser.close", {}, "");
      } catch (...) {
      }
      for (int i = 0; i < 50; ++i) {
        if (waitpid(pid_, nullptr, WNOHANG) == pid_) {
          pid_ = -1;
          break;
        }
        std::this_thread::sleep_for(std::chrono::milliseconds(100));
      }
      if (pid_ > 0) {
        kill(pid_, SIGKILL);
        waitpid(pid_, nullptr, 0);
      }
    }
    close(in_);
    close(out_);
  }

  // One command; waits for its answer (events meanwhile are kept). Throws on a protocol error.
  nlohmann::json call(const std::string& method, nlohmann::json params = nlohmann::json::object(),
                      std::optional<std::string> session = {}, double timeout_s = 30) {
    int id = send(method, std::move(params), session ? *session : session_);
    auto deadline = BrowserClock::now() + std::chrono::milliseconds(static_cast<int>(timeout_s * 1000));
    for (;;) {
      nlohmann::json m = read_message(deadline);
      if (m.is_null()) throw std::runtime_error("no answer to " + method);
      if (m.contains("id") && m["id"] == id) {
        if (m.contains("error")) throw std::runtime_error(method + ": " + m["error"].dump());
        return m["result"];
      }
      on_event(m);
    }
  }

  // The value of a JavaScript expression (promises awaited).
  nlohmann::json eval(const std::string& expr) {
    nlohmann::json r = call("Runtime.evaluate",
                            {{"expression", expr}, {"awaitPromise", true}, {"returnByValue", true}});
    if (r.contains("exceptionDetails")) throw std::runtime_error("JS: " + expr + ": " + r["exceptionDetails"].dump());
    return r["result"].value("value", nlohmann::json());
  }

  // Polls expr until it is true; false on timeout.
  bool wait_for(const std::string& expr, double timeout_s = 20) {
    auto end = BrowserClock::now() + std::chrono::milliseconds(static_cast<int>(timeout_s * 1000));
    while (BrowserClock::now() < end) {
      try {
        if (eval("!!(" + expr + ")") == true) return true;
      } catch (const std::runtime_error&) {  // the page is not there yet
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
    return false;
  }

  void navigate(const std::string& url) { call("Page.navigate", {{"url", url}}); }

  std::vector<std::string> errors;  // console errors, uncaught exceptions, failed loads

 private:
  int send(const std::string& method, nlohmann::json params, const std::string& session) {
    nlohmann::json m = {{"id", ++next_id_}, {"method", method}, {"params", std::move(params)}};
    if (!session.empty()) m["sessionId"] = session;
    std::string s = m.dump();
    s.push_back('\0');
    size_t off = 0;
    while (off < s.size()) {
      ssize_t n = write(out_, s.data() + off, s.size() - off);
      if (n <= 0) throw std::runtime_error("browser pipe closed");
      off += static_cast<size_t>(n);
    }
    return next_id_;
  }
  nlohmann::json read_message(BrowserClock::time_point deadline) {
    for (;;) {
      size_t z = buf_.find('\0');
      if (z != std::string::npos) {
        nlohmann::json m = nlohmann::json::parse(buf_.substr(0, z));
        buf_.erase(0, z + 1);
        return m;
      }
      int ms = static_cast<int>(
          std::chrono::duration_cast<std::chrono::milliseconds>(deadline - BrowserClock::now()).count());
      if (ms <= 0) return nullptr;
      pollfd p{in_, POLLIN, 0};
      if (poll(&p, 1, ms) <= 0) return nullptr;
      char tmp[65536];
      ssize_t n = read(in_, tmp, sizeof tmp);
      if (n <= 0) return nullptr;
      buf_.append(tmp, static_cast<size_t>(n));
    }
  }
  void on_event(const nlohmann::json& m) {
    const std::string method = m.value("method", "");
    const nlohmann::json& p = m.contains("params") ? m["params"] : nlohmann::json::object();
    if (method == "Runtime.exceptionThrown") errors.push_back("exception: " + p["exceptionDetails"].dump());
    if (method == "Runtime.consoleAPICalled" && p.value("type", "") == "error")
      errors.push_back("console: " + p["args"].dump());
    if (method == "Log.entryAdded" && p["entry"].value("level", "") == "error")
      errors.push_back("log: " + p["entry"].value("text", "") + " " + p["entry"].value("url", ""));
  }
  pid_t pid_ = -1;
  int in_ = -1, out_ = -1;
  int next_id_ = 0;
  std::string buf_, session_;
};

// Skips the test when no Chromium is installed.
class ViewBrowser : public ::testing::Test {
 protected:
  void SetUp() override {
    exe_ = find_chromium();
    if (exe_.empty()) GTEST_SKIP() << "chromium is not installed (set D2E_CHROMIUM to a Chromium binary)";
  }
  std::string exe_;
};

// Writes a screenshot of the page as PNG.
inline void screenshot(Browser& b, const std::filesystem::path& png) {
  auto shot = b.call("Page.captureScreenshot", {{"format", "png"}});
  std::ofstream(png, std::ios::binary) << base64_decode(shot["data"].get<std::string>());
}

}  // namespace d2e::view_test
