// The manipulation suite: a Cartesian gantry arm with a two-finger gripper (sim/scenes/arm.xml) and
// four tasks (reach, push, pick_place, stack), each with a scripted expert.
#include "sim/env.hpp"

#include <algorithm>
#include <array>
#include <cmath>

namespace d2e::sim {

namespace {

using Vec3 = std::array<double, 3>;

constexpr double kStep = 0.02;       // metres per unit action per control step
constexpr double kFingerMax = 0.04;  // opening of each finger
constexpr double kHandZ = 0.2;       // world z of the grip site when arm_z = 0

double dist(const Vec3& a, const Vec3& b) {
  return std::sqrt((a[0] - b[0]) * (a[0] - b[0]) + (a[1] - b[1]) * (a[1] - b[1]) + (a[2] - b[2]) * (a[2] - b[2]));
}
double dist_xy(const Vec3& a, const Vec3& b) { return std::hypot(a[0] - b[0], a[1] - b[1]); }

class ArmEnv : public Env {
 public:
  ArmEnv(const TaskInfo& task, ModelPtr model) : Env(task, std::move(model)) {
    for (int i = 0; i < 3; ++i) {
      static const char* names[3] = {"arm_x", "arm_y", "arm_z"};
      int j = id(mjOBJ_JOINT, names[i]);
      arm_q_[i] = model_->jnt_qposadr[j];
    }
    z_dof_ = model_->jnt_dofadr[id(mjOBJ_JOINT, "arm_z")];
    finger_q_[0] = model_->jnt_qposadr[id(mjOBJ_JOINT, "finger_l")];
    finger_q_[1] = model_->jnt_qposadr[id(mjOBJ_JOINT, "finger_r")];
    grip_ = id(mjOBJ_SITE, "grip");
    hand_mass_ = model_->body_subtreemass[id(mjOBJ_BODY, "hand")];
    if (model_->nu != 5) throw SimError(task.scene + ": expected the arm's 5 actuators (act_x/y/z, act_fl/fr)");
  }

  Vec3 grip() const {
    return {data_->site_xpos[3 * grip_], data_->site_xpos[3 * grip_ + 1], data_->site_xpos[3 * grip_ + 2]};
  }
  double opening() const { return data_->qpos[finger_q_[0]] + data_->qpos[finger_q_[1]]; }

  Vec3 body_pos(int body) const {
    return {data_->xpos[3 * body], data_->xpos[3 * body + 1], data_->xpos[3 * body + 2]};
  }
  double body_speed(int free_joint) const {
    const double* v = data_->qvel + model_->jnt_dofadr[free_joint];
    return std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
  }

 protected:
  // Places the arm at a random start above the table, gripper open.
  void place_arm(Rng& rng) {
    double q[3] = {rng.uniform(-0.06, 0.06), rng.uniform(-0.06, 0.06), rng.uniform(-0.06, 0.02)};
    for (int i = 0; i < 3; ++i) {
      data_->qpos[arm_q_[i]] = q[i];
      data_->ctrl[i] = q[i];
    }
    data_->qpos[finger_q_[0]] = data_->qpos[finger_q_[1]] = kFingerMax;
    data_->ctrl[3] = data_->ctrl[4] = kFingerMax;
  }
  // Puts a free-joint body at (x, y, z) with the given yaw, at rest.
  void place_free(int joint, double x, double y, double z, double yaw) {
    double* q = data_->qpos + model_->jnt_qposadr[joint];
    q[0] = x, q[1] = y, q[2] = z;
    q[3] = std::cos(yaw / 2), q[4] = 0, q[5] = 0, q[6] = std::sin(yaw / 2);
  }

