// python/d2e_gidm.py, a plain-PyTorch reading of a d2e run (no d2e code), against d2e's own logits: on real
// FSL sequences of the shared recording (tokens from `owl data fsl`, frames decoded by the training loader)
// with random, perturbed weights, both d2e paths (the training forward pass, and the inference session's
// encode_frame + prefill) and the Python module agree at every position.
// clang-format off
#include "idm/model.hpp"  // libtorch first (see src/idm/train.cpp); this file has no header of its own to put first
// clang-format on

#include "data/frame_loader.hpp"
#include "data/fsl_dataset.hpp"
#include "data/npy.hpp"
#include "idm/inference_model.hpp"
#include "idm/safetensors.hpp"
#include "run_program.hpp"
#include "temp_folder.hpp"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>

namespace fs = std::filesystem;
using nlohmann::json;
using namespace d2e;

namespace {

// This process's folder (ctest runs the cases in parallel processes), removed at exit.
fs::path root() { return d2e::testing::process_temp_folder("d2e_idm_python"); }
const char* kPython = "/usr/bin/python3";
std::string script() { return std::string(D2E_SOURCE_DIR) + "/python/d2e_gidm.py"; }

// One FSL row: its real tokens (padding cut) and its frames decoded at the model's size.
struct Sequence {
  std::vector<int32_t> tokens;
  torch::Tensor frames;  // uint8 [F, S, S, 3]
};

Sequence load_sequence(const data::FslDataset& ds, size_t row, int S) {
  Sequence s;
  auto t = ds.tokens(row);
  s.tokens.assign(t.begin(), t.begin() + ds.sequence(row).num_tokens);
  data::FrameLoaderOptions fo;
  fo.width = fo.height = S;
  fo.batch_size = 1;
  fo.workers = 1;
  data::FrameLoader fl(ds, fo, {row});
  auto b = fl.next();
  const int64_t n = int64_t(b->num_frames(0));
  s.frames = torch::empty({n, S, S, 3}, torch::kByte);
  if (n) std::memcpy(s.frames.data_ptr(), b->frame(0, 0).data(), size_t(n) * b->frame_bytes());
  return s;
}

// The tiny preset (frame_pair, action_head, tied embeddings, GQA 4/2) at 32 px and a 64-wide LM.
idm::ModelConfig tiny_like(const data::Vocabulary& v) {
  auto c = idm::ModelConfig::preset("tiny");
  c.name = "tiny-micro";
  c.vision.image_size = 32, c.vision.hidden = 32, c.vision.heads = 2, c.vision.mlp = 64;
  c.lm.hidden = 64, c.lm.layers = 2, c.lm.ffn = 128;
  int32_t mx = v.pad_id();
  for (const auto& t : v.sorted_tokens()) mx = std::max(mx, v.id(t));
  c.vocab_size = mx + 1;
  c.pad_id = v.pad_id();
  c.image_token_id = v.id("<IMG_CONTEXT>");
  return c;
}

// Random init with a fixed seed, every parameter then moved off its init (zero biases, unit norms).
idm::IdmModel make_model(const idm::ModelConfig& c, uint64_t seed) {
  torch::manual_seed(seed);
  idm::IdmModel m(c);
  torch::NoGradGuard ng;
  for (auto& p : m->parameters()) p.add_(torch::randn_like(p), 0.05);
  m->eval();
  return m;
}

fs::path write_run(idm::IdmModelImpl& model, const data::FslDataset& ds, const std::string& name) {
  const fs::path run = root() / name;
  fs::remove_all(run);
  fs::create_directories(run);
  const auto& mc = model.config();
  json cfg = {{"format", "d2e-idm-run/1"},
              {"model", mc.to_json()},
              {"image_size", mc.vision.image_size},
              {"image_tokens", mc.image_tokens()},
              {"tau_ns", ds.meta().at("config").at("tau_ns")},
              {"true_timestamps", true},
              {"vocab", {{"file", "vocab.json"}, {"size", mc.vocab_size}, {"pad_id", mc.pad_id}}}};
  std::ofstream(run / "config.json") << cfg.dump();
  std::ofstream(run / "vocab.json") << ds.vocabulary().to_json().dump();
  idm::export_safetensors(model, run / "model.safetensors", {{"format", "d2e-idm/1"}, {"config", cfg.dump()}},
                          /*record_checksum=*/true);
  return run;
}

void write_npy(const fs::path& p, const char* descr, const torch::Tensor& t) {
  auto c = t.contiguous();
  data::npy::Writer w(p.string(), descr, c.sizes().vec(), c.element_size());
  if (c.numel()) std::memcpy(w.data(), c.data_ptr(), size_t(c.numel()) * c.element_size());
  w.commit();
}

// d2e_gidm.py RUN on the sequence -> float32 [L, vocab] (undefined, with the output in *err, if it failed).
torch::Tensor python_logits(const fs::path& run, const Sequence& s, std::string* err = nullptr) {
  const fs::path dir = run / "py";
  fs::create_directories(dir);
  write_npy(dir / "tokens.npy", "<i8", torch::tensor(std::vector<int64_t>(s.tokens.begin(), s.tokens.end())));
  write_npy(dir / "frames.npy", "|u1", s.frames);
  fs::remove(dir / "logits.npy");
  auto r = d2e_test::run_program(std::string(kPython) + " " + script() + " " + run.string() + " " +
                                 (dir / "tokens.npy").string() + " " + (dir / "frames.npy").string() + " " +
                                 (dir / "logits.npy").string() + " 2>&1");
  if (r.rc != 0) {
    if (err) *err = r.out;
    else ADD_FAILURE() << "d2e_gidm.py failed (" << r.rc << "): " << r.out;
    return {};
  }
  data::npy::Array a((dir / "logits.npy").string());
  auto v = a.as<float>("<f4");
  return torch::from_blob(const_cast<float*>(v.data()), a.shape(), torch::kFloat).clone();
}

// d2e's training forward pass over the whole sequence -> [L, vocab].
torch::Tensor training_logits(idm::IdmModelImpl& m, const Sequence& s) {
  torch::NoGradGuard ng;
  auto tok = torch::tensor(std::vector<int64_t>(s.tokens.begin(), s.tokens.end())).unsqueeze(0);
  torch::Tensor feats;
  if (s.frames.size(0)) feats = m.encode_frames(s.frames, idm::IdmModelImpl::previous_in_sequences(s.frames, {0}));
  return m.forward(tok, feats)[0];
}

struct Agreement {
  double max_diff = 0, scale = 0;
  int ties = 0;  // positions whose top two d2e logits are closer than twice the difference there
};

// Python against d2e at every position: |diff| < 1e-5 of the logit scale (measured ~1e-6: the same torch build) and the
// same argmax.
Agreement expect_agree(const torch::Tensor& py, const torch::Tensor& ref, const std::string& what) {
  Agreement a;
  EXPECT_EQ(py.sizes().vec(), ref.sizes().vec()) << what;
  if (py.sizes().vec() != ref.sizes().vec()) return a;
  a.scale = ref.abs().max().item<double>();
  const double tol = 1e-5 * std::max(1.0, a.scale);
  auto diff = (py - ref).abs().amax(1);
  auto top = std::get<0>(ref.topk(2, 1));
  auto am_py = py.argmax(1), am_ref = ref.argmax(1);
  for (int64_t i = 0; i < ref.size(0); ++i) {
    const double d = diff[i].item<double>();
    a.max_diff = std::max(a.max_diff, d);
    EXPECT_LT(d, tol) << what << ": position " << i;
    const bool tie = (top[i][0] - top[i][1]).item<double>() <= 2 * d;  // argmax not determined by the error
    a.ties += tie;
    if (!tie) {
      EXPECT_EQ(am_py[i].item<int64_t>(), am_ref[i].item<int64_t>()) << what << ": position " << i;
    }
  }
  return a;
}

class IdmPython : public ::testing::Test {
 protected:
  // real tokens: an FSL dataset (4 image tokens per frame) of the shared recording, 3 rows of <= 256 tokens
  // (a fraction of a second)
  static void SetUpTestSuite() {
    const char* env = std::getenv("D2E_SHARED_DIR");  // overrides the configured folder
    const std::string rec = std::string(env && *env ? env : D2E_SHARED_DIR) + "/testdata/owamcap/0.5.1.mcap";
    auto r = d2e_test::run_owl("data events " + rec + " -o " + (root() / "ev").string() +
                               " --intervals all --mouse-from-absolute");
    ASSERT_EQ(r.rc, 0) << r.out;
    r = d2e_test::run_owl("data fsl " + (root() / "ev").string() + " -o " + (root() / "fsl").string() +
                          " --seq-len 256 --image-tokens 4 --split train");
    ASSERT_EQ(r.rc, 0) << r.out;
  }
  void SetUp() override {
    // (found, not imported: importing torch takes a second)
    static const auto r = d2e_test::run_program(std::string(kPython) +
                                                " -c 'import importlib.util as u, sys; sys.exit(not "
                                                "(u.find_spec(\"torch\") and u.find_spec(\"numpy\")))' 2>&1");
    if (r.rc != 0) GTEST_SKIP() << kPython << " has no torch or numpy (or is missing): " << r.out;
    at::set_num_threads(1);  // many small ops: a second thread only waits (long, on a busy machine)
  }
  // d2e (its training forward pass and its inference session) and d2e_gidm.py on FSL row `row`.
  static void check(idm::IdmModelImpl& m, const fs::path& run, const data::FslDataset& ds, size_t row) {
    const std::string what = run.filename().string() + " row " + std::to_string(row);
    const Sequence s = load_sequence(ds, row, m.config().vision.image_size);
    const int64_t L = int64_t(s.tokens.size()), K = m.config().image_tokens();
    auto ref = training_logits(m, s);
    // the inference session: frames encoded in order (the first is its own previous frame), the whole
    // sequence prefilled; then again piece by piece through the KV cache, for the logits at every position
    // that does not cut an image-context run
    auto im = idm::open_inference_model(run, "cpu", 1);
    std::vector<std::shared_ptr<const idm::FrameFeatures>> fr;
    for (int64_t f = 0; f < s.frames.size(0); ++f) fr.push_back(im->encode_frame(s.frames[f].data_ptr<uint8_t>()));
    auto py = python_logits(run, s);
    if (!py.defined()) return;
    auto full = im->prefill(s.tokens, fr);
    auto infer = torch::full({L, int64_t(full.size())}, NAN);
    infer[L - 1] = torch::from_blob(full.data(), {int64_t(full.size())}, torch::kFloat).clone();
    std::span<const int32_t> tokens(s.tokens);
    std::span<const std::shared_ptr<const idm::FrameFeatures>> frames(fr);
    int64_t img = 0, done = 0, done_img = 0, positions = 0;
    for (int64_t n = 1; n <= L; ++n) {
      img += tokens[size_t(n - 1)] == m.config().image_token_id;
      if (img % K) continue;
      auto piece = tokens.subspan(size_t(done), size_t(n - done));
      auto piece_frames = frames.subspan(size_t(done_img / K), size_t((img - done_img) / K));
      auto lg = done == 0 ? im->prefill(piece, piece_frames) : im->append(piece, piece_frames);
      auto t = torch::from_blob(lg.data(), {int64_t(lg.size())}, torch::kFloat);
      if (n == L) {
        EXPECT_LT((t - infer[L - 1]).abs().max().item<double>(), 1e-4) << what << ": append != prefill";
      }
      infer[n - 1] = t;
      done = n, done_img = img, ++positions;
    }
    EXPECT_EQ(img, s.frames.size(0) * K) << what;
    EXPECT_GT(positions, L / 2) << what;
    auto seen = infer.isnan().logical_not().all(1);
    const double infer_diff = (infer.index({seen}) - py.index({seen})).abs().max().item<double>();
    EXPECT_LT((infer.index({seen}) - ref.index({seen})).abs().max().item<double>(), 1e-4)
        << what << ": d2e's two paths";
    auto a = expect_agree(py, ref, what);
    EXPECT_LT(infer_diff, 1e-5 * std::max(1.0, a.scale)) << what << ": against the inference session";
    std::printf(
        "%s: %zu tokens, %ld frames, logit scale %.3f, max |python - d2e| %.3g (training forward), %.3g (inference), "
        "%d near-ties\n",
        what.c_str(), s.tokens.size(), long(s.frames.size(0)), a.scale, a.max_diff, infer_diff, a.ties);
  }
};

}  // namespace

