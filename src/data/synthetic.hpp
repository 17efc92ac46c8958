// Synthetic desktop episodes with a realistic event mix, for benchmarks and tests:
// per second about 20 screen frames (50 ms), 20 aggregated mouse moves, 1 click (down + up),
// 0.5 wheel events and 6 key events (press/release pairs), with epoch timestamps, some
// timestamp ties, and a small share of deltas beyond +-1999 (to exercise clamping).
#pragma once

#include "data/event.hpp"

#include <cstddef>
#include <cstdint>
#include <vector>

namespace d2e::data {

std::vector<Episode> synthetic_episodes(size_t num_events, size_t events_per_episode, uint64_t seed = 1);

}  // namespace d2e::data
