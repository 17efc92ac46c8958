#include "sim/policy.hpp"

#include "media/video_writer.hpp"

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include <cmath>
#include <filesystem>
#include <fstream>

namespace d2e::sim {

namespace {

class ExpertPolicy : public Policy {
 public:
  std::string name() const override { return "expert"; }
  bool wants_images() const override { return false; }
  void reset(const Env& env) override { expert_ = env.make_expert(); }
  std::vector<float> act(const Observation& obs) override { return expert_->act(*obs.env); }
  int phase() const override { return expert_ ? expert_->phase() : -1; }

 private:
  std::unique_ptr<Expert> expert_;
};

class RandomPolicy : public Policy {
 public:
  std::string name() const override { return "random"; }
  bool wants_images() const override { return false; }
  void reset(const Env& env) override { rng_ = Rng(env.seed() ^ 0xA5A5A5A5ull); }
  std::vector<float> act(const Observation& obs) override {
    std::vector<float> a(obs.task->action_dim());
    for (float& v : a) v = static_cast<float>(rng_.uniform(-1, 1));
    return a;
  }

 private:
  Rng rng_{0};
};

class NoopPolicy : public Policy {
 public:
  std::string name() const override { return "noop"; }
  bool wants_images() const override { return false; }
  void reset(const Env&) override {}
  std::vector<float> act(const Observation& obs) override {
    std::vector<float> a(obs.task->action_dim(), 0.0f);
    if (obs.task->family == "manipulation") a[3] = -1.0f;
    return a;
  }
};

}  // namespace

const std::vector<std::string>& builtin_policies() {
  static const std::vector<std::string> names = {"expert", "random", "noop"};
  return names;
}

std::unique_ptr<Policy> make_builtin_policy(const std::string& name) {
  if (name == "expert") return std::make_unique<ExpertPolicy>();
  if (name == "random") return std::make_unique<RandomPolicy>();
  if (name == "noop") return std::make_unique<NoopPolicy>();
  throw SimError(fmt::format("unknown policy '{}' (built in: expert, random, noop)", name));
}

namespace {
PolicyLoader& loader() {
  static PolicyLoader l;
  return l;
}
}  // namespace

void set_policy_loader(PolicyLoader l) { loader() = std::move(l); }

std::unique_ptr<Policy> make_policy(const std::string& spec) {
  for (const auto& n : builtin_policies())
    if (n == spec) return make_builtin_policy(spec);
  if (loader()) return loader()(spec);
  return make_builtin_policy(spec);  // the unknown-name error
}

uint64_t episode_seed(uint64_t seed, int task_index, int episode) {
  return seed + 1000ull * static_cast<uint64_t>(task_index) + static_cast<uint64_t>(episode);
}

std::pair<double, double> TaskResult::interval() const {
  if (episodes == 0) return {0, 1};
  const double z = 1.96, n = episodes, p = rate();
  double denom = 1 + z * z / n;
  double centre = (p + z * z / (2 * n)) / denom;
  double half = z * std::sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom;
  return {std::max(0.0, centre - half), std::min(1.0, centre + half)};
}

EpisodeResult run_episode(Env& env, Policy& policy, uint64_t seed, Renderer* renderer,
                          const std::function<void(const Observation&, const std::vector<float>&)>& on_step,
                          bool second_view, const std::function<void(std::vector<float>&)>& perturb) {
  env.reset(seed);
  policy.reset(env);
  Observation obs;
  obs.task = &env.task();
  obs.task_index = task_index(env.task().id);
  obs.env = &env;
  Image image, image2;
  int camera = -1, camera2 = -1;
  second_view = renderer && (second_view || policy.wants_second_view());
  if (renderer) {
    camera = env.id(mjOBJ_CAMERA, env.task().camera.c_str());
    image = {renderer->width(), renderer->height(),
             std::vector<uint8_t>(static_cast<size_t>(renderer->width()) * renderer->height() * 3)};
  }
  if (second_view) {
    if (env.task().second_camera.empty()) throw SimError("task " + env.task().id + " has no second camera");
    camera2 = env.id(mjOBJ_CAMERA, env.task().second_camera.c_str());
    image2 = image;
  }
  while (!env.done()) {
    obs.step = env.steps();
    obs.proprio = env.proprio();
    if (renderer) {
      renderer->render_into(env.data(), camera, image.rgb.data());
      obs.image = &image;
    }
    if (second_view) {
      renderer->render_into(env.data(), camera2, image2.rgb.data());
      obs.image2 = &image2;
    }
    std::vector<float> action = policy.act(obs);
    if (static_cast<int>(action.size()) != env.task().action_dim())
      throw SimError(fmt::format("policy {} returned {} action values for task {}, expected {}", policy.name(),
                                 action.size(), env.task().id, env.task().action_dim()));
    if (on_step) on_step(obs, action);
    if (perturb) perturb(action);
    env.step(action);
  }
  return {env.task().id, seed, env.success(), env.unstable(), env.steps(), {}};
}

std::vector<TaskResult> evaluate(Policy& policy, const EvalOptions& options) {
  std::vector<std::string> ids = options.tasks;
  if (ids.empty())
    for (const auto& t : tasks()) ids.push_back(t.id);
  for (const auto& id : ids) find_task(id);  // reject unknown ids before running anything
  const std::optional<bool> wants = policy.oracle_goal();
  if (options.oracle_goal && wants && *options.oracle_goal != *wants)
    throw SimError(
        fmt::format("policy {} was trained {} the oracle goal in proprio; evaluating it {} feeds other "
                    "proprio than it learned from (leave the oracle setting to the policy)",
                    policy.name(), *wants ? "with" : "without", *options.oracle_goal ? "with it" : "without it"));
  const bool oracle = options.oracle_goal.value_or(wants.value_or(false));
  std::vector<TaskResult> results;
  const int total = static_cast<int>(ids.size()) * options.episodes;
  int done = 0;
  for (const auto& id : ids) {
    auto env = make_env(id, options.scenes);
    env->set_oracle_goal(oracle);
    env->set_oracle_object(policy.oracle_object());
    std::unique_ptr<Renderer> renderer;
    if (policy.wants_images())
      renderer = std::make_unique<Renderer>(env->model(), policy.image_size(), policy.image_size());
    TaskResult r;
    r.task = id;
    double steps = 0;
    std::unique_ptr<Renderer> video_renderer;
    if (!options.video_dir.empty() && options.video_episodes > 0) {
      if (options.video_size < 16 || options.video_size % 2)
        throw SimError(fmt::format("video size {}: must be even and at least 16", options.video_size));
      std::filesystem::create_directories(options.video_dir);
      video_renderer = std::make_unique<Renderer>(env->model(), options.video_size, options.video_size);
    }
    if (!options.trace_dir.empty()) std::filesystem::create_directories(options.trace_dir);
    for (int k = 0; k < options.episodes; ++k) {
      const uint64_t seed = episode_seed(options.seed, task_index(id), k);
      EpisodeResult e;
      std::ofstream trace;
      std::string trace_path;
      if (!options.trace_dir.empty() && k < options.video_episodes) {
        trace_path = (std::filesystem::path(options.trace_dir) / fmt::format("{}-{:03}.jsonl", id, k)).string();
        trace.open(trace_path);
        if (!trace) throw SimError(trace_path + ": cannot create");
      }
      auto trace_step = [&](const Observation& o, const std::vector<float>& a) {
        if (!trace.is_open()) return;
        trace << nlohmann::json{{"step", o.step},
                                {"proprio", o.proprio},
                                {"action", a},
                                {"goal", env->goal_position()},
                                {"object", env->object_position()}}
                     .dump()
              << "\n";
      };
      if (video_renderer && k < options.video_episodes) {
        const int camera = env->id(mjOBJ_CAMERA, env->task().camera.c_str());
        const std::string tmp =
            (std::filesystem::path(options.video_dir) / fmt::format("{}-{:03}.partial.mp4", id, k)).string();
        media::VideoWriterOptions vo;
        vo.fps_num = 20;  // the control rate
        vo.preset = "veryfast";
        vo.format = "mp4";
        media::VideoWriter writer(tmp, options.video_size, options.video_size, media::InputPixels::RGB24, vo);
        std::vector<uint8_t> rgb(static_cast<size_t>(options.video_size) * options.video_size * 3);
        auto frame = [&] {
          video_renderer->render_into(env->data(), camera, rgb.data());
          writer.write(rgb.data());
        };
        e = run_episode(*env, policy, seed, renderer.get(), [&](const Observation& o, const std::vector<float>& a) {
          trace_step(o, a);
          frame();
        });
        frame();  // the state the episode ended in
        writer.finish();
        const std::string outcome = e.success ? "success" : e.unstable ? "unstable" : "failure";
        const auto final_path = std::filesystem::path(options.video_dir) /
                                fmt::format("{}-{:03}-{}.mp4", id, k, outcome);
        std::filesystem::rename(tmp, final_path);
        e.video = final_path.string();
      } else if (trace.is_open()) {
        e = run_episode(*env, policy, seed, renderer.get(), trace_step);
      } else {
        e = run_episode(*env, policy, seed, renderer.get());
      }
      if (trace.is_open()) {
        trace << nlohmann::json{{"seed", seed}, {"success", e.success}, {"unstable", e.unstable}, {"steps", e.steps}}
                     .dump()
              << "\n";
        trace.close();
        if (!trace) throw SimError(trace_path + ": write failed");
      }
      ++r.episodes;
      r.successes += e.success;
      r.unstable += e.unstable;
      if (e.success) steps += e.steps;
      if (options.on_episode) options.on_episode(e, ++done, total);
    }
    r.mean_steps = r.successes ? steps / r.successes : 0;
    results.push_back(r);
  }
  return results;
}

}  // namespace d2e::sim
