// d2e::sim — small MuJoCo benchmark tasks in the spirit of LIBERO (manipulation) and CANVAS (navigation).
//
//   auto env = sim::make_env("pick_place");          // loads sim/scenes/pick_place.xml
//   env->reset(7);                                    // seeded initial state
//   auto expert = env->make_expert();
//   while (!env->done()) env->step(expert->act(*env));
//   bool ok = env->success();
//
// Actions are floats in [-1, 1]. Manipulation (4): end-effector delta x, y, z (times 2 cm per step)
// and gripper (-1 open, +1 closed). Navigation (2): forward speed (times 0.5 m/s) and turn rate
// (times 1.5 rad/s). One step is 50 ms of simulated time (20 Hz control).
#pragma once

#include "util/error.hpp"

#include <mujoco/mujoco.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <memory>
#include <span>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

namespace d2e::sim {

// Bad scene files, unknown task ids, bad actions. Text says what, where and what was expected.
struct SimError : d2e::Error {  // the reason alone
  explicit SimError(const std::string& what) : d2e::Error(what) {}
};

struct TaskInfo {
  std::string id;           // "reach", "push", "pick_place", "stack", "nav"
  std::string family;       // "manipulation" or "navigation"
  std::string instruction;  // the language instruction that conditions a policy
  std::string scene;        // scene file name under the scene folder
  std::string camera;       // the policy's camera
  int step_limit = 0;
  std::vector<std::string> action_names;
  std::vector<std::string> proprio_names;
  // The second view a policy may ask for (Policy::wants_second_view, owl sim demos --second-view): the arm
  // tasks' topdown camera, which sees x and y where the agent view confuses depth with height; nav's overview.
  std::string second_camera;
  int action_dim() const { return static_cast<int>(action_names.size()); }
  int proprio_dim() const { return static_cast<int>(proprio_names.size()); }
};

// The names of the proprio values an Env gives: the task's proprio_names, then, with the oracle goal
// (Env::set_oracle_goal), "goal_x", "goal_y", "goal_z", then, with the oracle object (Env::set_oracle_object),
// "object_x", "object_y", "object_z".
std::vector<std::string> proprio_names(const TaskInfo& task, bool oracle_goal, bool oracle_object = false);
inline constexpr int kOracleGoalDim = 3, kOracleObjectDim = 3;

// All tasks, in a fixed order (their index is the task's integer id).
const std::vector<TaskInfo>& tasks();
// Throws SimError listing the known ids.
const TaskInfo& find_task(std::string_view id);
int task_index(std::string_view id);

// The folder holding the MJCF scenes: $D2E_SIM_SCENES if set, else the source tree's sim/scenes.
std::string scene_dir();

// Loads an MJCF file; throws SimError naming the file and MuJoCo's message.
struct ModelDeleter {
  void operator()(mjModel* m) const { mj_deleteModel(m); }
};
using ModelPtr = std::unique_ptr<mjModel, ModelDeleter>;
ModelPtr load_model(const std::string& path);

class Env;

// A scripted expert: reads the privileged simulator state, returns the next action.
class Expert {
 public:
  virtual ~Expert() = default;
  virtual std::vector<float> act(const Env& env) = 0;
  // The phase the last act() acted in (the place expert's above, descend, close, ...), or -1 for an expert
  // without phases. owl sim demos records it per step (phases.npy), and owl sim train --event-weight draws the
  // steps where it changes more often.
  virtual int phase() const { return -1; }
};

struct StepResult {
  bool done = false;  // success, step limit or unstable
  bool success = false;
  bool unstable = false;  // NaN / diverged state: the episode ends as a failure
};

class Env {
 public:
  virtual ~Env();
  Env(const Env&) = delete;
  Env& operator=(const Env&) = delete;

  const TaskInfo& task() const { return *task_; }
  const mjModel* model() const { return model_.get(); }
  const mjData* data() const { return data_; }
  // For tools and tests that perturb the state directly (e.g. to check the NaN handling).
  mjData* mutable_data() { return data_; }

