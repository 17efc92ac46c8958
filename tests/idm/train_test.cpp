// `owl idm train` end to end on FSL data built from the real recordings in testdata/owamcap:
// the model learns (overfits a few sequences), resume equals an uninterrupted run, 2 processes
// over c10d Gloo equal 1 process with the same global batch, safetensors load with numpy and
// re-import, and bad input / NaN / Ctrl-C behave as documented.
#include "idm/train.hpp"

#include "data/factorized.hpp"
#include "data/fsl_dataset.hpp"
#include "idm/safetensors.hpp"
#include "idm/tokens.hpp"
#include "run_program.hpp"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <sys/resource.h>

#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>

namespace fs = std::filesystem;
using nlohmann::json;
using namespace d2e;

namespace {

using Result = d2e_test::ProgramResult;
Result owl(const std::string& args) { return d2e_test::run_owl(args); }

const fs::path& root() {
  static fs::path p = fs::path(D2E_BINARY_DIR) / "test-output" / "idm_train";
  return p;
}
std::string fsl4() { return (root() / "fsl4").string(); }
std::string fresh(const std::string& name) {
  fs::path p = root() / name;
  fs::remove_all(p);
  return p.string();
}

// A model much smaller than `tiny` (32 px, 4 tokens per frame, LM 64 x 2) so that the default
// suite stays fast; the code path is the same for every preset.
std::string micro_config() {
  fs::path p = root() / "micro.json";
  std::ofstream(p) << R"({"preset": "tiny",
    "model": {"name": "micro", "vision": {"image_size": 32, "patch_size": 8, "hidden": 32, "layers": 1, "heads": 2, "mlp": 64},
              "lm": {"hidden": 64, "layers": 2, "heads": 4, "kv_heads": 2, "ffn": 128}},
    "train": {"lr": 0.003, "warmup_steps": 2}})";
  return p.string();
}

std::vector<json> read_metrics(const std::string& run, const std::string& split = "") {
  std::ifstream in(fs::path(run) / "metrics.jsonl");
  std::vector<json> out;
  std::string line;
  while (std::getline(in, line)) {
    json j = json::parse(line);
    if (j.value("split", std::string()) == split) out.push_back(j);
  }
  return out;
}

std::string train_cmd(const std::string& run, const std::string& extra) {
  return "idm train " + fsl4() + " -o " + run + " --config " + micro_config() + " --threads 1 --no-progress " + extra;
}

std::map<std::string, std::vector<float>> weights(const std::string& file) {
  auto f = idm::SafetensorsFile::read(file);
  std::map<std::string, std::vector<float>> w;
  for (const auto& [name, e] : f.tensors) {
    std::vector<float> v((e.end - e.begin) / 4);
    std::memcpy(v.data(), f.data.data() + e.begin, e.end - e.begin);
    w[name] = std::move(v);
  }
  return w;
}

class IdmTrain : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    fs::create_directories(root());
    if (fs::exists(root() / "fsl4" / "meta.json")) return;
    const char* env = std::getenv("D2E_SHARED_DIR");  // overrides the configured folder
    const std::string src = std::string(env && *env ? env : D2E_SHARED_DIR) + "/testdata/owamcap";
    auto r = owl("data events " + src + " -o " + fresh("ev") + " --intervals all --mouse-from-absolute");
    ASSERT_EQ(r.rc, 0) << r.out;
    for (int k : {4, 16}) {
      r = owl(fmt_fsl(k));
      ASSERT_EQ(r.rc, 0) << r.out;
    }
  }
  static std::string fmt_fsl(int k) {
    return "data fsl " + (root() / "ev").string() + " -o " + (root() / ("fsl" + std::to_string(k))).string() +
           " --seq-len 256 --image-tokens " + std::to_string(k);
  }
};

}  // namespace

