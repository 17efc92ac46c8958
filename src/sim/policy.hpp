// The policy interface and the evaluation harness.
//
// A policy sees an Observation per control step (the task, its instruction, the camera image at the
// policy's input size, proprio) and returns one action. Chunking policies keep their own queue.
// `env` gives the privileged simulator state; only scripted experts may read it.
//
//   auto policy = sim::make_builtin_policy("expert");
//   sim::EvalOptions opt{.tasks = {"reach", "push"}, .episodes = 20, .seed = 1000};
//   for (auto& r : sim::evaluate(*policy, opt)) fmt::print("{} {:.0f}%\n", r.task, 100 * r.rate());
#pragma once

#include "sim/env.hpp"
#include "sim/render.hpp"

#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

namespace d2e::sim {

struct Observation {
  const TaskInfo* task = nullptr;
  int task_index = 0;
  int step = 0;
  const Image* image = nullptr;   // null when the policy does not want images
  const Image* image2 = nullptr;  // the task's second_camera, when the policy wants a second view
  std::vector<float> proprio;
  const Env* env = nullptr;
};

class Policy {
 public:
  virtual ~Policy() = default;
  virtual std::string name() const = 0;
  virtual bool wants_images() const { return true; }
  virtual int image_size() const { return 64; }
  // Whether it also reads the task's second camera (Observation::image2, the same size).
  virtual bool wants_second_view() const { return false; }
  // Whether the proprio it reads ends with the goal's position (Env::set_oracle_goal): a trained run's setting;
  // nullopt for policies that do not care (the built-ins).
  virtual std::optional<bool> oracle_goal() const { return std::nullopt; }
  // Whether it then reads the moved object's position (Env::set_oracle_object): a trained run's setting, which
  // evaluation follows; false for the built-ins.
  virtual bool oracle_object() const { return false; }
  // Actions one query yields (a learned policy's chunk); 1 for the built-ins.
  virtual int chunk() const { return 1; }
  // Execute only the first `steps` actions of each chunk, then query again (re-planning; 1 = closed loop at every
  // step). 0 = the whole chunk, open-loop (the default). Callers check 0 <= steps <= chunk().
  virtual void set_execute(int steps) { (void)steps; }
  virtual void reset(const Env& env) = 0;  // a new episode begins
  virtual std::vector<float> act(const Observation& obs) = 0;
  // The scripted expert's phase after the last act() (Expert::phase); -1 for every other policy.
  virtual int phase() const { return -1; }
};

// "expert" (the scripted expert), "random" (uniform actions, seeded per episode), "noop" (zeros; the
// gripper stays open).
std::unique_ptr<Policy> make_builtin_policy(const std::string& name);
const std::vector<std::string>& builtin_policies();

// A built-in name, else whatever the registered loader makes of `spec` (e.g. a trained run folder:
// d2e_policy registers one through owl). Throws SimError when neither applies.
using PolicyLoader = std::function<std::unique_ptr<Policy>(const std::string& spec)>;
void set_policy_loader(PolicyLoader loader);
std::unique_ptr<Policy> make_policy(const std::string& spec);

// Episode seeds: seed + 1000 * task index + episode, so tasks and episodes never share a seed.
uint64_t episode_seed(uint64_t seed, int task_index, int episode);

struct EpisodeResult {
  std::string task;
  uint64_t seed = 0;
  bool success = false, unstable = false;
  int steps = 0;
  std::string video;  // the rollout video, when one was written
};

struct TaskResult {
  std::string task;
  int episodes = 0, successes = 0, unstable = 0;
  double mean_steps = 0;  // over successful episodes
  double rate() const { return episodes ? static_cast<double>(successes) / episodes : 0; }
  // 95% Wilson score interval of the success rate.
  std::pair<double, double> interval() const;
};

struct EvalOptions {
  std::vector<std::string> tasks;  // empty: all
  int episodes = 10;
  uint64_t seed = 1000000;
  std::string scenes;  // scene folder; empty: scene_dir()
  // The oracle goal in proprio (Env::set_oracle_goal). nullopt: the policy's setting (off for the built-ins); a
  // value the policy's setting contradicts is refused (SimError) before any episode.
  std::optional<bool> oracle_goal;
  // Rollout videos for viewing: the first `video_episodes` episodes of each task from the task's policy camera at
  // video_size x video_size, 20 fps H.264, as VIDEO_DIR/TASK-KKK-success.mp4 (or -failure, -unstable).
  std::string video_dir;
  int video_episodes = 2, video_size = 128;
  // Step traces of the same first `video_episodes` episodes (trace_dir set, video_dir or not), as
  // TRACE_DIR/TASK-KKK.jsonl: per step the proprio the policy read, the action it took, and the goal's and the
  // moved object's world positions (Env::goal_position, Env::object_position), whatever the policy was shown; a
  // last line holds the outcome.
  std::string trace_dir;
  // Called after each episode (for progress and logs).
  std::function<void(const EpisodeResult&, int done, int total)> on_episode;
};

// Runs `episodes` seeded episodes per task; an unstable simulation counts as a failure.
std::vector<TaskResult> evaluate(Policy& policy, const EvalOptions& options);

// One episode with the policy; `on_step` (if set) sees each observation and the action taken. With a renderer
// every observation has the task's camera image, and with second_view (or when the policy wants one) also the
// task's second camera's (Observation::image2), rendered by the same renderer. `perturb` (if set) may change the
// action after on_step saw it and before the environment executes it (demos with action noise).
EpisodeResult run_episode(Env& env, Policy& policy, uint64_t seed, Renderer* renderer,
                          const std::function<void(const Observation&, const std::vector<float>&)>& on_step = {},
                          bool second_view = false, const std::function<void(std::vector<float>&)>& perturb = {});

}  // namespace d2e::sim