// The tiny preset's architecture (frame_pair, pixel_norm image_mean, action_head) on the row with 11 frames and the one
// without frames (the third row's 3 frames are the bf16 test's).
TEST_F(IdmPython, TinyFramePairModelMatchesD2e) {
  data::FslDataset ds((root() / "fsl").string());
  ASSERT_EQ(ds.size(), 3u);
  ASSERT_EQ(ds.sequence(0).frames.size(), 11u);
  ASSERT_EQ(ds.sequence(2).frames.size(), 0u);
  auto c = tiny_like(ds.vocabulary());
  ASSERT_TRUE(c.vision.frame_pair && c.action_head && c.lm.tie_embeddings);
  ASSERT_EQ(c.vision.pixel_norm, "image_mean");
  auto m = make_model(c, 11);
  const fs::path run = write_run(*m, ds, "tiny");
  for (size_t row : {0, 2}) check(*m, run, ds, row);
}

// The other branches: untied LM head, one KV head for 4 query heads, a 4 x 4 pixel shuffle of 4-px
// patches, other eps and rope theta, no frame_pair, ImageNet-normalised pixels.
TEST_F(IdmPython, UntiedSingleKvHeadModelMatchesD2e) {
  data::FslDataset ds((root() / "fsl").string());
  auto c = tiny_like(ds.vocabulary());
  c.name = "variant";
  c.vision.frame_pair = false, c.vision.patch_size = 4, c.vision.downsample = 4, c.vision.ln_eps = 1e-3;
  c.vision.pixel_norm = "imagenet";
  c.lm.tie_embeddings = false, c.lm.kv_heads = 1, c.lm.rope_theta = 1e4, c.lm.rms_eps = 1e-3, c.lm.layers = 3;
  c.action_head = false;
  ASSERT_EQ(c.image_tokens(), 4);
  auto m = make_model(c, 12);
  check(*m, write_run(*m, ds, "variant"), ds, 0);
}

