// The simulated tasks: scenes load and render, seeds reproduce, experts succeed, no-op and random
// policies fail, bad scenes and unstable states are reported.
#include "sim/env.hpp"
#include "sim/policy.hpp"
#include "sim/render.hpp"

#include <fmt/format.h>
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>

using namespace d2e;

namespace {

std::vector<std::string> task_ids() {
  std::vector<std::string> ids;
  for (const auto& t : sim::tasks()) ids.push_back(t.id);
  return ids;
}

class PerTask : public ::testing::TestWithParam<std::string> {};

TEST_P(PerTask, LoadsAndRendersANonConstantImageOfTheRequestedSize) {
  auto env = sim::make_env(GetParam());
  env->reset(0);
  sim::Renderer r(env->model(), 64, 48);
  auto img = r.render(env->data(), env->task().camera);
  ASSERT_EQ(img.width, 64);
  ASSERT_EQ(img.height, 48);
  ASSERT_EQ(img.rgb.size(), 64u * 48 * 3);
  std::set<uint32_t> colours;
  double mean = 0, var = 0;
  for (size_t i = 0; i + 2 < img.rgb.size(); i += 3) {
    colours.insert(img.rgb[i] << 16 | img.rgb[i + 1] << 8 | img.rgb[i + 2]);
    mean += img.rgb[i];
  }
  mean /= 64 * 48;
  for (size_t i = 0; i < img.rgb.size(); i += 3) var += (img.rgb[i] - mean) * (img.rgb[i] - mean);
  EXPECT_GT(colours.size(), 20u);
  EXPECT_GT(std::sqrt(var / (64 * 48)), 5.0);
}

TEST_P(PerTask, SameSeedGivesTheSameStateAndImageOtherSeedsDiffer) {
  auto a = sim::make_env(GetParam());
  auto b = sim::make_env(GetParam());
  sim::Renderer ra(a->model(), 32, 32), rb(b->model(), 32, 32);
  const std::string cam = a->task().camera;
  a->reset(11);
  auto img_a = ra.render(a->data(), cam);
  auto state_a = a->state();
  // Step b from another seed first, so leftovers of an earlier episode would show.
  b->reset(12);
  auto img_other = rb.render(b->data(), cam);
  std::vector<float> act(b->task().action_dim(), 0.5f);
  for (int i = 0; i < 5; ++i) b->step(act);
  b->reset(11);
  EXPECT_EQ(b->state(), state_a);
  EXPECT_EQ(rb.render(b->data(), cam).rgb, img_a.rgb);
  EXPECT_NE(img_other.rgb, img_a.rgb);
  // The expert's rollout from the same seed is the same, step for step.
  for (auto* env : {a.get(), b.get()}) {
    env->reset(11);
    auto expert = env->make_expert();
    for (int i = 0; i < 30 && !env->done(); ++i) env->step(expert->act(*env));
  }
  EXPECT_EQ(a->state(), b->state());
}

TEST_P(PerTask, ConsecutiveSeedsGiveUnrelatedStarts) {
  // Issue 26: Rng(seed) began at seed * gamma + c and each draw adds gamma, so seed + 1's stream was
  // seed's shifted by one draw and episode k+1's arm x equalled episode k's arm y. The randomized
  // proprio values (those that differ between seeds) of consecutive seeds must share no value.
  auto env = sim::make_env(GetParam());
  std::vector<std::vector<float>> p;
  for (uint64_t k = 0; k < 21; ++k) {
    env->reset(k);
    p.push_back(env->proprio());
  }
  std::vector<size_t> randomized;
  for (size_t i = 0; i < p[0].size(); ++i)
    for (size_t k = 1; k < p.size(); ++k)
      if (p[k][i] != p[0][i]) {
        randomized.push_back(i);
        break;
      }
  ASSERT_FALSE(randomized.empty());
  for (size_t k = 0; k + 1 < p.size(); ++k)
    for (size_t i : randomized)
      for (size_t j : randomized)
        EXPECT_NE(p[k + 1][i], p[k][j]) << "seed " << k + 1 << " component " << i << " = seed " << k << " component "
                                        << j;
}

TEST(Sim, RngStreamsOfConsecutiveSeedsDoNotOverlap) {
  for (uint64_t s = 0; s < 1000; ++s) {
    sim::Rng a(s), b(s + 1);
    std::set<uint64_t> first;
    for (int i = 0; i < 16; ++i) first.insert(a.next());
    for (int i = 0; i < 16; ++i) ASSERT_EQ(first.count(b.next()), 0u) << "seed " << s;
  }
}

TEST_P(PerTask, ExpertSucceedsWithinTheStepLimit) {
  auto policy = sim::make_builtin_policy("expert");
  sim::EvalOptions opt;
  opt.tasks = {GetParam()};
  opt.episodes = 20;
  opt.seed = 500;
  int max_steps = 0;
  opt.on_episode = [&](const sim::EpisodeResult& e, int, int) {
    if (e.success) max_steps = std::max(max_steps, e.steps);
  };
  auto r = sim::evaluate(*policy, opt).at(0);
  EXPECT_GE(r.rate(), 0.95) << r.successes << "/" << r.episodes;
  EXPECT_EQ(r.unstable, 0);
  EXPECT_LE(max_steps, sim::find_task(GetParam()).step_limit);
}

TEST_P(PerTask, StepsAfterSuccessKeepTheEpisodeGoingAndSolved) {
  // Issue 26: demos stopped at success, so states at or past the goal never appeared in training.
  auto env = sim::make_env(GetParam());
  auto run = [&](int after) {
    env->set_steps_after_success(after);
    env->reset(3);
    auto expert = env->make_expert();  // experts keep a phase: a fresh one per episode
    int solved_at = -1;
    while (!env->done()) {
      env->step(expert->act(*env));
      if (env->success() && solved_at < 0) solved_at = env->steps();
    }
    return std::make_pair(solved_at, env->steps());
  };
  auto [solved0, steps0] = run(0);
  ASSERT_GT(solved0, 0) << "the expert solves seed 3";
  EXPECT_EQ(steps0, solved0);
  auto [solved3, steps3] = run(3);
  EXPECT_EQ(solved3, solved0);  // the same episode up to success
  EXPECT_EQ(steps3, std::min(solved0 + 3, sim::find_task(GetParam()).step_limit));
  EXPECT_TRUE(env->success());  // latched through the extra steps
}

TEST_P(PerTask, OracleGoalAppendsTheGoalsPositionInTheMujocoState) {
  // Issue 26: the control path is proved with the goal's position in proprio. It must be the goal's world position
  // as MuJoCo has it after reset: reach's marker body, push's disk, the bin (at the block's resting height), the
  // base block's top, nav's ball. Without the oracle, proprio is what it was.
  struct Goal {
    const char* body;
    bool z_fixed;  // pick_place: the point over the bin's floor where the block rests
    double z;      // z offset from the body (stack: the top block's centre), or the fixed z
  };
  const std::map<std::string, Goal> goals = {{"reach", {"target", false, 0}},
                                             {"push", {"goal", false, 0}},
                                             {"pick_place", {"bin", true, 0.06}},
                                             {"stack", {"base_block", false, 0.04}},
                                             {"nav", {"goal", false, 0}}};
  ASSERT_TRUE(goals.count(GetParam())) << "a new task needs its goal here";
  const Goal g = goals.at(GetParam());
  auto plain = sim::make_env(GetParam()), oracle = sim::make_env(GetParam());
  oracle->set_oracle_goal(true);
  EXPECT_FALSE(plain->oracle_goal());
  const auto& t = plain->task();
  EXPECT_EQ(plain->proprio_dim(), t.proprio_dim());
  EXPECT_EQ(oracle->proprio_dim(), t.proprio_dim() + 3);
  auto names = sim::proprio_names(t, true);
  EXPECT_EQ(sim::proprio_names(t, false), t.proprio_names);
  ASSERT_EQ(names.size(), t.proprio_names.size() + 3);
  EXPECT_EQ(std::vector<std::string>(names.end() - 3, names.end()),
            (std::vector<std::string>{"goal_x", "goal_y", "goal_z"}));
  std::set<float> goal_xs;
  for (uint64_t seed : {0, 1, 7, 42, 1000}) {
    plain->reset(seed);
    oracle->reset(seed);  // still on after reset
    const auto p = plain->proprio(), q = oracle->proprio();
    ASSERT_EQ(p.size(), static_cast<size_t>(t.proprio_dim())) << "seed " << seed;
    ASSERT_EQ(q.size(), p.size() + 3) << "seed " << seed;
    EXPECT_EQ(std::vector<float>(q.begin(), q.begin() + p.size()), p) << "seed " << seed;
    const int body = oracle->id(mjOBJ_BODY, g.body);
    const double* x = oracle->data()->xpos + 3 * body;
    const double want[3] = {x[0], x[1], g.z_fixed ? g.z : x[2] + g.z};
    for (int i = 0; i < 3; ++i)
      EXPECT_EQ(q[p.size() + i], static_cast<float>(want[i])) << "seed " << seed << " axis " << i;
    goal_xs.insert(q[p.size()]);
  }
  EXPECT_EQ(goal_xs.size(), 5u) << "the goal moves with the seed";
  // The oracle changes what the policy sees, not the episode: the expert does the same.
  auto run = [&](sim::Env& env) {
    env.reset(3);
    auto expert = env.make_expert();
    while (!env.done()) env.step(expert->act(env));
    return std::make_pair(env.steps(), env.state());
  };
  EXPECT_EQ(run(*plain), run(*oracle));
}

TEST_P(PerTask, OracleObjectAppendsTheMovedBlocksPositionAfterTheGoal) {
  // Issue 26: with the goal and the moved block in proprio, a policy that still fails push, pick_place or stack
  // fails for another reason than the camera. The block is the "block" body's position as MuJoCo has it, and it
  // follows the block while the expert carries it; reach and nav move no object and give the origin.
  const bool moves_block = GetParam() == "push" || GetParam() == "pick_place" || GetParam() == "stack";
  auto env = sim::make_env(GetParam());
  env->set_oracle_goal(true);
  env->set_oracle_object(true);
  EXPECT_TRUE(env->oracle_object());
  const auto& t = env->task();
  ASSERT_EQ(env->proprio_dim(), t.proprio_dim() + 6);
  const auto names = sim::proprio_names(t, true, true);
  ASSERT_EQ(names.size(), t.proprio_names.size() + 6);
  EXPECT_EQ(std::vector<std::string>(names.end() - 6, names.end()),
            (std::vector<std::string>{"goal_x", "goal_y", "goal_z", "object_x", "object_y", "object_z"}));
  env->reset(5);
  auto expert = env->make_expert();
  std::set<float> object_xs;
  double max_z = -1;
  while (!env->done()) {
    const auto q = env->proprio();
    ASSERT_EQ(q.size(), static_cast<size_t>(env->proprio_dim()));
    const size_t o = q.size() - 3;
    if (moves_block) {
      const double* x = env->data()->xpos + 3 * env->id(mjOBJ_BODY, "block");
      for (int i = 0; i < 3; ++i) ASSERT_EQ(q[o + i], static_cast<float>(x[i])) << "step " << env->steps();
    } else {
      for (int i = 0; i < 3; ++i) ASSERT_EQ(q[o + i], 0.0f) << "step " << env->steps();
    }
    object_xs.insert(q[o]);
    max_z = std::max(max_z, double(q[o + 2]));
    env->step(expert->act(*env));
  }
  EXPECT_TRUE(env->success());
  if (moves_block) {
    EXPECT_GT(object_xs.size(), 5u) << "the block moves as the expert solves the task";
  }
  if (GetParam() == "pick_place" || GetParam() == "stack") {
    EXPECT_GT(max_z, 0.05) << "the block was lifted";
  }
}

TEST_P(PerTask, ExpertDoesNotWaitInAStateAndThenLeaveIt) {
  // Issue 26: a policy learns the expert's action as a function of what it observes. The place expert used to
  // hold still for 6 steps with the gripper closed on the block and then lift from the same state, so a policy
  // given the whole state (the goal and the block in proprio) learned the median, "stay", and solved no pick_place
  // or stack. Here: when the expert has taken one action 3 or more times in a row while the whole observed state
  // (proprio with the goal and the object) stayed within 2 mm of where the run began, it does not then switch to
  // another action from that same state. (A phase switch across a threshold while moving is fine.)
  auto env = sim::make_env(GetParam());
  env->set_oracle_goal(true);
  env->set_oracle_object(true);
  int waits = 0;
  std::string first;
  auto dist = [](const std::vector<float>& x, const std::vector<float>& y) {
    float d = 0;
    for (size_t i = 0; i < x.size(); ++i) d = std::max(d, std::abs(x[i] - y[i]));
    return d;
  };
  for (uint64_t seed : {0, 1, 2, 3, 4, 5, 6, 7}) {
    env->reset(seed);
    auto expert = env->make_expert();
    std::vector<float> start = env->proprio(), run_action = expert->act(*env);
    int run = 1;
    env->step(run_action);
    while (!env->done()) {
      const std::vector<float> q = env->proprio(), a = expert->act(*env);
      const bool still = dist(q, start) < 0.002f;
      if (still && dist(a, run_action) < 0.01f) {
        ++run;
      } else {
        if (still && run >= 3 && dist(a, run_action) > 0.5f) {
          ++waits;
          if (first.empty())
            first = "seed " + std::to_string(seed) + " step " + std::to_string(env->steps()) + ": " +
                    std::to_string(run) + " steps of one action, then another from the same state";
        }
        start = q, run_action = a, run = 1;
      }
      env->step(a);
    }
    EXPECT_TRUE(env->success()) << "seed " << seed;
  }
  EXPECT_EQ(waits, 0) << first;
}

TEST_P(PerTask, ExpertsPhaseIsThePhaseItActedIn) {
  // Issue 26: the step whose state meets a phase's exit condition acts in the next phase. The place expert used to
  // act one more step in the old phase there: its first state within 8 mm of the grasp height was a "descend,
  // open" step, and its first state over the bin a "carry" one, so a policy given the whole state hovered at both.
  // Expert::phase() (recorded as phases.npy by owl sim demos) names the phase of the action just returned, checked
  // here against what the action does: closing and opening hold the arm still with the gripper command of the
  // phase, the approach keeps the gripper open, lowering starts down. Experts without phases say -1.
  const bool place = GetParam() == "pick_place" || GetParam() == "stack";
  auto env = sim::make_env(GetParam());
  std::map<int, int> seen;
  std::string bad;
  for (uint64_t seed : {0, 1, 2, 3, 4, 5}) {
    env->reset(seed);
    auto expert = env->make_expert();
    int last = -2;
    while (!env->done()) {
      const std::vector<float> a = expert->act(*env);
      const int p = expert->phase();
      ++seen[p];
      const bool still = std::abs(a[0]) + std::abs(a[1]) + std::abs(a[2]) == 0;
      const bool ok = !place                ? p == -1
                      : p == 0 || p == 1    ? a[3] == -1.0f                 // above, descend: open
                      : p == 2              ? a[3] == 1.0f && still         // close
                      : p == 5 && last != 5 ? a[3] == 1.0f && a[2] < -0.3f  // the first lowering step
                      : p == 6              ? a[3] == -1.0f && still        // open
                                            : p >= 0 && p <= 7;
      if (!ok && bad.empty())
        bad = fmt::format("seed {} step {}: phase {} (previous {}) with action {:.2f} {:.2f} {:.2f} {:.2f}", seed,
                          env->steps(), p, last, a[0], a[1], a[2], a[3]);
      last = p;
      env->step(a);
    }
    EXPECT_TRUE(env->success()) << "seed " << seed;
  }
  EXPECT_EQ(bad, "");
  if (place) {
    for (int p : {0, 1, 2, 3, 4, 5, 6, 7}) EXPECT_GT(seen[p], 0) << "phase " << p << " never seen";
  }
}

TEST_P(PerTask, NoopAndRandomPoliciesFail) {
  for (const char* name : {"noop", "random"}) {
    auto policy = sim::make_builtin_policy(name);
    sim::EvalOptions opt;
    opt.tasks = {GetParam()};
    opt.episodes = 10;
    opt.seed = 700;
    int steps = 0;
    opt.on_episode = [&](const sim::EpisodeResult& e, int, int) {
      if (!e.success) steps = e.steps;
    };
    auto r = sim::evaluate(*policy, opt).at(0);
    // Random flailing may touch the reach marker now and then; it never solves the others.
    EXPECT_LE(r.successes, GetParam() == "reach" && std::string(name) == "random" ? 2 : 0) << name;
    EXPECT_EQ(steps, sim::find_task(GetParam()).step_limit) << name << ": a failed episode runs to the limit";
  }
}

TEST_P(PerTask, InitialStateIsNotASuccess) {
  auto env = sim::make_env(GetParam());
  std::vector<float> still(env->task().action_dim(), 0.0f);
  if (env->task().family == "manipulation") still[3] = -1.0f;
  for (uint64_t seed = 0; seed < 50; ++seed) {
    env->reset(seed);
    ASSERT_FALSE(env->step(still).success) << "seed " << seed;
  }
}

TEST_P(PerTask, NanStateEndsTheEpisodeAsAFailure) {
  auto env = sim::make_env(GetParam());
  env->reset(3);
  env->mutable_data()->qvel[0] = std::nan("");
  std::vector<float> act(env->task().action_dim(), 0.0f);
  auto r = env->step(act);
  EXPECT_TRUE(r.done);
  EXPECT_TRUE(r.unstable);
  EXPECT_FALSE(r.success);
  EXPECT_TRUE(env->done());
}

INSTANTIATE_TEST_SUITE_P(Tasks, PerTask, ::testing::ValuesIn(task_ids()));

TEST(Sim, SuccessTestsRejectNearMisses) {
  // pick_place: carried over the bin but never released is not a success.
  auto env = sim::make_env("pick_place");
  env->reset(4);
  auto expert = env->make_expert();
  bool released = false;
  while (!env->done()) {
    auto a = expert->act(*env);
    if (a[3] < 0 && env->steps() > 20) a[3] = 1.0f, released = true;  // keep holding after the grasp
    env->step(a);
  }
  EXPECT_TRUE(released);
  EXPECT_FALSE(env->success());
}

TEST(Sim, MalformedSceneNamesTheFileAndMujocosMessage) {
  auto dir = std::filesystem::temp_directory_path() / "d2e_sim_bad_scene";
  std::filesystem::create_directories(dir);
  auto path = (dir / "bad.xml").string();
  std::ofstream(path) << "<mujoco><worldbody><geom type=\"box\" size=\"oops\"/></worldbody></mujoco>\n";
  try {
    sim::load_model(path);
    FAIL() << "no error";
  } catch (const sim::SimError& e) {
    std::string msg = e.what();
    EXPECT_NE(msg.find(path), std::string::npos) << msg;
    EXPECT_NE(msg.find("MuJoCo"), std::string::npos) << msg;
    EXPECT_NE(msg.find("size"), std::string::npos) << msg;
  }
  EXPECT_THROW(sim::load_model((dir / "missing.xml").string()), sim::SimError);
  // A scene folder whose reach.xml lacks the arm is rejected with the missing part named.
  std::ofstream(dir / "reach.xml") << "<mujoco><worldbody><geom type=\"plane\" size=\"1 1 1\"/></worldbody></mujoco>\n";
  try {
    sim::make_env("reach", dir.string());
    FAIL() << "no error";
  } catch (const sim::SimError& e) {
    EXPECT_NE(std::string(e.what()).find("arm_x"), std::string::npos) << e.what();
  }
  std::filesystem::remove_all(dir);
}

TEST(Sim, UnknownTaskAndWrongActionSizeAreErrors) {
  try {
    sim::find_task("fly");
    FAIL();
  } catch (const sim::SimError& e) {
    EXPECT_NE(std::string(e.what()).find("pick_place"), std::string::npos) << e.what();
  }
  auto env = sim::make_env("nav");
  env->reset(0);
  std::vector<float> wrong(4, 0.0f);
  EXPECT_THROW(env->step(wrong), sim::SimError);
  EXPECT_THROW(sim::make_builtin_policy("genius"), sim::SimError);
}

TEST(Sim, WilsonIntervalBracketsTheRate) {
  sim::TaskResult r;
  r.episodes = 50;
  r.successes = 45;
  auto [lo, hi] = r.interval();
  EXPECT_LT(lo, 0.9);
  EXPECT_GT(hi, 0.9);
  EXPECT_NEAR(lo, 0.786, 0.01);
  EXPECT_NEAR(hi, 0.957, 0.01);
}

}  // namespace

