// Issue 26 item 1, "prove the control path with an oracle": with the reach marker's position in proprio
// (owl sim demos --oracle-goal) a policy trained from scratch through owl must solve reach in >= 95 % of 50 seeded
// episodes; the same recipe without the oracle is the control. Label slow (about 2 minutes on 2 cores): a
// backbone much smaller than tiny (16 px frames, LM 32 x 1), chunk 1, 1500 steps; docs/results/vapt-oracle.md has
// the tiny-backbone run.
#include "run_program.hpp"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <filesystem>
#include <fstream>
#include <string>
#include <unistd.h>

using namespace d2e_test;
namespace fs = std::filesystem;

namespace {

nlohmann::json read_json(const fs::path& p) {
  std::ifstream f(p);
  return nlohmann::json::parse(f);
}

class PolicyOracle : public ::testing::Test {
 protected:
  void SetUp() override {
    dir = fs::temp_directory_path() / ("d2e_policy_oracle_" + std::to_string(::getpid()));
    fs::remove_all(dir);
    fs::create_directories(dir);
    std::ofstream(dir / "micro.json") << R"({"preset": "tiny", "name": "micro",
               "vision": {"image_size": 16, "patch_size": 4, "hidden": 32, "layers": 1, "heads": 2, "mlp": 64},
               "lm": {"hidden": 32, "layers": 1, "heads": 2, "kv_heads": 1, "ffn": 64}})";
  }
  void TearDown() override { fs::remove_all(dir); }

  // demos (200 reach episodes) -> train from scratch -> eval on 50 seeded episodes; the success rate.
  double reach_rate(const std::string& name, bool oracle) {
    const fs::path demos = dir / (name + "-demos"), run = dir / (name + "-run"), json = dir / (name + ".json");
    auto r = run_owl("sim demos reach -n 200 --seed 0 --size 16 -q" + std::string(oracle ? " --oracle-goal" : "") +
                     " -o " + demos.string());
    EXPECT_EQ(r.rc, 0) << r.out;
    r = run_owl("sim train " + demos.string() + " -o " + run.string() + " --backbone " + (dir / "micro.json").string() +
                " --steps 1500 --batch 32 --chunk 1 --lr 1e-3 --seed 0 --threads 1");
    EXPECT_EQ(r.rc, 0) << r.out;
    EXPECT_EQ(read_json(run / "config.json")["oracle_goal"], oracle);
    r = run_owl("sim eval --policy " + run.string() + " -t reach -k 50 --seed 1000000 -q --json " + json.string());
    EXPECT_EQ(r.rc, 0) << r.out;
    const auto j = read_json(json);
    EXPECT_EQ(j["oracle_goal"], oracle);
    return j["tasks"][0]["rate"].get<double>();
  }
  fs::path dir;
};

TEST_F(PolicyOracle, TheMarkersPositionInProprioSolvesReach) {
  const double with = reach_rate("oracle", true);
  EXPECT_GE(with, 0.95);
  const double without = reach_rate("plain", false);  // measured: 100 % with the oracle, 0 % without
  EXPECT_LT(without, with - 0.5) << "the control: without the oracle the camera-only policy is far worse";
}

}  // namespace
