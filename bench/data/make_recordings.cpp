// make_recordings: synthetic OWAMcap recordings for benchmarking `owl data events` on large
// inputs (bench/data/owl_data_bench.py). The events are data::synthetic_episodes' (20 Hz
// screen + mouse, clicks, wheel, keys) written as desktop/ScreenCaptured (a MediaRef into a
// video that is not created: run owl data events with --no-check-media), desktop/RawMouseEvent
// and desktop/KeyboardEvent messages, zstd-compressed 1 MiB chunks as ocap writes them.
//
//   build/bench/data/data_make_recordings OUT_DIR EVENTS [EVENTS_PER_RECORDING]
#include "data/synthetic.hpp"
#include "owa/writer.hpp"

#include <fmt/format.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>

using namespace d2e;

int main(int argc, char** argv) {
  if (argc < 3) {
    std::fprintf(stderr, "usage: %s OUT_DIR EVENTS [EVENTS_PER_RECORDING]\n", argv[0]);
    return 2;
  }
  std::string out = argv[1];
  size_t n = std::strtoull(argv[2], nullptr, 10);
  size_t per = argc > 3 ? std::strtoull(argv[3], nullptr, 10) : 100000;
  std::filesystem::create_directories(out);
  size_t done = 0, files = 0;
  for (uint64_t seed = 1; done < n; ++seed, ++files) {
    size_t k = std::min(per, n - done);
    auto eps = data::synthetic_episodes(k, k, seed);
    const auto& ep = eps.at(0);
    owa::Writer w(fmt::format("{}/rec_{:05d}.mcap", out, files));
    for (const auto& e : ep.events) {
      auto t = static_cast<uint64_t>(e.timestamp_ns);
      switch (e.kind) {
        case data::EventKind::Keyboard: {
          owa::KeyboardEvent m;
          m.event_type = e.action == data::KeyAction::Press ? owa::KeyEventType::Press : owa::KeyEventType::Release;
          m.vk = e.vk;
          m.timestamp = e.timestamp_ns;
          w.write("keyboard", t, m);
          break;
        }
        case data::EventKind::MouseRaw: {
          owa::RawMouseEvent m;
          m.last_x = e.dx, m.last_y = e.dy;
          m.button_flags = e.button_flags, m.button_data = e.button_data;
          m.timestamp = e.timestamp_ns;
          w.write("mouse/raw", t, m);
          break;
        }
        case data::EventKind::Screen: {
          owa::ScreenCaptured m;
          m.utc_ns = e.timestamp_ns;
          m.shape = owa::Shape{640, 360};
          m.source_shape = owa::Shape{640, 360};
          m.media_ref = owa::MediaRef{fmt::format("rec_{:05d}.mkv", files), e.pts_ns};
          w.write("screen", t, m);
          break;
        }
      }
    }
    w.close();
    done += k;
  }
  std::printf("%s: %zu events in %zu recordings\n", out.c_str(), done, files);
  return 0;
}
