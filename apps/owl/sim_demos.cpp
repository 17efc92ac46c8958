// owl sim demos: scripted-expert demonstrations (images, proprio, actions as .npy) for one or all tasks.
#include "command.hpp"

#include "sim/demos.hpp"
#include "sim/env.hpp"
#include "util/progress.hpp"

#include <fmt/format.h>

#include <memory>

using namespace d2e;

// A seed is a uint64_t, which CLI11 would fill from "-1" by wrapping it to 2^64 - 1.
static const CLI::Validator kSeedRange(
    [](std::string& v) {
      const auto at = v.find_first_not_of(" \t");
      return at != std::string::npos && v[at] == '-' ? std::string("must be 0 .. 2^64 - 1, got " + v) : std::string();
    },
    "0..2^64-1");

static owl::Command demos_cmd{
    "sim", "demos", "Write scripted-expert demonstrations (layout: docs/sim.md)", [](CLI::App& app) {
      struct Opt {
        std::string task, out, shard;
        bool all = false, keep_failed = false, quiet = false;
        sim::DemoOptions d;
      };
      auto o = std::make_shared<Opt>();
      app.add_option("task", o->task, "task id (owl sim list)");
      app.add_flag("--all", o->all, "every task");
      app.add_option("-n,--episodes", o->d.episodes, "episodes per task (seeds seed+1000*task+k)")
          ->capture_default_str();
      app.add_option("--seed", o->d.seed, "base seed")->check(kSeedRange)->capture_default_str();
      app.add_option("-o,--output", o->out, "output folder")->required();
      app.add_option("--size", o->d.image_size, "image width and height")->capture_default_str();
      app.add_option("--shard", o->shard, "I/N: write only episodes k with k % N == I");
      app.add_flag("--keep-failed", o->d.keep_failed, "also write episodes the expert failed");
      app.add_option("--after-success", o->d.steps_after_success,
                     "control steps recorded after the expert solved the task (states at and past the goal)")
          ->check(CLI::Range(0, 1000))
          ->capture_default_str();
      app.add_flag("--oracle-goal", o->d.oracle_goal,
                   "append the goal's world position (goal_x, goal_y, goal_z: reach's marker, push's disk, the bin, "
                   "the base block's top, nav's ball) to proprio (dataset.json oracle_goal; owl sim train records it "
                   "in the run, owl sim eval follows the run)");
      app.add_flag("--oracle-object", o->d.oracle_object,
                   "then append the moved block's world position (object_x, object_y, object_z; 0 for reach and "
                   "nav, which move no object) to proprio (dataset.json oracle_object; travels like --oracle-goal)");
      app.add_option("--noise", o->d.action_noise,
                     "action noise: execute the expert's action plus Gaussian noise of this standard deviation on the "
                     "movement values (not the gripper) and record the expert's own action (DART-style: demos off "
                     "the expert's path with its corrections; dataset.json action_noise)")
          ->check(CLI::Range(0.0, 1.0))
          ->capture_default_str();
      app.add_flag("--second-view", o->d.second_view,
                   "also record each task's second camera (the arm tasks' topdown, nav's overview) as images2.npy "
                   "(dataset.json second_view; owl sim train then gives the policy both views)");
      app.add_flag("-q,--quiet", o->quiet, "no progress");
      return owl::Run([o] {
        if (o->all == !o->task.empty()) throw owl::UsageError("give a TASK or --all (not both)");
        if (!o->all) o->d.tasks = {o->task};
        if (o->d.episodes < 1) throw owl::UsageError("--episodes must be at least 1");
        if (o->d.image_size < 8 || o->d.image_size > 1024) throw owl::UsageError("--size must be 8..1024");
        if (!o->shard.empty()) {
          int i = -1, n = -1;
          char c = 0;
          if (std::sscanf(o->shard.c_str(), "%d/%d%c", &i, &n, &c) != 2 || n < 1 || i < 0 || i >= n)
            throw owl::UsageError("--shard must be I/N with 0 <= I < N, got '" + o->shard + "'");
          o->d.shard = i, o->d.shards = n;
        }
        for (const auto& t : o->d.tasks) sim::find_task(t);
        auto progress = std::make_unique<Progress>("demos", 0, "episodes");
        progress->set_enabled(!o->quiet);
        o->d.on_episode = [&](const std::string&, int done, int total, bool) {
          progress->set_total(total);
          progress->update(done);
        };
        auto sum = sim::write_demos(o->out, o->d);
        progress->finish();
        fmt::print(stderr, "{}: {} episodes written ({} steps), {} expert failures{}\n", o->out, sum.written, sum.steps,
                   sum.failed, sum.failed && !o->d.keep_failed ? " (not written)" : "");
        return 0;
      });
    }};
