// The navigation task: a mobile base with a forward camera drives to the red ball in a room with
// box obstacles (sim/scenes/nav.xml). The expert plans on an occupancy grid (A*) and follows the path.
#include "sim/env.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <queue>

namespace d2e::sim {

namespace {

constexpr double kMaxSpeed = 0.5;  // m/s per unit action
constexpr double kMaxTurn = 1.5;   // rad/s per unit action
constexpr double kRoom = 2.0;      // half-size of the room (inner walls)
constexpr double kRobotRadius = 0.15;
constexpr double kGoalRadius = 0.12;  // the ball (its stand is thinner)
constexpr double kSuccessDist = 0.5;  // base centre to goal centre
constexpr int kObstacles = 5;

class NavEnv : public Env {
 public:
  NavEnv(const TaskInfo& t, ModelPtr m) : Env(t, std::move(m)) {
    qx_ = model_->jnt_qposadr[id(mjOBJ_JOINT, "base_x")];
    qy_ = model_->jnt_qposadr[id(mjOBJ_JOINT, "base_y")];
    qyaw_ = model_->jnt_qposadr[id(mjOBJ_JOINT, "base_yaw")];
    goal_ = id(mjOBJ_BODY, "goal");
    for (int i = 0; i < kObstacles; ++i) {
      std::string name = "obstacle" + std::to_string(i);
      obstacles_[i] = id(mjOBJ_BODY, name.c_str());
      obstacle_geoms_[i] = id(mjOBJ_GEOM, name.c_str());
    }
    if (model_->nu != 3) throw SimError(t.scene + ": expected the base's 3 actuators (act_vx, act_vy, act_wz)");
  }

  double x() const { return data_->qpos[qx_]; }
  double y() const { return data_->qpos[qy_]; }
  double yaw() const { return data_->qpos[qyaw_]; }
  std::array<double, 2> goal() const { return {model_->body_pos[3 * goal_], model_->body_pos[3 * goal_ + 1]}; }
  std::array<double, 3> goal_position() const override {
    return {data_->xpos[3 * goal_], data_->xpos[3 * goal_ + 1], data_->xpos[3 * goal_ + 2]};
  }
  // Obstacle boxes as (centre x, centre y, half x, half y), axis aligned.
  std::vector<std::array<double, 4>> boxes() const {
    std::vector<std::array<double, 4>> out;
    for (int i = 0; i < kObstacles; ++i) {
      const double* p = model_->body_pos + 3 * obstacles_[i];
      const double* s = model_->geom_size + 3 * obstacle_geoms_[i];
      out.push_back({p[0], p[1], s[0], s[1]});
    }
    return out;
  }
  std::unique_ptr<Expert> make_expert() const override;

 protected:
  void randomize(uint64_t seed) override {
    Rng rng(seed);
    const double margin = 0.35;
    auto clear_of = [](double x, double y, double hx, double hy, double px, double py, double r) {
      double dx = std::max(std::abs(px - x) - hx, 0.0), dy = std::max(std::abs(py - y) - hy, 0.0);
      return std::hypot(dx, dy) > r;
    };
    while (true) {
      double gx = rng.uniform(-kRoom + margin, kRoom - margin), gy = rng.uniform(-kRoom + margin, kRoom - margin);
      double sx = rng.uniform(-kRoom + margin, kRoom - margin), sy = rng.uniform(-kRoom + margin, kRoom - margin);
      if (std::hypot(gx - sx, gy - sy) < 2.0) continue;
      bool ok = true;
      std::array<std::array<double, 4>, kObstacles> placed{};
      for (int i = 0; i < kObstacles && ok; ++i) {
        double hx = rng.uniform(0.12, 0.3), hy = rng.uniform(0.12, 0.3);
        double ox = 0, oy = 0;
        int tries = 0;
        for (; tries < 50; ++tries) {
          ox = rng.uniform(-kRoom + hx, kRoom - hx), oy = rng.uniform(-kRoom + hy, kRoom - hy);
          if (clear_of(ox, oy, hx, hy, gx, gy, kGoalRadius + 0.45) && clear_of(ox, oy, hx, hy, sx, sy, 0.45)) break;
        }
        if (tries == 50) ok = false;
        placed[i] = {ox, oy, hx, hy};
      }
      if (!ok) continue;
      for (int i = 0; i < kObstacles; ++i) {
        double* p = model_->body_pos + 3 * obstacles_[i];
        p[0] = placed[i][0], p[1] = placed[i][1];
        double* s = model_->geom_size + 3 * obstacle_geoms_[i];
        s[0] = placed[i][2], s[1] = placed[i][3];
        // geom_rbound feeds broad-phase collision; keep it in step with the new size.
        model_->geom_rbound[obstacle_geoms_[i]] = std::sqrt(s[0] * s[0] + s[1] * s[1] + s[2] * s[2]);
      }
      model_->body_pos[3 * goal_] = gx;
      model_->body_pos[3 * goal_ + 1] = gy;
      data_->qpos[qx_] = sx;
      data_->qpos[qy_] = sy;
      data_->qpos[qyaw_] = rng.uniform(-M_PI, M_PI);
      // A path must exist; the planner decides.
      if (plan_exists()) break;
    }
  }
  void apply_action(std::span<const float> a) override {
    double v = a[0] * kMaxSpeed, w = a[1] * kMaxTurn, th = yaw();
    data_->ctrl[0] = v * std::cos(th);
    data_->ctrl[1] = v * std::sin(th);
    data_->ctrl[2] = w;
    forward_ = v;
  }
  void before_substep() override {
    // Keep the commanded velocity in the body frame while the base turns within the step.
    double th = yaw();
    data_->ctrl[0] = forward_ * std::cos(th);
    data_->ctrl[1] = forward_ * std::sin(th);
  }
  bool check_success() const override {
    auto g = goal();
    return std::hypot(x() - g[0], y() - g[1]) < kSuccessDist;
  }
  void write_proprio(std::vector<float>& out) const override {
    out.insert(out.end(), {static_cast<float>(x()), static_cast<float>(y()), static_cast<float>(std::cos(yaw())),
                           static_cast<float>(std::sin(yaw()))});
  }
  bool plan_exists() const;

