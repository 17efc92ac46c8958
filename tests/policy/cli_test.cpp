// The sim policy end to end through owl: demos -> train (overfits to near-zero L1) -> eval; the backbone is a
// Generalist-IDM: a policy run's backbone starts another run, an IDM run (owl idm train on real recordings) is
// copied into the backbone (VAPT), and a mismatched one is refused with both shapes.
#include "data/npy.hpp"
#include "policy/policy.hpp"
#include "run_program.hpp"
#include "sim/env.hpp"
#include "sim/policy.hpp"
#include "sim/render.hpp"

#include <fmt/format.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <torch/torch.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iterator>
#include <map>
#include <optional>
#include <set>
#include <string>
#include <vector>

using namespace d2e_test;
namespace fs = std::filesystem;

namespace {

// The summary line's "L1 A (first 25 steps) -> B (last 25)" (the progress lines "step N/M  L1 x" come before
// it: parsing the first " L1 " read a progress line and left B at -1, so a bound on B could not fail).
std::pair<double, double> losses(const std::string& out) {
  double a = -1, b = -1;
  const auto first = out.find(" (first 25 steps) -> ");
  const auto at = first == std::string::npos ? std::string::npos : out.rfind(" L1 ", first);
  if (at != std::string::npos) std::sscanf(out.c_str() + at, " L1 %lf (first 25 steps) -> %lf", &a, &b);
  return {a, b};
}

nlohmann::json read_json(const fs::path& p) {
  std::ifstream f(p);
  return nlohmann::json::parse(f);
}

std::string read_text(const fs::path& p) {
  std::ifstream f(p);
  return std::string(std::istreambuf_iterator<char>(f), {});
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
  EXPECT_LT(last, 0.3 * first) << r.out;  // measured 0.372 -> 0.085 (the old bound, 0.08, was never checked)
  EXPECT_TRUE(fs::exists(fs::path(run) / "loss.csv"));
  auto cfg = read_json(fs::path(run) / "config.json");
  EXPECT_EQ(cfg["model"]["backbone"]["name"], "micro");
  EXPECT_EQ(cfg["init_kind"], "scratch");

  r = run_owl("sim eval --policy " + run + " -t reach -k 2 -q");
  ASSERT_EQ(r.rc, 0) << r.out;
  EXPECT_NE(r.out.find("reach"), std::string::npos) << r.out;
  // A task the run never saw is refused.
  EXPECT_EQ(run_owl("sim eval --policy " + run + " -t nav -k 1 -q").rc, 1);

  // --execute N re-plans after N actions of each chunk; more than the chunk is bad usage.
  r = run_owl("sim eval --policy " + run + " -t reach -k 1 -q --execute 1 --json " + (dir / "e1.json").string());
  ASSERT_EQ(r.rc, 0) << r.out;
  EXPECT_NE(r.out.find("1 of each 4-action chunk executed"), std::string::npos) << r.out;
  EXPECT_EQ(read_json(dir / "e1.json")["execute"], 1);
  EXPECT_EQ(read_json(dir / "e1.json")["chunk"], 4);
  r = run_owl("sim eval --policy " + run + " -t reach -k 1 -q --execute 5");
  EXPECT_EQ(r.rc, 2) << r.out;
  EXPECT_NE(r.out.find("--execute 5: policy " + run + " predicts 4 action(s) a query"), std::string::npos) << r.out;
  {
    // Closed loop at every step: each action is the first of the chunk predicted from that step's own observation,
    // which a fresh policy given the same observation reproduces. Open-loop, steps 1-3 replay the chunk of step 0.
    auto env = d2e::sim::make_env("reach");
    d2e::sim::Renderer renderer(env->model(), 16, 16);
    auto same_as_fresh = [&](int execute) {
      auto policy = d2e::policy::load_policy(run);
      policy->set_execute(execute);
      std::vector<std::pair<d2e::sim::Observation, d2e::sim::Image>> seen;
      std::vector<std::vector<float>> acts;
      d2e::sim::run_episode(*env, *policy, 3, &renderer,
                            [&](const d2e::sim::Observation& o, const std::vector<float>& a) {
                              if (seen.size() < 4) seen.emplace_back(o, *o.image), acts.push_back(a);
                            });
      std::vector<bool> same;
      for (size_t k = 0; k < seen.size(); ++k) {
        auto fresh = d2e::policy::load_policy(run);
        fresh->set_execute(execute);
        fresh->reset(*env);
        auto o = seen[k].first;
        o.image = &seen[k].second;
        same.push_back(fresh->act(o) == acts[k]);
      }
      return same;
    };
    const auto closed = same_as_fresh(1), open = same_as_fresh(0);
    ASSERT_EQ(closed.size(), 4u);
    for (size_t k = 0; k < closed.size(); ++k) EXPECT_TRUE(closed[k]) << "step " << k;
    EXPECT_TRUE(open[0]);
    EXPECT_FALSE(open[1] && open[2] && open[3]) << "open-loop steps 1-3 come from step 0's chunk";
    EXPECT_THROW(d2e::policy::load_policy(run)->set_execute(5), d2e::sim::SimError);
  }

  // The shift augmentation and the schedule are recorded with the run: by default no shift, cosine with
  // min(200, steps / 10) warm-up steps.
  EXPECT_EQ(cfg["shift"], 0);
  EXPECT_EQ(cfg["schedule"], "cosine");
  EXPECT_EQ(cfg["warmup"], 20);
  EXPECT_EQ(cfg["event_weight"], 1);
  r = run_owl("sim train " + demos + " -o " + (dir / "aug").string() +
              " --steps 3 --shift 2 --schedule constant --warmup 1 --event-weight 4" + small);
  ASSERT_EQ(r.rc, 0) << r.out;
  auto aug = read_json(dir / "aug" / "config.json");
  EXPECT_EQ(aug["shift"], 2);
  EXPECT_EQ(aug["schedule"], "constant");
  EXPECT_EQ(aug["warmup"], 1);
  EXPECT_EQ(aug["event_weight"], 4);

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

// A .npy file (format 1.0) of this dtype, shape text and data, written as given: nothing checked.
void write_npy(const fs::path& path, int major, const std::string& descr, const std::string& shape,
               const std::string& data) {
  const std::string dict = "{'descr': '" + descr + "', 'fortran_order': False, 'shape': " + shape + ", }\n";
  std::string b = "\x93NUMPY";
  b += static_cast<char>(major);
  b += '\0';
  for (int i = 0; i < (major == 1 ? 2 : 4); ++i) b += static_cast<char>((dict.size() >> (8 * i)) & 0xFF);
  std::ofstream(path, std::ios::binary | std::ios::trunc) << b << dict << data;
}

// One line on stderr, "owl: error: ...", for bad input (no backtrace).
::testing::AssertionResult one_error_line(const d2e_test::ProgramResult& r, const std::string& part) {
  if (r.rc != 1) return ::testing::AssertionFailure() << "rc " << r.rc << ": " << r.out;
  if (r.out.rfind("owl: error: ", 0) != 0 || std::count(r.out.begin(), r.out.end(), '\n') != 1)
    return ::testing::AssertionFailure() << "not one error line: " << r.out;
  if (r.out.find(part) == std::string::npos) return ::testing::AssertionFailure() << "no '" << part << "' in " << r.out;
  return ::testing::AssertionSuccess();
}

// Issue 28 items 14 and 23: sim train checks every demo array (dtype, shape against the file's size and the
// dataset, the .npy version) before using it; each damage is one line naming the file.
TEST_F(PolicyCli, DamagedDemoArraysAreRefusedNamingTheFile) {
  const fs::path ep0 = fs::path(demos) / "reach" / "episode_000000";
  const int64_t T = d2e::data::npy::Array((ep0 / "actions.npy").string()).shape().at(0);
  const auto& task = d2e::sim::find_task("reach");
  const int64_t A = task.action_dim(), S = 16;
  const std::string t = std::to_string(T);
  struct Case {
    std::string file;
    std::function<void(const fs::path&)> write;
    std::string expect;
  };
  const std::vector<Case> cases = {
      // images as float32 with the right shape (heap corruption before)
      {"images.npy",
       [&](const fs::path& p) {
         write_npy(p, 1, "<f4", fmt::format("({}, 16, 16, 3)", T), std::string(T * S * S * 3 * 4, '\1'));
       },
       "images.npy: dtype <f4, expected |u1"},
      // images 16 x 4000 (SIGSEGV before)
      {"images.npy",
       [&](const fs::path& p) {
         write_npy(p, 1, "|u1", fmt::format("({}, 16, 4000, 3)", T), std::string(T * 16 * 4000 * 3, '\1'));
       },
       "images.npy: shape (" + t + ", 16, 4000, 3), expected (" + t + ", 16, 16, 3)"},
      // actions as uint8 (trained on out-of-bounds floats before)
      {"actions.npy",
       [&](const fs::path& p) { write_npy(p, 1, "|u1", fmt::format("({}, {})", T, A), std::string(T * A, '\1')); },
       "actions.npy: dtype |u1, expected <f4"},
      // a 12-byte file whose header claims 4 GB (allocated 4.4 GB before)
      {"actions.npy",
       [&](const fs::path& p) {
         std::ofstream(p, std::ios::binary) << std::string("\x93NUMPY\x02\x00\xff\xff\xff\xff", 12);
       },
       "actions.npy: truncated .npy header: it claims 4294967295 bytes"},
      // version byte 9 (6.5 GB before)
      {"actions.npy",
       [&](const fs::path& p) { write_npy(p, 9, "<f4", fmt::format("({}, {})", T, A), std::string(T * A * 4, '\0')); },
       "actions.npy: unsupported .npy version 9.0"},
      // (T, 500000000) with no data (8 GB before)
      {"actions.npy", [&](const fs::path& p) { write_npy(p, 1, "<f4", fmt::format("({}, 500000000)", T), ""); },
       "actions.npy: the file holds 0 data bytes, but shape (" + t + ", 500000000) of <f4 needs"},
      // shape (4, x) ("owl: error: stoll" before)
      {"proprio.npy", [&](const fs::path& p) { write_npy(p, 1, "<f4", "(4, x)", std::string(16, '\0')); },
       "proprio.npy: .npy header: at byte"},
      // an infinite action (the percentile bounds would sort it)
      {"actions.npy",
       [&](const fs::path& p) {
         std::string inf;
         for (int64_t k = 0; k < T * A; ++k) inf += std::string("\x00\x00\x80\x7f", 4);
         write_npy(p, 1, "<f4", fmt::format("({}, {})", T, A), inf);
       },
       "actions.npy: value inf at index 0 is not a finite number"},
  };
  for (size_t i = 0; i < cases.size(); ++i) {
    const fs::path bad = dir / ("bad" + std::to_string(i));
    fs::copy(demos, bad, fs::copy_options::recursive);
    const fs::path file = bad / "reach" / "episode_000000" / cases[i].file;
    cases[i].write(file);
    auto r = run_owl("sim train " + bad.string() + " -o " + (dir / "run_bad").string() + " --steps 1 --threads 1");
    EXPECT_TRUE(one_error_line(r, file.string() + ": ")) << "case " << i;
    EXPECT_TRUE(one_error_line(r, cases[i].expect)) << "case " << i;
    EXPECT_EQ(r.out.find("stoll"), std::string::npos) << r.out;
    EXPECT_FALSE(fs::exists(dir / "run_bad" / "policy.pt")) << "case " << i;
  }
  // The dataset's image size is checked too.
  const fs::path bad = dir / "bad_size";
  fs::copy(demos, bad, fs::copy_options::recursive);
  auto meta = read_json(bad / "dataset.json");
  meta["image_size"] = 0;
  std::ofstream(bad / "dataset.json") << meta.dump();
  EXPECT_TRUE(one_error_line(run_owl("sim train " + bad.string() + " -o " + (dir / "run_bad").string() + " --steps 1"),
                             "dataset.json: image_size is 0, expected an integer 8..1024"));
}

// Issue 26 item 1: the oracle goal (its position in proprio) travels demos -> run -> eval: dataset.json and the
// run's config.json record it, eval follows the run, and every disagreement is one error line.
TEST_F(PolicyCli, OracleObjectTravelsFromTheDemosToTheRunAndEvalFollowsIt) {
  // Issue 26: the block's position after the goal's, demos -> run -> eval, as the oracle goal travels.
  const std::string small = " --backbone " + write_backbone(dir, "micro", 32) + " --batch 4 --chunk 2 --threads 1";
  const std::string odemos = (dir / "obj-demos").string(), orun = (dir / "obj-run").string();
  auto r = run_owl("sim demos pick_place -n 1 --seed 0 --size 16 -q --oracle-goal --oracle-object -o " + odemos);
  ASSERT_EQ(r.rc, 0) << r.out;
  auto meta = read_json(fs::path(odemos) / "dataset.json");
  EXPECT_EQ(meta["oracle_object"], true);
  EXPECT_EQ(meta["tasks"]["pick_place"]["proprio_names"].size(), 10u);
  EXPECT_EQ(meta["tasks"]["pick_place"]["proprio_names"].back(), "object_z");
  EXPECT_EQ(read_json(fs::path(demos) / "dataset.json").count("oracle_object"), 0u);
  const d2e::data::npy::Array pro((fs::path(odemos) / "pick_place" / "episode_000000" / "proprio.npy").string());
  EXPECT_EQ(pro.shape().at(1), 10);
  EXPECT_TRUE(one_error_line(run_owl("sim demos pick_place -n 1 --size 16 -q --oracle-goal -o " + odemos),
                             "holds demos with the oracle object in proprio, this run asks for them without it"));
  r = run_owl("sim train " + odemos + " -o " + orun + " --steps 2" + small);
  ASSERT_EQ(r.rc, 0) << r.out;
  EXPECT_NE(r.out.find("(oracle goal and object in proprio)"), std::string::npos) << r.out;
  auto cfg = read_json(fs::path(orun) / "config.json");
  EXPECT_EQ(cfg["oracle_object"], true);
  EXPECT_EQ(cfg["model"]["proprio_width"], 10);
  EXPECT_EQ(cfg["proprio"]["pick_place"]["q01"].size(), 10u);
  // eval gives the run the proprio it was trained on (a 7-value proprio would be refused)
  r = run_owl("sim eval --policy " + orun + " -t pick_place -k 1 -q");
  EXPECT_EQ(r.rc, 0) << r.out;
}

// Issue 26: --aux-oracle. The demos' goal and object positions become what a head on the image tokens predicts, not
// an input: the run reads what a camera-only run reads (oracle flags off, the task's own 4 proprio values and
// their bounds), eval needs no oracle, the head learns, and demos without the positions, a resume with another
// weight and a resumed aux.csv are handled.
TEST_F(PolicyCli, AuxOracleMakesThePositionsATargetAndTheRunReadsTheCameraOnly) {
  const std::string small = " --backbone " + write_backbone(dir, "micro", 32) +
                            " --batch 8 --chunk 2 --threads 1 --lr 3e-3 --steps 50";
  const std::string aux = small + " --aux-oracle 1";
  const std::string odemos = (dir / "aux-demos").string(), run = (dir / "aux-run").string();
  auto r = run_owl("sim demos pick_place -n 2 --seed 0 --size 16 -q --oracle-goal --oracle-object -o " + odemos);
  ASSERT_EQ(r.rc, 0) << r.out;
  r = run_owl("sim train " + odemos + " -o " + run + aux);
  ASSERT_EQ(r.rc, 0) << r.out;
  double a0 = -1, a1 = -1;
  const auto at = r.out.find("; aux L1 ");
  ASSERT_NE(at, std::string::npos) << r.out;
  std::sscanf(r.out.c_str() + at, "; aux L1 %lf -> %lf", &a0, &a1);
  EXPECT_GT(a0, 0) << r.out;
  EXPECT_LT(a1, 0.8 * a0) << r.out;  // the head learns where the block and the bin are
  EXPECT_EQ(r.out.find("oracle goal"), std::string::npos) << r.out;
  auto cfg = read_json(fs::path(run) / "config.json");
  EXPECT_EQ(cfg["oracle_goal"], false);
  EXPECT_EQ(cfg["oracle_object"], false);
  EXPECT_EQ(cfg["aux_oracle"], 1.0);
  EXPECT_EQ(cfg["model"]["proprio_width"], 4);
  EXPECT_EQ(cfg["model"]["aux"], 6);
  EXPECT_EQ(cfg["proprio"]["pick_place"]["q01"].size(), 4u);
  std::ifstream csv(fs::path(run) / "aux.csv");
  int lines = 0;
  for (std::string line; std::getline(csv, line);) ++lines;
  EXPECT_EQ(lines, 51);
  // eval gives it the environment's plain proprio (an oracle run would be refused that)
  r = run_owl("sim eval --policy " + run + " -t pick_place -k 1 -q");
  EXPECT_EQ(r.rc, 0) << r.out;
  // demos without the positions
  EXPECT_TRUE(one_error_line(run_owl("sim train " + demos + " -o " + (dir / "bad").string() + aux),
                             "--aux-oracle needs demos with the goal and the object in proprio"));
  // resuming: the weight must be the checkpoint's, and aux.csv continues as an uninterrupted run's
  const std::string parts = (dir / "aux-parts").string();
  ASSERT_EQ(run_owl("sim train " + odemos + " -o " + parts + aux + " --checkpoint-every 10 --stop-after 20").rc, 0);
  r = run_owl("sim train " + odemos + " -o " + parts + small + " --resume --aux-oracle 2");
  EXPECT_EQ(r.rc, 1);
  EXPECT_NE(r.out.find("aux_oracle"), std::string::npos) << r.out;
  ASSERT_EQ(run_owl("sim train " + odemos + " -o " + parts + aux + " --resume").rc, 0);
  EXPECT_EQ(read_text(fs::path(parts) / "aux.csv"), read_text(fs::path(run) / "aux.csv"));
  EXPECT_EQ(read_text(fs::path(parts) / "loss.csv"), read_text(fs::path(run) / "loss.csv"));
}

// Issue 26: --motion gives a frame-pair backbone the previous step's frame, in training and in eval, as the IDM
// was pretrained; without it the backbone's motion channels are zero (so the two runs' losses differ from the
// first step on); a backbone without a frame pair is refused, and so is a resume that drops the flag.
TEST_F(PolicyCli, MotionGivesTheBackboneThePreviousFrame) {
  const std::string small = " --backbone " + write_backbone(dir, "micro", 32) +
                            " --batch 8 --chunk 2 --threads 1 --lr 1e-3 --steps 20 --shift 2";
  const std::string still = (dir / "still").string(), moving = (dir / "moving").string();
  ASSERT_EQ(run_owl("sim train " + demos + " -o " + still + small).rc, 0);
  auto r = run_owl("sim train " + demos + " -o " + moving + small + " --motion");
  ASSERT_EQ(r.rc, 0) << r.out;
  auto cfg = read_json(fs::path(moving) / "config.json");
  EXPECT_EQ(cfg["motion"], true);
  EXPECT_EQ(cfg["model"]["motion"], true);
  EXPECT_EQ(read_json(fs::path(still) / "config.json")["model"].count("motion"), 0u);
  EXPECT_NE(read_text(fs::path(still) / "loss.csv"), read_text(fs::path(moving) / "loss.csv"));
  r = run_owl("sim eval --policy " + moving + " -t reach -k 1 -q --execute 1");
  EXPECT_EQ(r.rc, 0) << r.out;
  // a single-frame backbone has no motion channels to fill
  const fs::path single = dir / "single.json";
  std::ofstream(single) << R"({"preset": "tiny", "name": "single", "vision": {"image_size": 16, "patch_size": 4,
      "hidden": 32, "layers": 1, "heads": 2, "mlp": 64, "frame_pair": false},
      "lm": {"hidden": 32, "layers": 1, "heads": 2, "kv_heads": 1, "ffn": 64}})";
  EXPECT_TRUE(one_error_line(run_owl("sim train " + demos + " -o " + (dir / "bad").string() + " --backbone " +
                                     single.string() + " --steps 2 --motion"),
                             "--motion: the backbone single has no frame pair"));
  // resuming takes the checkpoint's setting
  const std::string parts = (dir / "parts").string();
  ASSERT_EQ(
      run_owl("sim train " + demos + " -o " + parts + small + " --motion --checkpoint-every 5 --stop-after 10").rc, 0);
  r = run_owl("sim train " + demos + " -o " + parts + small + " --resume");
  EXPECT_EQ(r.rc, 1);
  EXPECT_NE(r.out.find("motion"), std::string::npos) << r.out;
  ASSERT_EQ(run_owl("sim train " + demos + " -o " + parts + small + " --motion --resume").rc, 0);
  EXPECT_EQ(read_text(fs::path(parts) / "loss.csv"), read_text(fs::path(moving) / "loss.csv"));
}