TEST_F(IdmTrain, OverfitsAFewRealSequences) {
  const std::string run = fresh("overfit");
  auto r = owl(train_cmd(run, "--limit 4 --micro-batch 2 --steps 200 --lr 0.004 --val " + fsl4() +
                                  " --val-sequences 2 --eval-every 100 --plot-every 25"));
  ASSERT_EQ(r.rc, 0) << r.out;
  auto m = read_metrics(run);
  ASSERT_EQ(m.size(), 200u);
  const double first = m.front()["loss"], last = m.back()["loss"];
  EXPECT_GT(first, 4.0);  // ~ln(vocab) at random init
  EXPECT_LT(last, 0.15) << "first " << first;
  for (const char* k :
       {"lr", "grad_norm", "tokens_per_s", "frames_per_s", "data_wait_s", "loss_by_kind", "loss_by_role"})
    EXPECT_TRUE(m.back().contains(k)) << k;
  EXPECT_TRUE(m.back()["loss_by_kind"]["screen"].is_number());
  EXPECT_TRUE(m.back()["loss_by_role"]["timestamp"].is_number());
  auto v = read_metrics(run, "val");
  ASSERT_EQ(v.size(), 2u);  // step 100 and the end
  // the validation rows are spread over the set (rows 0 and 3 of 7, not the first two), both trained here
  EXPECT_LT(v.back()["loss"].get<double>(), 0.5);
  ASSERT_TRUE(v.back().contains("motion_pearson_episodes")) << v.back().dump();
  EXPECT_EQ(v.back()["motion_pearson_episodes"].size(), 2u);
  // per-role greedy accuracy, and what the model takes from the screen's content: the same targets
  // with each sequence's frames rotated. This memorising run learns its two sequences from the
  // tokens (gain ~0: -0.00025 measured), so only check that the rotated frames reach the model.
  EXPECT_GT(v.back()["accuracy_by_role"]["delta"].get<double>(), 0.9);
  EXPECT_GT(v.back()["accuracy_by_role"]["event_type"].get<double>(), 0.6);  // near-simultaneous events stay ambiguous
  EXPECT_TRUE(m.back()["accuracy_by_role"]["timestamp"].is_number());
  ASSERT_TRUE(v.back().contains("misaligned_frames")) << v.back().dump();
  EXPECT_GT(std::abs(v.back()["image_gain"].get<double>()), 1e-7);
  EXPECT_LT(v.back()["image_gain"].get<double>(), 0.5);
  EXPECT_NEAR(v.back()["image_gain"].get<double>(),
              v.back()["misaligned_frames"]["loss"].get<double>() - v.back()["loss"].get<double>(), 1e-9);
  json cfg = json::parse(std::ifstream(fs::path(run) / "config.json"));
  EXPECT_EQ(cfg["image_tokens"], 4);
  EXPECT_EQ(cfg["image_size"], 32);
  EXPECT_EQ(cfg["tau_ns"], 100000000);
  EXPECT_EQ(cfg["true_timestamps"], true);
  EXPECT_EQ(cfg["timestamp_format"], 3);
  EXPECT_EQ(cfg["vocab"]["hash"].get<std::string>().size(), 16u);
  std::ifstream svg(fs::path(run) / "loss.svg");
  std::stringstream ss;
  ss << svg.rdbuf();
  EXPECT_NE(ss.str().find("<polyline"), std::string::npos);
}

// --acts-probe: at every validation the weights as they are label a recording, and the shares of bins
// where the model acted (where the player acted / did not) go to metrics.jsonl.
TEST_F(IdmTrain, ActsProbeLabelsARecordingAtEveryValidation) {
  const std::string run = fresh("probe");
  const char* env = std::getenv("D2E_SHARED_DIR");
  const std::string rec = std::string(env && *env ? env : D2E_SHARED_DIR) + "/testdata/owamcap/0.5.1.mcap";
  // stopped after the first probe and resumed: the resumed run re-reads the probe's line for its plot
  auto r = owl(train_cmd(run, "--limit 2 --steps 4 --eval-every 2 --val " + fsl4() +
                                  " --val-sequences 1 --acts-probe " + rec + " --acts-probe-seconds 2 --stop-after 2"));
  ASSERT_EQ(r.rc, 0) << r.out;
  ASSERT_EQ(read_metrics(run, "acts_probe").size(), 1u);
  r = owl("idm train " + fsl4() + " -o " + run + " --resume --threads 1 --no-progress --eval-every 2 --val " + fsl4() +
          " --val-sequences 1 --acts-probe " + rec + " --acts-probe-seconds 2");
  ASSERT_EQ(r.rc, 0) << r.out;
  auto p = read_metrics(run, "acts_probe");
  ASSERT_EQ(p.size(), 2u);  // step 2 and the end
  EXPECT_EQ(p[0]["step"], 2);
  EXPECT_EQ(p[1]["step"], 4);
  for (const auto& j : p) {
    EXPECT_GT(j["player_acted_bins"].get<int64_t>() + j["player_idle_bins"].get<int64_t>(), 20) << j.dump();
    EXPECT_LE(j["player_acted_bins"].get<int64_t>() + j["player_idle_bins"].get<int64_t>(), 41) << j.dump();
    for (const char* k : {"acts_when_player_acted", "acts_when_player_idle"})
      if (!j[k].is_null()) {
        EXPECT_GE(j[k].get<double>(), 0.0) << k;
        EXPECT_LE(j[k].get<double>(), 1.0) << k;
      }
    EXPECT_TRUE(j["predicted_actions"].is_number_unsigned());
  }
  // loss.svg plots them under the losses, with validation's greedy accuracy per role (issue 25 item 2)
  std::stringstream svg;
  svg << std::ifstream(fs::path(run) / "loss.svg").rdbuf();
  for (const char* name : {"validation loss", "val accuracy: event_type", "val accuracy: key",
                           "val accuracy: timestamp", "acts probe: acted where the player did"})
    EXPECT_NE(svg.str().find(name), std::string::npos) << name;
  // the labels it scored are the run's, readable by owl idm eval
  auto e = owl("idm eval " + rec + " " + (fs::path(run) / "acts_probe.mcap").string() + " --json");
  EXPECT_EQ(e.rc, 0) << e.out;
  // a missing probe file is a usage error before any work
  EXPECT_EQ(owl(train_cmd(fresh("probe-bad"), "--steps 1 --acts-probe /nonexistent.mcap")).rc, 2);
}

