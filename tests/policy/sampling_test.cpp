// Issue 26: training steps are drawn per task by default, so a task with short episodes is not rare
// (reach was 355 of 11 780 demo steps under uniform sampling).
#include "policy/policy.hpp"

#include <gtest/gtest.h>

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
