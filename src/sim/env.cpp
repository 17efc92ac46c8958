#include "sim/env.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>

namespace d2e::sim {

namespace {

const std::vector<std::string> kArmActions = {"dx", "dy", "dz", "gripper"};
const std::vector<std::string> kArmProprio = {"ee_x", "ee_y", "ee_z", "gripper_opening"};

}  // namespace

const std::vector<TaskInfo>& tasks() {
  static const std::vector<TaskInfo> all = {
      {"reach", "manipulation", "reach the red marker", "reach.xml", "agentview", 80, kArmActions, kArmProprio,
       "topdown"},
      {"push", "manipulation", "push the red block onto the green disk", "push.xml", "agentview", 200, kArmActions,
       kArmProprio, "topdown"},
      {"pick_place", "manipulation", "put the red block in the blue bin", "pick_place.xml", "agentview", 200,
       kArmActions, kArmProprio, "topdown"},
      {"stack", "manipulation", "stack the red block on the blue block", "stack.xml", "agentview", 200, kArmActions,
       kArmProprio, "topdown"},
      {"nav",
       "navigation",
       "go to the red ball",
       "nav.xml",
       "ego",
       400,
       {"forward", "turn"},
       {"x", "y", "cos_yaw", "sin_yaw"},
       "overview"},
  };
  return all;
}

int task_index(std::string_view id) {
  const auto& all = tasks();
  for (size_t i = 0; i < all.size(); ++i)
    if (all[i].id == id) return static_cast<int>(i);
  std::string known;
  for (const auto& t : all) known += (known.empty() ? "" : ", ") + t.id;
  throw SimError(fmt::format("unknown task '{}' (known: {})", id, known));
}

const TaskInfo& find_task(std::string_view id) { return tasks()[task_index(id)]; }

std::vector<std::string> proprio_names(const TaskInfo& task, bool oracle_goal, bool oracle_object) {
  std::vector<std::string> names = task.proprio_names;
  if (oracle_goal) names.insert(names.end(), {"goal_x", "goal_y", "goal_z"});
  if (oracle_object) names.insert(names.end(), {"object_x", "object_y", "object_z"});
  return names;
}

std::string scene_dir() {
  if (const char* env = std::getenv("D2E_SIM_SCENES"); env && *env) return env;
  return D2E_SIM_SCENE_DIR;
}

ModelPtr load_model(const std::string& path) {
  // MuJoCo's default warning handler also appends to MUJOCO_LOG.TXT in the working folder.
  static const bool quiet = [] {
    mju_user_warning = [](const char* msg) { std::fprintf(stderr, "mujoco warning: %s\n", msg); };
    return true;
  }();
  (void)quiet;
  if (!std::filesystem::exists(path)) throw SimError(path + ": scene file not found");
  char err[1024] = {0};
  mjModel* m = mj_loadXML(path.c_str(), nullptr, err, sizeof err);
  if (!m) throw SimError(fmt::format("{}: MuJoCo could not load the scene: {}", path, err));
  return ModelPtr(m);
}

Env::Env(const TaskInfo& task, ModelPtr model) : task_(&task), model_(std::move(model)) {
  data_ = mj_makeData(model_.get());
  if (!data_) throw SimError(task.scene + ": MuJoCo could not allocate the simulation data");
}

Env::~Env() {
  if (data_) mj_deleteData(data_);
}

int Env::id(mjtObj type, const char* name) const {
  int i = mj_name2id(model_.get(), type, name);
  if (i < 0) throw SimError(fmt::format("{}: scene has no {} named '{}'", task_->scene, mju_type2Str(type), name));
  return i;
}

int Env::substeps() const { return static_cast<int>(std::lround(0.05 / model_->opt.timestep)); }

void Env::reset(uint64_t seed) {
  seed_ = seed;
  steps_ = success_step_ = 0;
  success_ = unstable_ = false;
  mj_resetData(model_.get(), data_);
  randomize(seed);
  mj_forward(model_.get(), data_);
}

StepResult Env::step(std::span<const float> action) {
  if (static_cast<int>(action.size()) != task_->action_dim())
    throw SimError(
        fmt::format("task {}: action has {} values, expected {}", task_->id, action.size(), task_->action_dim()));
  StepResult r;
  if (done()) {
    r.done = true;
    r.success = success_;
    r.unstable = unstable_;
    return r;
  }
  std::vector<float> a(action.begin(), action.end());
  for (float& v : a) v = std::isfinite(v) ? std::clamp(v, -1.0f, 1.0f) : 0.0f;
  apply_action(a);
  const int n = substeps();
  for (int i = 0; i < n && !unstable_; ++i) {
    before_substep();
    mj_step(model_.get(), data_);
    for (int k = 0; k < model_->nq; ++k)
      if (!std::isfinite(data_->qpos[k])) unstable_ = true;
    for (int k = 0; k < model_->nv; ++k)
      if (!std::isfinite(data_->qvel[k]) || std::abs(data_->qvel[k]) > 1e3) unstable_ = true;
    // MuJoCo itself resets the state when it finds NaN/huge positions, velocities or accelerations
    // (and counts a warning); such an episode is over.
    for (int w : {mjWARN_BADQPOS, mjWARN_BADQVEL, mjWARN_BADQACC})
      if (data_->warning[w].number > 0) unstable_ = true;
  }
  ++steps_;
  if (!unstable_ && !success_) {  // latched: once solved, the episode stays a success
    success_ = check_success();
    if (success_) success_step_ = steps_;
  }
  r.done = done();
  r.success = success_;
  r.unstable = unstable_;
  return r;
}

std::vector<float> Env::proprio() const {
  std::vector<float> out;
  out.reserve(proprio_dim());
  write_proprio(out);
  if (oracle_goal_)
    for (double v : goal_position()) out.push_back(static_cast<float>(v));
  if (oracle_object_)
    for (double v : object_position()) out.push_back(static_cast<float>(v));
  return out;
}

std::vector<double> Env::state() const {
  std::vector<double> s(data_->qpos, data_->qpos + model_->nq);
  s.insert(s.end(), data_->qvel, data_->qvel + model_->nv);
  return s;
}

std::unique_ptr<Env> make_manipulation_env(const TaskInfo& task, ModelPtr model);
std::unique_ptr<Env> make_navigation_env(const TaskInfo& task, ModelPtr model);

std::unique_ptr<Env> make_env(std::string_view task_id, const std::string& scenes) {
  const TaskInfo& t = find_task(task_id);
  std::string dir = scenes.empty() ? scene_dir() : scenes;
  ModelPtr m = load_model((std::filesystem::path(dir) / t.scene).string());
  if (t.family == "navigation") return make_navigation_env(t, std::move(m));
  return make_manipulation_env(t, std::move(m));
}

}  // namespace d2e::sim