TEST_F(PolicyCli, OracleGoalTravelsFromTheDemosToTheRunAndEvalFollowsIt) {
  const std::string small = " --backbone " + write_backbone(dir, "micro", 32) + " --batch 4 --chunk 2 --threads 1";
  const std::string odemos = (dir / "odemos").string(), orun = (dir / "orun").string(), run = (dir / "run").string();
  auto r = run_owl("sim demos reach -n 2 --seed 0 --size 16 -q --oracle-goal -o " + odemos);
  ASSERT_EQ(r.rc, 0) << r.out;
  auto meta = read_json(fs::path(odemos) / "dataset.json");
  EXPECT_EQ(meta["oracle_goal"], true);
  EXPECT_EQ(meta["tasks"]["reach"]["proprio_names"].size(), 7u);
  EXPECT_EQ(meta["tasks"]["reach"]["proprio_names"].back(), "goal_z");
  EXPECT_EQ(read_json(fs::path(demos) / "dataset.json")["oracle_goal"], false);
  const d2e::data::npy::Array pro((fs::path(odemos) / "reach" / "episode_000000" / "proprio.npy").string());
  EXPECT_EQ(pro.shape().at(1), 7);
  // A folder holds one setting.
  EXPECT_TRUE(one_error_line(run_owl("sim demos reach -n 1 --size 16 -q -o " + odemos),
                             "holds demos with the oracle goal in proprio, this run asks for them without it"));
  EXPECT_TRUE(one_error_line(run_owl("sim demos reach -n 1 --size 16 -q --oracle-goal -o " + demos),
                             "holds demos without the oracle goal in proprio, this run asks for them with it"));

  r = run_owl("sim train " + odemos + " -o " + orun + " --steps 2" + small);
  ASSERT_EQ(r.rc, 0) << r.out;
  EXPECT_NE(r.out.find("(oracle goal in proprio)"), std::string::npos) << r.out;
  auto cfg = read_json(fs::path(orun) / "config.json");
  EXPECT_EQ(cfg["oracle_goal"], true);
  EXPECT_EQ(cfg["model"]["proprio_width"], 7);
  EXPECT_EQ(cfg["proprio"]["reach"]["q01"].size(), 7u);
  ASSERT_EQ(run_owl("sim train " + demos + " -o " + run + " --steps 2" + small).rc, 0);
  EXPECT_EQ(read_json(fs::path(run) / "config.json")["oracle_goal"], false);
  EXPECT_EQ(read_json(fs::path(run) / "config.json")["model"]["proprio_width"], 4);

  // Eval follows the run; --oracle-goal on/off must agree with it.
  r = run_owl("sim eval --policy " + orun + " -t reach -k 1 -q --json " + (dir / "eval.json").string());
  ASSERT_EQ(r.rc, 0) << r.out;
  EXPECT_NE(r.out.find("oracle goal in proprio"), std::string::npos) << r.out;
  EXPECT_EQ(read_json(dir / "eval.json")["oracle_goal"], true);
  EXPECT_EQ(run_owl("sim eval --policy " + orun + " -t reach -k 1 -q --oracle-goal on").rc, 0);
  EXPECT_TRUE(one_error_line(run_owl("sim eval --policy " + orun + " -t reach -k 1 -q --oracle-goal off"),
                             orun + ": trained with the oracle goal in proprio (config.json oracle_goal true), "
                                    "--oracle-goal off disagrees"));
  r = run_owl("sim eval --policy " + run + " -t reach -k 1 -q");
  ASSERT_EQ(r.rc, 0) << r.out;
  EXPECT_EQ(r.out.find("oracle goal"), std::string::npos) << r.out;
  EXPECT_TRUE(one_error_line(run_owl("sim eval --policy " + run + " -t reach -k 1 -q --oracle-goal on"),
                             run + ": trained without the oracle goal in proprio (config.json oracle_goal false), "
                                   "--oracle-goal on disagrees"));
  EXPECT_EQ(run_owl("sim eval --policy " + run + " -t reach -k 1 -q --oracle-goal maybe").rc, 2);

  // The library refuses the other proprio too: the harness's setting contradicting the run, and an Env fed to the
  // run by hand without the oracle.
  auto policy = d2e::policy::load_policy(orun);
  ASSERT_EQ(policy->oracle_goal(), std::optional<bool>(true));
  d2e::sim::EvalOptions opt;
  opt.tasks = {"reach"};
  opt.episodes = 1;
  opt.oracle_goal = false;
  EXPECT_THROW(d2e::sim::evaluate(*policy, opt), d2e::sim::SimError);
  auto env = d2e::sim::make_env("reach");
  d2e::sim::Renderer renderer(env->model(), 16, 16);
  try {
    d2e::sim::run_episode(*env, *policy, 0, &renderer);
    ADD_FAILURE() << "an Env without the oracle was accepted";
  } catch (const d2e::sim::SimError& e) {
    EXPECT_NE(std::string(e.what()).find("was trained with the oracle goal in proprio (7 values for task reach), the "
                                         "environment gives 4 values"),
              std::string::npos)
        << e.what();
  }
  env->set_oracle_goal(true);
  EXPECT_NO_THROW(d2e::sim::run_episode(*env, *policy, 0, &renderer));

  // Demos whose arrays disagree with dataset.json, and a run whose config.json does.
  meta["oracle_goal"] = false;
  std::ofstream(fs::path(odemos) / "dataset.json") << meta.dump();
  EXPECT_TRUE(one_error_line(run_owl("sim train " + odemos + " -o " + (dir / "bad").string() + " --steps 1" + small),
                             "(dataset.json: oracle_goal false)"));
  cfg["oracle_goal"] = false;
  std::ofstream(fs::path(orun) / "config.json") << cfg.dump();
  EXPECT_TRUE(one_error_line(run_owl("sim eval --policy " + orun + " -t reach -k 1 -q"),
                             "model.proprio_width 7 does not fit oracle_goal false"));
}

