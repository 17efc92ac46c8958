// The sim policy end to end through owl: demos -> train (overfits to near-zero L1) -> eval; the backbone is a
// Generalist-IDM: a policy run's backbone starts another run, an IDM run (owl idm train on real recordings) is
// copied into the backbone (VAPT), and a mismatched one is refused with both shapes.
#include "run_program.hpp"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>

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

nlohmann::json read_json(const fs::path& p) {
  std::ifstream f(p);
  return nlohmann::json::parse(f);
}

// A backbone much smaller than `tiny` (16 px frames, 4 image tokens, LM 32 x 1), so the suite stays fast.
std::string write_backbone(const fs::path& dir, const std::string& name, int lm_hidden) {
  const fs::path p = dir / (name + ".json");
  std::ofstream(p)
      << R"({"preset": "tiny", "name": ")" << name
      << R"(", "vision": {"image_size": 16, "patch_size": 4, "hidden": 32, "layers": 1, "heads": 2, "mlp": 64},
                      "lm": {"hidden": )"
      << lm_hidden << R"(, "layers": 1, "heads": 2, "kv_heads": 1, "ffn": 64}})";
  return p.string();
}

class PolicyCli : public ::testing::Test {
 protected:
  void SetUp() override {
    dir = fs::temp_directory_path() / ("d2e_policy_cli_" + std::to_string(::getpid()));
    fs::remove_all(dir);
    fs::create_directories(dir);
    demos = (dir / "demos").string();
    auto r = run_owl("sim demos reach -n 2 --seed 0 --size 16 -q -o " + demos);
    ASSERT_EQ(r.rc, 0) << r.out;
  }
  void TearDown() override { fs::remove_all(dir); }
  fs::path dir;
  std::string demos;
};

TEST_F(PolicyCli, OverfitsFewDemosEvaluatesAndInitialisesFromAnotherRun) {
  const std::string run = (dir / "run").string();
  const std::string small = " --backbone " + write_backbone(dir, "micro", 32) +
                            " --batch 16 --chunk 4 --threads 1 --lr 1e-3";
  auto r = run_owl("sim train " + demos + " -o " + run + " --steps 200" + small);
  ASSERT_EQ(r.rc, 0) << r.out;
  auto [first, last] = losses(r.out);
  EXPECT_GT(first, 0.1) << r.out;
  EXPECT_LT(last, 0.08) << r.out;
  EXPECT_TRUE(fs::exists(fs::path(run) / "loss.csv"));
  auto cfg = read_json(fs::path(run) / "config.json");
  EXPECT_EQ(cfg["model"]["backbone"]["name"], "micro");
  EXPECT_EQ(cfg["init_kind"], "scratch");

  r = run_owl("sim eval --policy " + run + " -t reach -k 2 -q");
  ASSERT_EQ(r.rc, 0) << r.out;
  EXPECT_NE(r.out.find("reach"), std::string::npos) << r.out;
  // A task the run never saw is refused.
  EXPECT_EQ(run_owl("sim eval --policy " + run + " -t nav -k 1 -q").rc, 1);

  // The trained run's backbone starts a new run (its architecture taken from it; lower first loss than scratch).
  r = run_owl("sim train " + demos + " -o " + (dir / "init").string() + " --steps 25 --init " + run +
              " --batch 16 --chunk 4 --threads 1 --lr 1e-3");
  ASSERT_EQ(r.rc, 0) << r.out;
  EXPECT_LT(losses(r.out).first, first) << r.out;
  EXPECT_EQ(read_json(dir / "init" / "config.json")["init_kind"], "policy");
  r = run_owl("sim train " + demos + " -o " + (dir / "bad").string() + " --steps 5 --chunk 4 --backbone " +
              write_backbone(dir, "wider", 48) + " --init " + run + "/policy.pt");
  EXPECT_EQ(r.rc, 1);
  EXPECT_NE(r.out.find("has shape"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("the policy needs"), std::string::npos) << r.out;
  EXPECT_EQ(run_owl("sim eval --policy " + (dir / "nope").string() + " -k 1").rc, 1);
}

TEST_F(PolicyCli, AGeneralistIdmRunBecomesTheBackbone) {
  // An IDM trained for a few steps on FSL data of the real OWA recordings, with a micro architecture.
  const char* env = std::getenv("D2E_SHARED_DIR");
  const std::string src = std::string(env && *env ? env : D2E_SHARED_DIR) + "/testdata/owamcap";
  const std::string ev = (dir / "ev").string(), fsl = (dir / "fsl").string(), idm = (dir / "idm").string();
  auto r = run_owl("data events " + src + " -o " + ev + " --intervals all --mouse-from-absolute");
  ASSERT_EQ(r.rc, 0) << r.out;
  r = run_owl("data fsl " + ev + " -o " + fsl + " --seq-len 256 --image-tokens 4");
  ASSERT_EQ(r.rc, 0) << r.out;
  const fs::path idm_cfg = dir / "idm_micro.json";
  std::ofstream(idm_cfg) << R"({"preset": "tiny", "model": {"name": "idm-micro",
      "vision": {"image_size": 32, "patch_size": 8, "hidden": 32, "layers": 1, "heads": 2, "mlp": 64},
      "lm": {"hidden": 32, "layers": 1, "heads": 2, "kv_heads": 1, "ffn": 64}}})";
  r = run_owl("idm train " + fsl + " -o " + idm + " --config " + idm_cfg.string() +
              " --steps 2 --micro-batch 1 --threads 1 --no-progress");
  ASSERT_EQ(r.rc, 0) << r.out;

  // VAPT: the IDM's vision encoder, projector and LM are the policy's backbone (16 px demos resized to its 32 px).
  const std::string run = (dir / "vapt").string();
  r = run_owl("sim train " + demos + " -o " + run + " --steps 30 --batch 8 --chunk 4 --threads 1 --init " + idm);
  ASSERT_EQ(r.rc, 0) << r.out;
  auto cfg = read_json(fs::path(run) / "config.json");
  EXPECT_EQ(cfg["init_kind"], "idm");
  EXPECT_EQ(cfg["model"]["backbone"]["name"], "idm-micro");
  EXPECT_EQ(cfg["model"]["backbone"]["vision"]["image_size"], 32);
  r = run_owl("sim eval --policy " + run + " -t reach -k 1 -q");
  EXPECT_EQ(r.rc, 0) << r.out;
  // The same from its weights file.
  r = run_owl("sim train " + demos + " -o " + (dir / "vapt2").string() + " --steps 2 --batch 4 --chunk 4 --init " +
              idm + "/model.safetensors");
  EXPECT_EQ(r.rc, 0) << r.out;

  // A backbone of another shape than the IDM: refused, naming the tensor and both shapes.
  r = run_owl("sim train " + demos + " -o " + (dir / "bad").string() + " --steps 2 --chunk 4 --backbone " +
              write_backbone(dir, "micro", 32) + " --init " + idm);
  EXPECT_EQ(r.rc, 1) << r.out;
  EXPECT_NE(r.out.find("in the IDM, the policy needs"), std::string::npos) << r.out;
  // Neither an IDM nor a policy run.
  r = run_owl("sim train " + demos + " -o " + (dir / "bad2").string() + " --steps 2 --init " + ev);
  EXPECT_EQ(r.rc, 1) << r.out;
  EXPECT_NE(r.out.find("neither a policy run nor a Generalist-IDM run"), std::string::npos) << r.out;
}

}  // namespace