// owl idm train keeps freed activations in the heap (util/allocator.hpp): with glibc's defaults (kept
// when the user sets any MALLOC_* variable) every step page-faults its large blocks in again. Counted,
// not timed: measured 69 k minor faults against 134 k for one `tiny` step of 8 x 256 tokens.
TEST_F(IdmTrain, StepsDoNotPageFaultTheirActivationsAgain) {
  auto faults = [](const std::string& env, const std::string& run) {
    rusage before{}, after{};
    getrusage(RUSAGE_CHILDREN, &before);
    auto r = d2e_test::run_program(env + " " + d2e_test::owl_program() + " idm train " + (root() / "fsl16").string() +
                                   " -o " + run +
                                   " --preset tiny --micro-batch 8 --steps 2 --threads 1 --no-progress 2>&1");
    getrusage(RUSAGE_CHILDREN, &after);
    EXPECT_EQ(r.rc, 0) << r.out;
    return after.ru_minflt - before.ru_minflt;
  };
  const long ours = faults("env", fresh("faults_a")), glibc = faults("env MALLOC_ARENA_MAX=4", fresh("faults_b"));
  EXPECT_LT(double(ours), 0.75 * double(glibc)) << ours << " minor faults against glibc's " << glibc;
}

// Issue 25: the auxiliary head's loss is the squared error in units of the training targets' RMS (measured at the
// start and written to config.json), by default each frame's own episode's RMS; smooth-L1 in raw mouse counts
// drove the head to predict 0 on game data, and one RMS over all games let the largest raw deltas dominate.
TEST_F(IdmTrain, ActionLossIsTheSquaredErrorInTheTargetsRms) {
  const std::string run = fresh("action_mse");
  auto r = owl(train_cmd(run, "--steps 6 --micro-batch 2"));
  ASSERT_EQ(r.rc, 0) << r.out;
  json cfg = json::parse(std::ifstream(fs::path(run) / "config.json"));
  EXPECT_EQ(cfg["train"]["action_loss"], "mse");
  EXPECT_EQ(cfg["train"]["action_loss_scale_by"], "episode");
  data::FslDataset ds(fsl4());
  const auto ids = idm::TokenIds::from_vocabulary(ds.vocabulary());
  double sq = 0;
  int64_t n = 0;
  std::map<uint32_t, std::pair<double, int64_t>> per;
  for (size_t row = 0; row < ds.size(); ++row)
    for (const auto& f : idm::frame_action_targets(ds.tokens(row), ids, 100000000 / data::kTimestampUnitNs))
      if (f.valid) {
        const double q = double(f.dx) * f.dx + double(f.dy) * f.dy;
        sq += q, n += 2;
        per[ds.sequence(row).episode].first += q, per[ds.sequence(row).episode].second += 2;
      }
  ASSERT_GT(n, 0);
  const double rms = std::sqrt(sq / double(n));
  EXPECT_NEAR(cfg["train"]["action_loss_scale"].get<double>(), rms, 1e-9 * rms);
  // the test episodes' own scales differ, so dividing by them changes the loss
  ASSERT_GE(per.size(), 2u);
  double lo = 1e300, hi = 0;
  for (const auto& [e, p] : per) {
    lo = std::min(lo, std::sqrt(p.first / double(p.second))), hi = std::max(hi, std::sqrt(p.first / double(p.second)));
  }
  EXPECT_GT(hi, 1.2 * lo);
  auto mean_loss = [](const std::string& dir) {
    double sum = 0;
    int with = 0;
    for (const auto& m : read_metrics(dir))
      if (m.contains("action_loss")) sum += m["action_loss"].get<double>(), ++with;
    EXPECT_GT(with, 0) << dir;
    return with ? sum / with : 0.0;
  };
  EXPECT_GT(mean_loss(run), 0.05);  // about 2 (both axes) for a head that predicts ~0 at initialisation
  EXPECT_LT(mean_loss(run), 20.0);
  // one scale for all: the same run otherwise, another loss
  fs::path ca = root() / "mse_all.json";
  json c1 = json::parse(std::ifstream(micro_config()));
  c1["train"]["action_loss_scale_by"] = "all";
  std::ofstream(ca) << c1.dump();
  const std::string all = fresh("action_mse_all");
  r = owl("idm train " + fsl4() + " -o " + all + " --config " + ca.string() +
          " --threads 1 --no-progress --steps 6 --micro-batch 2");
  ASSERT_EQ(r.rc, 0) << r.out;
  EXPECT_GT(std::abs(mean_loss(all) - mean_loss(run)), 1e-3 * mean_loss(all));
  // a set scale is kept
  const std::string fixed = fresh("action_mse_fixed");
  fs::path cf = root() / "mse_fixed.json";
  json c2 = json::parse(std::ifstream(micro_config()));
  c2["train"]["action_loss_scale"] = 3.5;
  std::ofstream(cf) << c2.dump();
  r = owl("idm train " + fsl4() + " -o " + fixed + " --config " + cf.string() + " --threads 1 --no-progress --steps 1");
  ASSERT_EQ(r.rc, 0) << r.out;
  EXPECT_EQ(json::parse(std::ifstream(fs::path(fixed) / "config.json"))["train"]["action_loss_scale"], 3.5);
}