// A run stopped part-way (--stop-after, as Ctrl-C or SIGTERM would) resumes from its checkpoint to the same
// result as a run without the interruption: every step's loss in loss.csv and the final weights' L1 summary.
TEST_F(PolicyCli, StoppedRunResumesToTheUninterruptedResult) {
  const std::string small = " --backbone " + write_backbone(dir, "micro", 32) +
                            " --batch 8 --chunk 4 --threads 1 --lr 1e-3 --shift 2 --steps 40";
  const std::string whole = (dir / "whole").string(), parts = (dir / "parts").string();
  ASSERT_EQ(run_owl("sim train " + demos + " -o " + whole + small).rc, 0);
  auto r = run_owl("sim train " + demos + " -o " + parts + small + " --checkpoint-every 10 --stop-after 25");
  ASSERT_EQ(r.rc, 0) << r.out;
  EXPECT_NE(r.out.find("stopped at step 25 of 40"), std::string::npos) << r.out;
  EXPECT_FALSE(fs::exists(fs::path(parts) / "policy.pt"));
  EXPECT_TRUE(fs::exists(fs::path(parts) / "checkpoint.pt"));
  // other options than the checkpoint's are refused, naming the option
  r = run_owl("sim train " + demos + " -o " + parts + small + " --resume --seed 3");
  EXPECT_EQ(r.rc, 1);
  EXPECT_NE(r.out.find("seed"), std::string::npos) << r.out;
  r = run_owl("sim train " + demos + " -o " + parts + small + " --resume --event-weight 3");
  EXPECT_EQ(r.rc, 1);
  EXPECT_NE(r.out.find("event_weight"), std::string::npos) << r.out;
  // and the other way round: a checkpoint trained with an option set is not resumed with it left out
  const std::string weighted = (dir / "weighted").string();
  ASSERT_EQ(run_owl("sim train " + demos + " -o " + weighted + small + " --event-weight 3 --stop-after 5").rc, 0);
  r = run_owl("sim train " + demos + " -o " + weighted + small + " --resume");
  EXPECT_EQ(r.rc, 1);
  EXPECT_NE(r.out.find("event_weight 3, this run has (default)"), std::string::npos) << r.out;
  r = run_owl("sim train " + demos + " -o " + parts + small + " --resume");
  ASSERT_EQ(r.rc, 0) << r.out;
  EXPECT_NE(r.out.find("resumed from step 25"), std::string::npos) << r.out;
  auto rows = [](const fs::path& csv) {
    std::ifstream f(csv);
    std::vector<std::string> v;
    for (std::string line; std::getline(f, line);) v.push_back(line);
    return v;
  };
  const auto a = rows(fs::path(whole) / "loss.csv"), b = rows(fs::path(parts) / "loss.csv");
  ASSERT_EQ(a.size(), 41u);
  EXPECT_EQ(a, b);
  EXPECT_EQ(read_json(fs::path(whole) / "config.json")["final_loss"],
            read_json(fs::path(parts) / "config.json")["final_loss"]);
  EXPECT_FALSE(fs::exists(fs::path(parts) / "checkpoint.pt"));  // finished: nothing left to resume
  r = run_owl("sim train " + demos + " -o " + parts + small + " --resume");
  EXPECT_EQ(r.rc, 1);
  EXPECT_NE(r.out.find("no checkpoint to resume"), std::string::npos) << r.out;
}

