#include "data/synthetic_recording.hpp"

#include "media/errors.hpp"
#include "media/video_writer.hpp"
#include "owa/errors.hpp"
#include "owa/writer.hpp"
#include "util/error.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <random>
#include <tuple>
#include <utility>

namespace d2e::data {

namespace {

constexpr int kWorld = 1024;  // world side, pixels (toroidal)
constexpr int64_t kFrameNs = 50'000'000;

uint64_t splitmix(uint64_t x) {
  x += 0x9E3779B97F4A7C15ull;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
  return x ^ (x >> 31);
}

uint8_t clamp8(double v) { return static_cast<uint8_t>(std::clamp(std::lround(v), 0l, 255l)); }

// The world: value noise (random colours on lattices of 16 and 6 px, bilinearly interpolated,
// tiling the torus) and a few hundred coloured discs. Nothing in it repeats, so every shift up to
// the view's size is visible and unambiguous.
std::vector<uint8_t> make_world(std::mt19937_64& rng) {
  std::vector<float> acc(static_cast<size_t>(kWorld) * kWorld * 3, 0.0f);
  std::uniform_real_distribution<float> unit(0.0f, 1.0f);
  for (const auto& [cell, weight] : {std::pair{16, 0.65f}, std::pair{8, 0.35f}}) {
    const int n = kWorld / cell;  // lattice nodes per side (the world's side is a multiple of both)
    std::vector<float> node(static_cast<size_t>(n) * n * 3);
    for (auto& v : node) v = unit(rng);
    for (int v = 0; v < kWorld; ++v)
      for (int u = 0; u < kWorld; ++u) {
        const int i0 = u / cell, j0 = v / cell, i1 = (i0 + 1) % n, j1 = (j0 + 1) % n;
        const float fx = float(u % cell) / float(cell), fy = float(v % cell) / float(cell);
        for (int c = 0; c < 3; ++c) {
          auto at = [&](int i, int j) { return node[(static_cast<size_t>(j) * n + i) * 3 + c]; };
          const float top = at(i0, j0) * (1 - fx) + at(i1, j0) * fx, bot = at(i0, j1) * (1 - fx) + at(i1, j1) * fx;
          acc[(static_cast<size_t>(v) * kWorld + u) * 3 + c] += weight * (top * (1 - fy) + bot * fy);
        }
      }
  }
  std::vector<uint8_t> w(acc.size());
  for (size_t i = 0; i < acc.size(); ++i) w[i] = clamp8(128.0 + 400.0 * (acc[i] - 0.5));  // high contrast
  std::uniform_int_distribution<int> pos(0, kWorld - 1), rad(3, 12), col(0, 255);
  for (int d = 0; d < 300; ++d) {
    const int cx = pos(rng), cy = pos(rng), r = rad(rng);
    const uint8_t c[3] = {static_cast<uint8_t>(col(rng)), static_cast<uint8_t>(col(rng)),
                          static_cast<uint8_t>(col(rng))};
    for (int dy = -r; dy <= r; ++dy)
      for (int dx = -r; dx <= r; ++dx) {
        if (dx * dx + dy * dy > r * r) continue;
        const int u = (cx + dx + kWorld) % kWorld, v = (cy + dy + kWorld) % kWorld;
        std::copy(c, c + 3, &w[(static_cast<size_t>(v) * kWorld + u) * 3]);
      }
  }
  return w;
}

// The messages of an episode by kind, written in time order (screens first at equal times).
struct Messages {
  std::vector<std::pair<int64_t, owa::ScreenCaptured>> screens;
  std::vector<std::pair<int64_t, owa::RawMouseEvent>> mouse;
  std::vector<std::pair<int64_t, owa::KeyboardEvent>> keys;
};

}  // namespace

const std::vector<int>& pan_scene_keys() {
  static const std::vector<int> k = {0x57, 0x41, 0x53, 0x44};  // W A S D
  return k;
}

PanEpisodeStats write_pan_episode(const std::string& dir, const std::string& name, const PanSceneOptions& o,
                                  uint64_t episode_index) {
  namespace fs = std::filesystem;
  if (o.size < 32 || o.size % 2 || o.size > kWorld)
    throw d2e::Error(fmt::format("pan scene: size must be even and in 32..{}, got {}", kWorld, o.size));
  if (!(o.seconds > 0) || o.seconds > 24 * 3600)
    throw d2e::Error(fmt::format("pan scene: seconds must be in (0, 86400], got {}", o.seconds));
  if (!(o.key_presses_per_second >= 0 && o.key_presses_per_second <= 80))
    throw d2e::Error(
        fmt::format("pan scene: key presses per second must be in [0, 80], got {}", o.key_presses_per_second));
  if (!(o.move_probability >= 0 && o.move_probability <= 1))
    throw d2e::Error(fmt::format("pan scene: move probability must be in [0, 1], got {}", o.move_probability));
  if (o.max_delta < 1 || o.max_delta > o.size / 2)
    throw d2e::Error(fmt::format("pan scene: max delta must be in 1..{}, got {}", o.size / 2, o.max_delta));
  fs::create_directories(dir);
  PanEpisodeStats st;
  st.mcap = (fs::path(dir) / (name + ".mcap")).string();
  st.mkv = (fs::path(dir) / (name + ".mkv")).string();

  std::mt19937_64 rng(splitmix(splitmix(o.seed) ^ splitmix(episode_index + 0x51ED)));
  const auto world = make_world(rng);
  const int S = o.size;
  const int64_t frames = std::max<int64_t>(2, std::llround(o.seconds * 20));
  const auto& keys = pan_scene_keys();
  const int nk = static_cast<int>(keys.size());
  // key blocks: the bottom row, one block per key
  const int block_h = std::max(4, S / 10), margin = 2, block_w = S / nk - 2 * margin;

  Messages msgs;
  media::VideoWriterOptions vo;
  vo.fps_num = 20, vo.fps_den = 1, vo.keyint = 20, vo.crf = o.crf, vo.preset = "veryfast", vo.threads = 1;
  media::VideoWriter video(st.mkv, S, S, media::InputPixels::RGB24, vo);
  std::vector<uint8_t> frame(static_cast<size_t>(S) * S * 3);

  int64_t x = static_cast<int64_t>(rng() % kWorld), y = static_cast<int64_t>(rng() % kWorld);
  double vx = 0, vy = 0;
  bool moving = false;
  int spell = 5;
  std::vector<int64_t> release_frame(keys.size(), -1);  // key held until the screen before this frame
  std::normal_distribution<double> noise(0.0, 3.0);
  std::uniform_real_distribution<double> uni(0.0, 1.0);
  std::uniform_int_distribution<int64_t> within(5'000'000, 45'000'000);

  for (int64_t k = 0; k < frames; ++k) {
    const int64_t t = o.t0_ns + k * kFrameNs;
    // frame k: the view at (x, y), then the key blocks
    for (int j = 0; j < S; ++j) {
      const size_t wy = static_cast<size_t>(((y + j) % kWorld + kWorld) % kWorld);
      for (int i = 0; i < S; ++i) {
        const size_t wx = static_cast<size_t>(((x + i) % kWorld + kWorld) % kWorld);
        std::copy_n(&world[(wy * kWorld + wx) * 3], 3, &frame[(static_cast<size_t>(j) * S + i) * 3]);
      }
    }
    for (int b = 0; b < nk; ++b) {
      const bool held = release_frame[static_cast<size_t>(b)] > k;
      const uint8_t c = held ? 255 : 0;
      for (int j = S - margin - block_h; j < S - margin; ++j)
        for (int i = 0; i < block_w; ++i) {
          uint8_t* p = &frame[(static_cast<size_t>(j) * S + (b * (S / nk) + margin + i)) * 3];
          p[0] = p[1] = p[2] = c;
        }
    }
    owa::ScreenCaptured sc;
    sc.utc_ns = t;
    sc.shape = owa::Shape{S, S};
    sc.source_shape = owa::Shape{S, S};
    sc.media_ref = owa::MediaRef{name + ".mkv", video.write(frame.data())};
    msgs.screens.emplace_back(t, sc);
    ++st.screens;
    if (k + 1 == frames) break;

    // the gap (t, t + 50 ms): at most one mouse move, which frame k+1 shows
    auto move = [&](int64_t dx, int64_t dy) {
      owa::RawMouseEvent me;
      me.last_x = dx, me.last_y = dy;
      msgs.mouse.emplace_back(t + 25'000'000, me);
      ++st.mouse_events;
      x += dx, y += dy;
    };
    if (o.motion == PanMotion::Independent) {
      std::uniform_int_distribution<int> d(-o.max_delta, o.max_delta);
      if (uni(rng) < o.move_probability) {
        int64_t dx = 0, dy = 0;
        while (dx == 0 && dy == 0) dx = d(rng), dy = d(rng);
        move(dx, dy);
      }
    } else {  // smooth: idle and moving spells
      if (--spell <= 0) {
        moving = !moving;
        spell = moving ? 20 + static_cast<int>(rng() % 61) : 10 + static_cast<int>(rng() % 31);
      }
      if (moving) {
        const double m = o.max_delta;
        vx = std::clamp(0.85 * vx + noise(rng), -m, m);
        vy = std::clamp(0.85 * vy + noise(rng), -m, m);
        const auto dx = static_cast<int64_t>(std::lround(vx)), dy = static_cast<int64_t>(std::lround(vy));
        if (dx != 0 || dy != 0) move(dx, dy);
      } else {
        vx = vy = 0;
      }
    }
    // keys: a press (held 4-16 frames) or the release of a held key, inside the gap
    for (int b = 0; b < nk; ++b) {
      auto& rel = release_frame[static_cast<size_t>(b)];
      if (rel == k + 1) {  // released before frame k+1
        owa::KeyboardEvent ke;
        ke.vk = keys[static_cast<size_t>(b)], ke.event_type = owa::KeyEventType::Release;
        msgs.keys.emplace_back(t + within(rng), ke);
        ++st.key_events;
      } else if (rel <= k && uni(rng) < o.key_presses_per_second / double(nk) / 20.0) {
        owa::KeyboardEvent ke;
        ke.vk = keys[static_cast<size_t>(b)], ke.event_type = owa::KeyEventType::Press;
        msgs.keys.emplace_back(t + within(rng), ke);
        ++st.key_events;
        rel = std::min<int64_t>(frames, k + 1 + 4 + static_cast<int64_t>(rng() % 13));
      }
    }
  }
  video.finish();
  // Keys still held at the end are released after the last screen (no key stays down).
  for (int b = 0; b < nk; ++b)
    if (release_frame[static_cast<size_t>(b)] >= frames) {
      owa::KeyboardEvent ke;
      ke.vk = keys[static_cast<size_t>(b)], ke.event_type = owa::KeyEventType::Release;
      msgs.keys.emplace_back(o.t0_ns + (frames - 1) * kFrameNs + 1'000'000, ke);
      ++st.key_events;
    }
  // (time, kind, index), kinds 0 screen, 1 mouse, 2 key: sorted, screens first at equal times
  std::vector<std::tuple<int64_t, int, size_t>> order;
  for (size_t i = 0; i < msgs.screens.size(); ++i) order.emplace_back(msgs.screens[i].first, 0, i);
  for (size_t i = 0; i < msgs.mouse.size(); ++i) order.emplace_back(msgs.mouse[i].first, 1, i);
  for (size_t i = 0; i < msgs.keys.size(); ++i) order.emplace_back(msgs.keys[i].first, 2, i);
  std::stable_sort(order.begin(), order.end());
  try {
    owa::Writer w(st.mcap);
    for (const auto& [t, kind, i] : order) {
      const auto lt = static_cast<uint64_t>(t);
      if (kind == 0) w.write("screen", lt, msgs.screens[i].second);
      else if (kind == 1) w.write("mouse/raw", lt, msgs.mouse[i].second);
      else w.write("keyboard", lt, msgs.keys[i].second);
    }
    w.close();
  } catch (const std::exception& e) {
    throw d2e::Error(e.what(), st.mcap);
  }
  return st;
}

}  // namespace d2e::data