// Issue 25: the key head (model.key_head) learns, from the frames, the key events they show: its loss is in every
// training line and falls, validation reports it with the head's accuracy, and config.json records it.
TEST_F(IdmTrain, KeyHeadLearnsTheKeyEventsItsFramesShow) {
  data::FslDataset ds(fsl4());
  const auto ids = idm::TokenIds::from_vocabulary(ds.vocabulary());
  int64_t with_keys = 0;
  for (size_t row = 0; row < ds.size(); ++row)
    for (const auto& f : idm::frame_action_targets(ds.tokens(row), ids, 100000000 / data::kTimestampUnitNs))
      with_keys += f.valid && !f.key_events.empty();
  ASSERT_GT(with_keys, 0) << "the test recordings' frames show no key event";
  fs::path c = root() / "key_head.json";
  json j = json::parse(std::ifstream(micro_config()));
  j["model"]["key_head"] = true;
  j["train"]["key_head_weight"] = 0.5;
  std::ofstream(c) << j.dump();
  const std::string run = fresh("key_head");
  auto r = owl("idm train " + fsl4() + " -o " + run + " --config " + c.string() + " --val " + fsl4() +
               " --val-sequences 2 --eval-every 40 --threads 1 --no-progress --steps 40 --micro-batch 2");
  ASSERT_EQ(r.rc, 0) << r.out;
  json cfg = json::parse(std::ifstream(fs::path(run) / "config.json"));
  EXPECT_EQ(cfg["model"]["key_head"], true);
  EXPECT_EQ(cfg["train"]["key_head_weight"], 0.5);
  auto m = read_metrics(run);
  ASSERT_EQ(m.size(), 40u);
  // the key head's mean loss over the first and the last 10 steps (steps whose batch has frames with a target:
  // those with the action head's loss as well)
  double first = 0, last = 0, n_first = 0, n_last = 0;
  for (size_t i = 0; i < m.size(); ++i) {
    ASSERT_EQ(m[i].contains("key_head_loss"), m[i].contains("action_loss")) << "step " << i + 1;
    if (!m[i].contains("key_head_loss")) continue;
    if (i < 10) first += m[i]["key_head_loss"].get<double>(), ++n_first;
    if (i >= 30) last += m[i]["key_head_loss"].get<double>(), ++n_last;
  }
  ASSERT_GT(n_first, 0);
  ASSERT_GT(n_last, 0);
  EXPECT_LT(last / n_last, 0.8 * first / n_first)
      << "the key head's loss did not fall: first 10 steps " << first / n_first << ", last 10 " << last / n_last;
  auto v = read_metrics(run, "val");
  ASSERT_EQ(v.size(), 1u);
  EXPECT_GT(v[0]["key_head_loss"].get<double>(), 0.0);
  EXPECT_TRUE(v[0].contains("key_head_accuracy")) << v[0].dump();
  // the tiny preset (which the micro config starts from) has the head; a model without it logs no key head loss
  const std::string preset = fresh("key_head_preset");
  r = owl(train_cmd(preset, "--steps 1 --micro-batch 2"));
  ASSERT_EQ(r.rc, 0) << r.out;
  EXPECT_EQ(json::parse(std::ifstream(fs::path(preset) / "config.json"))["model"]["key_head"], true);
  fs::path cn = root() / "key_head_none.json";
  j["model"]["key_head"] = false;
  std::ofstream(cn) << j.dump();
  const std::string plain = fresh("key_head_none");
  r = owl("idm train " + fsl4() + " -o " + plain + " --config " + cn.string() +
          " --threads 1 --no-progress --steps 2 --micro-batch 2");
  ASSERT_EQ(r.rc, 0) << r.out;
  const auto pm = read_metrics(plain);
  ASSERT_EQ(pm.size(), 2u);
  for (const auto& x : pm) EXPECT_FALSE(x.contains("key_head_loss"));
}