// Issue 26: the reach marker's position is readable from the 64 px policy camera. One view leaves the marker's
// depth and height ambiguous; its stem, down to the table, shows where it stands (the foot) and how high it is.
// The stem was 0.6 cm wide at 35 % opacity: at 64 px it broke into dashes (rows without a red pixel between the
// ball and the foot). It is now 1.2 cm wide and opaque: for the highest of 200 seeded markers the red pixels run
// unbroken from the ball down at least twice the ball's width (measured: 6 x 22 px, no gap; the old stem: gaps).
TEST(Sim, ReachMarkersStemShowsWhereItStandsAt64Px) {
  auto env = sim::make_env("reach");
  uint64_t high = 0;
  double z = -1;
  for (uint64_t seed = 0; seed < 200; ++seed) {
    env->reset(seed);
    if (env->goal_position()[2] > z) z = env->goal_position()[2], high = seed;
  }
  ASSERT_GT(z, 0.2);
  env->reset(high);
  sim::Renderer r(env->model(), 64, 64);
  auto img = r.render(env->data(), env->task().camera);
  int top = 64, bottom = -1, left = 64, right = -1;
  std::vector<int> red_in_row(64, 0);
  for (int y = 0; y < 64; ++y)
    for (int x = 0; x < 64; ++x) {
      const uint8_t* p = &img.rgb[static_cast<size_t>((y * 64 + x) * 3)];
      if (p[0] > 120 && p[1] < 80 && p[2] < 80 && p[0] > 2 * p[1]) {
        top = std::min(top, y), bottom = std::max(bottom, y);
        left = std::min(left, x), right = std::max(right, x);
        ++red_in_row[static_cast<size_t>(y)];
      }
    }
  ASSERT_GE(bottom, 0) << "no red pixel: the marker is not in view";
  int gaps = 0;
  for (int y = top; y <= bottom; ++y) gaps += red_in_row[static_cast<size_t>(y)] == 0;
  const int height = bottom - top + 1, width = right - left + 1;
  EXPECT_GE(height, 2 * width) << "red region " << width << " x " << height << " px at seed " << high;
  EXPECT_EQ(gaps, 0) << "rows without red between the ball and the stem's foot, of " << height;
}