  void apply_action(std::span<const float> a) override {
    Vec3 g = grip();
    for (int i = 0; i < 3; ++i) {
      double target = g[i] + kStep * a[i] - (i == 2 ? kHandZ : 0.0);
      const double* range = model_->actuator_ctrlrange + 2 * i;
      data_->ctrl[i] = std::clamp(target, range[0], range[1]);
    }
    double open = (1.0 - a[3]) / 2 * kFingerMax;
    data_->ctrl[3] = data_->ctrl[4] = open;
  }
  void before_substep() override { data_->qfrc_applied[z_dof_] = hand_mass_ * -model_->opt.gravity[2]; }

  void write_proprio(std::vector<float>& out) const override {
    Vec3 g = grip();
    out.insert(out.end(), {static_cast<float>(g[0]), static_cast<float>(g[1]), static_cast<float>(g[2]),
                           static_cast<float>(opening())});
  }

  int arm_q_[3] = {0, 0, 0};
  int finger_q_[2] = {0, 0};
  int z_dof_ = 0, grip_ = 0;
  double hand_mass_ = 0;
};

// Moves the grip site toward `target` (at most one full step per axis), with the given gripper command.
std::vector<float> move_to(const Vec3& grip, const Vec3& target, float gripper, double gain = 1.0) {
  std::vector<float> a(4);
  for (int i = 0; i < 3; ++i) a[i] = static_cast<float>(std::clamp(gain * (target[i] - grip[i]) / kStep, -1.0, 1.0));
  a[3] = gripper;
  return a;
}

// ---------------------------------------------------------------- reach
class ReachEnv : public ArmEnv {
 public:
  ReachEnv(const TaskInfo& t, ModelPtr m) : ArmEnv(t, std::move(m)) { target_ = id(mjOBJ_BODY, "target"); }
  Vec3 target() const { return body_pos(target_); }
  Vec3 goal_position() const override { return target(); }
  std::unique_ptr<Expert> make_expert() const override;

 protected:
  void randomize(uint64_t seed) override {
    Rng rng(seed);
    place_arm(rng);
    Vec3 start = {data_->qpos[arm_q_[0]], data_->qpos[arm_q_[1]], data_->qpos[arm_q_[2]] + kHandZ};
    Vec3 p;
    do {
      p = {rng.uniform(-0.2, 0.2), rng.uniform(-0.2, 0.2), rng.uniform(0.04, 0.25)};
    } while (dist(p, start) < 0.12);
    for (int i = 0; i < 3; ++i) model_->body_pos[3 * target_ + i] = p[i];
  }
  bool check_success() const override { return dist(grip(), target()) < 0.025; }
  int target_ = 0;
};

struct ReachExpert : Expert {
  std::vector<float> act(const Env& env) override {
    const auto& e = static_cast<const ReachEnv&>(env);
    return move_to(e.grip(), e.target(), -1.0f, 0.8);
  }
};
std::unique_ptr<Expert> ReachEnv::make_expert() const { return std::make_unique<ReachExpert>(); }

// ---------------------------------------------------------------- push
class PushEnv : public ArmEnv {
 public:
  PushEnv(const TaskInfo& t, ModelPtr m) : ArmEnv(t, std::move(m)) {
    block_ = id(mjOBJ_BODY, "block");
    block_joint_ = id(mjOBJ_JOINT, "block");
    goal_ = id(mjOBJ_BODY, "goal");
  }
  Vec3 block() const { return body_pos(block_); }
  Vec3 goal() const { return body_pos(goal_); }
  Vec3 goal_position() const override { return goal(); }
  Vec3 object_position() const override { return block(); }
  std::unique_ptr<Expert> make_expert() const override;