// Issue 25 (round 4): train.history_dropout changes what the model reads (mouse deltas become <pad>), not what
// it is scored on: the same targets, another loss; the field is recorded and a resumed run drops the same.
TEST_F(IdmTrain, HistoryDropoutChangesTheInputNotTheTargets) {
  auto config = [&](double p, const std::string& name) {  // the micro config with history_dropout p
    fs::path c = root() / (name + ".json");
    json j = json::parse(std::ifstream(micro_config()));
    j["train"]["history_dropout"] = p;
    std::ofstream(c) << j.dump();
    return c.string();
  };
  auto with_dropout = [&](double p, const std::string& name) {
    const std::string run = fresh(name);
    auto r = owl("idm train " + fsl4() + " -o " + run + " --config " + config(p, name) +
                 " --threads 1 --no-progress --steps 4 --micro-batch 2");
    EXPECT_EQ(r.rc, 0) << r.out;
    EXPECT_EQ(json::parse(std::ifstream(fs::path(run) / "config.json"))["train"]["history_dropout"], p);
    return read_metrics(run);
  };
  auto off = with_dropout(0, "dropout_off"), on = with_dropout(1, "dropout_on"), on2 = with_dropout(1, "dropout_on2");
  ASSERT_EQ(off.size(), 4u);
  ASSERT_EQ(on.size(), 4u);
  EXPECT_EQ(on[0]["targets"], off[0]["targets"]);                                         // the same tokens are scored
  EXPECT_GT(std::abs(on[0]["loss"].get<double>() - off[0]["loss"].get<double>()), 1e-6);  // from another input
  for (size_t i = 0; i < on.size(); ++i) EXPECT_EQ(on[i]["loss"], on2[i]["loss"]) << "step " << i + 1;
  // validation reads the tokens as they are, except for a model blind to mouse deltas (p = 1), which is
  // validated as it labels; at lr 1e-12 the weights stay the initialisation, so only the input differs
  auto val_loss = [&](double p, const std::string& name) {
    const std::string run = fresh(name);
    auto r = owl("idm train " + fsl4() + " -o " + run + " --config " + config(p, name) + " --val " + fsl4() +
                 " --val-sequences 2 --eval-every 1 --threads 1 --no-progress --steps 1 --lr 1e-12");
    EXPECT_EQ(r.rc, 0) << r.out;
    auto val = read_metrics(run, "val");
    if (val.empty()) ADD_FAILURE() << name << ": no validation line";
    return val.empty() ? 0.0 : val.front()["loss"].get<double>();
  };
  const double v0 = val_loss(0, "val_dropout_0"), vh = val_loss(0.5, "val_dropout_half"),
               v1 = val_loss(1, "val_dropout_1");
  EXPECT_EQ(vh, v0);
  EXPECT_GT(std::abs(v1 - v0), 1e-6);
}

TEST_F(IdmTrain, ResumeGivesTheSameCurve) {
  const std::string a = fresh("resume_a"), b = fresh("resume_b");
  auto r = owl(train_cmd(a, "--steps 10 --micro-batch 2 --grad-accum 2"));
  ASSERT_EQ(r.rc, 0) << r.out;
  r = owl(train_cmd(b, "--steps 10 --micro-batch 2 --grad-accum 2 --stop-after 4"));
  ASSERT_EQ(r.rc, 0) << r.out;
  EXPECT_EQ(read_metrics(b).size(), 4u);
  // the resumed run re-reads everything from the run directory; pass different hyper-parameters to prove it
  r = owl("idm train " + fsl4() + " -o " + b + " --resume --threads 1 --no-progress --lr 0.5");
  ASSERT_EQ(r.rc, 0) << r.out;
  auto ma = read_metrics(a), mb = read_metrics(b);
  ASSERT_EQ(ma.size(), 10u);
  ASSERT_EQ(mb.size(), 10u);
  for (size_t i = 0; i < ma.size(); ++i) {
    EXPECT_EQ(ma[i]["step"], mb[i]["step"]);
    EXPECT_EQ(ma[i]["loss"].get<double>(), mb[i]["loss"].get<double>()) << "step " << i + 1;
    EXPECT_EQ(ma[i]["lr"].get<double>(), mb[i]["lr"].get<double>());
  }
  EXPECT_EQ(weights(a + "/model.safetensors"), weights(b + "/model.safetensors"));
}

// A model with the convolutional stem trains, stops and resumes to the same weights, and its checkpoint.pt reads
// back (re-exported to the same tensors as its model.safetensors); a stem-less run's checkpoint has no stem
// submodule, which an always-registered empty one made unreadable.
TEST_F(IdmTrain, ConvStemRunResumesAndItsCheckpointReadsBack) {
  const fs::path cfg = root() / "micro_stem.json";
  std::ofstream(cfg) << R"({"preset": "tiny",
    "model": {"name": "micro-stem", "vision": {"image_size": 32, "patch_size": 8, "hidden": 32, "layers": 1, "heads": 2,
              "mlp": 64, "conv_stem": 2}, "lm": {"hidden": 64, "layers": 2, "heads": 4, "kv_heads": 2, "ffn": 128}},
    "train": {"lr": 0.003, "warmup_steps": 2}})";
  const std::string a = fresh("stem_a"), b = fresh("stem_b");
  const std::string cmd = " --config " + cfg.string() + " --threads 1 --no-progress --steps 6 --checkpoint-every 3";
  auto r = owl("idm train " + fsl4() + " -o " + a + cmd);
  ASSERT_EQ(r.rc, 0) << r.out;
  r = owl("idm train " + fsl4() + " -o " + b + cmd + " --stop-after 3");
  ASSERT_EQ(r.rc, 0) << r.out;
  r = owl("idm train " + fsl4() + " -o " + b + " --resume --threads 1 --no-progress");
  ASSERT_EQ(r.rc, 0) << r.out;
  const auto wa = weights(a + "/model.safetensors");
  EXPECT_TRUE(wa.count("vision.stem.1.weight"));
  EXPECT_EQ(wa, weights(b + "/model.safetensors"));
  idm::reexport_safetensors(b + "/checkpoint.pt", b + "/from_ckpt.safetensors");
  EXPECT_EQ(weights(b + "/from_ckpt.safetensors"), wa);
}

