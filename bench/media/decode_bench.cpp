// decode_bench: the D2E paper's "media decoding benchmark on FSLDataset", on this machine.
//
// Workload (FSL-like): each sample asks for all frames of a contiguous window (the frames a
// 4096-token sequence holds) of a random episode; samples come in random order; one worker,
// one core, one decoder thread. Configurations, all on the same sample sequence:
//   1. default x264   + per-frame decoding (one seek + decode per requested frame)
//   2. optimized x264 + per-frame decoding
//   3. optimized x264 + the batch decoder (one call per sample)
//   4. sequential whole-file decoding of the optimized files: the ceiling
// The configurations run interleaved in short slices so that load from other processes hits
// them alike. Bytes read are counted by d2e_media's counting AVIOContext (bytes the demuxer
// actually requested from the file, independent of the page cache).
//
//   scripts/make_decode_bench_videos.sh && build/bench/media/decode_bench
//   scripts/make_decode_bench_videos.sh --paper && build/bench/media/decode_bench --paper
#include "media/batch_decoder.hpp"
#include "media/errors.hpp"
#include "media/probe.hpp"

#include <sched.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

namespace fs = std::filesystem;
using namespace d2e::media;
using Clock = std::chrono::steady_clock;

namespace {

struct Episode {
  std::string name, default_path, optimized_path;
  std::vector<int64_t> pts;         // frame times (optimized file), sorted
  std::vector<int64_t> size;        // compressed size of each frame (optimized file)
  std::vector<size_t> key_before;   // index of the keyframe at or before each frame
};

struct Sample {
  size_t episode, start;
};

struct Args {
  std::string dir;
  double seconds = 30;     // decode time per configuration
  int window = 14;         // frames per sample
  unsigned seed = 1;
  bool pin = true;
  int size = 0;            // output square size (0 = native)
  double slice = 1.0;      // seconds per configuration per round
  int io_buffer = 8192;    // AVIOContext buffer, bytes per read
  int only = 0;            // run only this configuration (1..3), for profiling
};

void usage() {
  std::puts(
      "decode_bench [--dir DIR] [--seconds S] [--window FRAMES] [--size PX] [--seed N] [--paper] [--no-pin]\n"
      "  --dir      videos from scripts/make_decode_bench_videos.sh (default build/bench-videos)\n"
      "  --seconds  decoding time per configuration (default 30; --paper: 120)\n"
      "  --window   frames per sample (default 14: a 4096-token InternVL3 sequence at 20 Hz, owa-data.md 3.7)\n"
      "  --size     resize output to PXxPX (default: native 640x360)\n"
      "  --paper    the paper's size: videos in build/bench-videos-paper (64 episodes x 5 min)\n"
      "  --no-pin   do not pin the process to one CPU core\n"
      "  --io-buffer BYTES  read size of the counting AVIOContext (default 8192)\n"
      "  --only N   run only configuration N (1..3) and the ceiling, e.g. for profiling");
}

struct Config {
  std::string name;
  bool optimized;
  bool batch;
  BatchDecoder dec;
  std::mt19937_64 rng;
  uint64_t images = 0, samples = 0, errors = 0;
  double secs = 0;
  uint64_t needed_bytes = 0, requested_bytes = 0;  // from the packet table, for the samples run
  Config(std::string n, bool opt, bool b, BatchOptions o, unsigned seed)
      : name(std::move(n)), optimized(opt), batch(b), dec(o), rng(seed) {}
};

}  // namespace