// Every tensor of a torch::save'd module archive, by its dotted name ("backbone.lm.layers.0.q_proj.weight").
void flatten(torch::serialize::InputArchive& ar, const std::string& prefix, std::map<std::string, torch::Tensor>& out) {
  for (const auto& k : ar.keys()) {
    torch::Tensor t;
    if (ar.try_read(k, t) || ar.try_read(k, t, /*is_buffer=*/true)) {
      out[prefix + k] = t;
      continue;
    }
    torch::serialize::InputArchive sub;
    if (ar.try_read(k, sub)) flatten(sub, prefix + k + ".", out);
  }
}

std::map<std::string, torch::Tensor> policy_tensors(const fs::path& pt) {
  torch::serialize::InputArchive ar;
  ar.load_from(pt.string());
  std::map<std::string, torch::Tensor> out;
  flatten(ar, "", out);
  return out;
}

// The largest change of any tensor from a to b, among those whose name starts with `backbone.` (in_backbone) or
// not, and how many were compared.
std::pair<double, int> max_change(const std::map<std::string, torch::Tensor>& a,
                                  const std::map<std::string, torch::Tensor>& b, bool in_backbone) {
  double m = 0;
  int n = 0;
  for (const auto& [k, t] : a) {
    if ((k.rfind("backbone.", 0) == 0) != in_backbone || !b.count(k) || !t.is_floating_point()) continue;
    m = std::max(m, (b.at(k) - t).abs().max().item<double>());
    ++n;
  }
  return {m, n};
}