TEST_F(IdmTrain, TwoGlooProcessesEqualOneWithTheSameGlobalBatch) {
  if (!idm::have_gloo()) GTEST_SKIP() << "this libtorch has no c10d ProcessGroupGloo";
  const std::string one = fresh("ddp1"), two = fresh("ddp2");
  auto r = owl(train_cmd(one, "--steps 5 --micro-batch 1 --grad-accum 2"));
  ASSERT_EQ(r.rc, 0) << r.out;
  r = owl(train_cmd(two, "--steps 5 --micro-batch 1 --grad-accum 1 --nproc 2"));
  ASSERT_EQ(r.rc, 0) << r.out;
  auto m1 = read_metrics(one), m2 = read_metrics(two);
  ASSERT_EQ(m1.size(), 5u);
  ASSERT_EQ(m2.size(), 5u);
  for (size_t i = 0; i < m1.size(); ++i) EXPECT_NEAR(m1[i]["loss"].get<double>(), m2[i]["loss"].get<double>(), 1e-5);
  auto w1 = weights(one + "/model.safetensors"), w2 = weights(two + "/model.safetensors");
  ASSERT_EQ(w1.size(), w2.size());
  double worst = 0;
  for (const auto& [name, v] : w1) {
    ASSERT_EQ(v.size(), w2[name].size()) << name;
    for (size_t i = 0; i < v.size(); ++i) worst = std::max(worst, double(std::fabs(v[i] - w2[name][i])));
  }
  EXPECT_LT(worst, 1e-5);
  json cfg = json::parse(std::ifstream(fs::path(two) / "config.json"));
  EXPECT_EQ(cfg["world_size"], 2);
  EXPECT_EQ(cfg["global_batch"], 2);
}

TEST(IdmDist, BackendChoiceFollowsTheDeviceAndWhatThisLibtorchHas) {
  if (idm::have_gloo()) {
    EXPECT_EQ(idm::resolve_dist_backend("auto", "cpu"), "gloo");
    EXPECT_EQ(idm::resolve_dist_backend("gloo", "cuda"), "gloo");
  }
  EXPECT_EQ(idm::resolve_dist_backend("auto", "cuda:1"), idm::have_nccl() ? "nccl" : "gloo");
  EXPECT_THROW(idm::resolve_dist_backend("nccl", "cpu"), std::invalid_argument);  // NCCL reduces GPU tensors only
  EXPECT_THROW(idm::resolve_dist_backend("mpi", "cpu"), std::invalid_argument);
}

TEST_F(IdmTrain, UnavailableNcclIsAClearErrorBeforeAnyWork) {
  if (idm::have_nccl()) GTEST_SKIP() << "this libtorch has NCCL";
  const std::string run = fresh("nccl");
  auto r = owl(train_cmd(run, "--steps 1 --nproc 2 --device cuda --dist-backend nccl"));
  EXPECT_EQ(r.rc, 1) << r.out;
  EXPECT_NE(r.out.find("no c10d ProcessGroupNCCL"), std::string::npos) << r.out;
  EXPECT_FALSE(fs::exists(fs::path(run) / "config.json"));
}

TEST_F(IdmTrain, SafetensorsLoadWithNumpyAndReimport) {
  const std::string run = fresh("st");
  auto r = owl(train_cmd(run, "--steps 2"));
  ASSERT_EQ(r.rc, 0) << r.out;
  const std::string st = run + "/model.safetensors";
  auto w = weights(st);
  double sum = 0;
  size_t count = 0;
  for (const auto& [n, v] : w)
    for (float x : v) sum += x, ++count;
  // numpy alone: header length, JSON header, raw little-endian float32 bytes
  const std::string py = run + "/load.py";
  std::ofstream(py)
      << "import json, sys, numpy as np\n"
         "b = open(sys.argv[1], 'rb').read()\n"
         "n = int.from_bytes(b[:8], 'little'); h = json.loads(b[8:8 + n]); base = 8 + n\n"
         "meta = h.pop('__metadata__'); cfg = json.loads(meta['config'])\n"
         "tot = 0.0; cnt = 0\n"
         "for k, e in h.items():\n"
         "    s, t = e['data_offsets']; assert e['dtype'] == 'F32'\n"
         "    a = np.frombuffer(b, np.float32, count=(t - s) // 4, offset=base + s).reshape(e['shape'])\n"
         "    tot += float(a.astype(np.float64).sum()); cnt += a.size\n"
         "print(len(h), cnt, repr(tot), cfg['model']['lm']['hidden'], h['lm.embed_tokens.weight']['shape'])\n";
  r = d2e_test::run_program("/usr/bin/python3 " + py + " " + st + " 2>&1");
  ASSERT_EQ(r.rc, 0) << r.out;
  std::istringstream is(r.out);
  size_t nt = 0, nc = 0;
  double psum = 0;
  int hidden = 0;
  is >> nt >> nc >> psum >> hidden;
  EXPECT_EQ(nt, w.size());
  EXPECT_EQ(nc, count);
  EXPECT_NEAR(psum, sum, 1e-6 * (1 + std::fabs(sum)));
  EXPECT_EQ(hidden, 64);
  EXPECT_NE(r.out.find("[295, 64]"), std::string::npos) << r.out;
  // re-import into d2e (a fresh model from the run's config) and export again: same tensors
  EXPECT_EQ(idm::reexport_safetensors(st, run + "/again.safetensors"), w.size());
  EXPECT_EQ(weights(run + "/again.safetensors"), w);
  // and from the checkpoint
  idm::reexport_safetensors(run + "/checkpoint.pt", run + "/from_ckpt.safetensors");
  EXPECT_EQ(weights(run + "/from_ckpt.safetensors"), w);
}

