// mcap_vs_foxglove: d2e's MCAP library against foxglove's C++ library (github.com/foxglove/mcap,
// cpp/mcap, header-only) on a realistic recording: 1,000,000 desktop input events as ocap
// records them (JSON payloads of about 100 bytes whose values vary: mouse/raw deltas, mouse
// positions, key codes, nanosecond timestamps), three channels, zstd level 1 in both, 1 MiB
// chunks, every index and the summary on (both libraries' defaults).
//
// Measured, best of --runs rounds with every configuration once per round (interleaved):
//   write                         each library writes its own file
//   indexed read (log-time order) each library reads its own file and the other's
//   streamed / file-order read    d2e StreamReader with and without chunk CRC checks; foxglove
//                                 readMessages in file order (its reader checks no CRCs)
// Rates use the thread's CPU time (user + system; steadier than wall time on a shared machine);
// wall time is shown beside it. Every read must see the same messages (count and checksum).
//
//   cmake -B build -DFOXGLOVE_MCAP_DIR=/path/to/foxglove-mcap-checkout && ninja -C build mcap_vs_foxglove
//   build/bench/mcap/mcap_vs_foxglove [--messages N] [--runs R] [--dir DIR]
#include "bench_clock.hpp"
#include "common.hpp"

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <functional>
#include <map>
#include <random>
#include <string>
#include <vector>

using namespace mcap_compare;
using d2e::bench::thread_cpu_seconds;
using d2e::bench::wall_seconds;

namespace {

Workload make_workload(size_t n, uint64_t seed) {
  Workload w;
  w.channels = {{"mouse/raw", "desktop/RawMouseEvent", R"({"type":"object","title":"RawMouseEvent"})"},
                {"mouse", "desktop/MouseEvent", R"({"type":"object","title":"MouseEvent"})"},
                {"keyboard", "desktop/KeyboardEvent", R"({"type":"object","title":"KeyboardEvent"})"}};
  std::mt19937_64 rng(seed);
  uint64_t t = 1'756'000'000'000'000'000ull;
  int x = 960, y = 540;
  char buf[256];
  w.messages.reserve(n);
  for (size_t i = 0; i < n; ++i) {
    t += 200'000 + rng() % 1'800'000;  // 0.2-2 ms apart: ~1 kHz raw mouse input
    uint64_t r = rng() % 100;
    int len;
    uint16_t ch;
    if (r < 60) {
      int dx = int(rng() % 41) - 20, dy = int(rng() % 41) - 20;
      unsigned flags = rng() % 50 == 0 ? 1u << (rng() % 4) : 0;
      len = std::snprintf(
          buf, sizeof buf,
          R"({"us_flags":0,"last_x":%d,"last_y":%d,"button_flags":%u,"button_data":%u,"device_handle":%llu,"timestamp":%llu})",
          dx, dy, flags, flags & 0x400 ? 120u : 0u, 65539ull + rng() % 3, (unsigned long long)t);
      ch = 0;
    } else if (r < 85) {
      x = std::clamp(x + int(rng() % 61) - 30, 0, 1919);
      y = std::clamp(y + int(rng() % 61) - 30, 0, 1079);
      len = std::snprintf(buf, sizeof buf,
                          R"({"event_type":"move","x":%d,"y":%d,"button":null,"pressed":null,"timestamp":%llu})", x, y,
                          (unsigned long long)t);
      ch = 1;
    } else {
      len = std::snprintf(buf, sizeof buf, R"({"event_type":"%s","vk":%u,"timestamp":%llu})",
                          rng() % 2 ? "press" : "release", unsigned(8 + rng() % 240), (unsigned long long)t);
      ch = 2;
    }
    w.messages.push_back({ch, t, std::string(buf, size_t(len))});
  }
  return w;
}

struct Best {
  double cpu = 1e300, wall = 1e300;
};

}  // namespace

