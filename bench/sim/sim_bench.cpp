// Simulation throughput per task: control steps/s with the scripted expert and no rendering (the
// baseline), OSMesa frames/s of the policy camera at 64 and 128 px, and episodes/min of the full
// loop as evaluation runs it with an image policy (render 64 px + policy + physics each step).
// Best of R interleaved rounds; ratios are against the physics-only rate of the same round set.
//
//   build/bench/sim/sim_bench [--episodes N] [--rounds R]
#include "sim/env.hpp"
#include "sim/policy.hpp"
#include "sim/render.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <string>

using namespace d2e;
using Clock = std::chrono::steady_clock;

namespace {

double seconds_since(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }

// The expert in the loop; optionally a camera image per step (what an image policy would see).
struct Run {
  double seconds = 0;
  long steps = 0;
};

Run rollouts(sim::Env& env, int episodes, sim::Renderer* r) {
  auto policy = sim::make_builtin_policy("expert");
  Run run;
  auto t = Clock::now();
  for (int k = 0; k < episodes; ++k) run.steps += sim::run_episode(env, *policy, 100 + k, r).steps;
  run.seconds = seconds_since(t);
  return run;
}

double frames_per_second(sim::Env& env, sim::Renderer& r, int frames) {
  env.reset(1);
  int cam = env.id(mjOBJ_CAMERA, env.task().camera.c_str());
  std::vector<uint8_t> rgb(static_cast<size_t>(r.width()) * r.height() * 3);
  auto t = Clock::now();
  for (int i = 0; i < frames; ++i) r.render_into(env.data(), cam, rgb.data());
  return frames / seconds_since(t);
}

}  // namespace

int main(int argc, char** argv) {
  int episodes = 10, rounds = 3;
  for (int i = 1; i + 1 < argc; i += 2) {
    std::string a = argv[i];
    if (a == "--episodes") episodes = std::stoi(argv[i + 1]);
    else if (a == "--rounds") rounds = std::stoi(argv[i + 1]);
    else {
      fmt::print(stderr, "usage: sim_bench [--episodes N] [--rounds R]\n");
      return 2;
    }
  }
  fmt::print("sim_bench: {} expert episodes per task per round, best of {} interleaved rounds\n", episodes, rounds);
  fmt::print("{:<11} {:>12} {:>11} {:>12} {:>14} {:>11} {:>12}\n", "task", "steps/s", "fps 64px", "fps 128px",
             "loop steps/s", "loop/phys", "episodes/min");
  for (const auto& t : sim::tasks()) {
    auto env = sim::make_env(t.id);
    sim::Renderer r64(env->model(), 64, 64), r128(env->model(), 128, 128);
    double phys = 0, f64 = 0, f128 = 0, loop = 0, epm = 0;
    for (int round = 0; round < rounds; ++round) {
      Run p = rollouts(*env, episodes, nullptr);
      phys = std::max(phys, p.steps / p.seconds);
      f64 = std::max(f64, frames_per_second(*env, r64, 200));
      f128 = std::max(f128, frames_per_second(*env, r128, 100));
      Run l = rollouts(*env, episodes, &r64);
      loop = std::max(loop, l.steps / l.seconds);
      epm = std::max(epm, episodes / l.seconds * 60);
    }
    fmt::print("{:<11} {:>12.0f} {:>11.0f} {:>12.0f} {:>14.0f} {:>10.3f}x {:>12.1f}\n", t.id, phys, f64, f128, loop,
               loop / phys, epm);
  }
  return 0;
}