TEST_F(IdmTrain, InitStartsFromAnotherRunsWeights) {
  const std::string a = fresh("init_a"), b = fresh("init_b");
  auto r = owl(train_cmd(a, "--steps 20 --micro-batch 2 --lr 0.004"));
  ASSERT_EQ(r.rc, 0) << r.out;
  // one step at a negligible learning rate: b starts from a's weights (and architecture, without --config)
  r = owl("idm train " + fsl4() + " -o " + b + " --init " + a + " --steps 1 --micro-batch 2 --lr 1e-12 " +
          "--threads 1 --no-progress");
  ASSERT_EQ(r.rc, 0) << r.out;
  auto wa = weights(a + "/model.safetensors"), wb = weights(b + "/model.safetensors");
  ASSERT_EQ(wa.size(), wb.size());
  for (const auto& [name, va] : wa) {
    ASSERT_TRUE(wb.count(name)) << name;
    const auto& vb = wb[name];
    ASSERT_EQ(va.size(), vb.size()) << name;
    for (size_t i = 0; i < va.size(); ++i) ASSERT_NEAR(va[i], vb[i], 1e-5) << name << "[" << i << "]";
  }
  const double a_first = read_metrics(a).front()["loss"], b_first = read_metrics(b).front()["loss"];
  EXPECT_LT(b_first, a_first - 1.0);  // a trained start, not a random one
  json cfg = json::parse(std::ifstream(fs::path(b) / "config.json"));
  EXPECT_EQ(cfg["model"]["name"], "micro");
  EXPECT_EQ(cfg["total_steps"], 1);  // a fresh schedule
  EXPECT_NE(cfg["init"]["weights"].get<std::string>().find("model.safetensors"), std::string::npos);
  // a checkpoint works as well
  r = owl("idm train " + fsl4() + " -o " + fresh("init_c") + " --init " + a + "/checkpoint.pt --steps 1 " +
          "--threads 1 --no-progress");
  EXPECT_EQ(r.rc, 0) << r.out;
  // mismatches are named: image tokens, tau, a model in --config, a missing file, --init with --resume
  r = owl("idm train " + (root() / "fsl16").string() + " -o " + fresh("init_k") + " --init " + a + " --steps 1");
  EXPECT_EQ(r.rc, 1) << r.out;
  EXPECT_NE(r.out.find("image tokens"), std::string::npos) << r.out;
  const std::string tau0 = (root() / "fsl4_tau0").string();
  r = owl("data fsl " + (root() / "ev").string() + " -o " + tau0 + " --seq-len 256 --image-tokens 4 --tau 0");
  ASSERT_EQ(r.rc, 0) << r.out;
  r = owl("idm train " + tau0 + " -o " + fresh("init_tau") + " --init " + a + " --steps 1");
  EXPECT_EQ(r.rc, 1) << r.out;
  EXPECT_NE(r.out.find("tau 100000000 ns, the datasets have tau 0 ns"), std::string::npos) << r.out;
  r = owl(train_cmd(fresh("init_cfg"), "--init " + a + " --steps 1"));
  EXPECT_EQ(r.rc, 1) << r.out;
  EXPECT_NE(r.out.find("architecture comes from"), std::string::npos) << r.out;
  r = owl("idm train " + fsl4() + " -o " + fresh("init_missing") + " --init " + a + "/nope.safetensors --steps 1");
  EXPECT_EQ(r.rc, 1) << r.out;
  EXPECT_NE(r.out.find("nope.safetensors does not exist"), std::string::npos) << r.out;
  r = owl("idm train " + fsl4() + " -o " + b + " --init " + a + " --resume");
  EXPECT_EQ(r.rc, 2) << r.out;
}

