// The sim policy end to end through owl: demos -> train (overfits to near-zero L1) -> eval, and the
// backbone hook: a matching archive initialises it, a mismatched one is refused with both shapes.
#include "run_program.hpp"

#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>

using namespace d2e_test;
namespace fs = std::filesystem;

namespace {

// "L1 A (first 25 steps) -> B (last 25)"
std::pair<double, double> losses(const std::string& out) {
  double a = -1, b = -1;
  auto at = out.find(" L1 ");
  if (at != std::string::npos) std::sscanf(out.c_str() + at, " L1 %lf (first 25 steps) -> %lf", &a, &b);
  return {a, b};
}

TEST(PolicyCli, OverfitsFewDemosEvaluatesAndInitialisesFromABackbone) {
  auto dir = fs::temp_directory_path() / ("d2e_policy_cli_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  const std::string demos = (dir / "demos").string(), run = (dir / "run").string();
  auto r = run_owl("sim demos reach -n 2 --seed 0 --size 16 -q -o " + demos);
  ASSERT_EQ(r.rc, 0) << r.out;
  const std::string small = " --dim 32 --layers 1 --batch 16 --chunk 4 --threads 1 --lr 1e-3";
  r = run_owl("sim train " + demos + " -o " + run + " --steps 200" + small);
  ASSERT_EQ(r.rc, 0) << r.out;
  auto [first, last] = losses(r.out);
  EXPECT_GT(first, 0.1) << r.out;
  EXPECT_LT(last, 0.08) << r.out;
  EXPECT_TRUE(fs::exists(fs::path(run) / "loss.csv"));

  r = run_owl("sim eval --policy " + run + " -t reach -k 2 -q");
  ASSERT_EQ(r.rc, 0) << r.out;
  EXPECT_NE(r.out.find("reach"), std::string::npos) << r.out;
  // A task the run never saw is refused.
  EXPECT_EQ(run_owl("sim eval --policy " + run + " -t nav -k 1 -q").rc, 1);

  // The backbone hook: the trained run's backbone starts a new run (lower first loss than scratch).
  r = run_owl("sim train " + demos + " -o " + (dir / "init").string() + " --steps 25 --init " + run + "/policy.pt" +
              small);
  ASSERT_EQ(r.rc, 0) << r.out;
  EXPECT_LT(losses(r.out).first, first) << r.out;
  r = run_owl("sim train " + demos + " -o " + (dir / "bad").string() +
              " --steps 5 --dim 48 --layers 1 --chunk 4 --init " + run + "/policy.pt");
  EXPECT_EQ(r.rc, 1);
  EXPECT_NE(r.out.find("has shape"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("the policy needs"), std::string::npos) << r.out;
  EXPECT_EQ(run_owl("sim eval --policy " + (dir / "nope").string() + " -k 1").rc, 1);
  fs::remove_all(dir);
}

}  // namespace
