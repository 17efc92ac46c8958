#include "corpus/episode.hpp"

#include "capture/owamcap_sink.hpp"
#include "capture/recording.hpp"
#include "capture/x11.hpp"

#include <fmt/format.h>
#include <netinet/in.h>
#include <nlohmann/json.hpp>
#include <sys/prctl.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/wait.h>

#include <cerrno>
#include <chrono>
#include <cstring>
#include <fcntl.h>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <set>
#include <signal.h>
#include <sstream>
#include <thread>
#include <time.h>
#include <unistd.h>

// Xlib last: it defines None, Status, ... which clash with names in the headers above.
#include <X11/Xlib.h>
#include <X11/Xutil.h>

extern char** environ;

namespace fs = std::filesystem;
using clock_type = std::chrono::steady_clock;

namespace d2e::corpus {

namespace {

void sleep_ms(int ms) { std::this_thread::sleep_for(std::chrono::milliseconds(ms)); }

double seconds_since(clock_type::time_point t) { return std::chrono::duration<double>(clock_type::now() - t).count(); }

// CPU seconds of a process (itself plus waited-for children) or of one of our threads.
double proc_cpu_s(const std::string& stat_path, bool with_children) {
  std::ifstream in(stat_path);
  std::string s((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const size_t rp = s.rfind(')');
  if (rp == std::string::npos) return 0;
  std::istringstream ss(s.substr(rp + 2));
  std::vector<std::string> f;
  for (std::string x; ss >> x;) f.push_back(x);
  // After "pid (comm) ": field 3 is state = f[0]; utime = field 14 = f[11], stime f[12], cutime f[13], cstime f[14].
  if (f.size() < 15) return 0;
  double ticks = std::stod(f[11]) + std::stod(f[12]);
  if (with_children) ticks += std::stod(f[13]) + std::stod(f[14]);
  return ticks / double(sysconf(_SC_CLK_TCK));
}

std::set<int> own_threads() {
  std::set<int> t;
  std::error_code ec;
  for (const auto& e : fs::directory_iterator("/proc/self/task", ec)) t.insert(std::atoi(e.path().filename().c_str()));
  return t;
}

std::string tail_of(const std::string& path, size_t max_bytes) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return "";
  in.seekg(0, std::ios::end);
  const auto size = static_cast<size_t>(in.tellg());
  const size_t from = size > max_bytes ? size - max_bytes : 0;
  in.seekg(static_cast<std::streamoff>(from));
  std::string s(size - from, '\0');
  in.read(s.data(), static_cast<std::streamsize>(s.size()));
  return s;
}

// A child process in its own process group, with argv/envp built before fork() (only
// async-signal-safe calls happen in the child).
class Child {
 public:
  Child() = default;
  Child(const std::vector<std::string>& argv, const std::vector<std::string>& env, const std::string& cwd,
        const std::string& log) {
    std::vector<char*> av, ev;
    for (auto& a : argv) av.push_back(const_cast<char*>(a.c_str()));
    av.push_back(nullptr);
    for (auto& e : env) ev.push_back(const_cast<char*>(e.c_str()));
    ev.push_back(nullptr);
    const int fd = open(log.c_str(), O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC, 0644);
    pid_ = fork();
    if (pid_ == 0) {
      setpgid(0, 0);
      prctl(PR_SET_PDEATHSIG, SIGKILL);
      const int devnull = open("/dev/null", O_RDONLY);
      if (devnull >= 0) dup2(devnull, 0);
      if (fd >= 0) dup2(fd, 1), dup2(fd, 2);
      if (!cwd.empty() && chdir(cwd.c_str()) != 0) _exit(126);
      execve(av[0], av.data(), ev.data());
      _exit(127);
    }
    if (fd >= 0) close(fd);
    if (pid_ > 0) setpgid(pid_, pid_);
  }
  pid_t pid() const { return pid_; }
  bool running() {
    if (pid_ <= 0 || exited_) return false;
    int st = 0;
    if (waitpid(pid_, &st, WNOHANG) == pid_) {
      exited_ = true;
      status_ = st;
    }
    return !exited_;
  }
  std::string exit_text() const {
    if (WIFSIGNALED(status_))
      return fmt::format("killed by signal {} ({})", WTERMSIG(status_), strsignal(WTERMSIG(status_)));
    return fmt::format("exited with status {}", WEXITSTATUS(status_));
  }
  double cpu_s() const { return pid_ > 0 && !exited_ ? proc_cpu_s(fmt::format("/proc/{}/stat", pid_), true) : 0; }
  // SIGTERM to the group, SIGKILL after grace_ms.
  void stop(int grace_ms = 3000) {
    if (pid_ <= 0) return;
    if (!exited_) {
      kill(-pid_, SIGTERM);
      for (int i = 0; i < grace_ms / 20 && running(); ++i) sleep_ms(20);
      if (running()) {
        kill(-pid_, SIGKILL);
        int st = 0;
        waitpid(pid_, &st, 0);
        exited_ = true;
      }
    }
    kill(-pid_, SIGKILL);  // whatever else the game left in its group
    pid_ = -1;
  }

 private:
  pid_t pid_ = -1;
  bool exited_ = false;
  int status_ = 0;
};

std::mutex g_display_mu;
std::set<int> g_displays;  // displays taken by this process

bool display_in_use(int n) {
  if (g_displays.count(n)) return true;
  if (fs::exists(fmt::format("/tmp/.X11-unix/X{}", n))) return true;
  std::FILE* f = std::fopen(fmt::format("/tmp/.X{}-lock", n).c_str(), "r");
  if (!f) return false;
  long pid = 0;
  const bool read = std::fscanf(f, "%ld", &pid) == 1;
  std::fclose(f);
  return !read || pid <= 0 || kill(static_cast<pid_t>(pid), 0) == 0 || errno != ESRCH;
}

// A private Xvfb on the first free display from :100.
class XServer {
 public:
  XServer(int w, int h, const std::string& log) {
    const std::string xvfb = find_program("Xvfb");
    if (xvfb.empty()) throw std::runtime_error("Xvfb not found: install the Debian package 'xvfb'");
    for (int attempt = 0; attempt < 20 && !ok_; ++attempt) {
      int n = -1;
      {
        std::lock_guard lk(g_display_mu);
        for (int d = 100; d < 400; ++d)
          if (!display_in_use(d)) {
            n = d;
            g_displays.insert(d);
            break;
          }
      }
      if (n < 0) throw std::runtime_error("no free X display in :100..:399");
      name_ = fmt::format(":{}", n);
      child_ = Child({xvfb, name_, "-screen", "0", fmt::format("{}x{}x24", w, h), "-nolisten", "tcp", "-noreset"},
                     {"PATH=/usr/bin:/bin"}, "", log);
      const auto t0 = clock_type::now();
      while (seconds_since(t0) < 10 && child_.running()) {
        if (Display* d = XOpenDisplay(name_.c_str())) {
          XCloseDisplay(d);
          ok_ = true;
          num_ = n;
          break;
        }
        sleep_ms(50);
      }
      if (!ok_) {
        child_.stop(500);
        std::lock_guard lk(g_display_mu);
        g_displays.erase(n);
      }
    }
    if (!ok_) throw std::runtime_error("could not start Xvfb (see " + log + ")");
  }
  ~XServer() {
    child_.stop(1000);
    std::lock_guard lk(g_display_mu);
    g_displays.erase(num_);
  }
  const std::string& name() const { return name_; }
  int number() const { return num_; }
  double cpu_s() const { return child_.cpu_s(); }

 private:
  Child child_;
  std::string name_;
  int num_ = -1;
  bool ok_ = false;
};

// Whether nothing on this machine holds `port` for UDP or TCP on any address.
bool port_free(int port) {
  for (int type : {SOCK_DGRAM, SOCK_STREAM}) {
    const int fd = socket(AF_INET, type, 0);
    if (fd < 0) return false;
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_addr.s_addr = htonl(INADDR_ANY);
    a.sin_port = htons(static_cast<uint16_t>(port));
    const bool ok = bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0;
    close(fd);
    if (!ok) return false;
  }
  return true;
}

// The {port} placeholder: a network port for a game's own local server (minetest's singleplayer server binds one;
// two episodes on the same port make the second game exit). Derived from the episode's X display, which is unique
// among running episodes, and checked free; the next free one above it otherwise.
int episode_port(int display) {
  const int base = 20000 + 16 * (display % 1000);
  for (int p = base; p < base + 16; ++p)
    if (port_free(p)) return p;
  for (int p = 40000; p < 60000; ++p)
    if (port_free(p)) return p;
  throw std::runtime_error("no free network port for the {port} placeholder");
}

// Largest viewable top-level window (the game's), or 0.
Window game_window(Display* d, int min_area) {
  Window root = DefaultRootWindow(d), r, p, *kids = nullptr;
  unsigned n = 0;
  Window best = 0;
  long best_area = 0;
  if (!XQueryTree(d, root, &r, &p, &kids, &n)) return 0;
  for (unsigned i = 0; i < n; ++i) {
    XWindowAttributes a;
    if (!XGetWindowAttributes(d, kids[i], &a) || a.map_state != IsViewable || a.c_class != InputOutput) continue;
    const long area = long(a.width) * a.height;
    if (area >= min_area && area > best_area) best = kids[i], best_area = area;
  }
  if (kids) XFree(kids);
  return best;
}

// Whether the screen shows more than one colour (sampled every 8th pixel).
bool screen_has_content(Display* d, int w, int h, uint64_t* hash) {
  XImage* img = XGetImage(d, DefaultRootWindow(d), 0, 0, static_cast<unsigned>(w), static_cast<unsigned>(h), AllPlanes,
                          ZPixmap);
  if (!img) return false;
  const unsigned long first = XGetPixel(img, 0, 0);
  bool varied = false;
  uint64_t hh = 1469598103934665603ull;
  for (int y = 0; y < h; y += 8)
    for (int x = 0; x < w; x += 8) {
      const unsigned long px = XGetPixel(img, x, y);
      if (px != first) varied = true;
      hh = (hh ^ px) * 1099511628211ull;
    }
  XDestroyImage(img);
  if (hash) *hash = hh;
  return varied;
}

}  // namespace

void preflight(const Profile& p) {
  if (find_program("Xvfb").empty()) throw ProfileError("Xvfb not found: install the Debian package 'xvfb'");
  const std::string prog = find_program(p.command[0]);
  if (prog.empty())
    throw ProfileError(fmt::format("{}: command: '{}' not found: install the Debian package '{}' (apt-get install {})",
                                   fs::path(p.file).filename().string(), p.command[0], p.package, p.package));
}

EpisodeResult run_episode(const EpisodeSpec& spec, const std::atomic<bool>& stop,
                          const std::function<void(const std::string&)>& progress) {
  const Profile& p = spec.profile;
  EpisodeResult res;
  res.id = spec.id, res.game = p.name, res.profile_hash = p.hash, res.kind = p.kind;
  res.seed = spec.seed, res.seconds = spec.seconds;
  res.dir = spec.dir;
  res.mcap = (fs::path(spec.dir) / (spec.id + ".mcap")).string();
  res.mkv = (fs::path(spec.dir) / (spec.id + ".mkv")).string();
  res.log = (fs::path(spec.dir) / "game.log").string();
  const auto t_start = clock_type::now();
  auto say = [&](const std::string& s) {
    if (progress) progress(spec.id + ": " + s);
  };
  auto fail = [&](const std::string& why) {
    if (res.status.empty() || res.status == "ok") res.status = "failed";
    if (res.error.empty()) res.error = why;
  };

  const Script script = make_script(p, spec.seed, spec.seconds);
  res.actions = script.actions.size();
  res.key_presses = script.count(Action::Type::KeyDown);
  try {
    fs::create_directories(spec.dir);
    for (const auto& f : {res.mcap, res.mkv, res.log}) fs::remove(f);
    const fs::path home = fs::absolute(fs::path(spec.dir) / "home");
    fs::remove_all(home);
    fs::create_directories(home);
    { std::ofstream(fs::path(spec.dir) / "script.txt") << script.to_text(); }

    XServer x(p.width, p.height, (fs::path(spec.dir) / "xvfb.log").string());
    res.display = x.name();
    const std::map<std::string, std::string> vars = {{"home", home.string()},
                                                     {"width", std::to_string(p.width)},
                                                     {"height", std::to_string(p.height)},
                                                     {"seed", std::to_string(spec.seed % 1000000007ull)},
                                                     {"display", x.name()},
                                                     {"port", std::to_string(episode_port(x.number()))}};
    for (const auto& [rel, content] : p.files) {
      const fs::path f = home / rel;
      fs::create_directories(f.parent_path());
      std::ofstream(f) << expand(content, vars);
    }
    std::vector<std::string> argv;
    for (const auto& a : p.command) argv.push_back(expand(a, vars));
    argv[0] = find_program(argv[0]);
    if (argv[0].empty())
      throw ProfileError(fmt::format("'{}' not found: install the Debian package '{}'", p.command[0], p.package));
    std::map<std::string, std::string> env;
    for (char** e = environ; *e; ++e) {
      const std::string kv = *e;
      const size_t eq = kv.find('=');
      if (eq != std::string::npos) env[kv.substr(0, eq)] = kv.substr(eq + 1);
    }
    env.erase("WAYLAND_DISPLAY");
    env["DISPLAY"] = x.name();
    env["HOME"] = home.string();
    env["XDG_CONFIG_HOME"] = (home / ".config").string();
    env["XDG_DATA_HOME"] = (home / ".local/share").string();
    env["XDG_CACHE_HOME"] = (home / ".cache").string();
    env["SDL_AUDIODRIVER"] = "dummy";
    env["ALSOFT_DRIVERS"] = "null";
    env["LIBGL_ALWAYS_SOFTWARE"] = "1";
    for (const auto& [k, v] : p.env) env[k] = expand(v, vars);
    std::vector<std::string> envv;
    for (const auto& [k, v] : env) envv.push_back(k + "=" + v);

    std::ofstream(res.log) << fmt::format("# d2e corpus: {} on {}: {}\n", spec.id, x.name(), fmt::join(argv, " "));
    Child game(argv, envv, home.string(), res.log);
    if (game.pid() <= 0) throw std::runtime_error("fork failed");
    struct GameGuard {
      Child& c;
      ~GameGuard() { c.stop(); }
    } game_guard{game};

    // Readiness: a window of at least a quarter of the screen, then content on the screen.
    // capture's open_display installs the process-wide X error handler that records errors
    // instead of exiting (the game's windows come and go between our requests).
    auto dpy = capture::open_display(x.name());
    Display* d = dpy.get();
    const auto t_launch = clock_type::now();
    Window win = 0;
    while (!stop && game.running() && seconds_since(t_launch) < p.ready.window_timeout_s &&
           !(win = game_window(d, p.width * p.height / 4)))
      sleep_ms(100);
    auto died = [&](const char* when) {
      return fmt::format("the game {} {}; last lines of {}:\n{}", game.exit_text(), when, res.log,
                         tail_of(res.log, 1500));
    };
    if (!game.running()) throw std::runtime_error(died("before its window appeared"));
    if (stop) {
      res.status = "interrupted";
      game.stop();
      return res;
    }
    if (!win)
      throw std::runtime_error(
          fmt::format("no game window within {} s (ready.window_timeout_s)", p.ready.window_timeout_s));
    const auto t_win = clock_type::now();
    bool content = false;
    while (!stop && game.running() && seconds_since(t_win) < p.ready.change_timeout_s &&
           !(content = screen_has_content(d, p.width, p.height, nullptr)))
      sleep_ms(200);
    if (!game.running()) throw std::runtime_error(died("while starting"));
    if (!content && p.ready.change_timeout_s > 0)
      throw std::runtime_error(
          fmt::format("the screen stayed uniform for {} s after the window appeared (ready.change_timeout_s)",
                      p.ready.change_timeout_s));
    for (int i = 0; i < static_cast<int>(p.ready.settle_s * 10) && !stop; ++i) sleep_ms(100);
    XSetInputFocus(d, win, RevertToPointerRoot, CurrentTime);
    XSync(d, False);
    say(fmt::format("ready after {:.1f} s on {}", seconds_since(t_launch), x.name()));

    Injector inj(x.name());
    play(startup_script(p), inj, stop);
    if (stop) {
      res.status = "interrupted";
      game.stop();
      return res;
    }

    // The recording, with its threads noted (CPU by component).
    capture::RecordingOptions ro;
    ro.display = x.name();
    ro.audio = false;
    ro.video_options.path = res.mkv;
    ro.video_options.uri = fs::path(res.mkv).filename().string();
    ro.video_options.fps = p.fps;
    ro.video_options.encoder = spec.encoder;
    ro.video_options.preset = spec.preset;
    static std::mutex rec_mu;
    std::unique_ptr<capture::Recording> rec;
    std::set<int> rec_threads;
    {
      std::lock_guard lk(rec_mu);
      const auto before = own_threads();
      rec = std::make_unique<capture::Recording>(ro, std::make_unique<capture::OwaMcapSink>(res.mcap));
      rec->start();
      for (int t : own_threads())
        if (!before.count(t)) rec_threads.insert(t);
    }
    const double game_cpu0 = game.cpu_s(), x_cpu0 = x.cpu_s();
    auto rec_cpu = [&] {
      double s = 0;
      for (int t : rec_threads) s += proc_cpu_s(fmt::format("/proc/self/task/{}/stat", t), false);
      return s;
    };

    std::atomic<bool> stop_player{false};
    std::atomic<size_t> injected{0};
    std::atomic<double> player_cpu{0};
    std::string player_error;
    std::thread player([&] {
      try {
        injected = play(script, inj, stop_player);
      } catch (const std::exception& e) {
        player_error = e.what();
      }
      timespec ts{};
      clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
      player_cpu = double(ts.tv_sec) + ts.tv_nsec / 1e9;
    });
    const auto t_play = clock_type::now();
    auto next_report = t_play + std::chrono::seconds(10);
    double rec_cpu_last = 0, game_cpu_total = 0;
    int restarts = 0;
    while (seconds_since(t_play) < spec.seconds + 0.3) {
      if (stop) {
        res.status = "interrupted";
        break;
      }
      if (!player_error.empty()) break;
      auto st = rec->status();
      if (st.failed) {
        fail("recording stopped: " + st.error);
        break;
      }
      if (!game.running()) {
        if (p.on_exit.action == "restart" && restarts < 5) {
          say(fmt::format("the game {}: restarting it (on_exit.action restart)", game.exit_text()));
          game = Child(argv, envv, home.string(), res.log);
          ++restarts;
        } else {
          fail(died("mid-episode"));
          break;
        }
      }
      if (clock_type::now() >= next_report) {
        next_report += std::chrono::seconds(10);
        say(fmt::format("{:.0f}/{:.0f} s, {} frames, {} dropped, {} events", st.elapsed_s, spec.seconds, st.frames,
                        st.dropped, st.events));
      }
      rec_cpu_last = rec_cpu();
      sleep_ms(100);
    }
    stop_player = true;
    player.join();
    res.actions_injected = injected;
    if (!player_error.empty()) fail("player: " + player_error);
    res.cpu_s["recorder"] = std::max(rec_cpu(), rec_cpu_last);
    res.cpu_s["game"] = game.cpu_s() - game_cpu0 + game_cpu_total;
    res.cpu_s["xvfb"] = x.cpu_s() - x_cpu0;
    res.cpu_s["player"] = player_cpu;
    rec->stop();
    game.stop();
    for (auto& n : rec->take_notes()) say(n);
  } catch (const std::exception& e) {
    fail(e.what());
  }
  res.wall_s = seconds_since(t_start);
  if (!spec.keep_home) {
    std::error_code ec;
    fs::remove_all(fs::path(spec.dir) / "home", ec);
  }
  if (fs::exists(res.mcap)) {
    CheckSpec cs;
    cs.kind = p.kind;
    cs.seconds = res.status == "ok" || res.status.empty() ? spec.seconds : 0;
    cs.fps = p.fps;
    cs.max_repeated = spec.max_repeated;
    cs.max_drop_fraction = spec.max_drop_fraction;
    cs.expect_keys = script.count(Action::Type::KeyDown) > 0;
    try {
      res.check = check_episode(res.mcap, cs);
    } catch (const std::exception& e) {
      fail(e.what());
    }
    if (!res.check.ok()) fail("check failed: " + res.check.failures());
  } else if (res.status.empty()) {
    fail("no recording was written");
  }
  if (res.status.empty()) res.status = "ok";
  std::ofstream(fs::path(spec.dir) / "episode.json") << episode_json(res, spec.dir) << "\n";
  return res;
}

std::string episode_json(const EpisodeResult& r, const std::string& relative_to) {
  using nlohmann::json;
  auto rel = [&](const std::string& p) {
    if (p.empty()) return std::string();
    std::error_code ec;
    auto q = fs::relative(p, relative_to, ec);
    return ec ? p : q.string();
  };
  json j;
  j["id"] = r.id;
  j["game"] = r.game;
  j["kind"] = r.kind;
  j["profile_hash"] = r.profile_hash;
  j["seed"] = r.seed;
  j["seconds"] = r.seconds;
  j["status"] = r.status;
  if (!r.error.empty()) j["error"] = r.error;
  const auto& s = r.check.stats;
  j["duration_s"] = s.duration_s;
  j["frames"] = s.frames;
  j["drops"] = s.drops;
  j["events"] = s.events;
  json rates = json::object();
  for (const auto& [t, n] : s.events) rates[t] = s.duration_s > 0 ? double(n) / s.duration_s : 0.0;
  j["events_per_s"] = rates;
  j["repeated_fraction"] = s.repeated_fraction;
  if (s.repeated_turning_fraction >= 0) j["repeated_turning_fraction"] = s.repeated_turning_fraction;
  j["black_fraction"] = s.black_fraction;
  if (s.motion_effect >= 0) j["mouse_effect"] = s.motion_effect;
  j["raw_delta"] = {s.raw_dx, s.raw_dy};
  json checks = json::object();
  for (const auto& c : r.check.items) checks[c.name] = {{"ok", c.ok}, {"value", c.value}, {"detail", c.detail}};
  j["checks"] = checks;
  j["cpu_s"] = r.cpu_s;
  j["wall_s"] = r.wall_s;
  j["actions"] = r.actions;
  j["actions_injected"] = r.actions_injected;
  j["key_presses"] = r.key_presses;
  j["files"] = {{"mcap", rel(r.mcap)}, {"mkv", rel(r.mkv)}, {"log", rel(r.log)}, {"dir", rel(r.dir)}};
  return j.dump(1);
}

}  // namespace d2e::corpus
