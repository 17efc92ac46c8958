// decode_bench: the D2E paper's "media decoding benchmark on FSLDataset", on this machine.
//
// Workload (FSL-like): each sample asks for all frames of a contiguous window (the frames a
// 4096-token sequence holds) of a random episode; samples come in random order; one worker,
// one core, one decoder thread. Configurations, all on the same sample sequence:
//   1. default x264   + per-frame decoding (one seek + decode per requested frame)
//   2. optimized x264 + per-frame decoding
//   3. optimized x264 + the batch decoder (one call per sample)
// ("optimized x264" = DIR/optimized: keyframe every 7 frames, tune fastdecode, no B-frames; the
// best images/s of the --sweep below, see docs/performance.md, Video decoding)
//   4. sequential whole-file decoding of the optimized files: the ceiling
// The configurations run interleaved in short slices so that load from other processes hits
// them alike. Bytes read are counted by d2e_media's counting AVIOContext (bytes the demuxer
// actually requested from the file, independent of the page cache).
//
//   scripts/make_decode_bench_videos.sh && build/bench/media/decode_bench
//   scripts/make_decode_bench_videos.sh --paper && build/bench/media/decode_bench --paper
//
// --sweep: the trade-off of the training encoding for this workload. For every setting in
// DIR/sweep/NAME/ (scripts/make_decode_bench_videos.sh --sweep: keyframe interval, tune fastdecode,
// CABAC, deblocking, reference frames) it measures the batch decoder and the sequential ceiling of
// that setting's own files, plus per-frame decoding and the ceiling of the default x264 files; all
// interleaved in one run, every configuration on the same sample sequence.
#include "media/batch_decoder.hpp"
#include "media/errors.hpp"
#include "media/probe.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <random>
#include <sched.h>
#include <stdexcept>
#include <string>
#include <vector>

namespace fs = std::filesystem;
using namespace d2e::media;
using Clock = std::chrono::steady_clock;

namespace {

struct Episode {
  std::string name, default_path, optimized_path;
  std::vector<int64_t> pts;        // frame times (optimized file), sorted
  std::vector<int64_t> size;       // compressed size of each frame (optimized file)
  std::vector<size_t> key_before;  // index of the keyframe at or before each frame
};

struct Sample {
  size_t episode, start;
};

struct Args {
  std::string dir;
  double seconds = 30;  // decode time per configuration
  int window = 14;      // frames per sample
  unsigned seed = 1;
  bool pin = true;
  int size = 0;          // output square size (0 = native)
  double slice = 1.0;    // seconds per configuration per round
  int io_buffer = 8192;  // AVIOContext buffer, bytes per read
  int only = 0;          // run only this configuration (1..3), for profiling
  bool sweep = false;    // the encoding sweep (DIR/sweep/*)
};

// Output frames as the run asks for them: one decoder thread, the chosen read size and pixel size.
static BatchOptions batch_options(const Args& a) {
  BatchOptions bo;
  bo.threads = 1;
  bo.io_buffer = a.io_buffer;
  bo.format = {PixelFormat::RGB24, a.size, a.size};
  return bo;
}

static std::string output_label(const Args& a) {
  return a.size > 0 ? std::to_string(a.size) + "x" + std::to_string(a.size) + " RGB24" : "native RGB24";
}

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
      "  --only N   run only configuration N (1..3) and the ceiling, e.g. for profiling\n"
      "  --sweep    batch decoder and ceiling for every encoding setting in DIR/sweep/* (from\n"
      "             scripts/make_decode_bench_videos.sh --sweep), default --seconds 15 per configuration");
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

// ---- --sweep ------------------------------------------------------------------------------

// One encoding of all episodes with its frame tables.
struct FileSet {
  std::string name, dir;
  std::vector<std::string> paths;               // per episode
  std::vector<std::vector<int64_t>> pts, size;  // per episode, per frame (presentation order)
  std::vector<std::vector<size_t>> key_before;
  uint64_t frames = 0, bytes = 0;
  double keyint = 0;
};