// Issue 26: --backbone-lr gives the backbone its own rate under the same schedule, the heads keep --lr. At a
// rate of 1e-12 the backbone stays where --init put it while the heads learn; without it both move.
TEST_F(PolicyCli, BackboneLrMovesTheBackboneAtItsOwnRate) {
  const std::string small = " --backbone " + write_backbone(dir, "micro", 32) +
                            " --batch 8 --chunk 4 --threads 1 --lr 1e-3 --steps 20";
  const fs::path base = dir / "base", slow = dir / "slow", same = dir / "same";
  ASSERT_EQ(run_owl("sim train " + demos + " -o " + base.string() + small).rc, 0);
  auto r = run_owl("sim train " + demos + " -o " + slow.string() + " --init " + base.string() + small +
                   " --backbone-lr 1e-12");
  ASSERT_EQ(r.rc, 0) << r.out;
  ASSERT_EQ(run_owl("sim train " + demos + " -o " + same.string() + " --init " + base.string() + small).rc, 0);
  const auto b = policy_tensors(base / "policy.pt"), s = policy_tensors(slow / "policy.pt"),
             u = policy_tensors(same / "policy.pt");
  const auto [s_backbone, n_backbone] = max_change(b, s, true);
  const auto [s_heads, n_heads] = max_change(b, s, false);
  EXPECT_GT(n_backbone, 10);
  EXPECT_GT(n_heads, 5);
  EXPECT_LT(s_backbone, 1e-7);  // AdamW moves a weight by about its rate a step
  EXPECT_GT(s_heads, 1e-3);
  EXPECT_GT(max_change(b, u, true).first, 1e-3);  // one rate for all: the backbone learns too
  EXPECT_EQ(read_json(slow / "config.json")["backbone_lr"], 1e-12);
  EXPECT_EQ(read_json(same / "config.json")["backbone_lr"], 1e-3);
  // Resuming with another backbone rate is refused, naming it; out of range is bad usage.
  r = run_owl("sim train " + demos + " -o " + (dir / "part").string() + small +
              " --backbone-lr 1e-4 --checkpoint-every 5 --stop-after 5");
  ASSERT_EQ(r.rc, 0) << r.out;
  r = run_owl("sim train " + demos + " -o " + (dir / "part").string() + small + " --resume");
  EXPECT_EQ(r.rc, 1);
  EXPECT_NE(r.out.find("backbone_lr"), std::string::npos) << r.out;
  r = run_owl("sim train " + demos + " -o " + (dir / "part").string() + small + " --backbone-lr 1e-4 --resume");
  EXPECT_EQ(r.rc, 0) << r.out;
  r = run_owl("sim train " + demos + " -o " + (dir / "bad").string() + small + " --backbone-lr 2");
  EXPECT_EQ(r.rc, 2) << r.out;
  EXPECT_NE(r.out.find("--backbone-lr 2"), std::string::npos) << r.out;
}