// The convolutional stem (vision.conv_stem: 3x3 stride-2 convolutions before a smaller patch embedding) with
// frame_pair's 6 input channels.
TEST_F(IdmPython, ConvStemModelMatchesD2e) {
  data::FslDataset ds((root() / "fsl").string());
  auto c = tiny_like(ds.vocabulary());
  c.name = "stem";
  c.vision.conv_stem = 2;
  ASSERT_TRUE(c.vision.frame_pair);
  ASSERT_EQ(c.vision.patch_kernel(), c.vision.patch_size / 4);
  auto m = make_model(c, 14);
  check(*m, write_run(*m, ds, "stem"), ds, 0);
}

// BF16 weights read as d2e's model with those weights rounded to bf16; a missing tensor is an error naming it.
TEST_F(IdmPython, ReadsBf16WeightsAndNamesAMissingTensor) {
  data::FslDataset ds((root() / "fsl").string());
  auto m = make_model(tiny_like(ds.vocabulary()), 13);
  {
    torch::NoGradGuard ng;
    for (auto& p : m->parameters()) p.copy_(p.to(torch::kBFloat16).to(torch::kFloat));
  }
  const fs::path run = write_run(*m, ds, "bf16");
  fs::copy_file(run / "model.safetensors", run / "f32.safetensors");
  const Sequence s = load_sequence(ds, 1, 32);
  // model.safetensors rewritten from the F32 export: its tensors as BF16, without `drop`
  auto rewrite = [&](const std::string& drop) {
    auto f = idm::SafetensorsFile::read(run / "f32.safetensors");
    std::vector<torch::Tensor> keep;
    std::vector<idm::SafeTensorView> views;
    for (const auto& [name, e] : f.tensors) {
      if (name == drop) continue;
      auto t = torch::from_blob(f.data.data() + e.begin, e.shape, torch::kFloat);
      keep.push_back(t.to(torch::kBFloat16).contiguous());
      views.push_back({name, "BF16", e.shape, keep.back().data_ptr(), size_t(keep.back().nbytes())});
    }
    idm::write_safetensors(run / "model.safetensors", views, f.metadata);
  };
  rewrite("");
  auto py = python_logits(run, s);
  ASSERT_TRUE(py.defined());
  auto a = expect_agree(py, training_logits(*m, s), "bf16");
  std::printf("bf16: max |python - d2e| %.3g (logit scale %.3f)\n", a.max_diff, a.scale);

  rewrite("lm.layers.1.k_proj.bias");
  std::string err;
  EXPECT_FALSE(python_logits(run, s, &err).defined());
  EXPECT_NE(err.find("tensor lm.layers.1.k_proj.bias is missing"), std::string::npos) << err;
}