  // Seeded initial state; the same seed gives the same state bit for bit.
  void reset(uint64_t seed);
  // Applies one action (size task().action_dim(); values clipped to [-1, 1]) for one control step.
  StepResult step(std::span<const float> action);
  bool success() const { return success_; }
  bool unstable() const { return unstable_; }
  // Done on success (or `after_success` steps after it), the step limit, or an unstable state.
  bool done() const {
    return unstable_ || steps_ >= task_->step_limit || (success_ && steps_ >= success_step_ + after_success_);
  }
  // Keep stepping `k` more steps once the task is solved (success stays latched): demonstrations then
  // hold states at and past the goal, which a policy that stopped at success never saw (issue 26).
  // Evaluation leaves it at 0. Kept across reset().
  void set_steps_after_success(int k) { after_success_ = k < 0 ? 0 : k; }
  int steps() const { return steps_; }
  uint64_t seed() const { return seed_; }

  // The task's proprio values, then, with the oracle goal, goal_position() (see proprio_names()).
  std::vector<float> proprio() const;
  int proprio_dim() const {
    return task_->proprio_dim() + (oracle_goal_ ? kOracleGoalDim : 0) + (oracle_object_ ? kOracleObjectDim : 0);
  }
  // Appends the goal's world position to proprio(): privileged information a camera-only policy must infer, given
  // to check that the control path can use it at all (issue 26: the oracle must solve reach). Kept across reset().
  void set_oracle_goal(bool on) { oracle_goal_ = on; }
  bool oracle_goal() const { return oracle_goal_; }
  // Appends object_position() after the goal (issue 26: with the goal and the block, does the control path
  // solve push, pick_place and stack, that is, is what fails the camera or the rest?). Kept across reset().
  void set_oracle_object(bool on) { oracle_object_ = on; }
  bool oracle_object() const { return oracle_object_; }
  // The world position of what the task moves: push's, pick_place's and stack's red block; the origin for tasks
  // that move nothing but the agent (reach, nav).
  virtual std::array<double, 3> object_position() const { return {0, 0, 0}; }
  // Where the task wants things to end up, in world coordinates: reach's marker, push's green disk, the point
  // over the bin's floor where pick_place's block rests, the top of stack's blue block, nav's red ball.
  virtual std::array<double, 3> goal_position() const = 0;
  // qpos and qvel, for reproducibility checks.
  std::vector<double> state() const;

  virtual std::unique_ptr<Expert> make_expert() const = 0;

  // Names a body/site/joint id; throws SimError if the scene lacks it.
  int id(mjtObj type, const char* name) const;

 protected:
  Env(const TaskInfo& task, ModelPtr model);
  virtual void randomize(uint64_t seed) = 0;  // place objects; called after mj_resetData
  virtual void apply_action(std::span<const float> a) = 0;
  virtual void before_substep() {}
  virtual bool check_success() const = 0;
  virtual void write_proprio(std::vector<float>& out) const = 0;
  virtual int substeps() const;

  const TaskInfo* task_;
  ModelPtr model_;
  mjData* data_ = nullptr;

 private:
  bool success_ = false, unstable_ = false, oracle_goal_ = false, oracle_object_ = false;
  int steps_ = 0, success_step_ = 0, after_success_ = 0;
  uint64_t seed_ = 0;
};

// Creates the task's environment from scene_dir() (or `scenes` when not empty).
std::unique_ptr<Env> make_env(std::string_view task_id, const std::string& scenes = {});

// Deterministic random numbers (splitmix64 / xoshiro-free: the same on every platform and stdlib).
class Rng {
 public:
  // The seed is hashed (SplitMix64's output function) into the start state, so that consecutive seeds
  // give unrelated streams: with the state seed * gamma + c, seed + 1's stream was seed's shifted by
  // one draw (episode k+1's arm x equalled episode k's arm y; issue 26).
  explicit Rng(uint64_t seed) : s_(mix(seed ^ 0x6A09E667F3BCC909ull)) {}
  uint64_t next() { return mix(s_ += 0x9E3779B97F4A7C15ull); }
  double uniform() { return static_cast<double>(next() >> 11) * 0x1.0p-53; }
  double uniform(double lo, double hi) { return lo + (hi - lo) * uniform(); }
  // A standard normal draw (Box-Muller from two uniform draws).
  double normal() {
    const double u1 = std::max(uniform(), 1e-300), u2 = uniform();
    return std::sqrt(-2 * std::log(u1)) * std::cos(2 * M_PI * u2);
  }

 private:
  static uint64_t mix(uint64_t z) {
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
  }
  uint64_t s_;
};

}  // namespace d2e::sim
