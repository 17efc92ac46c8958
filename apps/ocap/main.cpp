// ocap: record the X11 screen, keyboard, mouse and active window (Linux counterpart of OWA's ocap).
#include <fmt/format.h>
#include <signal.h>
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <atomic>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <thread>

#include "capture/owamcap_sink.hpp"
#include "capture/recording.hpp"
#include "util/error.hpp"

extern "C" {
#include <libavutil/log.h>
}

namespace fs = std::filesystem;
using namespace d2e::capture;

namespace {

std::atomic<int> g_signal{0};

void on_signal(int sig) {
  if (g_signal.exchange(sig) != 0) {  // second Ctrl-C: give up at once
    signal(sig, SIG_DFL);
    raise(sig);
  }
}

std::string human_bytes(uint64_t b) {
  if (b < 1024 * 1024) return fmt::format("{:.1f} KiB", static_cast<double>(b) / 1024.0);
  if (b < 1024ull * 1024 * 1024) return fmt::format("{:.1f} MiB", static_cast<double>(b) / (1024.0 * 1024));
  return fmt::format("{:.2f} GiB", static_cast<double>(b) / (1024.0 * 1024 * 1024));
}

std::string clock_text(double s) {
  const int t = static_cast<int>(s);
  return fmt::format("{:02}:{:02}:{:02}", t / 3600, (t / 60) % 60, t % 60);
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{
      "ocap: record screen (XShm -> H.264/H.265 in Matroska), keyboard, mouse (XInput2 raw + absolute) "
      "and the active window of an X11 display.\n"
      "Writes NAME.mcap (OWAMcap: topics keyboard, mouse, mouse/raw, keyboard/state, mouse/state, window,\n"
      "screen) and NAME.mkv (video, audio, UTC subtitle track); screen messages reference frames of NAME.mkv."};
  std::string name;
  double fps = 60.0;
  std::string window_name, region, encoder = "auto", display, preset;
  int monitor = -1, crf = 23;
  bool no_audio = false, no_video = false, show_cursor = true, overwrite = false, quiet = false;
  double start_after = 0, stop_after = 0;
  app.add_option("NAME", name, "output name: writes NAME.mcap and NAME.mkv (an extension of NAME is replaced)")
      ->required();
  app.add_option("--fps", fps, "target frame rate")->capture_default_str()->check(CLI::Range(0.1, 240.0));
  app.add_option("--window-name", window_name, "record only the window whose title contains this text");
  app.add_option("--monitor", monitor, "record only this monitor (XRandR index, 0 = first)")->check(CLI::NonNegativeNumber);
  app.add_option("--region", region, "record only this area, WxH+X+Y");
  app.add_flag("--no-audio", no_audio, "do not record audio");
  app.add_flag("--no-video", no_video, "record input events only");
  app.add_flag("--show-cursor,!--no-show-cursor", show_cursor, "draw the mouse cursor into the video (default on)");
  app.add_option("--encoder", encoder,
                 "video encoder: auto (hevc_nvenc, h264_nvenc, then libx264) or an FFmpeg encoder name "
                 "(libx264, libx265, h264_nvenc, hevc_nvenc, ...)")
      ->capture_default_str();
  app.add_option("--preset", preset, "encoder preset (default: superfast for libx264, ultrafast for libx265, p1 for NVENC)");
  app.add_option("--crf", crf, "quality for software encoders (lower = better)")->capture_default_str()->check(CLI::Range(0, 51));
  app.add_option("--start-after", start_after, "wait this many seconds before recording")->check(CLI::NonNegativeNumber);
  app.add_option("--stop-after", stop_after, "stop after this many seconds of recording")->check(CLI::NonNegativeNumber);
  app.add_option("--display", display, "X display (default: $DISPLAY)");
  app.add_flag("-y,--overwrite", overwrite, "replace existing output files");
  app.add_flag("-q,--quiet", quiet, "no status line");
  app.footer(
      "Status line: elapsed, achieved fps, dropped frames, events, bytes written. Ctrl-C or SIGTERM stops\n"
      "cleanly (video finalised, .mcap closed). The .mcap hands its data to the kernel at least once a\n"
      "second and the .mkv closes a cluster every second, so kill -9 or a crash loses at most about a\n"
      "second: the .mkv stays playable and `owl mcap recover NAME.mcap OUT.mcap` restores the .mcap.");
  CLI11_PARSE(app, argc, argv);

  int targets = (!window_name.empty()) + (monitor >= 0) + (!region.empty());
  if (targets > 1) {
    fmt::print(stderr, "ocap: use only one of --window-name, --monitor, --region\n");
    return 2;
  }
  av_log_set_level(AV_LOG_ERROR);

  std::vector<fs::path> created;  // removed again if setup fails before recording starts
  bool started = false;
  try {
    fs::path base(name);
    base.replace_extension();
    if (base.filename().empty()) throw CaptureError("NAME '" + name + "' has no file name");
    if (base.has_parent_path()) fs::create_directories(base.parent_path());
    const fs::path mkv = fs::path(base).concat(".mkv");
    const fs::path mcap_path = fs::path(base).concat(".mcap");
    for (const auto& p : {mkv, mcap_path}) {
      if (fs::exists(p) && !overwrite)
        throw CaptureError(p.string() + " already exists (use --overwrite to replace it)");
    }

    RecordingOptions ro;
    ro.display = display;
    ro.video = !no_video;
    ro.audio = !no_audio;
    auto& vo = ro.video_options;
    vo.path = mkv.string();
    vo.uri = mkv.filename().string();  // relative to the .mcap's folder (both are written side by side)
    vo.fps = fps;
    vo.show_cursor = show_cursor;
    vo.encoder = encoder;
    vo.preset = preset;
    vo.crf = crf;
    if (!window_name.empty()) {
      vo.target.kind = CaptureTarget::Kind::Window;
      vo.target.window_name = window_name;
    } else if (monitor >= 0) {
      vo.target.kind = CaptureTarget::Kind::Monitor;
      vo.target.monitor = monitor;
    } else if (!region.empty()) {
      vo.target.kind = CaptureTarget::Kind::Region;
      vo.target.region = parse_geometry(region);
    }

    struct sigaction sa {};
    sa.sa_handler = on_signal;
    sigemptyset(&sa.sa_mask);
    sigaction(SIGINT, &sa, nullptr);
    sigaction(SIGTERM, &sa, nullptr);

    if (start_after > 0) {
      fmt::print(stderr, "ocap: starting in {:.1f} s\n", start_after);
      const auto until = std::chrono::steady_clock::now() + std::chrono::duration<double>(start_after);
      int last_shown = static_cast<int>(std::ceil(start_after));
      while (std::chrono::steady_clock::now() < until && g_signal == 0) {
        const double left = std::chrono::duration<double>(until - std::chrono::steady_clock::now()).count();
        const int s = static_cast<int>(std::ceil(left));
        if (start_after >= 3 && s != last_shown && s > 0) {
          fmt::print(stderr, "ocap: {} ...\n", s);
          last_shown = s;
        }
        std::this_thread::sleep_for(std::chrono::milliseconds(20));
      }
      if (g_signal != 0) return 0;
    }

    fmt::print(stderr, "ocap: privacy note: everything on the screen and every key press is recorded.\n");
    created = {mkv, mcap_path};
    Recording rec(ro, std::make_unique<OwaMcapSink>(mcap_path.string()));
    for (auto& n : rec.take_notes()) fmt::print(stderr, "ocap: {}\n", n);
    if (rec.video() && !window_name.empty())
      fmt::print(stderr,
                 "ocap: note: the video shows only the window (its area follows the window); mouse and window "
                 "events stay in screen coordinates\n");
    if (rec.video())
      fmt::print(stderr, "ocap: recording {}x{} at {} fps with {}{} -> {}, events -> {}\n",
                 rec.video()->width(), rec.video()->height(), fps, rec.video()->encoder_name(),
                 rec.video()->has_audio() ? " + Opus audio" : "", mkv.string(), mcap_path.string());
    else
      fmt::print(stderr, "ocap: recording input events only -> {}\n", mcap_path.string());
    rec.start();
    started = true;

    const bool tty = isatty(STDERR_FILENO);
    auto next_status = std::chrono::steady_clock::now() + std::chrono::seconds(1);
    RecordingStatus st;
    while (g_signal == 0) {
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
      st = rec.status();
      if (st.failed) break;
      if (stop_after > 0 && st.elapsed_s >= stop_after) break;
      if (!quiet && std::chrono::steady_clock::now() >= next_status) {
        next_status += std::chrono::seconds(tty ? 1 : 5);
        const std::string line = fmt::format("{} | {:5.1f} fps | drops {} | events {} | {}", clock_text(st.elapsed_s),
                                             st.fps, st.dropped, st.events, human_bytes(st.bytes));
        if (tty)
          fmt::print(stderr, "\r{}   ", line);
        else
          fmt::print(stderr, "{}\n", line);
      }
    }
    if (tty && !quiet) fmt::print(stderr, "\n");
    if (g_signal != 0) fmt::print(stderr, "ocap: stopping ({})\n", g_signal == SIGINT ? "Ctrl-C" : "SIGTERM");
    rec.stop();
    st = rec.status();
    fmt::print(stderr, "ocap: {} | {} frames, {} dropped | {} events | {}\n", clock_text(st.elapsed_s), st.frames,
               st.dropped, st.events, human_bytes(st.bytes));
    if (st.failed) {
      fmt::print(stderr, "ocap: recording stopped early: {}\n", st.error);
      fmt::print(stderr,
                 "ocap: what was written so far is kept; if {} lacks its summary, restore it with: "
                 "owl mcap recover {} {}\n",
                 mcap_path.string(), mcap_path.string(), fs::path(base).concat(".recovered.mcap").string());
      return 1;
    }
    return 0;
  } catch (...) {
    int rc = d2e::report_exception("ocap");  // 1 bad input, 3 a bug in d2e (util/error.hpp)
    if (!started) {
      std::error_code ec;
      for (const auto& p : created) fs::remove(p, ec);
    }
    return rc;
  }
}
