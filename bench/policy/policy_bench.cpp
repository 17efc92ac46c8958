// A trained policy in the evaluation loop, per task: latency of one chunk (the forward pass that fills the
// action queue: image resize, vision encoder, LM, L1 head; timed inside the loop, at the steps where the queue is
// empty), and evaluation episodes/min and control steps/s with the policy in the loop. Baseline in the same round:
// the scripted expert in the same loop with the same camera rendering (what an image-free policy would cost).
// Best of R interleaved rounds (latency: the median over all chunks of the best round).
//
//   build/bench/policy/policy_bench --policy RUN [--episodes N] [--rounds R] [--task ID ...]
//
// RUN is a folder from `owl sim train` (weights do not change the cost; a 1-step run will do:
//   owl sim demos --all -n 2 -o /tmp/d && owl sim train /tmp/d -o /tmp/p --steps 1).
// Threads: libtorch's default, as `owl sim eval` runs.
#include "policy/policy.hpp"
#include "sim/env.hpp"
#include "sim/policy.hpp"
#include "sim/render.hpp"

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <chrono>
#include <fstream>
#include <string>
#include <vector>

using namespace d2e;
using Clock = std::chrono::steady_clock;

namespace {

double seconds_since(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }

// Times the calls of the wrapped policy that compute a chunk (the queue is empty at step % chunk == 0).
class Timed : public sim::Policy {
 public:
  Timed(sim::Policy& p, int chunk) : p_(p), chunk_(chunk) {}
  std::string name() const override { return p_.name(); }
  bool wants_images() const override { return p_.wants_images(); }
  int image_size() const override { return p_.image_size(); }
  bool wants_second_view() const override { return p_.wants_second_view(); }
  std::optional<bool> oracle_goal() const override { return p_.oracle_goal(); }
  int chunk() const override { return p_.chunk(); }
  void set_execute(int steps) override { p_.set_execute(steps); }
  void reset(const sim::Env& env) override { p_.reset(env); }
  std::vector<float> act(const sim::Observation& obs) override {
    auto t = Clock::now();
    auto a = p_.act(obs);
    if (obs.step % chunk_ == 0) chunk_s.push_back(seconds_since(t));
    return a;
  }
  std::vector<double> chunk_s;

 private:
  sim::Policy& p_;
  int chunk_;
};

struct Loop {
  double seconds = 0;
  long steps = 0;
  int successes = 0;
};

Loop rollouts(sim::Env& env, sim::Policy& policy, int episodes, sim::Renderer& r) {
  Loop l;
  auto t = Clock::now();
  for (int k = 0; k < episodes; ++k) {
    auto e = sim::run_episode(env, policy, sim::episode_seed(1000000, 0, k), &r);
    l.steps += e.steps;
    l.successes += e.success;
  }
  l.seconds = seconds_since(t);
  return l;
}

double median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

double percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, static_cast<size_t>(q * v.size()))];
}

int usage() {
  fmt::print(stderr, "usage: policy_bench --policy RUN [--episodes N] [--rounds R] [--task ID ...]\n");
  return 2;
}

}  // namespace

int main(int argc, char** argv) {
  std::string run;
  int episodes = 5, rounds = 3;
  std::vector<std::string> ids;
  for (int i = 1; i < argc; ++i) {
    std::string a = argv[i];
    if (i + 1 >= argc) return usage();
    if (a == "--policy") run = argv[++i];
    else if (a == "--episodes") episodes = std::stoi(argv[++i]);
    else if (a == "--rounds") rounds = std::stoi(argv[++i]);
    else if (a == "--task") ids.push_back(argv[++i]);
    else return usage();
  }
  if (run.empty()) return usage();
  try {
    int chunk = 8;
    {
      std::ifstream f(run + "/config.json");
      if (!f) throw sim::SimError(run + "/config.json: cannot open (not an owl sim train run?)");
      auto j = nlohmann::json::parse(f, nullptr, false);
      if (j.is_object() && j.contains("model") && j["model"].contains("chunk")) chunk = j["model"]["chunk"].get<int>();
    }
    auto learned = policy::load_policy(run);
    auto expert = sim::make_builtin_policy("expert");
    if (ids.empty())
      for (const auto& t : sim::tasks()) ids.push_back(t.id);
    const int S = learned->image_size();
    fmt::print("policy_bench: {} (chunk {}, {} px), {} episodes per task per round, best of {} interleaved rounds\n",
               run, chunk, S, episodes, rounds);
    fmt::print("{:<11} {:>10} {:>10} {:>10} {:>12} {:>13} {:>14} {:>13} {:>9}\n", "task", "chunk ms", "p90 ms",
               "ms/step", "steps/s", "episodes/min", "expert steps/s", "expert ep/min", "ratio");
    double all_steps = 0, all_s = 0, all_ex_steps = 0, all_ex_s = 0;
    std::vector<double> all_chunks;
    for (const auto& id : ids) {
      auto env = sim::make_env(id);
      sim::Renderer r(env->model(), S, S);
      Loop best_p, best_e;
      std::vector<double> best_chunks;
      for (int round = 0; round < rounds; ++round) {
        Timed timed(*learned, chunk);
        Loop p = rollouts(*env, timed, episodes, r);
        Loop e = rollouts(*env, *expert, episodes, r);
        if (best_p.seconds == 0 || p.steps / p.seconds > best_p.steps / best_p.seconds) {
          best_p = p;
          best_chunks = timed.chunk_s;
        }
        if (best_e.seconds == 0 || e.steps / e.seconds > best_e.steps / best_e.seconds) best_e = e;
      }
      double med = median(best_chunks) * 1e3;
      fmt::print("{:<11} {:>10.2f} {:>10.2f} {:>10.2f} {:>12.0f} {:>13.1f} {:>14.0f} {:>13.1f} {:>8.3f}x\n", id, med,
                 percentile(best_chunks, 0.9) * 1e3, best_p.seconds / best_p.steps * 1e3, best_p.steps / best_p.seconds,
                 episodes / best_p.seconds * 60, best_e.steps / best_e.seconds, episodes / best_e.seconds * 60,
                 (best_p.steps / best_p.seconds) / (best_e.steps / best_e.seconds));
      all_steps += best_p.steps;
      all_s += best_p.seconds;
      all_ex_steps += best_e.steps;
      all_ex_s += best_e.seconds;
      all_chunks.insert(all_chunks.end(), best_chunks.begin(), best_chunks.end());
    }
    fmt::print("{:<11} {:>10.2f} {:>10.2f} {:>10.2f} {:>12.0f} {:>13.1f} {:>14.0f} {:>13.1f} {:>8.3f}x\n", "all",
               median(all_chunks) * 1e3, percentile(all_chunks, 0.9) * 1e3, all_s / all_steps * 1e3, all_steps / all_s,
               episodes * ids.size() / all_s * 60, all_ex_steps / all_ex_s, episodes * ids.size() / all_ex_s * 60,
               (all_steps / all_s) / (all_ex_steps / all_ex_s));
    fmt::print("ratio: steps/s with the policy in the loop / with the expert in the same loop (rendering included)\n");
  } catch (const std::exception& e) {
    fmt::print(stderr, "policy_bench: {}\n", e.what());
    return 1;
  }
  return 0;
}
