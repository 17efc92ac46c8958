// owl sim eval: success rate per task of a policy over K seeded episodes per task.
#include "command.hpp"

#include "sim/policy.hpp"
#include "util/progress.hpp"

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include <filesystem>
#include <fstream>
#include <iostream>

using namespace d2e;

// A seed is a uint64_t, which CLI11 would fill from "-1" by wrapping it to 2^64 - 1.
static const CLI::Validator kSeedRange(
    [](std::string& v) {
      const auto at = v.find_first_not_of(" \t");
      return at != std::string::npos && v[at] == '-' ? std::string("must be 0 .. 2^64 - 1, got " + v) : std::string();
    },
    "0..2^64-1");

static owl::Command eval_cmd{
    "sim", "eval", "Evaluate a policy: success % per task over seeded episodes", [](CLI::App& app) {
      struct Opt {
        std::string policy = "expert", json_out, oracle = "policy";
        std::vector<std::string> tasks;
        bool quiet = false;
        int execute = 0;
        sim::EvalOptions e;
      };
      auto o = std::make_shared<Opt>();
      app.add_option("--policy", o->policy, "expert, random, noop, or a run folder from owl sim train")
          ->capture_default_str();
      app.add_option("-t,--task", o->tasks, "task id (repeatable; default: all)");
      app.add_option("-k,--episodes", o->e.episodes, "episodes per task")->capture_default_str();
      app.add_option("--seed", o->e.seed, "base seed (episode seed = seed + 1000*task + k)")
          ->check(kSeedRange)
          ->capture_default_str();
      app.add_option("--json", o->json_out, "also write per-episode results and the summary as JSON");
      app.add_option("--videos", o->e.video_dir,
                     "write rollout videos (the policy camera, 20 fps) of the first --video-episodes episodes of each "
                     "task here: TASK-KKK-success|failure|unstable.mp4");
      app.add_option("--video-episodes", o->e.video_episodes, "episodes per task with a video (and a trace)")
          ->capture_default_str();
      app.add_option("--traces", o->e.trace_dir,
                     "write step traces of the first --video-episodes episodes of each task here: TASK-KKK.jsonl, a "
                     "line per step (proprio, action, the goal's and the moved object's positions), then the outcome");
      app.add_option("--video-size", o->e.video_size, "video width and height (even)")->capture_default_str();
      app.add_option("--oracle-goal", o->oracle,
                     "the goal's world position at the end of proprio (owl sim demos --oracle-goal): policy (a run's "
                     "config.json oracle_goal; off for built-ins), on or off (refused when the run disagrees)")
          ->check(CLI::IsMember({"policy", "on", "off"}))
          ->capture_default_str();
      app.add_option("--execute", o->execute,
                     "actions of each predicted chunk executed before the policy is queried again: 1 re-plans at "
                     "every step (closed loop), 0 executes the whole chunk open-loop (openvla-oft's way)")
          ->check(CLI::Range(0, 1024))
          ->capture_default_str();
      app.add_flag("-q,--quiet", o->quiet, "no progress");
      return owl::Run([o] {
        if (o->e.episodes < 1) throw owl::UsageError("--episodes must be at least 1");
        if (o->e.video_episodes < 0) throw owl::UsageError("--video-episodes must not be negative");
        if (o->e.video_size < 16 || o->e.video_size > 4096 || o->e.video_size % 2)
          throw owl::UsageError(fmt::format("--video-size {}: must be even, 16..4096", o->e.video_size));
        o->e.tasks = o->tasks;
        auto policy = sim::make_policy(o->policy);
        if (o->execute > policy->chunk())
          throw owl::UsageError(fmt::format("--execute {}: policy {} predicts {} action(s) a query", o->execute,
                                            o->policy, policy->chunk()));
        policy->set_execute(o->execute);
        if (o->oracle != "policy") o->e.oracle_goal = o->oracle == "on";
        const auto trained = policy->oracle_goal();
        if (o->e.oracle_goal && trained && *trained != *o->e.oracle_goal)
          throw sim::SimError(fmt::format(
              "{}: trained {} the oracle goal in proprio (config.json oracle_goal {}), --oracle-goal {} disagrees; "
              "leave --oracle-goal out to follow the run",
              o->policy, *trained ? "with" : "without", *trained ? "true" : "false", o->oracle));
        const bool oracle = o->e.oracle_goal.value_or(trained.value_or(false));
        Progress progress("eval " + o->policy, 0, "episodes");
        progress.set_enabled(!o->quiet);
        nlohmann::json episodes = nlohmann::json::array();
        o->e.on_episode = [&](const sim::EpisodeResult& r, int done, int total) {
          progress.set_total(total);
          progress.update(done);
          episodes.push_back({{"task", r.task},
                              {"seed", r.seed},
                              {"success", r.success},
                              {"unstable", r.unstable},
                              {"steps", r.steps}});
          if (!r.video.empty()) episodes.back()["video"] = r.video;
        };
        auto results = sim::evaluate(*policy, o->e);
        progress.finish();
        const int executed = o->execute > 0 ? o->execute : policy->chunk();
        fmt::print(
            "policy {}, {} episodes per task, seed {}{}{}\n", o->policy, o->e.episodes, o->e.seed,
            oracle ? ", oracle goal in proprio" : "",
            policy->chunk() > 1 ? fmt::format(", {} of each {}-action chunk executed", executed, policy->chunk()) : "");
        fmt::print("{:<11} {:>8} {:>15} {:>9} {:>10}\n", "task", "success", "95% interval", "unstable", "steps(ok)");
        int n = 0, s = 0;
        nlohmann::json summary = nlohmann::json::array();
        for (const auto& r : results) {
          auto [lo, hi] = r.interval();
          fmt::print("{:<11} {:>7.1f}% {:>6.1f}%..{:>5.1f}% {:>9} {:>10.1f}\n", r.task, 100 * r.rate(), 100 * lo,
                     100 * hi, r.unstable, r.mean_steps);
          n += r.episodes, s += r.successes;
          summary.push_back({{"task", r.task},
                             {"episodes", r.episodes},
                             {"successes", r.successes},
                             {"rate", r.rate()},
                             {"ci95", {lo, hi}},
                             {"unstable", r.unstable},
                             {"mean_steps", r.mean_steps}});
        }
        fmt::print("{:<11} {:>7.1f}%\n", "overall", n ? 100.0 * s / n : 0.0);
        if (!o->json_out.empty()) {
          const auto parent = std::filesystem::path(o->json_out).parent_path();
          if (!parent.empty()) std::filesystem::create_directories(parent);
          std::ofstream f(o->json_out);
          f << nlohmann::json{{"policy", o->policy},      {"seed", o->e.seed},   {"oracle_goal", oracle},
                              {"chunk", policy->chunk()}, {"execute", executed}, {"tasks", summary},
                              {"episodes", episodes}}
                   .dump(1)
            << "\n";
          if (!f) throw std::runtime_error(o->json_out + ": write failed");
        }
        return 0;
      });
    }};