  int qx_ = 0, qy_ = 0, qyaw_ = 0, goal_ = 0;
  std::array<int, kObstacles> obstacles_{}, obstacle_geoms_{};
  double forward_ = 0;
};

// Occupancy grid over the room; cells closer than the robot radius (plus a margin) to an obstacle,
// a wall or the goal's stand are blocked.
struct Grid {
  static constexpr double kCell = 0.05;
  int n = static_cast<int>(2 * kRoom / kCell);
  std::vector<uint8_t> blocked;
  explicit Grid(const NavEnv& env) : blocked(n * n, 0) {
    const double inflate = kRobotRadius + 0.08;
    auto boxes = env.boxes();
    for (int j = 0; j < n; ++j)
      for (int i = 0; i < n; ++i) {
        double x = center(i), y = center(j);
        bool b = std::abs(x) > kRoom - inflate || std::abs(y) > kRoom - inflate;
        for (const auto& o : boxes) {
          double dx = std::max(std::abs(x - o[0]) - o[2], 0.0), dy = std::max(std::abs(y - o[1]) - o[3], 0.0);
          if (std::hypot(dx, dy) < inflate) b = true;
        }
        blocked[j * n + i] = b;
      }
  }
  static double center(int i) { return -kRoom + (i + 0.5) * kCell; }
  int cell(double v) const { return std::clamp(static_cast<int>((v + kRoom) / kCell), 0, n - 1); }

  // A* from (sx, sy) to any free cell within `reach` of (gx, gy); the path as world points, start first.
  std::vector<std::array<double, 2>> plan(double sx, double sy, double gx, double gy, double reach) const {
    int s = cell(sy) * n + cell(sx);
    std::vector<double> cost(n * n, 1e18);
    std::vector<int> parent(n * n, -1);
    using Item = std::pair<double, int>;
    std::priority_queue<Item, std::vector<Item>, std::greater<>> open;
    auto h = [&](int c) { return std::max(0.0, std::hypot(center(c % n) - gx, center(c / n) - gy) - reach); };
    cost[s] = 0;
    open.push({h(s), s});
    int found = -1;
    while (!open.empty()) {
      auto [f, c] = open.top();
      open.pop();
      if (f > cost[c] + h(c) + 1e-9) continue;
      if (std::hypot(center(c % n) - gx, center(c / n) - gy) < reach) {
        found = c;
        break;
      }
      int ci = c % n, cj = c / n;
      for (int dj = -1; dj <= 1; ++dj)
        for (int di = -1; di <= 1; ++di) {
          if (!di && !dj) continue;
          int i = ci + di, j = cj + dj;
          if (i < 0 || j < 0 || i >= n || j >= n) continue;
          int k = j * n + i;
          if (blocked[k] && k != s) continue;
          if (di && dj && (blocked[cj * n + i] || blocked[j * n + ci])) continue;  // no corner cutting
          double nc = cost[c] + kCell * ((di && dj) ? M_SQRT2 : 1.0);
          if (nc < cost[k]) {
            cost[k] = nc;
            parent[k] = c;
            open.push({nc + h(k), k});
          }
        }
    }
    std::vector<std::array<double, 2>> path;
    for (int c = found; c >= 0; c = parent[c]) path.push_back({center(c % n), center(c / n)});
    std::reverse(path.begin(), path.end());
    return path;
  }
};

bool NavEnv::plan_exists() const {
  auto g = goal();
  return !Grid(*this).plan(x(), y(), g[0], g[1], kSuccessDist - 0.15).empty();
}

// Plans once per episode, then follows the path with a look-ahead point: turn toward it, drive when
// roughly facing it. Re-plans when it strays from the path.
struct NavExpert : Expert {
  std::vector<std::array<double, 2>> path;
  size_t next = 0;
  std::vector<float> act(const Env& env) override {
    const auto& e = static_cast<const NavEnv&>(env);
    auto g = e.goal();
    double x = e.x(), y = e.y();
    if (path.empty() ||
        std::hypot(path[std::min(next, path.size() - 1)][0] - x, path[std::min(next, path.size() - 1)][1] - y) > 0.5) {
      path = Grid(e).plan(x, y, g[0], g[1], kSuccessDist - 0.15);
      next = 0;
      if (path.empty()) return {0.0f, 0.0f};
    }
    // Advance the look-ahead point to 0.3 m ahead of the robot along the path.
    while (next + 1 < path.size() && std::hypot(path[next][0] - x, path[next][1] - y) < 0.3) ++next;
    double tx = path[next][0], ty = path[next][1];
    if (next + 1 == path.size()) tx = g[0], ty = g[1];
    double err = std::atan2(ty - y, tx - x) - e.yaw();
    err = std::remainder(err, 2 * M_PI);
    float turn = static_cast<float>(std::clamp(2.5 * err / kMaxTurn, -1.0, 1.0));
    float fwd = std::abs(err) > 0.6 ? 0.0f : static_cast<float>(std::cos(err));
    return {fwd, turn};
  }
};

std::unique_ptr<Expert> NavEnv::make_expert() const { return std::make_unique<NavExpert>(); }

}  // namespace

std::unique_ptr<Env> make_navigation_env(const TaskInfo& task, ModelPtr model) {
  return std::make_unique<NavEnv>(task, std::move(model));
}

}  // namespace d2e::sim