 protected:
  void randomize(uint64_t seed) override {
    Rng rng(seed);
    place_arm(rng);
    double bx, by, gx, gy;
    do {
      bx = rng.uniform(-0.15, 0.15), by = rng.uniform(-0.15, 0.15);
      double ang = rng.uniform(0, 2 * M_PI), r = rng.uniform(0.1, 0.16);
      gx = bx + r * std::cos(ang), gy = by + r * std::sin(ang);
    } while (std::abs(gx) > 0.22 || std::abs(gy) > 0.22);
    place_free(block_joint_, bx, by, 0.02, rng.uniform(-0.5, 0.5));
    model_->body_pos[3 * goal_] = gx;
    model_->body_pos[3 * goal_ + 1] = gy;
  }
  bool check_success() const override { return dist_xy(block(), goal()) < 0.03 && block()[2] < 0.03; }
  int block_ = 0, block_joint_ = 0, goal_ = 0;
};

// Closes the gripper, gets behind the block on the goal line, lowers, pushes; re-approaches when the
// block leaves the line.
struct PushExpert : Expert {
  bool pushing = false;
  std::vector<float> act(const Env& env) override {
    const auto& e = static_cast<const PushEnv&>(env);
    Vec3 g = e.grip(), b = e.block(), goal = e.goal();
    double ux = goal[0] - b[0], uy = goal[1] - b[1];
    double n = std::hypot(ux, uy);
    if (n < 1e-6) return move_to(g, g, 1.0f);
    ux /= n, uy /= n;
    // Where the gripper is relative to the block, along the push direction and across it.
    double rx = g[0] - b[0], ry = g[1] - b[1];
    double along = rx * ux + ry * uy, across = -rx * uy + ry * ux;
    const double low = 0.02, high = 0.08;
    if (pushing && (along > -0.02 || std::abs(across) > 0.014 || along < -0.08)) pushing = false;
    if (pushing) {
      double step = std::min(0.018, n + 0.005);
      Vec3 t = {g[0] + ux * step - across * -uy * 0.5, g[1] + uy * step - across * ux * 0.5, low};
      return move_to(g, t, 1.0f);
    }
    Vec3 pre = {b[0] - ux * 0.055, b[1] - uy * 0.055, low};
    double off = dist_xy(g, pre);
    if (off < 0.008) {
      if (g[2] < low + 0.006) pushing = true;
      return move_to(g, pre, 1.0f);
    }
    // Travel high so the block is not knocked, then come down over the pre-push point.
    if (g[2] < high - 0.015 && off > 0.02) return move_to(g, {g[0], g[1], high}, 1.0f);
    return move_to(g, {pre[0], pre[1], off < 0.02 ? low : high}, 1.0f);
  }
};
std::unique_ptr<Expert> PushEnv::make_expert() const { return std::make_unique<PushExpert>(); }

// ---------------------------------------------------------------- pick_place and stack
// Both move the red "block" onto a destination: into the bin, or on top of the blue block.
class PlaceEnv : public ArmEnv {
 public:
  PlaceEnv(const TaskInfo& t, ModelPtr m) : ArmEnv(t, std::move(m)) {
    block_ = id(mjOBJ_BODY, "block");
    block_joint_ = id(mjOBJ_JOINT, "block");
  }
  Vec3 block() const { return body_pos(block_); }
  virtual Vec3 destination() const = 0;  // where the block's centre should end up
  double release_height() const { return destination()[2] + 0.012; }
  Vec3 goal_position() const override { return destination(); }
  Vec3 object_position() const override { return block(); }
  std::unique_ptr<Expert> make_expert() const override;

 protected:
  int block_ = 0, block_joint_ = 0;
};

// Two table-plane points by rejection sampling: b in [-b_range, b_range]^2, c in [-c_range, c_range]^2,
// at least min_gap apart (draws bx, by, cx, cy per try, in that order).
struct PointPair {
  double bx, by, cx, cy;
};
PointPair sample_apart(Rng& rng, double b_range, double c_range, double min_gap) {
  PointPair p{};
  do {
    p.bx = rng.uniform(-b_range, b_range), p.by = rng.uniform(-b_range, b_range);
    p.cx = rng.uniform(-c_range, c_range), p.cy = rng.uniform(-c_range, c_range);
  } while (std::hypot(p.bx - p.cx, p.by - p.cy) < min_gap);
  return p;
}

class PickPlaceEnv : public PlaceEnv {
 public:
  PickPlaceEnv(const TaskInfo& t, ModelPtr m) : PlaceEnv(t, std::move(m)) { bin_ = id(mjOBJ_BODY, "bin"); }
  Vec3 destination() const override {
    Vec3 p = body_pos(bin_);
    return {p[0], p[1], 0.06};
  }