int main(int argc, char** argv) {
  size_t n = 1'000'000;
  int runs = 5;
  std::string dir = "/tmp";
  for (int i = 1; i < argc; ++i) {
    std::string a = argv[i];
    if (a == "--messages" && i + 1 < argc) n = std::strtoull(argv[++i], nullptr, 10);
    else if (a == "--runs" && i + 1 < argc) runs = std::atoi(argv[++i]);
    else if (a == "--dir" && i + 1 < argc) dir = argv[++i];
    else {
      std::fprintf(stderr, "usage: %s [--messages N] [--runs R] [--dir DIR]\n", argv[0]);
      return 2;
    }
  }
  Workload w = make_workload(n, 1);
  size_t payload = 0;
  for (auto& m : w.messages) payload += m.data.size();
  std::printf("workload: %zu messages, %.1f bytes mean payload, 3 channels, zstd level %d, %llu KiB chunks\n", n,
              double(payload) / n, w.zstd_level, (unsigned long long)(w.chunk_size >> 10));
  const std::string fd2e = dir + "/mcap_vs_foxglove_d2e.mcap", ffox = dir + "/mcap_vs_foxglove_foxglove.mcap";
  ReadResult want{};
  for (auto& m : w.messages)
    want.messages++, want.checksum += message_hash(m.log_time, reinterpret_cast<const uint8_t*>(m.data.data()),
                                                   m.data.size(), w.channels[m.channel].topic.size());
  struct Config {
    std::string name;
    std::function<ReadResult()> run;  // returns what was read (writes: nothing)
    bool write;
  };
  std::vector<Config> configs = {
      {"d2e      write",
       [&] {
         d2e_side::write(w, fd2e);
         return ReadResult{};
       },
       true},
      {"foxglove write",
       [&] {
         foxglove_side::write(w, ffox);
         return ReadResult{};
       },
       true},
      {"d2e      indexed read, d2e file", [&] { return d2e_side::read_indexed(fd2e, false); }, false},
      {"d2e      indexed read + CRC checks, d2e file", [&] { return d2e_side::read_indexed(fd2e, true); }, false},
      {"foxglove indexed read, foxglove file", [&] { return foxglove_side::read_indexed(ffox); }, false},
      {"d2e      indexed read, foxglove file", [&] { return d2e_side::read_indexed(ffox, false); }, false},
      {"foxglove indexed read, d2e file", [&] { return foxglove_side::read_indexed(fd2e); }, false},
      {"d2e      streamed read + CRC checks, d2e file", [&] { return d2e_side::read_streamed(fd2e, true); }, false},
      {"d2e      streamed read, no CRC checks, d2e file", [&] { return d2e_side::read_streamed(fd2e, false); }, false},
      {"foxglove file-order read (no CRC checks), foxglove file", [&] { return foxglove_side::read_file_order(ffox); },
       false},
      {"d2e      streamed read + CRC checks, foxglove file", [&] { return d2e_side::read_streamed(ffox, true); },
       false},
      {"foxglove file-order read, d2e file", [&] { return foxglove_side::read_file_order(fd2e); }, false},
  };
  std::vector<Best> best(configs.size());
  for (int r = 0; r < runs; ++r) {
    for (size_t c = 0; c < configs.size(); ++c) {
      double c0 = thread_cpu_seconds(), w0 = wall_seconds();
      ReadResult got = configs[c].run();
      double cpu = thread_cpu_seconds() - c0, wall = wall_seconds() - w0;
      if (!configs[c].write && (got.messages != want.messages || got.checksum != want.checksum)) {
        std::fprintf(stderr, "%s: read %llu messages (checksum %llx), expected %llu (%llx)\n", configs[c].name.c_str(),
                     (unsigned long long)got.messages, (unsigned long long)got.checksum,
                     (unsigned long long)want.messages, (unsigned long long)want.checksum);
        return 1;
      }
      best[c].cpu = std::min(best[c].cpu, cpu);
      best[c].wall = std::min(best[c].wall, wall);
    }
  }
  double loads[3] = {0, 0, 0};
  if (FILE* f = std::fopen("/proc/loadavg", "r")) {
    if (std::fscanf(f, "%lf %lf %lf", &loads[0], &loads[1], &loads[2]) != 3) loads[0] = -1;
    std::fclose(f);
  }
  std::printf("best of %d interleaved rounds (load average %.1f %.1f %.1f at the end)\n", runs, loads[0], loads[1],
              loads[2]);
  std::printf("%-58s %11s %9s %9s\n", "", "M msg/s", "cpu ms", "wall ms");
  for (size_t c = 0; c < configs.size(); ++c)
    std::printf("%-58s %11.2f %9.1f %9.1f\n", configs[c].name.c_str(), n / best[c].cpu / 1e6, best[c].cpu * 1e3,
                best[c].wall * 1e3);
  auto ratio = [&](size_t a, size_t b) { return best[b].cpu / best[a].cpu; };
  std::printf("ratios (d2e / foxglove, CPU time):\n");
  std::printf("  write                                     %.2fx\n", ratio(0, 1));
  std::printf("  indexed read, own files                   %.2fx\n", ratio(2, 4));
  std::printf("  indexed read + CRC checks vs foxglove     %.2fx\n", ratio(3, 4));
  std::printf("  indexed read of the other's file          %.2fx (d2e reads foxglove's vs foxglove reads d2e's)\n",
              ratio(5, 6));
  std::printf("  streamed + CRC vs foxglove file order     %.2fx\n", ratio(7, 9));
  std::printf("  streamed, no CRC vs foxglove file order   %.2fx\n", ratio(8, 9));
  std::remove(fd2e.c_str());
  std::remove(ffox.c_str());
  return 0;
}