int main(int argc, char** argv) {
  Args a;
  bool paper = false, seconds_set = false;
  std::string root = fs::current_path().string();
  for (int i = 1; i < argc; ++i) {
    std::string s = argv[i];
    auto next = [&]() -> std::string {
      if (i + 1 >= argc) throw std::invalid_argument(s + " needs a value");
      return argv[++i];
    };
    if (s == "--dir") a.dir = next();
    else if (s == "--seconds") { a.seconds = std::stod(next()); seconds_set = true; }
    else if (s == "--window") a.window = std::stoi(next());
    else if (s == "--size") a.size = std::stoi(next());
    else if (s == "--seed") a.seed = static_cast<unsigned>(std::stoul(next()));
    else if (s == "--paper") paper = true;
    else if (s == "--no-pin") a.pin = false;
    else if (s == "--only") a.only = std::stoi(next());
    else if (s == "--io-buffer") a.io_buffer = std::stoi(next());
    else if (s == "-h" || s == "--help") { usage(); return 0; }
    else { usage(); return 2; }
  }
  if (a.dir.empty()) a.dir = root + (paper ? "/build/bench-videos-paper" : "/build/bench-videos");
  if (paper && !seconds_set) a.seconds = 120;
  if (a.window < 1) { std::fputs("--window must be >= 1\n", stderr); return 2; }
  quiet_ffmpeg_logs();

  if (a.pin) {
    cpu_set_t set;
    CPU_ZERO(&set);
    int cpu = sched_getcpu();
    CPU_SET(cpu < 0 ? 0 : cpu, &set);
    if (sched_setaffinity(0, sizeof set, &set) != 0) std::perror("sched_setaffinity");
  }

  // Episodes and their frame tables.
  std::vector<Episode> eps;
  if (!fs::is_directory(a.dir + "/optimized")) {
    std::fprintf(stderr, "no videos in %s: run scripts/make_decode_bench_videos.sh%s first\n", a.dir.c_str(),
                 paper ? " --paper" : "");
    return 1;
  }
  for (auto& e : fs::directory_iterator(a.dir + "/optimized")) {
    if (e.path().extension() != ".mkv" || e.path().string().find(".tmp.") != std::string::npos) continue;
    Episode ep;
    ep.name = e.path().filename().string();
    ep.optimized_path = e.path().string();
    ep.default_path = a.dir + "/default/" + ep.name;
    if (!fs::exists(ep.default_path)) continue;
    eps.push_back(std::move(ep));
  }
  std::sort(eps.begin(), eps.end(), [](const Episode& x, const Episode& y) { return x.name < y.name; });
  uint64_t total_frames = 0, total_bytes = 0;
  for (auto& ep : eps) {
    auto pk = list_video_packets(ep.optimized_path);
    std::sort(pk.begin(), pk.end(), [](const PacketInfo& x, const PacketInfo& y) { return x.pts_ns < y.pts_ns; });
    size_t last_key = 0;
    for (size_t i = 0; i < pk.size(); ++i) {
      if (pk[i].key) last_key = i;
      ep.pts.push_back(pk[i].pts_ns);
      ep.size.push_back(pk[i].size);
      ep.key_before.push_back(last_key);
      total_bytes += static_cast<uint64_t>(pk[i].size);
    }
    total_frames += pk.size();
  }
  eps.erase(std::remove_if(eps.begin(), eps.end(), [&](const Episode& e) { return e.pts.size() < size_t(a.window); }),
            eps.end());
  if (eps.empty()) { std::fprintf(stderr, "no usable episodes in %s\n", a.dir.c_str()); return 1; }
  auto def_probe = probe_video(eps[0].default_path, 1);
  auto opt_probe = probe_video(eps[0].optimized_path, 1);

  std::printf("decode_bench: %zu episodes in %s, %llu frames (%.1f min at 20 Hz), %.1f KB/frame encoded (optimized)\n",
              eps.size(), a.dir.c_str(), static_cast<unsigned long long>(total_frames), total_frames / 20.0 / 60.0,
              total_bytes / 1024.0 / std::max<uint64_t>(1, total_frames));
  std::printf("  default x264:   %s, keyframe interval mean %.1f frames, B-frames %lld of %lld (%s)\n",
              def_probe.codec.c_str(), def_probe.keyframe_interval_frames.mean,
              static_cast<long long>(def_probe.b_frames), static_cast<long long>(def_probe.frame_count),
              eps[0].name.c_str());
  std::printf("  optimized x264: %s, keyframe interval mean %.1f frames, B-frames %lld\n", opt_probe.codec.c_str(),
              opt_probe.keyframe_interval_frames.mean, static_cast<long long>(opt_probe.b_frames));
  std::printf("  window %d frames per sample, output %s, %.0f s per configuration, %d-byte reads, one core%s\n\n",
              a.window,
              a.size > 0 ? (std::to_string(a.size) + "x" + std::to_string(a.size) + " RGB24").c_str() : "native RGB24",
              a.seconds, a.io_buffer, a.pin ? " (pinned)" : "");

  BatchOptions bo;
  bo.threads = 1;
  bo.io_buffer = a.io_buffer;
  bo.format = {PixelFormat::RGB24, a.size, a.size};
  std::vector<std::unique_ptr<Config>> cfgs;
  cfgs.push_back(std::make_unique<Config>("default x264 + per-frame", false, false, bo, a.seed));
  cfgs.push_back(std::make_unique<Config>("optimized x264 + per-frame", true, false, bo, a.seed));
  cfgs.push_back(std::make_unique<Config>("optimized x264 + batch decoder", true, true, bo, a.seed));

  auto draw = [&](std::mt19937_64& rng) {
    Sample s;
    s.episode = std::uniform_int_distribution<size_t>(0, eps.size() - 1)(rng);
    s.start = std::uniform_int_distribution<size_t>(0, eps[s.episode].pts.size() - a.window)(rng);
    return s;
  };
  auto run_sample = [&](Config& c, const Sample& s) {
    const Episode& ep = eps[s.episode];
    const std::string& path = c.optimized ? ep.optimized_path : ep.default_path;
    std::vector<FrameRequest> reqs;
    for (int i = 0; i < a.window; ++i) reqs.push_back({path, ep.pts[s.start + i]});
    auto t0 = Clock::now();
    if (c.batch) {
      auto r = c.dec.decode(reqs);
      for (auto& x : r) c.errors += !x.ok();
    } else {
      for (auto& q : reqs) {
        auto r = c.dec.decode(std::span<const FrameRequest>(&q, 1));
        c.errors += !r[0].ok();
      }
    }
    c.secs += std::chrono::duration<double>(Clock::now() - t0).count();
    c.images += reqs.size();
    ++c.samples;
    for (size_t i = ep.key_before[s.start]; i < s.start + a.window; ++i) c.needed_bytes += ep.size[i];
    for (size_t i = s.start; i < s.start + a.window; ++i) c.requested_bytes += ep.size[i];
  };

  // Sequential ceiling: whole optimized files, start to end, one file per round.
  uint64_t seq_frames = 0, seq_bytes = 0;
  double seq_secs = 0;
  size_t seq_file = 0;
  auto run_sequential = [&] {
    auto t0 = Clock::now();
    VideoReader r(eps[seq_file++ % eps.size()].optimized_path, {1, bo.io_buffer});
    seq_frames += r.decode_all(bo.format, [](const Image&) {});
    seq_bytes += r.stats().bytes_read;
    seq_secs += std::chrono::duration<double>(Clock::now() - t0).count();
  };

  if (a.only > 0) {
    for (size_t i = 0; i < cfgs.size(); ++i)
      if (int(i) + 1 != a.only) cfgs[i]->secs = a.seconds;
  }
  // Interleaved rounds, so that load from other processes hits every configuration alike.
  int round = 0;
  for (;;) {
    bool any = false;
    for (auto& c : cfgs) {
      if (c->secs >= a.seconds) continue;
      any = true;
      double until = std::min(a.seconds, c->secs + a.slice);
      do run_sample(*c, draw(c->rng));
      while (c->secs < until);
    }
    if (seq_secs < a.seconds) {
      run_sequential();
      any = true;
    }
    if (!any) break;
    if (++round % 10 == 0) {
      std::fprintf(stderr, "\r  round %d:", round);
      for (auto& c : cfgs) std::fprintf(stderr, " %.0f/%.0fs", c->secs, a.seconds);
      std::fprintf(stderr, " %.0f/%.0fs", seq_secs, a.seconds);
      std::fflush(stderr);
    }
  }
  std::fputc('\n', stderr);

  const double paper_ips[3] = {11.68, NAN, 119.16};
  const double paper_kb[3] = {63.46, NAN, 18.73};
  const Config& base = *cfgs[0];
  double base_ips = base.images / base.secs;
  double seq_ips = seq_frames / seq_secs;
  std::printf("| configuration | images/s | vs per-frame default | KB read/image | samples | paper images/s | paper KB/image |\n");
  std::printf("|---|---|---|---|---|---|---|\n");
  for (size_t i = 0; i < cfgs.size(); ++i) {
    const Config& c = *cfgs[i];
    double ips = c.images / c.secs;
    double kb = c.dec.stats().bytes_read / 1024.0 / c.images;
    char p1[32] = "-", p2[32] = "-";
    if (!std::isnan(paper_ips[i])) std::snprintf(p1, sizeof p1, "%.2f", paper_ips[i]);
    if (!std::isnan(paper_kb[i])) std::snprintf(p2, sizeof p2, "%.2f", paper_kb[i]);
    std::printf("| %s | %.1f | %.1fx | %.2f | %llu | %s | %s |\n", c.name.c_str(), ips, ips / base_ips, kb,
                static_cast<unsigned long long>(c.samples), p1, p2);
    if (c.errors) std::printf("|   (%llu requests failed) | | | | | | |\n", static_cast<unsigned long long>(c.errors));
  }
  std::printf("| sequential decoding (ceiling) | %.1f | %.1fx | %.2f | %llu frames | - | - |\n", seq_ips,
              seq_ips / base_ips, seq_bytes / 1024.0 / std::max<uint64_t>(1, seq_frames),
              static_cast<unsigned long long>(seq_frames));
  std::printf("| paper: TorchCodec (batch) | | | | | 79.73 | 770.39 |\n\n");

  const Config& b = *cfgs[2];
  double b_ips = b.images / b.secs;
  double b_kb = b.dec.stats().bytes_read / 1024.0 / b.images;
  double req_kb = b.requested_bytes / 1024.0 / b.images;
  double need_kb = b.needed_bytes / 1024.0 / b.images;
  auto verdict = [](bool ok) { return ok ? "met" : "NOT met"; };
  std::printf("targets (same run):\n");
  std::printf("  batch / per-frame default      = %.1fx  (target >= 10x: %s)\n", b_ips / base_ips,
              verdict(b_ips >= 10 * base_ips));
  std::printf("  batch / sequential ceiling     = %.0f%%  (target >= 70%%: %s)\n", 100 * b_ips / seq_ips,
              verdict(b_ips >= 0.7 * seq_ips));
  std::printf("  KB read / image                = %.2f; encoded size of the requested frames %.2f KB/image -> %.2fx "
              "(target <= 1.2x: %s)\n",
              b_kb, req_kb, b_kb / req_kb, verdict(b_kb <= 1.2 * req_kb));
  std::printf("  least any decoder must read    = %.2f KB/image (keyframe before the window .. window end) -> "
              "batch reads %.2fx that\n",
              need_kb, b_kb / need_kb);
  std::printf("  frames decoded per image: per-frame default %.1f, per-frame optimized %.1f, batch %.2f, "
              "sequential 1.00\n",
              double(cfgs[0]->dec.stats().frames_decoded) / cfgs[0]->images,
              double(cfgs[1]->dec.stats().frames_decoded) / cfgs[1]->images,
              double(b.dec.stats().frames_decoded) / b.images);
  return 0;
}