FileSet load_set(const std::string& name, const std::string& dir, const std::vector<std::string>& episodes) {
  FileSet f;
  f.name = name;
  f.dir = dir;
  uint64_t keys = 0;
  for (auto& e : episodes) {
    f.paths.push_back(dir + "/" + e);
    auto pk = list_video_packets(f.paths.back());
    std::sort(pk.begin(), pk.end(), [](const PacketInfo& x, const PacketInfo& y) { return x.pts_ns < y.pts_ns; });
    std::vector<int64_t> pts, size;
    std::vector<size_t> kb;
    size_t last_key = 0;
    for (size_t i = 0; i < pk.size(); ++i) {
      if (pk[i].key) {
        last_key = i;
        ++keys;
      }
      pts.push_back(pk[i].pts_ns);
      size.push_back(pk[i].size);
      kb.push_back(last_key);
      f.bytes += static_cast<uint64_t>(pk[i].size);
    }
    f.frames += pk.size();
    f.pts.push_back(std::move(pts));
    f.size.push_back(std::move(size));
    f.key_before.push_back(std::move(kb));
  }
  f.keyint = keys ? double(f.frames) / keys : 0;
  return f;
}

// A configuration of the sweep: batch or per-frame decoding of samples, or sequential decoding.
struct SweepTask {
  std::string label;
  size_t set = 0;
  enum Kind { PerFrame, Batch, Sequential } kind = Batch;
  std::unique_ptr<BatchDecoder> dec;
  std::mt19937_64 rng;
  double secs = 0;
  uint64_t images = 0, samples = 0, errors = 0, requested_bytes = 0, needed_bytes = 0;
  uint64_t seq_bytes = 0, seq_decoded = 0;
  size_t next_file = 0;
};