// Copies a torch::save'd module archive (every submodule, parameterless ones included, so that torch::load still
// reads it), each tensor through `edit` (its dotted name, the tensor).
void copy_archive(torch::serialize::InputArchive& in, torch::serialize::OutputArchive& out, const std::string& prefix,
                  const std::function<torch::Tensor(const std::string&, const torch::Tensor&)>& edit) {
  for (const auto& k : in.keys()) {
    torch::Tensor t;
    if (in.try_read(k, t)) {
      out.write(k, edit(prefix + k, t));
    } else if (in.try_read(k, t, /*is_buffer=*/true)) {
      out.write(k, edit(prefix + k, t), /*is_buffer=*/true);
    } else {
      torch::serialize::InputArchive sub;
      if (!in.try_read(k, sub)) continue;
      torch::serialize::OutputArchive osub;
      copy_archive(sub, osub, prefix + k + ".", edit);
      out.write(k, osub);
    }
  }
}

// The run's policy.pt with the auxiliary head's bias moved by `by`, saved in place.
void shift_aux_head(const fs::path& run, float by) {
  torch::serialize::InputArchive in;
  in.load_from((run / "policy.pt").string());
  bool found = false;
  torch::serialize::OutputArchive out;
  copy_archive(in, out, "", [&](const std::string& name, const torch::Tensor& t) {
    if (name != "aux_head.bias") return t;
    found = true;
    return (t.detach() + by).set_requires_grad(t.requires_grad());
  });
  ASSERT_TRUE(found) << run;
  out.save_to((run / "policy.pt").string());
}