// The shipped model (models/generalist-idm, when the tree has one): python/d2e_gidm.py gives d2e's logits, those of
// its training forward pass and of the inference session owl idm label runs, on real frames at the model's own size
// and tokens per frame. A copy is read, so nothing is written into the source tree.
TEST_F(IdmPython, TheShippedModelMatchesD2e) {
  const fs::path shipped = fs::path(D2E_SOURCE_DIR) / "models" / "generalist-idm";
  if (!fs::exists(shipped / "config.json")) GTEST_SKIP() << "no shipped model in " << shipped;
  const fs::path run = root() / "shipped";
  fs::remove_all(run);
  fs::create_directories(run);
  for (const char* f : {"config.json", "vocab.json", "model.safetensors", "checksums.json"})
    if (fs::exists(shipped / f)) fs::copy_file(shipped / f, run / f);
  auto lr = idm::load_run(run);
  ASSERT_EQ(lr.weights.filename(), "model.safetensors");
  lr.model->eval();
  const auto& mc = lr.model->config();
  const fs::path fsl = root() / ("fsl-shipped-" + std::to_string(mc.image_tokens()));
  if (!fs::exists(fsl / "meta.json")) {
    auto r = d2e_test::run_owl("data fsl " + (root() / "ev").string() + " -o " + fsl.string() +
                               " --seq-len 512 --split train --image-tokens " + std::to_string(mc.image_tokens()));
    ASSERT_EQ(r.rc, 0) << r.out;
  }
  data::FslDataset ds(fsl.string());
  ASSERT_EQ(ds.vocabulary().to_json(), nlohmann::json::parse(std::ifstream(run / "vocab.json")))
      << "the shipped model's vocabulary is not the one owl data fsl writes";
  ASSERT_GE(ds.size(), 1u);
  ASSERT_GT(ds.sequence(0).frames.size(), 1u);
  check(*lr.model, run, ds, 0);
}
