// Issue 26: training steps are drawn per task by default, so a task with short episodes is not rare
// (reach was 355 of 11 780 demo steps under uniform sampling).
#include "policy/policy.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <map>
#include <vector>

using namespace d2e;

TEST(PolicySampling, TaskBalancedByDefaultUniformOnRequest) {
  // reach: 355 steps, nav: 5375, pick_place: 6050 (the shares of the demo set), stack: none
  std::vector<std::vector<int64_t>> by_task(4);
  int64_t n = 0;
  for (int t : {0, 1, 2})
    for (int i = 0; i < (t == 0 ? 355 : t == 1 ? 5375 : 6050); ++i) by_task[static_cast<size_t>(t)].push_back(n++);
  auto task_of = [&](int64_t i) { return i < 355 ? 0 : i < 355 + 5375 ? 1 : 2; };
  for (const char* mode : {"task", "uniform"}) {
    std::mt19937_64 rng(7);
    std::map<int, int> count;
    const int draws = 30000;
    for (int k = 0; k < draws; ++k) {
      const int64_t i = policy::sample_step(by_task, n, mode, rng);
      ASSERT_GE(i, 0);
      ASSERT_LT(i, n);
      ++count[task_of(i)];
    }
    const double reach = double(count[0]) / draws;
    if (std::string(mode) == "task") {
      EXPECT_NEAR(reach, 1.0 / 3, 0.02);  // each present task a third, the absent one never
      EXPECT_NEAR(double(count[1]) / draws, 1.0 / 3, 0.02);
    } else {
      EXPECT_NEAR(reach, 355.0 / double(n), 0.01);
    }
  }
  policy::TrainOptions o;
  EXPECT_EQ(o.sampling, "task");
  o.sampling = "shuffle";
  EXPECT_NE(policy::check_train_options(o).find("--sampling"), std::string::npos);
}

// Issue 26: a pick expert closes the gripper in about one step per demo, so the policy never learned to close at
// the grasp point; --event-weight W draws the step of each gripper change or expert phase change W times as often.
TEST(PolicySampling, GripperAndPhaseChangesAreDrawnMoreOften) {
  const float nan = std::nanf("");
  // episode 0 (steps 0-5): open, open, close, close, open, open; episode 1 (6-8) starts closed after an open end
  // (no change across episodes); episode 2 (9-10): no gripper (nav).
  const std::vector<float> g = {-1, -1, 1, 1, -1, -1, 1, 1, 1, nan, nan};
  const std::vector<int> end = {6, 6, 6, 6, 6, 6, 9, 9, 9, 11, 11};
  const std::vector<int> none(g.size(), -1);
  const auto flags = policy::event_steps(g, none, end);
  const std::vector<bool> want = {false, false, true, false, true, false, false, false, false, false, false};
  EXPECT_EQ(flags, want);
  // a change on an episode's last step flags no step of the next one
  EXPECT_EQ(policy::event_steps({-1, 1, 1}, {-1, -1, -1}, {2, 2, 3}), (std::vector<bool>{false, true, false}));
  EXPECT_EQ(policy::event_steps({-1, -1, 1}, {-1, -1, -1}, {2, 2, 3}), (std::vector<bool>{false, false, false}));
  EXPECT_EQ(policy::event_steps({}, {}, {}), std::vector<bool>{});
  // the expert's phase: a change within an episode (step 7 of episode 1, step 10 of episode 2) flags that step; a
  // new episode's first phase, and -1 (no phase), flag nothing
  const std::vector<int> phase = {0, 0, 0, 0, 0, 0, 3, 4, 4, 1, 2};
  EXPECT_EQ(policy::event_steps(g, phase, end),
            (std::vector<bool>{false, false, true, false, true, false, false, true, false, false, true}));
  EXPECT_EQ(policy::event_steps({nan, nan, nan}, {-1, 2, -1}, {3, 3, 3}), (std::vector<bool>{false, false, false}));

  std::vector<std::vector<int64_t>> by_task = {{0, 1, 2, 3, 4, 5, 6, 7, 8}, {9, 10}};
  const auto same = policy::weight_steps(by_task, flags, 1);
  EXPECT_EQ(same, by_task);
  const auto w = policy::weight_steps(by_task, flags, 10);
  ASSERT_EQ(w.size(), 2u);
  EXPECT_EQ(w[0].size(), 9u + 2 * 9);  // two flagged steps, each nine more times
  EXPECT_EQ(w[1], by_task[1]);
  std::mt19937_64 rng(3);
  std::map<int64_t, int> count;
  const int draws = 40000;
  for (int k = 0; k < draws; ++k) ++count[policy::sample_step(w, 11, "task", rng)];
  // task 0 gets half the draws: a flagged step 10/27 of them, another 1/27; task 1's steps a quarter each
  EXPECT_NEAR(double(count[2]) / draws, 0.5 * 10 / 27, 0.01);
  EXPECT_NEAR(double(count[3]) / draws, 0.5 * 1 / 27, 0.005);
  EXPECT_NEAR(double(count[9]) / draws, 0.25, 0.01);

  policy::TrainOptions o;
  EXPECT_EQ(o.event_weight, 1);
  EXPECT_EQ(policy::check_train_options(o), "");
  for (int bad : {0, -2, policy::kMaxEventWeight + 1}) {
    o.event_weight = bad;
    EXPECT_NE(policy::check_train_options(o).find("--event-weight"), std::string::npos) << bad;
  }
}
