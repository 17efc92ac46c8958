// Frame loader throughput against the batch decoder's frame rate, measured in the same run.
//
//   build/bench/data/data_frame_loader_bench [--videos DIR] [--episodes N] [--sequences S]
//                                            [--batch B] [--workers W...] [--size 224]
//
// DIR holds the decoding benchmark's videos (scripts/make_decode_bench_videos.sh; default
// build/bench-videos/optimized). Each video becomes an episode with 20 Hz screen events (plus
// one mouse event per frame) packed into 8192-token FSL sequences (256 image tokens per frame,
// ~29 frames per sequence). S sequences are drawn in a shuffled order, as training does. The
// baseline decodes the same sequences in the same order with one media::BatchDecoder on the
// calling thread (one decode() per sequence, RGB24 at size x size); the loader then delivers
// them with W worker threads and prefetch. Reported: sequences/s, frames/s and loader / baseline.
#include "data/frame_loader.hpp"
#include "data/fsl.hpp"
#include "data/fsl_dataset.hpp"
#include "media/batch_decoder.hpp"
#include "media/pixel_buffer.hpp"
#include "media/video_reader.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <cstring>
#include <filesystem>
#include <random>
#include <string>
#include <vector>

using namespace d2e;

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

int main(int argc, char** argv) {
  std::string videos = "build/bench-videos/optimized";
  size_t episodes = 8, nseq = 96, batch = 8;
  int size = 224;
  std::vector<unsigned> workers;
  for (int i = 1; i < argc; ++i) {
    std::string a = argv[i];
    auto val = [&] {
      if (i + 1 >= argc) {
        fmt::print(stderr, "{} needs a value\n", a);
        std::exit(2);
      }
      return std::string(argv[++i]);
    };
    if (a == "--videos") videos = val();
    else if (a == "--episodes") episodes = std::stoul(val());
    else if (a == "--sequences") nseq = std::stoul(val());
    else if (a == "--batch") batch = std::stoul(val());
    else if (a == "--size") size = std::stoi(val());
    else if (a == "--workers") workers.push_back(static_cast<unsigned>(std::stoul(val())));
    else {
      fmt::print(stderr,
                 "usage: {} [--videos DIR] [--episodes N] [--sequences S] [--batch B] [--workers W]... [--size PX]\n",
                 argv[0]);
      return 2;
    }
  }
  if (workers.empty()) workers = {1, 2};
  std::vector<std::string> files;
  if (fs::is_directory(videos))
    for (auto& e : fs::directory_iterator(videos))
      if (e.path().extension() == ".mkv") files.push_back(e.path().filename().string());
  std::sort(files.begin(), files.end());
  if (files.empty()) {
    fmt::print(stderr, "no .mkv videos in {} (make them with scripts/make_decode_bench_videos.sh)\n", videos);
    return 1;
  }
  if (files.size() > episodes) files.resize(episodes);

  // Episodes: 20 Hz frames over each video, one small mouse move per frame.
  std::vector<data::Episode> eps;
  for (const auto& f : files) {
    d2e::media::VideoReader r((fs::path(videos) / f).string());
    data::Episode ep;
    ep.path = fs::path(f).replace_extension(".mcap").string();
    uint32_t u = ep.intern_uri(f);
    int64_t t0 = 1'700'000'000'000'000'000ll;
    for (int64_t pts = r.info().begin_ns; pts + 50'000'000 < r.info().end_ns; pts += 50'000'000) {
      ep.events.push_back(data::Event::screen(t0 + pts, u, pts));
      ep.events.push_back(data::Event::mouse(t0 + pts + 10'000'000, 3, -2));
    }
    eps.push_back(std::move(ep));
  }
  fs::path tmp = fs::temp_directory_path() / ("d2e_loader_bench_" + std::to_string(::getpid()));
  data::FslConfig cfg;
  cfg.seq_len = 8192;
  cfg.threads = 2;
  cfg.media_root = fs::absolute(videos).string();
  data::FactorizedEncoder enc;
  data::write_fsl_dataset(eps, enc, enc.make_vocabulary(data::HostTokenizer::standalone()), cfg, tmp.string());
  data::FslDataset ds(tmp.string());
  std::vector<size_t> order(ds.size());
  for (size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::shuffle(order.begin(), order.end(), std::mt19937_64(1));
  if (order.size() > nseq) order.resize(nseq);
  size_t frames = 0;
  for (size_t r : order) frames += ds.sequence(r).frames.size();
  fmt::print(
      "{} videos from {}, {} sequences of {} tokens in the dataset; loading {} sequences ({} frames, {:.1f} per "
      "sequence) at {}x{} RGB24, batch {}\n",
      files.size(), videos, ds.size(), cfg.seq_len, order.size(), frames, double(frames) / order.size(), size, size,
      batch);

  data::FrameLoaderOptions ropt;
  ropt.workers = 1, ropt.prefetch = 1;
  data::FrameLoader resolver(ds, ropt, {order[0]});
  auto baseline = [&] {
    d2e::media::BatchOptions bo;
    bo.format = {d2e::media::PixelFormat::RGB24, size, size};
    d2e::media::BatchDecoder dec(bo);
    auto t = Clock::now();
    size_t n = 0;
    std::vector<d2e::media::FrameRequest> reqs;
    std::vector<uint8_t> sink;
    for (size_t r : order) {
      const auto& s = ds.sequence(r);
      reqs.clear();
      for (const auto& f : s.frames) reqs.push_back({resolver.resolve(f, s.episode), f.pts_ns});
      for (auto& res : dec.decode(reqs)) {
        if (!res.ok()) {
          fmt::print(stderr, "decode failed: {}\n", res.error);
          std::exit(1);
        }
        sink.assign(res.image->data.begin(), res.image->data.end());  // the loader copies into its batch too
        ++n;
      }
    }
    return std::pair{std::chrono::duration<double>(Clock::now() - t).count(), n};
  };
  auto [b0, n0] = baseline();  // also warms the page cache
  auto [b1, n1] = baseline();
  double base_s = std::min(b0, b1);
  double base_fps = n1 / base_s;
  fmt::print("  batch decoder (1 thread)  : {:8.1f} frames/s {:7.2f} sequences/s   [baseline]\n", base_fps,
             order.size() / base_s);
  for (unsigned w : workers) {
    data::FrameLoaderOptions o;
    o.width = o.height = size;
    o.batch_size = batch;
    o.workers = w;
    o.prefetch = std::max<size_t>(2, 2 * w);
    auto pool0 = d2e::media::pixel_pool_stats();
    auto t = Clock::now();
    size_t n = 0;
    {
      data::FrameLoader loader(ds, o, order);
      while (auto b = loader.next()) n += b->num_frames();
    }
    double s = std::chrono::duration<double>(Clock::now() - t).count();
    fmt::print("  frame loader ({} worker{}) : {:8.1f} frames/s {:7.2f} sequences/s   {:.2f}x baseline{}\n", w,
               w > 1 ? "s" : " ", n / s, order.size() / s, (n / s) / base_fps,
               n == n1 ? "" : "  (FRAME COUNT MISMATCH)");
    auto pool1 = d2e::media::pixel_pool_stats();
    fmt::print("    pixel memory: {} large blocks, {} of them reused from the pool\n",
               pool1.allocations - pool0.allocations, pool1.reused - pool0.reused);
  }
  fs::remove_all(tmp);
  return 0;
}