 protected:
  void randomize(uint64_t seed) override {
    Rng rng(seed);
    place_arm(rng);
    const auto [bx, by, cx, cy] = sample_apart(rng, 0.2, 0.18, 0.16);
    place_free(block_joint_, bx, by, 0.02, rng.uniform(-0.3, 0.3));
    model_->body_pos[3 * bin_] = cx;
    model_->body_pos[3 * bin_ + 1] = cy;
  }
  bool check_success() const override {
    Vec3 b = block(), c = body_pos(bin_);
    return std::abs(b[0] - c[0]) < 0.05 && std::abs(b[1] - c[1]) < 0.05 && b[2] < 0.045 && opening() > 0.05 &&
           body_speed(block_joint_) < 0.05;
  }
  int bin_ = 0;
};

class StackEnv : public PlaceEnv {
 public:
  StackEnv(const TaskInfo& t, ModelPtr m) : PlaceEnv(t, std::move(m)) {
    base_ = id(mjOBJ_BODY, "base_block");
    base_joint_ = id(mjOBJ_JOINT, "base_block");
  }
  Vec3 destination() const override {
    Vec3 p = body_pos(base_);
    return {p[0], p[1], p[2] + 0.04};
  }

 protected:
  void randomize(uint64_t seed) override {
    Rng rng(seed);
    place_arm(rng);
    const auto [bx, by, cx, cy] = sample_apart(rng, 0.2, 0.2, 0.12);
    place_free(block_joint_, bx, by, 0.02, rng.uniform(-0.3, 0.3));
    place_free(base_joint_, cx, cy, 0.02, rng.uniform(-0.3, 0.3));
  }
  bool check_success() const override {
    Vec3 b = block(), c = body_pos(base_);
    double dz = b[2] - c[2];
    return dist_xy(b, c) < 0.02 && dz > 0.035 && dz < 0.045 && opening() > 0.05 && body_speed(block_joint_) < 0.05;
  }
  int base_ = 0, base_joint_ = 0;
};

// Above the block, down, close, lift, carry, lower, open, retreat. Starts over when the block is dropped.
// Each phase ends on what proprio shows (issue 26): it lifts as soon as the fingers hold the block and retreats as
// soon as they are open. With a fixed wait instead (6 steps, before 2026-12-24), the closed gripper sat still at
// the block for 5 steps and then lifted from the same state, so a policy that reads the state learned the median,
// "stay", and never lifted: with the block's and the goal's positions in proprio it solved push (80 %) but no
// pick_place or stack (docs/results/vapt-oracle.md). It lowers at full gain and opens within 6 mm of the release
// height, and it descends to the block at full gain and closes within 8 mm of the grasp height: at gains 0.6 / 0.7
// and 4 / 5 mm it crept down in ever smaller steps, and a policy hovering just outside the threshold held the block
// over the bin, or never closed on it.
struct PlaceExpert : Expert {
  enum Phase { kAbove, kDescend, kClose, kLift, kCarry, kLower, kOpen, kRetreat } phase_ = kAbove;
  int wait = 0;
  int phase() const override { return phase_; }
  // The phase's exit conditions are checked before it acts, so the step that meets one already acts in the next
  // phase. Before 2026-12-25 the step that met one still acted in the old phase: the first state within 8 mm of
  // the grasp height was a "descend, open" step and the next a "close" one, and the first state over the bin a
  // "carry" step; the policy given the whole state hovered there (docs/results/vapt-oracle.md).
  void advance(const PlaceEnv& e) {
    const Vec3 g = e.grip(), b = e.block(), d = e.destination();
    const double carry_z = carry_height(e);
    const bool held = dist(g, b) < 0.03 && e.opening() < 0.045;
    if ((phase_ == kLift || phase_ == kCarry || phase_ == kLower) && !held) phase_ = kAbove;
    for (int k = 0; k < 8; ++k) {  // each phase at most once: the exits do not cycle within one state
      const Phase was = phase_;
      switch (phase_) {
        case kAbove: {
          const Vec3 t = above(e);
          if (dist_xy(g, t) < 0.006 && std::abs(g[2] - t[2]) < 0.02) phase_ = kDescend;
          break;
        }
        case kDescend:
          if (dist_xy(g, b) > 0.015) phase_ = kAbove;
          else if (std::abs(g[2] - (b[2] + 0.004)) < 0.008) phase_ = kClose, wait = 0;
          break;
        case kClose:
          if (e.opening() < 0.045 || wait >= 12) phase_ = kLift;
          break;
        case kLift:
          if (g[2] > carry_z - 0.01) phase_ = kCarry;
          break;
        case kCarry:
          if (dist_xy(b, d) < 0.006) phase_ = kLower;
          break;
        case kLower:
          if (b[2] < e.release_height() + 0.006) phase_ = kOpen, wait = 0;
          break;
        case kOpen:
          if (e.opening() > 0.07 || wait >= 12) phase_ = kRetreat;
          break;
        case kRetreat: break;
      }
      if (phase_ == was || phase_ == kAbove) break;
    }
  }
  static double carry_height(const PlaceEnv& e) { return std::max(0.14, e.destination()[2] + 0.07); }
  static Vec3 above(const PlaceEnv& e) {
    const Vec3 b = e.block();
    return {b[0], b[1], std::max(b[2] + 0.07, 0.09)};
  }
  std::vector<float> act(const Env& env) override {
    const auto& e = static_cast<const PlaceEnv&>(env);
    advance(e);
    const Vec3 g = e.grip(), b = e.block(), d = e.destination();
    const double carry_z = carry_height(e);
    switch (phase_) {
      case kAbove: {
        Vec3 t = above(e);
        if (g[2] < t[2] - 0.02 && dist_xy(g, t) > 0.02) t = {g[0], g[1], t[2]};  // rise before travelling
        return move_to(g, t, -1.0f);
      }
      case kDescend: return move_to(g, {b[0], b[1], b[2] + 0.004}, -1.0f);
      case kClose: ++wait; return move_to(g, g, 1.0f);
      case kLift: return move_to(g, {g[0], g[1], carry_z}, 1.0f);
      case kCarry:  // steer the block (not the gripper) over the destination
        return move_to(g, {g[0] + d[0] - b[0], g[1] + d[1] - b[1], carry_z}, 1.0f, 0.8);
      case kLower:
        return move_to(g, {g[0] + d[0] - b[0], g[1] + d[1] - b[1], g[2] + (e.release_height() - b[2])}, 1.0f);
      case kOpen: ++wait; return move_to(g, g, -1.0f);
      case kRetreat: return move_to(g, {g[0], g[1], carry_z}, -1.0f, 0.5);
    }
    return move_to(g, g, -1.0f);
  }
};
std::unique_ptr<Expert> PlaceEnv::make_expert() const { return std::make_unique<PlaceExpert>(); }

}  // namespace

std::unique_ptr<Env> make_manipulation_env(const TaskInfo& task, ModelPtr model) {
  if (task.id == "reach") return std::make_unique<ReachEnv>(task, std::move(model));
  if (task.id == "push") return std::make_unique<PushEnv>(task, std::move(model));
  if (task.id == "pick_place") return std::make_unique<PickPlaceEnv>(task, std::move(model));
  if (task.id == "stack") return std::make_unique<StackEnv>(task, std::move(model));
  throw SimError("no manipulation environment for task " + task.id);
}

}  // namespace d2e::sim
