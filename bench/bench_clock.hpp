// Clocks shared by the benchmarks. Rates are computed from the calling thread's CPU time
// (user + system), which stays meaningful on a machine shared with other jobs; wall time is
// shown beside it.
#pragma once

#include <chrono>
#include <time.h>

namespace d2e::bench {

inline double thread_cpu_seconds() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + static_cast<double>(ts.tv_nsec) * 1e-9;
}

inline double wall_seconds() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

}  // namespace d2e::bench
