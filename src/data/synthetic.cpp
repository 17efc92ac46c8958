#include "data/synthetic.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <random>

namespace d2e::data {

std::vector<Episode> synthetic_episodes(size_t num_events, size_t events_per_episode, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::vector<Episode> out;
  events_per_episode = std::max<size_t>(events_per_episode, 1);
  size_t left = num_events;
  for (size_t ep_index = 0; left > 0; ++ep_index) {
    Episode ep;
    ep.path = fmt::format("synthetic/episode_{:05d}.mcap", ep_index);
    uint32_t uri = ep.intern_uri(fmt::format("episode_{:05d}.mkv", ep_index));
    size_t n = std::min(left, events_per_episode);
    ep.events.reserve(n);
    const int64_t t0 = 1'756'000'000'000'000'000 + static_cast<int64_t>(ep_index) * 3'600'000'000'000;
    int64_t t = t0;
    std::uniform_int_distribution<int> small(-40, 40);
    while (ep.events.size() < n) {
      // One 50 ms tick: a frame, an aggregated move, and sometimes clicks, wheel, keys.
      ep.events.push_back(Event::screen(t, uri, t - t0));
      if (ep.events.size() >= n) break;
      int64_t tm = t + 1'000'000 + static_cast<int64_t>(rng() % 48'000'000);
      int32_t dx = small(rng), dy = small(rng);
      if (rng() % 500 == 0) dx = 2500;  // a fast flick beyond the encodable range
      ep.events.push_back(Event::mouse(tm, dx, dy));
      uint64_t r = rng() % 1000;
      if (r < 50 && ep.events.size() + 2 <= n) {  // ~1 click per second
        ep.events.push_back(Event::mouse(tm + 1'000'000, 0, 0, 0x001));
        ep.events.push_back(Event::mouse(tm + 9'000'000, 0, 0, 0x002));
      } else if (r < 75 && ep.events.size() < n) {  // ~0.5 wheel events per second
        ep.events.push_back(Event::mouse(tm + 2'000'000, 0, 0, 0x400, (rng() % 2) ? 120 : 65416));
      }
      if (rng() % 100 < 15 && ep.events.size() + 2 <= n) {  // ~3 key taps per second
        uint32_t vk = 65 + static_cast<uint32_t>(rng() % 26);
        int64_t tk = t + static_cast<int64_t>(rng() % 50'000'000);
        ep.events.push_back(Event::keyboard(tk, vk, KeyAction::Press));
        ep.events.push_back(Event::keyboard(tk + 30'000'000, vk, KeyAction::Release));
      }
      t += 50'000'000;
    }
    ep.events.resize(n);
    std::stable_sort(ep.events.begin(), ep.events.end(),
                     [](const Event& a, const Event& b) { return a.timestamp_ns < b.timestamp_ns; });
    left -= n;
    out.push_back(std::move(ep));
  }
  return out;
}

}  // namespace d2e::data