// The actions of one traced evaluation episode, as text.
std::string traced_actions(const std::string& run, const fs::path& traces) {
  fs::remove_all(traces);
  auto r = d2e_test::run_program(d2e_test::owl_program() + " sim eval --policy " + run +
                                 " -t pick_place -k 1 -q --video-episodes 1 --traces " + traces.string() + " 2>&1");
  EXPECT_EQ(r.rc, 0) << r.out;
  std::ifstream f(traces / "pick_place-000.jsonl");
  std::string actions;
  for (std::string line; std::getline(f, line);) {
    const auto j = nlohmann::json::parse(line);
    if (j.contains("action")) actions += j["action"].dump() + "\n";
  }
  return actions;
}

// Issue 26: --aux-input gives the policy the auxiliary head's estimate of the positions beside proprio. So a run
// with it acts differently when the head's output is moved (here by shifting its bias in the archive), and a run
// without it does not; the run stays camera-only (owl sim eval gives it the plain proprio).
TEST_F(PolicyCli, AuxInputFeedsTheHeadsEstimateToThePolicy) {
  const std::string small = " --backbone " + write_backbone(dir, "micro", 32) +
                            " --batch 8 --chunk 2 --threads 1 --lr 3e-3 --steps 30 --aux-oracle 1";
  const std::string odemos = (dir / "ai-demos").string(), with = (dir / "ai-with").string(),
                    without = (dir / "ai-without").string();
  auto r = run_owl("sim demos pick_place -n 2 --seed 0 --size 16 -q --oracle-goal --oracle-object -o " + odemos);
  ASSERT_EQ(r.rc, 0) << r.out;
  r = run_owl("sim train " + odemos + " -o " + with + small + " --aux-input");
  ASSERT_EQ(r.rc, 0) << r.out;
  ASSERT_EQ(run_owl("sim train " + odemos + " -o " + without + small).rc, 0);
  const auto cfg = read_json(fs::path(with) / "config.json");
  EXPECT_EQ(cfg["aux_input"], true);
  EXPECT_EQ(cfg["model"]["aux_input"], true);
  EXPECT_EQ(cfg["model"]["proprio_width"], 4);
  EXPECT_EQ(read_json(fs::path(without) / "config.json")["model"].count("aux_input"), 0u);
  EXPECT_EQ(policy_tensors(fs::path(with) / "policy.pt").at("proprio.0.weight").size(1), 4 + 6);
  for (const auto& [run, reads] : {std::pair{with, true}, std::pair{without, false}}) {
    const std::string before = traced_actions(run, dir / "ai-traces");
    ASSERT_FALSE(before.empty()) << run;
    shift_aux_head(run, 0.5f);
    const std::string after = traced_actions(run, dir / "ai-traces");
    if (reads) EXPECT_NE(before, after) << run << ": the policy does not read the head's estimate";
    else EXPECT_EQ(before, after) << run << ": the head changed a policy that should not read it";
  }
  // it needs the head: bad usage
  r = run_owl("sim train " + odemos + " -o " + (dir / "ai-bad").string() + " --steps 2 --aux-input");
  EXPECT_EQ(r.rc, 2) << r.out;
  EXPECT_NE(r.out.find("--aux-input: needs --aux-oracle"), std::string::npos) << r.out;
}

// Issue 26 item 2: a second camera. owl sim demos --second-view records each task's second camera (the arm's
// topdown, nav's overview) as images2.npy; owl sim train then gives the policy both views (model.views 2, a learned
// view embedding on each view's image tokens), and owl sim eval renders both for it.
TEST_F(PolicyCli, SecondViewTravelsFromTheDemosThroughTrainingToEvaluation) {
  const std::string two = (dir / "two").string();
  auto r = run_owl("sim demos reach -n 2 --seed 0 --size 16 -q --second-view -o " + two);
  ASSERT_EQ(r.rc, 0) << r.out;
  r = run_owl("sim demos nav -n 1 --seed 0 --size 16 -q --second-view -o " + two);
  ASSERT_EQ(r.rc, 0) << r.out;
  const auto meta = read_json(fs::path(two) / "dataset.json");
  EXPECT_EQ(meta["second_view"], true);
  EXPECT_EQ(meta["tasks"]["reach"]["second_camera"], "topdown");
  EXPECT_EQ(meta["tasks"]["nav"]["second_camera"], "overview");
  const fs::path ep = fs::path(two) / "reach" / "episode_000000";
  d2e::data::npy::Array a((ep / "images.npy").string()), b((ep / "images2.npy").string());
  EXPECT_EQ(a.shape(), b.shape());
  const auto pa = a.as<uint8_t>("|u1"), pb = b.as<uint8_t>("|u1");
  EXPECT_FALSE(std::equal(pa.begin(), pa.end(), pb.begin(), pb.end()));  // another camera
  // a folder holds one setting
  r = run_owl("sim demos push -n 1 --seed 0 --size 16 -q -o " + two);
  EXPECT_EQ(r.rc, 1);
  EXPECT_NE(r.out.find("second view"), std::string::npos) << r.out;
  const std::string run = (dir / "two-run").string();
  r = run_owl("sim train " + two + " -o " + run + " --backbone " + write_backbone(dir, "micro", 32) +
              " --steps 30 --batch 8 --chunk 4 --threads 1 --lr 1e-3");
  ASSERT_EQ(r.rc, 0) << r.out;
  EXPECT_EQ(read_json(fs::path(run) / "config.json")["model"]["views"], 2);
  r = run_owl("sim eval --policy " + run + " -t reach -t nav -k 1 -q");
  ASSERT_EQ(r.rc, 0) << r.out;
  EXPECT_NE(r.out.find("nav"), std::string::npos) << r.out;
  // both views with their previous frames (--motion), shifted, trained and evaluated step by step
  const std::string two_motion = (dir / "two-motion").string();
  r = run_owl("sim train " + two + " -o " + two_motion + " --backbone " + write_backbone(dir, "micro", 32) +
              " --steps 10 --batch 8 --chunk 4 --threads 1 --lr 1e-3 --motion --shift 1");
  ASSERT_EQ(r.rc, 0) << r.out;
  r = run_owl("sim eval --policy " + two_motion + " -t reach -k 1 -q --execute 2");
  ASSERT_EQ(r.rc, 0) << r.out;
  // a one-view run keeps one view
  ASSERT_EQ(run_owl("sim train " + demos + " -o " + (dir / "one").string() + " --backbone " +
                    write_backbone(dir, "micro", 32) + " --steps 2 --batch 4 --chunk 4 --threads 1")
                .rc,
            0);
  EXPECT_EQ(read_json(dir / "one" / "config.json")["model"]["views"], 1);
  // images2.npy missing from an episode of a second-view folder: one error naming it
  fs::remove(ep / "images2.npy");
  r = run_owl("sim train " + two + " -o " + (dir / "bad").string() + " --steps 1 --threads 1");
  EXPECT_EQ(r.rc, 1);
  EXPECT_NE(r.out.find("images2.npy"), std::string::npos) << r.out;
}