int run_sweep(const Args& a) {
  std::vector<std::string> names;
  std::vector<std::pair<std::string, std::string>> dirs = {{"default x264", a.dir + "/default"}};
  if (!fs::is_directory(a.dir + "/sweep")) {
    std::fprintf(stderr, "no %s/sweep: run scripts/make_decode_bench_videos.sh --sweep first\n", a.dir.c_str());
    return 1;
  }
  std::vector<std::string> settings;
  for (auto& e : fs::directory_iterator(a.dir + "/sweep"))
    if (e.is_directory()) settings.push_back(e.path().filename().string());
  // Natural order: k30 k15 k10 k7 k5 k10-... (by keyframe interval, descending, then name).
  auto key_of = [](const std::string& n) {
    int k = n.size() > 1 && n[0] == 'k' ? std::atoi(n.c_str() + 1) : 0;
    return std::make_pair(n.find('-') != std::string::npos, -k);
  };
  std::sort(settings.begin(), settings.end(), [&](const std::string& x, const std::string& y) {
    auto kx = key_of(x), ky = key_of(y);
    return kx != ky ? kx < ky : x < y;
  });
  for (auto& s : settings) dirs.push_back({s, a.dir + "/sweep/" + s});
  // Episodes present in every set.
  for (auto& e : fs::directory_iterator(a.dir + "/default")) {
    std::string n = e.path().filename().string();
    if (e.path().extension() != ".mkv" || n.find(".tmp.") != std::string::npos) continue;
    bool all = true;
    for (auto& d : dirs) all = all && fs::exists(d.second + "/" + n);
    if (all) names.push_back(n);
  }
  std::sort(names.begin(), names.end());
  if (names.empty() || settings.empty()) {
    std::fprintf(stderr, "no episodes present in default/ and every sweep/* of %s\n", a.dir.c_str());
    return 1;
  }
  std::vector<FileSet> sets;
  for (auto& d : dirs) sets.push_back(load_set(d.first, d.second, names));
  // Same frames in every set (same raw source): samples may start anywhere all sets have a window.
  std::vector<size_t> frames(names.size(), SIZE_MAX);
  for (auto& s : sets)
    for (size_t e = 0; e < names.size(); ++e) frames[e] = std::min(frames[e], s.pts[e].size());
  for (size_t e = 0; e < names.size(); ++e)
    if (frames[e] < size_t(a.window)) {
      std::fprintf(stderr, "%s has fewer frames than the window\n", names[e].c_str());
      return 1;
    }
  std::printf(
      "decode_bench --sweep: %zu episodes in %s, %llu frames, window %d frames, %s, %.0f s per "
      "configuration, %d-byte reads, one core%s, one decoder thread\n\n",
      names.size(), a.dir.c_str(), static_cast<unsigned long long>(sets[0].frames), a.window, output_label(a).c_str(),
      a.seconds, a.io_buffer, a.pin ? " (pinned)" : "");

  BatchOptions bo = batch_options(a);
  std::vector<std::unique_ptr<SweepTask>> tasks;
  auto add = [&](size_t set, SweepTask::Kind kind, std::string label, BatchOptions o) {
    auto t = std::make_unique<SweepTask>();
    t->set = set;
    t->kind = kind;
    t->label = std::move(label);
    t->rng.seed(a.seed);
    if (kind != SweepTask::Sequential) t->dec = std::make_unique<BatchDecoder>(o);
    tasks.push_back(std::move(t));
  };
  add(0, SweepTask::PerFrame, "default x264 + per-frame", bo);
  add(0, SweepTask::Sequential, "default x264 sequential", bo);
  for (size_t i = 1; i < sets.size(); ++i) {
    add(i, SweepTask::Batch, sets[i].name, bo);
    add(i, SweepTask::Sequential, sets[i].name + " sequential", bo);
  }
  // The decoder-side change, on the first setting: reading the packet after each window to see
  // that it is later (the batch decoder before stop_at_exact_time).
  BatchOptions old = bo;
  old.stop_at_exact_time = false;
  add(1, SweepTask::Batch, sets[1].name + ", reading the packet after the window", old);

  auto step = [&](SweepTask& t) {
    const FileSet& fs_ = sets[t.set];
    if (t.kind == SweepTask::Sequential) {
      auto t0 = Clock::now();
      VideoReader r(fs_.paths[t.next_file++ % fs_.paths.size()], {1, bo.io_buffer});
      t.images += r.decode_all(bo.format, [](const Image&) {});
      t.seq_bytes += r.stats().bytes_read;
      t.seq_decoded += r.stats().frames_decoded;
      t.secs += std::chrono::duration<double>(Clock::now() - t0).count();
      return;
    }
    size_t e = std::uniform_int_distribution<size_t>(0, names.size() - 1)(t.rng);
    size_t start = std::uniform_int_distribution<size_t>(0, frames[e] - a.window)(t.rng);
    std::vector<FrameRequest> reqs;
    for (int i = 0; i < a.window; ++i) reqs.push_back({fs_.paths[e], fs_.pts[e][start + i]});
    auto t0 = Clock::now();
    if (t.kind == SweepTask::Batch) {
      for (auto& x : t.dec->decode(reqs)) t.errors += !x.ok();
    } else {
      for (auto& q : reqs) t.errors += !t.dec->decode(std::span<const FrameRequest>(&q, 1))[0].ok();
    }
    t.secs += std::chrono::duration<double>(Clock::now() - t0).count();
    t.images += reqs.size();
    ++t.samples;
    for (size_t i = fs_.key_before[e][start]; i < start + a.window; ++i) t.needed_bytes += fs_.size[e][i];
    for (size_t i = start; i < start + a.window; ++i) t.requested_bytes += fs_.size[e][i];
  };
  int round = 0;
  for (;;) {
    bool any = false;
    for (auto& t : tasks) {
      if (t->secs >= a.seconds) continue;
      any = true;
      double until = std::min(a.seconds, t->secs + a.slice);
      do step(*t);
      while (t->secs < until);
    }
    if (!any) break;
    double done = 0;
    for (auto& t : tasks) done += std::min(t->secs, a.seconds);
    std::fprintf(stderr, "\r  round %d: %.0f%%", ++round, 100 * done / (a.seconds * tasks.size()));
    std::fflush(stderr);
  }
  std::fputc('\n', stderr);

  auto ips = [](const SweepTask& t) { return t.images / t.secs; };
  const SweepTask& per_frame = *tasks[0];
  const SweepTask& def_seq = *tasks[1];
  std::printf(
      "default x264 (keyframe interval mean %.1f, %.2f KB/frame): per-frame %.1f images/s, %.2f KB read/image; "
      "sequential %.1f images/s\n\n",
      sets[0].keyint, sets[0].bytes / 1024.0 / sets[0].frames, ips(per_frame),
      per_frame.dec->stats().bytes_read / 1024.0 / per_frame.images, ips(def_seq));
  std::printf(
      "| setting | KB/frame | batch images/s | vs per-frame default | ceiling images/s | batch %% of ceiling | "
      "ceiling vs default ceiling | frames decoded/image | KB read/image | requested KB/image | read/requested |"
      " read/least needed |\n");
  std::printf("|---|---|---|---|---|---|---|---|---|---|---|---|\n");
  for (auto& tp : tasks) {
    if (tp->kind != SweepTask::Batch) continue;
    const SweepTask& b = *tp;
    const SweepTask* seq = nullptr;
    for (auto& x : tasks)
      if (x->kind == SweepTask::Sequential && x->set == b.set) seq = x.get();
    const SweepTask& q = *seq;
    const FileSet& f = sets[b.set];
    auto st = b.dec->stats();
    double kb = st.bytes_read / 1024.0 / b.images, req = b.requested_bytes / 1024.0 / b.images;
    std::printf("| %s | %.2f | %.1f | %.1fx | %.1f | %.0f%% | %.2fx | %.2f | %.2f | %.2f | %.2fx | %.2fx |%s\n",
                b.label.c_str(), f.bytes / 1024.0 / f.frames, ips(b), ips(b) / ips(per_frame), ips(q),
                100 * ips(b) / ips(q), ips(q) / ips(def_seq), double(st.frames_decoded) / b.images, kb, req, kb / req,
                st.bytes_read / double(b.needed_bytes), b.errors ? " (requests failed)" : "");
  }
  return 0;
}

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
    else if (s == "--seconds") {
      a.seconds = std::stod(next());
      seconds_set = true;
    } else if (s == "--window") a.window = std::stoi(next());
    else if (s == "--size") a.size = std::stoi(next());
    else if (s == "--seed") a.seed = static_cast<unsigned>(std::stoul(next()));
    else if (s == "--paper") paper = true;
    else if (s == "--no-pin") a.pin = false;
    else if (s == "--only") a.only = std::stoi(next());
    else if (s == "--io-buffer") a.io_buffer = std::stoi(next());
    else if (s == "--sweep") a.sweep = true;
    else if (s == "-h" || s == "--help") {
      usage();
      return 0;
    } else {
      usage();
      return 2;
    }
  }
  if (a.dir.empty()) a.dir = root + (paper ? "/build/bench-videos-paper" : "/build/bench-videos");
  if (paper && !seconds_set) a.seconds = 120;
  if (a.sweep && !seconds_set) a.seconds = 15;
  if (a.window < 1) {
    std::fputs("--window must be >= 1\n", stderr);
    return 2;
  }
  quiet_ffmpeg_logs();

  if (a.pin) {
    cpu_set_t set;
    CPU_ZERO(&set);
    int cpu = sched_getcpu();
    CPU_SET(cpu < 0 ? 0 : cpu, &set);
    if (sched_setaffinity(0, sizeof set, &set) != 0) std::perror("sched_setaffinity");
  }

  if (a.sweep) return run_sweep(a);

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
  if (eps.empty()) {
    std::fprintf(stderr, "no usable episodes in %s\n", a.dir.c_str());
    return 1;
  }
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
              a.window, output_label(a).c_str(), a.seconds, a.io_buffer, a.pin ? " (pinned)" : "");

  BatchOptions bo = batch_options(a);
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
  std::printf(
      "| configuration | images/s | vs per-frame default | KB read/image | samples | paper images/s | paper KB/image "
      "|\n");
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
  std::printf(
      "  KB read / image                = %.2f; encoded size of the requested frames %.2f KB/image -> %.2fx "
      "(target <= 1.2x: %s)\n",
      b_kb, req_kb, b_kb / req_kb, verdict(b_kb <= 1.2 * req_kb));
  std::printf(
      "  least any decoder must read    = %.2f KB/image (keyframe before the window .. window end) -> "
      "batch reads %.2fx that\n",
      need_kb, b_kb / need_kb);
  std::printf(
      "  frames decoded per image: per-frame default %.1f, per-frame optimized %.1f, batch %.2f, "
      "sequential 1.00\n",
      double(cfgs[0]->dec.stats().frames_decoded) / cfgs[0]->images,
      double(cfgs[1]->dec.stats().frames_decoded) / cfgs[1]->images, double(b.dec.stats().frames_decoded) / b.images);
  return 0;
}