TEST_F(IdmTrain, BadInputIsNamed) {
  // K mismatch: the dataset has 16 image tokens per frame, the micro model produces 4
  auto r = owl("idm train " + (root() / "fsl16").string() + " -o " + fresh("bad_k") + " --config " + micro_config() +
               " --steps 1");
  EXPECT_EQ(r.rc, 1) << r.out;
  EXPECT_NE(r.out.find("16 image tokens per frame"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("produces 4"), std::string::npos) << r.out;
  // vocabulary mismatch between datasets: fsl16 mixes in with a different K, so use the vocab check
  // through a dataset whose vocab.json was edited (a different pad id)
  const fs::path odd = root() / "fsl4_odd";
  fs::remove_all(odd);
  fs::copy(fsl4(), odd, fs::copy_options::recursive);
  {
    json v = json::parse(std::ifstream(odd / "vocab.json"));
    v["host"] = "other-host";
    std::ofstream(odd / "vocab.json") << v.dump();
  }
  r = owl(train_cmd(fresh("bad_vocab"), "--steps 1 " + odd.string()));
  EXPECT_EQ(r.rc, 1) << r.out;
  EXPECT_NE(r.out.find("vocabulary"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("differs"), std::string::npos) << r.out;
  // missing media: the error names the video and the frame time
  r = owl(train_cmd(fresh("bad_media"), "--steps 1 --media-root /nonexistent"));
  EXPECT_EQ(r.rc, 1) << r.out;
  EXPECT_NE(r.out.find(".mkv"), std::string::npos) << r.out;
  // usage
  r = owl("idm train " + fsl4() + " -o " + fresh("bad_usage") + " --preset huge");
  EXPECT_EQ(r.rc, 2) << r.out;
}

TEST_F(IdmTrain, NanLossStopsAndKeepsTheLastCheckpoint) {
  const std::string run = fresh("nan");
  auto r = owl(train_cmd(run, "--steps 30 --lr 1e30 --warmup-steps 0 --grad-clip 0 --checkpoint-every 1"));
  EXPECT_EQ(r.rc, 1) << r.out;
  EXPECT_NE(r.out.find("the loss is"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("last good checkpoint"), std::string::npos) << r.out;
  EXPECT_TRUE(fs::exists(fs::path(run) / "checkpoint.pt"));
  for (const auto& m : read_metrics(run)) EXPECT_TRUE(std::isfinite(m["loss"].get<double>()));
}

TEST_F(IdmTrain, CtrlCWritesACheckpointAndResumes) {
  const std::string run = fresh("sigint");
  const std::string cmd = d2e_test::owl_program() + " " + train_cmd(run, "--steps 100000 --micro-batch 1");
  // start, wait for two logged steps, Ctrl-C, report the exit code
  auto r = d2e_test::run_program("(" + cmd + " > " + run +
                                 ".log 2>&1 & pid=$!; for i in $(seq 600); do "
                                 "[ $(cat " +
                                 run +
                                 "/metrics.jsonl 2>/dev/null | wc -l) -ge 2 ] && break; sleep 0.1; done; "
                                 "kill -INT $pid; wait $pid; echo rc=$?)");
  EXPECT_NE(r.out.find("rc=130"), std::string::npos) << r.out;
  ASSERT_TRUE(fs::exists(fs::path(run) / "checkpoint.pt"));
  const size_t done = read_metrics(run).size();
  EXPECT_GE(done, 2u);
  std::ifstream log(run + ".log");
  std::stringstream ls;
  ls << log.rdbuf();
  EXPECT_NE(ls.str().find("interrupted at step"), std::string::npos) << ls.str();
}

TEST_F(IdmTrain, FullDiskKeepsThePreviousCheckpoint) {
  // a small tmpfs as the run directory's disk (needs root; skipped otherwise)
  const fs::path mnt = root() / "small_disk";
  d2e_test::run_program("umount " + mnt.string() + " 2>/dev/null");
  fs::remove_all(mnt);
  fs::create_directories(mnt);
  if (d2e_test::run_program("mount -t tmpfs -o size=8m tmpfs " + mnt.string() + " 2>&1").rc != 0)
    GTEST_SKIP() << "cannot mount a tmpfs here";
  const std::string run = (mnt / "run").string();
  auto r = owl(train_cmd(run, "--steps 4 --stop-after 2"));
  ASSERT_EQ(r.rc, 0) << r.out;
  const auto before = weights(run + "/model.safetensors");
  std::ifstream c0(run + "/checkpoint.pt", std::ios::binary);
  const std::string ckpt0((std::istreambuf_iterator<char>(c0)), std::istreambuf_iterator<char>());
  // fill the disk but for ~64 KiB: the metrics still fit, a checkpoint does not
  d2e_test::run_program("dd if=/dev/zero of=" + mnt.string() + "/fill bs=4k 2>/dev/null");
  d2e_test::run_program("truncate -s -64K " + mnt.string() + "/fill");
  r = owl("idm train " + fsl4() + " -o " + run + " --resume --threads 1 --no-progress --checkpoint-every 1");
  EXPECT_EQ(r.rc, 1) << r.out;
  EXPECT_NE(r.out.find("previous file is unchanged"), std::string::npos) << r.out;
  std::ifstream c1(run + "/checkpoint.pt", std::ios::binary);
  const std::string ckpt1((std::istreambuf_iterator<char>(c1)), std::istreambuf_iterator<char>());
  EXPECT_EQ(ckpt0, ckpt1);
  EXPECT_EQ(weights(run + "/model.safetensors"), before);
  EXPECT_FALSE(fs::exists(run + "/checkpoint.pt.tmp"));
  // with space again, resume from the intact checkpoint
  fs::remove(mnt / "fill");
  r = owl("idm train " + fsl4() + " -o " + run + " --resume --threads 1 --no-progress");
  EXPECT_EQ(r.rc, 0) << r.out;
  c0.close();  // open files on the tmpfs would keep it busy
  c1.close();
  EXPECT_EQ(d2e_test::run_program("umount " + mnt.string() + " 2>&1").rc, 0) << "the test's tmpfs stayed mounted";
}