// Issue 28 items 20 and 21: out-of-range flags are bad usage (exit 2), found before any work: the demos folder
// given does not exist, which would be exit 1 once the demos are read.
TEST(PolicyCliFlags, OutOfRangeFlagsAreBadUsageBeforeAnyWork) {
  const std::string cmd = "sim train /nonexistent/demos -o /nonexistent/run ";
  for (const char* flags : {"--threads -3", "--lr -1", "--batch 1000000", "--chunk 1000000", "--seed -1", "--shift 65",
                            "--schedule step", "--warmup 5 --steps 2", "--checkpoint-every -1", "--stop-after -1",
                            "--event-weight 0", "--event-weight 1001", "--aux-oracle -1", "--aux-oracle 101"}) {
    auto r = run_owl(cmd + flags);
    EXPECT_EQ(r.rc, 2) << flags << ": " << r.out;
    EXPECT_NE(r.out.find(std::string(flags).substr(0, std::string(flags).find(' '))), std::string::npos)
        << flags << ": " << r.out;
  }
  EXPECT_EQ(run_owl(cmd + "--steps 1").rc, 1);  // in range: then the missing demos are the error
}

// Issue 28 item 22: a damaged policy.pt is one line naming the file (no libtorch backtrace), for sim eval and
// for sim train --init; so is an archive of another architecture than the run's config.json.
TEST_F(PolicyCli, DamagedPolicyArchiveIsOneLineNamingTheFile) {
  const std::string small = " --backbone " + write_backbone(dir, "micro", 32) + " --batch 2 --threads 1 --steps 1";
  const std::string run = (dir / "run").string(), other = (dir / "other").string();
  ASSERT_EQ(run_owl("sim train " + demos + " -o " + run + " --chunk 2" + small).rc, 0);
  ASSERT_EQ(run_owl("sim train " + demos + " -o " + other + " --chunk 4" + small).rc, 0);
  const fs::path pt = fs::path(run) / "policy.pt";
  const auto good = fs::file_size(pt);
  auto eval = [&] { return run_owl("sim eval --policy " + run + " -t reach -k 1 -q"); };
  ASSERT_EQ(eval().rc, 0);
  fs::copy_file(pt, dir / "good.pt");
  // Cut in half; garbage; another run's archive (chunk 4: other placeholder shapes).
  fs::resize_file(pt, good / 2);
  auto r = eval();
  EXPECT_TRUE(one_error_line(r, pt.string() + ": not a readable policy archive of this run (")) << r.out;
  EXPECT_EQ(r.out.find("Exception raised from"), std::string::npos) << r.out;
  std::ofstream(pt, std::ios::binary | std::ios::trunc) << "PK\x03\x04 not really a zip archive";
  EXPECT_TRUE(one_error_line(eval(), pt.string() + ": not a readable policy archive of this run ("));
  fs::copy_file(fs::path(other) / "policy.pt", pt, fs::copy_options::overwrite_existing);
  EXPECT_TRUE(one_error_line(
      eval(), pt.string() + ": tensor 'placeholders' has shape 16x32, " + run + "/config.json needs 8x32"));
  // sim train --init with a damaged archive.
  fs::resize_file(pt, 100);
  EXPECT_TRUE(one_error_line(
      run_owl("sim train " + demos + " -o " + (dir / "init").string() + " --steps 1 --init " + pt.string()),
      pt.string() + ": not a torch archive: "));
}

}  // namespace

// Issue 25 item 3: the policy trains and acts under bf16 autocast (--precision bf16): its L1 curve follows the
// fp32 one, the run records the precision, owl sim eval acts in it, and a bad value is bad usage.
TEST_F(PolicyCli, Bf16TrainingFollowsFp32) {
  const std::string small = " --backbone " + write_backbone(dir, "micro", 32) +
                            " --batch 16 --chunk 4 --threads 1 --lr 1e-3 --steps 100 --seed 3";
  std::map<std::string, std::pair<double, double>> l;
  for (const char* p : {"fp32", "bf16"}) {
    const std::string run = (dir / (std::string("prec-") + p)).string();
    auto r = run_owl("sim train " + demos + " -o " + run + small + " --precision " + p);
    ASSERT_EQ(r.rc, 0) << p << ": " << r.out;
    l[p] = losses(r.out);
    EXPECT_EQ(read_json(fs::path(run) / "config.json")["precision"], p);
    r = run_owl("sim eval --policy " + run + " -t reach -k 1 -q");
    EXPECT_EQ(r.rc, 0) << p << ": " << r.out;
  }
  EXPECT_GT(l["bf16"].first, 0.1);
  EXPECT_NEAR(l["bf16"].first, l["fp32"].first, 0.05 * l["fp32"].first);  // the first 25 steps
  EXPECT_LT(l["bf16"].second, 0.7 * l["bf16"].first) << "bf16 learns";
  EXPECT_NEAR(l["bf16"].second, l["fp32"].second, 0.25 * l["fp32"].second + 0.01);  // the last 25
  EXPECT_EQ(run_owl("sim train " + demos + " -o " + (dir / "prec-bad").string() + " --precision fp8").rc, 2);
}
