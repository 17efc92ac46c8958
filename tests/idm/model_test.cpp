// The libtorch IDM: shapes of every preset, the loss mask and its splits, and the inference
// interface (append with the KV cache equals a prefill of the whole sequence).
#include "idm/model.hpp"  // libtorch first (see src/idm/train.cpp)

#include "data/factorized.hpp"
#include "idm/inference_model.hpp"
#include "idm/safetensors.hpp"
#include "idm/tokens.hpp"
#include "idm/train.hpp"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <thread>

namespace fs = std::filesystem;
using nlohmann::json;
using namespace d2e;

namespace {

// A sequence of real event tokens: screen, mouse, keyboard, screen, then padding.
struct Seq {
  data::Vocabulary vocab;
  std::vector<int32_t> tokens;
  std::vector<uint8_t> mask;
  int frames = 0;
};

Seq make_seq(int k, int pad_to = 0) {
  data::ImageTokenConfig img;
  img.length = k;
  data::FactorizedEncoder enc(img);
  Seq s;
  s.vocab = enc.make_vocabulary();
  auto add = [&](const std::string& text) {
    for (size_t i = 0; i < text.size();) {
      size_t j = text.find('>', i);
      s.tokens.push_back(s.vocab.id(text.substr(i, j + 1 - i)));
      s.mask.push_back(1);
      i = j + 1;
    }
  };
  auto screen = [&] {
    std::string t = "<EVENT_START><SCREEN><0><1><2><img>";
    for (int i = 0; i < k; ++i) t += "<IMG_CONTEXT>";
    add(t + "</img><EVENT_END>");
    ++s.frames;
  };
  screen();
  add("<EVENT_START><MOUSE><0><1><3><SIGN_PLUS><0><0><1><2><SIGN_MINUS><0><0><0><5><MB_0><MB_0><MB_1><EVENT_END>");
  add("<EVENT_START><KEYBOARD><0><1><4><VK_65><press><EVENT_END>");
  screen();
  add("<EVENT_START><MOUSE><0><1><6><SIGN_PLUS><0><0><0><1><SIGN_PLUS><0><0><0><0><MB_0><MB_0><MB_0>"
      "<SIGN_MINUS><1><EVENT_END>");
  while (int(s.tokens.size()) < pad_to) {
    s.tokens.push_back(s.vocab.pad_id());
    s.mask.push_back(0);
  }
  return s;
}

idm::ModelConfig micro(const data::Vocabulary& v) {
  idm::ModelConfig c = idm::ModelConfig::preset("tiny");
  c.name = "micro";
  c.vision = {.image_size = 32, .patch_size = 8, .hidden = 32, .layers = 1, .heads = 2, .mlp = 64};
  c.lm = {.hidden = 64, .layers = 2, .heads = 4, .kv_heads = 2, .ffn = 128};
  int32_t mx = 0;
  for (const auto& t : v.sorted_tokens()) mx = std::max(mx, v.id(t));
  c.vocab_size = mx + 1;
  c.pad_id = v.pad_id();
  c.image_token_id = v.id("<IMG_CONTEXT>");
  return c;
}

// A run directory (config.json with tau 100 ms, vocab.json, model.safetensors) of `model` under test-output/NAME.
fs::path write_run(idm::IdmModelImpl& model, const data::Vocabulary& vocab, const std::string& name) {
  const fs::path run = fs::path(D2E_BINARY_DIR) / "test-output" / name;
  fs::remove_all(run);
  fs::create_directories(run);
  json cfg = {{"model", model.config().to_json()},
              {"tau_ns", 100000000},
              {"true_timestamps", true},
              {"vocab", {{"file", "vocab.json"}}}};
  std::ofstream(run / "config.json") << cfg.dump();
  std::ofstream(run / "vocab.json") << vocab.to_json().dump();
  idm::export_safetensors(model, run / "model.safetensors", {{"format", "d2e-idm/1"}});
  return run;
}

torch::Tensor as_tensor(const std::vector<int32_t>& t) {
  return torch::tensor(std::vector<int64_t>(t.begin(), t.end()), torch::kLong).unsqueeze(0);
}

}  // namespace

TEST(IdmModel, PresetShapes) {
  at::set_num_threads(2);
  for (const std::string name : {"tiny", "small"}) {
    auto c = idm::ModelConfig::preset(name);
    const int k = c.image_tokens();
    Seq s = make_seq(k, 2 * k + 80);
    auto m = micro(s.vocab);
    c.vocab_size = m.vocab_size;
    c.pad_id = m.pad_id;
    c.image_token_id = m.image_token_id;
    idm::IdmModel model(c);
    int64_t n = 0;
    for (const auto& p : model->parameters()) n += p.numel();
    EXPECT_EQ(n, c.parameter_count()) << name;
    const int S = c.vision.image_size;
    auto px = torch::randint(0, 256, {s.frames, S, S, 3}, torch::kByte);
    auto f = model->encode_frames(px);
    EXPECT_EQ(f.sizes().vec(), (std::vector<int64_t>{s.frames, k, c.lm.hidden})) << name;
    auto tok = as_tensor(s.tokens).repeat({2, 1});
    auto lg = model->forward(tok, torch::cat({f, f}));
    EXPECT_EQ(lg.sizes().vec(), (std::vector<int64_t>{2, int64_t(s.tokens.size()), c.vocab_size})) << name;
    // wrong number of frames is a clear error naming both counts
    try {
      model->forward(tok, f);
      ADD_FAILURE() << "expected an error";
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find("image-context tokens"), std::string::npos) << e.what();
    }
  }
  EXPECT_EQ(idm::ModelConfig::preset("tiny").image_tokens(), 16);
  EXPECT_EQ(idm::ModelConfig::preset("small").image_tokens(), 36);
  EXPECT_EQ(idm::ModelConfig::preset("internvl3-1b").image_tokens(), 256);
  EXPECT_THROW(idm::ModelConfig::preset("huge"), std::invalid_argument);
}

// The paper's dimensions on random weights: one forward and backward pass, with one frame and a
// short sequence (a full 2048/8192-token pass is too slow for this 2-core machine).
TEST(IdmModel, DISABLED_InternVL3_1B_ForwardBackward) {
  at::set_num_threads(2);
  auto c = idm::ModelConfig::preset("internvl3-1b");
  Seq s = make_seq(256);
  auto m = micro(s.vocab);
  c.vocab_size = m.vocab_size;
  c.pad_id = m.pad_id;
  c.image_token_id = m.image_token_id;
  auto t0 = std::chrono::steady_clock::now();
  idm::IdmModel model(c);
  int64_t n = 0;
  for (const auto& p : model->parameters()) n += p.numel();
  EXPECT_EQ(n, c.parameter_count());
  EXPECT_GT(
      n,
      600'000'000);  // ~0.67B with the 296-token vocabulary (InternViT-300M + Qwen2.5-0.5B without its 151k embeddings)
  std::vector<int32_t> one(s.tokens.begin(), s.tokens.begin() + 264 + 19 + 8);  // a screen, a mouse, a key
  auto px = torch::randint(0, 256, {1, 448, 448, 3}, torch::kByte);
  auto lg = model->forward(as_tensor(one), model->encode_frames(px));
  EXPECT_EQ(lg.size(1), int64_t(one.size()));
  EXPECT_EQ(lg.size(2), c.vocab_size);
  lg.logsumexp(-1).mean().backward();
  EXPECT_TRUE(model->vision->patch_embed->weight.grad().defined());
  EXPECT_GT(model->vision->patch_embed->weight.grad().abs().sum().item<double>(), 0.0);
  std::printf("internvl3-1b: %lld parameters, forward+backward of %zu tokens + 1 frame in %.1f s\n",
              static_cast<long long>(n), one.size(),
              std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
}

TEST(IdmLoss, MaskAndSplitsFollowTheReference) {
  const int k = 4;
  Seq s = make_seq(k, 120);
  auto ids = idm::TokenIds::from_vocabulary(s.vocab);
  idm::TargetInfo ti;
  idm::classify_targets(s.tokens, s.mask, ids, ti);
  ASSERT_EQ(ti.mask.size(), s.tokens.size() - 1);
  size_t carried = 0;
  for (size_t t = 0; t + 1 < s.tokens.size(); ++t) {
    const int32_t tgt = s.tokens[t + 1];
    const bool want = s.mask[t + 1] && tgt != ids.pad && tgt != ids.image_context;
    EXPECT_EQ(bool(ti.mask[t]), want) << t;
    carried += want;
  }
  EXPECT_EQ(idm::count_targets(s.tokens, s.mask, ids), carried);
  // screen-event tokens carry loss: <SCREEN>, its timestamp, <img>, </img>, <EVENT_END>
  EXPECT_EQ(ti.mask[0], 1);  // target <SCREEN>
  EXPECT_EQ(ti.kind[0], uint8_t(idm::TargetKind::Screen));
  EXPECT_EQ(ti.role[0], uint8_t(idm::TargetRole::EventType));  // <SCREEN>: the "act or not" decision
  EXPECT_EQ(ti.role[1], uint8_t(idm::TargetRole::Timestamp));
  EXPECT_EQ(ti.mask[5], 0);          // first <IMG_CONTEXT>
  EXPECT_EQ(ti.mask[4 + k + 1], 1);  // </img>
  // the mouse event starts at 8 + k: roles of its targets
  const size_t m0 = 8 + k;
  EXPECT_EQ(ti.kind[m0], uint8_t(idm::TargetKind::Mouse));      // target <MOUSE>
  EXPECT_EQ(ti.kind[m0 - 1], uint8_t(idm::TargetKind::Mouse));  // its <EVENT_START>: the event it opens
  EXPECT_EQ(ti.role[m0 - 1], uint8_t(idm::TargetRole::Structure));
  EXPECT_EQ(ti.role[m0], uint8_t(idm::TargetRole::EventType));
  EXPECT_EQ(ti.role[m0 + 1], uint8_t(idm::TargetRole::Timestamp));
  for (size_t o = 5; o <= 14; ++o) EXPECT_EQ(ti.role[m0 + o - 1], uint8_t(idm::TargetRole::Delta)) << o;
  for (size_t o = 15; o <= 17; ++o) EXPECT_EQ(ti.role[m0 + o - 1], uint8_t(idm::TargetRole::Button)) << o;
  EXPECT_EQ(ti.role[m0 + 18 - 1], uint8_t(idm::TargetRole::Structure));  // <EVENT_END>, no scroll
  const size_t k0 = m0 + 19;
  EXPECT_EQ(ti.kind[k0 + 4], uint8_t(idm::TargetKind::Keyboard));
  EXPECT_EQ(ti.role[k0 + 4], uint8_t(idm::TargetRole::Key));  // <VK_65>
  EXPECT_EQ(ti.role[k0 + 5], uint8_t(idm::TargetRole::Key));  // <press>
  // the last mouse event has a scroll
  const size_t m1 = k0 + 8 + 8 + k;
  EXPECT_EQ(ti.role[m1 + 18 - 1], uint8_t(idm::TargetRole::Scroll));
  EXPECT_EQ(ti.role[m1 + 19 - 1], uint8_t(idm::TargetRole::Scroll));
  EXPECT_EQ(ti.role[m1 + 20 - 1], uint8_t(idm::TargetRole::Structure));

  // next_token_loss = plain CE averaged over exactly those targets
  torch::manual_seed(1);
  auto c = micro(s.vocab);
  idm::IdmModel model(c);
  auto tok = as_tensor(s.tokens);
  auto px = torch::randint(0, 256, {s.frames, 32, 32, 3}, torch::kByte);
  auto lg = model->forward(tok, model->encode_frames(px));
  auto u8 = [](const std::vector<uint8_t>& v) {
    return torch::tensor(std::vector<int64_t>(v.begin(), v.end())).to(torch::kByte).unsqueeze(0);
  };
  auto l = idm::next_token_loss(lg, tok, u8(ti.mask), u8(ti.kind), u8(ti.role));
  auto logp = torch::log_softmax(lg[0], -1);
  double manual = 0;
  for (size_t t = 0; t + 1 < s.tokens.size(); ++t)
    if (ti.mask[t]) manual -= logp[int64_t(t)][s.tokens[t + 1]].item<double>();
  EXPECT_EQ(l.count, double(carried));
  EXPECT_NEAR(l.sum.item<double>(), manual, 1e-3);
  EXPECT_NEAR(l.total, manual, 1e-3);
  double kinds = 0, roles = 0;
  for (double x : l.kind_count) kinds += x;
  for (double x : l.role_count) roles += x;
  EXPECT_EQ(kinds, double(carried));
  EXPECT_EQ(roles, double(carried));
  EXPECT_GT(l.kind_count[int(idm::TargetKind::Screen)], 0);

  // train.key_loss_weight: the keyboard event's targets count w times in the objective, the logged sums stay plain
  double key_terms = 0;
  for (size_t t = 0; t + 1 < s.tokens.size(); ++t)
    if (ti.mask[t] && ti.kind[t] == uint8_t(idm::TargetKind::Keyboard))
      key_terms -= logp[int64_t(t)][s.tokens[t + 1]].item<double>();
  ASSERT_GT(key_terms, 0);
  auto lw = idm::next_token_loss(lg, tok, u8(ti.mask), u8(ti.kind), u8(ti.role), 4.0);
  EXPECT_NEAR(lw.sum.item<double>(), manual + 3 * key_terms, 1e-3);
  EXPECT_NEAR(lw.total, manual, 1e-3);
  EXPECT_NEAR(lw.kind_sum[int(idm::TargetKind::Keyboard)], l.kind_sum[int(idm::TargetKind::Keyboard)], 1e-9);
}

TEST(IdmInference, AppendWithCacheEqualsPrefill) {
  at::set_num_threads(2);
  const int k = 4;
  Seq s = make_seq(k);
  torch::manual_seed(3);
  auto c = micro(s.vocab);
  idm::IdmModel model(c);
  const fs::path run = write_run(*model, s.vocab, "idm_infer");

  auto im = idm::open_inference_model(run, "cpu", 2);
  EXPECT_EQ(im->image_tokens(), k);
  EXPECT_EQ(im->image_size(), 32);
  EXPECT_EQ(im->vocab_size(), c.vocab_size);
  EXPECT_EQ(im->tau_ns(), 100000000);
  EXPECT_TRUE(im->true_timestamps());
  EXPECT_EQ(im->vocab_path(), run / "vocab.json");
  std::vector<uint8_t> rgb0(32 * 32 * 3), rgb1(32 * 32 * 3);
  for (size_t i = 0; i < rgb0.size(); ++i) rgb0[i] = uint8_t(i * 7), rgb1[i] = uint8_t(255 - i * 3);
  std::vector<std::shared_ptr<const idm::FrameFeatures>> fr{im->encode_frame(rgb0.data()),
                                                            im->encode_frame(rgb1.data())};
  auto full = im->prefill(s.tokens, fr);
  ASSERT_EQ(full.size(), size_t(c.vocab_size));
  // the same from the training forward pass
  {
    torch::NoGradGuard ng;
    auto px = torch::cat({torch::from_blob(rgb0.data(), {1, 32, 32, 3}, torch::kByte),
                          torch::from_blob(rgb1.data(), {1, 32, 32, 3}, torch::kByte)});
    auto lg = model->forward(as_tensor(s.tokens), model->encode_frames(px));
    auto last = lg[0][int64_t(s.tokens.size()) - 1];
    for (int i = 0; i < c.vocab_size; ++i) EXPECT_NEAR(full[i], last[i].item<float>(), 1e-4);
  }
  // first event (with frame 0) by prefill, then the rest in pieces by append, frame 1 bound in its piece
  const size_t first = 8 + k, second_screen = first + 19 + 8;
  std::span<const int32_t> all(s.tokens);
  im->prefill(all.subspan(0, first), std::span(fr).subspan(0, 1));
  im->append(all.subspan(first, 19), {});
  im->append(all.subspan(first + 19, second_screen - first - 19), {});
  im->append(all.subspan(second_screen, 8 + k), std::span(fr).subspan(1, 1));
  std::vector<float> inc;
  for (size_t i = second_screen + 8 + k; i < s.tokens.size(); ++i) inc = im->append(all.subspan(i, 1), {});
  double worst = 0;
  for (int i = 0; i < c.vocab_size; ++i) worst = std::max(worst, double(std::fabs(inc[i] - full[i])));
  EXPECT_LT(worst, 1e-4);
  // append_each (a blind model's ten <pad> deltas in one call): row i equals the logits of appending token by token
  {
    const size_t at = second_screen + 8 + k, n = std::min<size_t>(6, s.tokens.size() - at);
    ASSERT_GE(n, 2u);
    im->truncate(at);
    auto rows = im->append_each(all.subspan(at, n));
    ASSERT_EQ(rows.size(), n * size_t(c.vocab_size));
    im->truncate(at);
    double w = 0;
    for (size_t j = 0; j < n; ++j) {
      auto one = im->append(all.subspan(at + j, 1), {});
      for (int i = 0; i < c.vocab_size; ++i)
        w = std::max(w, double(std::fabs(one[i] - rows[j * size_t(c.vocab_size) + size_t(i)])));
    }
    EXPECT_LT(w, 1e-4);
  }
  // evicting keeps working (positions continue), and over-evicting is an error
  im->evict_front(first);
  auto after = im->append(all.subspan(0, 1), {});
  EXPECT_EQ(after.size(), size_t(c.vocab_size));
  EXPECT_THROW(im->evict_front(100000), std::invalid_argument);

  // sessions for segment-parallel labeling: same weights, own caches, usable from two threads at once
  auto s1 = im->new_session();
  auto s2 = im->new_session();
  ASSERT_TRUE(s1 && s2);
  std::vector<float> r1, r2;
  auto use = [&](idm::InferenceModel& m, std::vector<float>& out) {
    m.set_thread_budget(1);
    std::vector<std::shared_ptr<const idm::FrameFeatures>> f{m.encode_frame(rgb0.data()), m.encode_frame(rgb1.data())};
    for (int rep = 0; rep < 20; ++rep) out = m.prefill(s.tokens, f);
  };
  std::thread t1(use, std::ref(*s1), std::ref(r1));
  std::thread t2(use, std::ref(*s2), std::ref(r2));
  t1.join(), t2.join();
  ASSERT_EQ(r1.size(), full.size());
  double w1 = 0, w2 = 0;
  for (size_t i = 0; i < full.size(); ++i)
    w1 = std::max(w1, double(std::fabs(r1[i] - full[i]))), w2 = std::max(w2, double(std::fabs(r2[i] - full[i])));
  EXPECT_LT(w1, 1e-4);
  EXPECT_LT(w2, 1e-4);
}

// Issue 25 item 3: labeling under bf16 autocast (owl idm label --precision bf16) gives the fp32 logits within
// bf16's precision, by prefill and by cached appends (the KV cache then holds bf16), and is named in the
// model's description (the label file's metadata).
TEST(IdmInference, Bf16FollowsFp32) {
  at::set_num_threads(2);
  const int k = 4;
  Seq s = make_seq(k);
  torch::manual_seed(5);
  auto c = micro(s.vocab);
  idm::IdmModel model(c);
  const fs::path run = write_run(*model, s.vocab, "idm_infer_precision");
  auto fp32 = idm::open_inference_model(run, "cpu", 2, "fp32");
  auto bf16 = idm::open_inference_model(run, "cpu", 2, "bf16");
  EXPECT_EQ(fp32->description().find("bf16"), std::string::npos);
  EXPECT_NE(bf16->description().find("bf16"), std::string::npos);
  EXPECT_THROW(idm::open_inference_model(run, "cpu", 2, "fp8"), std::invalid_argument);
  std::vector<uint8_t> rgb0(32 * 32 * 3), rgb1(32 * 32 * 3);
  for (size_t i = 0; i < rgb0.size(); ++i) rgb0[i] = uint8_t(i * 7), rgb1[i] = uint8_t(255 - i * 3);
  auto logits = [&](idm::InferenceModel& m, bool incremental) {
    std::vector<std::shared_ptr<const idm::FrameFeatures>> fr{m.encode_frame(rgb0.data()), m.encode_frame(rgb1.data())};
    if (!incremental) return m.prefill(s.tokens, fr);
    const size_t first = 8 + k;
    std::span<const int32_t> all(s.tokens);
    const int32_t ctx = s.vocab.id("<IMG_CONTEXT>");
    m.prefill(all.subspan(0, first), std::span(fr).subspan(0, 1));
    std::vector<float> out;
    size_t used = 1;
    for (size_t i = first; i < s.tokens.size(); ++i) {
      // bind frame 1 to the second image run when it starts
      const bool img = s.tokens[i] == ctx && s.tokens[i - 1] != ctx;
      if (img && used < fr.size()) {
        size_t j = i;
        while (j < s.tokens.size() && s.tokens[j] == ctx) ++j;
        out = m.append(all.subspan(i, j - i), std::span(fr).subspan(used++, 1));
        i = j - 1;
      } else {
        out = m.append(all.subspan(i, 1), {});
      }
    }
    return out;
  };
  for (bool incremental : {false, true}) {
    auto a = logits(*fp32, incremental), b = logits(*bf16, incremental);
    ASSERT_EQ(a.size(), b.size());
    double worst = 0, scale = 0, differs = 0;
    for (size_t i = 0; i < a.size(); ++i) {
      worst = std::max(worst, double(std::fabs(a[i] - b[i])));
      scale = std::max(scale, double(std::fabs(a[i])));
      differs += a[i] != b[i];
    }
    EXPECT_GT(differs, 0) << "bf16 ran in fp32";  // the products really were bf16
    EXPECT_LT(worst, 0.05 * std::max(1.0, scale)) << "incremental " << incremental << " scale " << scale;
    EXPECT_EQ(std::max_element(a.begin(), a.end()) - a.begin(), std::max_element(b.begin(), b.end()) - b.begin());
  }
}

// Issue 25: a frame_pair model's patch embedding sees [frame, frame - previous]; the previous frame is the
// one before in the training sequence (the frame itself for the first), and in a labeling session the last
// frame that session encoded (none after reset_frame_history).
TEST(IdmModel, FramePairSeesThePreviousFrame) {
  at::set_num_threads(2);
  const int k = 4;
  Seq s = make_seq(k);
  torch::manual_seed(5);
  auto c = micro(s.vocab);
  c.vision.frame_pair = true;
  EXPECT_TRUE(idm::ModelConfig::from_json(c.to_json()).vision.frame_pair);
  EXPECT_FALSE(idm::ModelConfig::from_json({{"vision", {{"image_size", 32}}}}).vision.frame_pair);  // old runs
  idm::IdmModel model(c);
  std::map<std::string, std::vector<int64_t>> actual;
  int64_t n = 0;
  for (const auto& p : model->named_parameters()) actual[p.key()] = p.value().sizes().vec(), n += p.value().numel();
  EXPECT_EQ(idm::expected_parameter_shapes(c), actual);
  EXPECT_EQ(actual["vision.patch_embed.weight"], (std::vector<int64_t>{32, 6, 8, 8}));
  EXPECT_EQ(n, c.parameter_count());

  // previous frames within sequences: two sequences of 3 and 2 frames
  auto px = torch::randint(0, 256, {5, 32, 32, 3}, torch::kByte);
  auto prev = idm::IdmModelImpl::previous_in_sequences(px, {0, 3});
  for (auto [f, p] : std::vector<std::pair<int, int>>{{0, 0}, {1, 0}, {2, 1}, {3, 3}, {4, 3}})
    EXPECT_TRUE(torch::equal(prev[f], px[p])) << f;
  torch::NoGradGuard ng;
  // no previous frame = the frame itself; another previous frame changes the features
  auto own = model->encode_frames(px, px), none = model->encode_frames(px), moved = model->encode_frames(px, prev);
  EXPECT_TRUE(torch::allclose(own, none));
  EXPECT_GT((moved[1] - own[1]).abs().max().item<double>(), 1e-3);
  EXPECT_TRUE(torch::allclose(moved[0], own[0]));
  EXPECT_THROW(model->encode_frames(px, px.slice(0, 0, 2)), std::invalid_argument);

  // a session remembers the last frame it encoded: labeling frames 0, 1 gives the training pass's logits
  const fs::path run = write_run(*model, s.vocab, "idm_frame_pair");
  auto im = idm::open_inference_model(run, "cpu", 2);
  std::vector<uint8_t> rgb0(32 * 32 * 3), rgb1(32 * 32 * 3);
  for (size_t i = 0; i < rgb0.size(); ++i) rgb0[i] = uint8_t(i * 7), rgb1[i] = uint8_t(255 - i * 3);
  auto two = torch::cat({torch::from_blob(rgb0.data(), {1, 32, 32, 3}, torch::kByte),
                         torch::from_blob(rgb1.data(), {1, 32, 32, 3}, torch::kByte)});
  auto train_logits = [&](const torch::Tensor& previous) {
    auto lg = model->forward(as_tensor(s.tokens), model->encode_frames(two, previous));
    return lg[0][int64_t(s.tokens.size()) - 1];
  };
  auto worst = [](const std::vector<float>& a, const torch::Tensor& b) {
    double w = 0;
    for (size_t i = 0; i < a.size(); ++i) w = std::max(w, double(std::fabs(a[i] - b[int64_t(i)].item<float>())));
    return w;
  };
  const auto in_sequence = train_logits(idm::IdmModelImpl::previous_in_sequences(two, {0}));
  std::vector<std::shared_ptr<const idm::FrameFeatures>> fr{im->encode_frame(rgb0.data()),
                                                            im->encode_frame(rgb1.data())};
  EXPECT_LT(worst(im->prefill(s.tokens, fr), in_sequence), 1e-4);
  // after a reset, frame 1 has no previous frame: the features of a still frame
  im->reset_frame_history();
  auto alone = im->encode_frame(rgb1.data());
  std::vector<std::shared_ptr<const idm::FrameFeatures>> fr2{fr[0], alone};
  EXPECT_LT(worst(im->prefill(s.tokens, fr2), train_logits(two)), 1e-4);
  EXPECT_GT(worst(im->prefill(s.tokens, fr2), in_sequence), 1e-4);
  // a new session starts without history too: rgb1 twice is two still frames
  auto s2 = im->new_session();
  std::vector<std::shared_ptr<const idm::FrameFeatures>> fr3{s2->encode_frame(rgb1.data()),
                                                             s2->encode_frame(rgb1.data())};
  auto still = torch::cat({two.slice(0, 1, 2), two.slice(0, 1, 2)});
  auto lg = model->forward(as_tensor(s.tokens), model->encode_frames(still))[0][int64_t(s.tokens.size()) - 1];
  EXPECT_LT(worst(s2->prefill(s.tokens, fr3), lg), 1e-4);
}

// Issue 25: the presets' frames are zero-mean per image (vision.pixel_norm "image_mean"): the IDM trained from
// scratch learned no game motion from ImageNet-normalised frame_pair input (docs/results/idm-corpus.md, round 2).
// A global brightness change leaves such a model's features unchanged (ImageNet input: it changes them), the
// difference channels still see motion, and an unknown value is refused.
TEST(IdmModel, ImageMeanPixelsIgnoreAGlobalBrightnessChange) {
  at::set_num_threads(2);
  EXPECT_EQ(idm::ModelConfig::preset("tiny").vision.pixel_norm, "image_mean");
  EXPECT_EQ(idm::ModelConfig::preset("small").vision.pixel_norm, "image_mean");
  EXPECT_EQ(idm::ModelConfig::preset("internvl3-1b").vision.pixel_norm, "imagenet");
  EXPECT_EQ(idm::ModelConfig::from_json({{"vision", {{"image_size", 32}}}}).vision.pixel_norm, "imagenet");  // old runs
  Seq s = make_seq(2);
  auto px = torch::randint(40, 200, {3, 32, 32, 3}, torch::kByte);
  auto prev = torch::cat({px.slice(0, 0, 1), px.slice(0, 0, 2)});  // frame 0 still, frames 1 and 2 moved
  auto brighter = [](const torch::Tensor& u8) { return (u8.to(torch::kInt) + 37).to(torch::kByte); };
  torch::NoGradGuard ng;
  for (const char* norm : {"image_mean", "imagenet"}) {
    auto c = micro(s.vocab);
    c.vision.frame_pair = true;
    c.vision.pixel_norm = norm;
    EXPECT_EQ(idm::ModelConfig::from_json(c.to_json()).vision.pixel_norm, norm);
    torch::manual_seed(6);
    idm::IdmModel model(c);
    auto a = model->encode_frames(px, prev), b = model->encode_frames(brighter(px), brighter(prev));
    const double change = (a - b).abs().max().item<double>();
    if (std::string(norm) == "image_mean") EXPECT_LT(change, 1e-4) << norm;
    else EXPECT_GT(change, 1e-2) << norm;
    // motion still counts: another previous frame changes the features of frames 1 and 2, not of still frame 0
    auto moved = model->encode_frames(px, torch::cat({px.slice(0, 0, 1), px.slice(0, 2, 3), px.slice(0, 0, 1)}));
    EXPECT_LT((moved[0] - a[0]).abs().max().item<double>(), 1e-5) << norm;
    EXPECT_GT((moved[1] - a[1]).abs().max().item<double>(), 1e-3) << norm;
  }
  auto bad = micro(s.vocab);
  bad.vision.pixel_norm = "per_image";
  EXPECT_THROW(bad.validate(), std::invalid_argument);
  EXPECT_THROW(idm::ModelConfig::from_json({{"vision", {{"image_size", 32}, {"pixel_norm", "zscore"}}}}),
               std::invalid_argument);
}

// A factorized encoder with 4 image tokens, its vocabulary and ids: sequences are built event by event.
struct EventTokens {
  data::ImageTokenConfig img = [] {
    data::ImageTokenConfig c;
    c.length = 4;
    return c;
  }();
  data::FactorizedEncoder enc{img};
  data::Vocabulary vocab = enc.make_vocabulary();
  data::FactorizedIds fids{enc, vocab};
  idm::TokenIds ids = idm::TokenIds::from_vocabulary(vocab);
};

// Issue 25: the auxiliary action loss's targets. Each frame's target is the summed delta of the mouse events
// and the keys of the keyboard events that happened since the previous frame, wherever NEP-tau placed them
// in the sequence; a sequence's first frame has none; the 10 s timestamp wrap is undone.
TEST(IdmActionTargets, EachFrameGetsTheMouseEventsItShows) {
  EventTokens et;
  auto& vocab = et.vocab;
  auto& fids = et.fids;
  const auto& ids = et.ids;
  const int64_t ms = 1'000'000;
  auto seq = [&](int64_t base) {
    // tau = 50 ms order: each event after the first screen at or past its time + 50 ms
    std::vector<data::Event> ev = {
        data::Event::screen(base + 50 * ms, 0, 0),    // frame 0 (first: no target)
        data::Event::mouse(base + 25 * ms, -8, -12),  // shown by frame 0
        data::Event::screen(base + 100 * ms, 0, 0),   // frame 1: nothing
        data::Event::screen(base + 150 * ms, 0, 0),   // frame 2: +1 +10
        data::Event::mouse(base + 125 * ms, 1, 10),
        data::Event::screen(base + 200 * ms, 0, 0),  // frame 3: the 160 ms and 175 ms events summed
        data::Event::mouse(base + 160 * ms, 3, -4),
        data::Event::mouse(base + 175 * ms, 2, 5),
        data::Event::keyboard(base + 180 * ms, 65, data::KeyAction::Press),
        data::Event::screen(base + 250 * ms, 0, 0),  // frame 4: the 215 ms event (placed after it)
        data::Event::mouse(base + 215 * ms, -100, 7),
        data::Event::keyboard(base + 220 * ms, 65, data::KeyAction::Release),
        data::Event::keyboard(base + 230 * ms, 87, data::KeyAction::Press),
        data::Event::screen(base + 300 * ms, 0, 0),  // frame 5: its events would come after the end
    };
    std::vector<int32_t> t;
    for (const auto& e : ev) {
      auto x = fids.encode(e);
      t.insert(t.end(), x.begin(), x.end());
    }
    t.resize(t.size() + 9, vocab.pad_id());
    return t;
  };
  for (int64_t base : {int64_t(0), int64_t(9'900) * ms}) {  // the second wraps at 10 s between frames 0 and 1
    auto fm = idm::frame_action_targets(seq(base), ids, 5);
    ASSERT_EQ(fm.size(), 6u) << base;
    EXPECT_FALSE(fm[0].valid);
    for (size_t f = 1; f < 5; ++f) EXPECT_TRUE(fm[f].valid) << f;
    // the sequence reaches 300 ms (its last screen; its last event's 215 + 50 is earlier), so a frame's events
    // are all in it up to 250 ms: frame 5 (300 + 50) has no target rather than a false (0, 0)
    EXPECT_FALSE(fm[5].valid) << base;
    // at tau 100 ms it reaches 315 ms (the 215 ms event + 100): frames 4 and 5 may miss events
    auto f100 = idm::frame_action_targets(seq(base), ids, 10);
    ASSERT_EQ(f100.size(), 6u);
    for (size_t f = 0; f < 6; ++f) EXPECT_EQ(f100[f].valid, f >= 1 && f <= 3) << f << " " << base;
    EXPECT_EQ(f100[3].dx, 5.f);
    // at tau 0 every frame but the first has its events
    auto f0 = idm::frame_action_targets(seq(base), ids, 0);
    for (size_t f = 1; f < 6; ++f) EXPECT_TRUE(f0[f].valid) << f;
    auto xy = [&](size_t f) { return std::pair<float, float>{fm[f].dx, fm[f].dy}; };
    EXPECT_EQ(xy(1), (std::pair<float, float>{0, 0})) << base;
    EXPECT_EQ(xy(2), (std::pair<float, float>{1, 10})) << base;
    EXPECT_EQ(xy(3), (std::pair<float, float>{5, 1})) << base;
    EXPECT_EQ(xy(4), (std::pair<float, float>{-100, 7})) << base;
    EXPECT_EQ(fm[3].keys, (std::vector<int16_t>{65})) << base;  // the 180 ms press
    for (size_t f : {0, 1, 2}) EXPECT_TRUE(fm[f].keys.empty()) << f;
    EXPECT_EQ(fm[4].keys, (std::vector<int16_t>{65, 87})) << base;
    // the key head's targets: 2 vk for a press, 2 vk + 1 for a release
    EXPECT_EQ(fm[3].key_events, (std::vector<int16_t>{130})) << base;
    EXPECT_EQ(fm[4].key_events, (std::vector<int16_t>{131, 174})) << base;
    for (size_t f : {0, 1, 2}) EXPECT_TRUE(fm[f].key_events.empty()) << f;
  }
}

// Issue 25 (round 4): action-history dropout replaces whole mouse deltas (both signs and all eight digits) by
// <pad> in the model's input and touches nothing else: not the types, times, button flags, keys or screens.
TEST(IdmHistoryDropout, DropsWholeMouseDeltasAndNothingElse) {
  const EventTokens et;
  const auto& ids = et.ids;
  const int64_t ms = 1'000'000;
  std::vector<int32_t> t;
  std::vector<size_t> mouse_at;  // each mouse event's <EVENT_START>
  for (int k = 0; k < 400; ++k) {
    const int64_t at = k * 50 * ms;
    for (const auto& e : {data::Event::screen(at, 0, 0), data::Event::mouse(at + 10 * ms, k % 7 - 3, -(k % 5)),
                          data::Event::keyboard(at + 20 * ms, 65 + k % 3, data::KeyAction::Press)}) {
      if (e.kind == data::EventKind::MouseRaw) mouse_at.push_back(t.size());
      auto x = et.fids.encode(e);
      t.insert(t.end(), x.begin(), x.end());
    }
  }
  t.resize(t.size() + 5, et.vocab.pad_id());
  auto dropped_events = [&](const std::vector<int32_t>& in) {
    size_t n = 0;
    for (size_t i = 0; i < t.size(); ++i) {
      const bool in_delta = std::any_of(mouse_at.begin(), mouse_at.end(),
                                        [&](size_t m) { return i >= m + 5 && i < m + 15; });
      if (!in_delta) {
        EXPECT_EQ(in[i], t[i]) << "position " << i << " is not a mouse delta";
      }
    }
    for (size_t m : mouse_at) {
      size_t padded = 0;
      for (size_t i = m + 5; i < m + 15; ++i) padded += in[i] == ids.pad;
      EXPECT_TRUE(padded == 0 || padded == 10) << "event at " << m << ": " << padded << " of 10 dropped";
      n += padded == 10;
    }
    return n;
  };
  auto none = t;
  EXPECT_EQ(idm::drop_mouse_history(none, ids, 0.0, 1), 0u);
  EXPECT_EQ(none, t);
  auto all = t;
  EXPECT_EQ(idm::drop_mouse_history(all, ids, 1.0, 1), mouse_at.size());
  EXPECT_EQ(dropped_events(all), mouse_at.size());
  auto half = t, again = t, other = t;
  const size_t n = idm::drop_mouse_history(half, ids, 0.5, 7);
  EXPECT_EQ(dropped_events(half), n);
  EXPECT_GT(n, 160u);  // 400 events, p = 0.5: 200 expected, sd 10
  EXPECT_LT(n, 240u);
  idm::drop_mouse_history(again, ids, 0.5, 7);
  EXPECT_EQ(again, half);  // the same seed drops the same events
  idm::drop_mouse_history(other, ids, 0.5, 8);
  EXPECT_NE(other, half);
}

// Issue 28 item 16: the shapes weights files are checked against before a model is built are the model's own.
TEST(IdmModel, ExpectedParameterShapesAreTheModels) {
  Seq s = make_seq(4);
  auto tied = micro(s.vocab), untied = micro(s.vocab), tiny = idm::ModelConfig::preset("tiny");
  untied.lm.tie_embeddings = false;
  tiny.vocab_size = tied.vocab_size;
  auto stem = tiny;  // the convolutional stem: 3 stride-2 convolutions, then a 1 x 1 patch embedding
  stem.name = "stem";
  stem.vision.conv_stem = 3;
  for (const auto& c : {tied, untied, tiny, stem}) {
    idm::IdmModel model(c);
    std::map<std::string, std::vector<int64_t>> actual;
    int64_t n = 0;
    for (const auto& p : model->named_parameters()) actual[p.key()] = p.value().sizes().vec(), n += p.value().numel();
    EXPECT_EQ(idm::expected_parameter_shapes(c), actual) << c.name << " tied " << c.lm.tie_embeddings;
    EXPECT_EQ(n, c.parameter_count()) << c.name;
  }
  idm::IdmModel with_stem(stem);
  const auto shapes = idm::expected_parameter_shapes(stem);
  EXPECT_EQ(shapes.at("vision.stem.0.weight"), (std::vector<int64_t>{16, 6, 3, 3}));
  EXPECT_EQ(shapes.at("vision.stem.2.weight"), (std::vector<int64_t>{64, 32, 3, 3}));
  EXPECT_EQ(shapes.at("vision.patch_embed.weight"), (std::vector<int64_t>{128, 64, 1, 1}));
  EXPECT_EQ(idm::ModelConfig::from_json(stem.to_json()).vision.conv_stem, 3);
  EXPECT_EQ(idm::ModelConfig::from_json({{"vision", {{"image_size", 32}}}, {"vocab_size", 8}}).vision.conv_stem,
            0);  // runs before it
  // the stem's frame features differ from the plain model's and still have the tokens the LM expects
  auto px = torch::randint(0, 256, {2, 64, 64, 3}, torch::kByte);
  auto f = with_stem->encode_frames(px);
  EXPECT_EQ(f.sizes().vec(), (std::vector<int64_t>{2, stem.image_tokens(), stem.lm.hidden}));
  EXPECT_GT(f.std().item<double>(), 0.01);  // the signal survives the stem's initialisation
  stem.vision.conv_stem = 4;                // patch 8 is not divisible by 16
  EXPECT_THROW(stem.validate(), std::invalid_argument);
}

// Issue 28 items 20 and 23: config fields are typed and range-checked, and errors name the field.
TEST(IdmConfig, FieldsAreTypedAndRangeChecked) {
  auto error_of = [](const json& j) -> std::string {
    try {
      idm::ModelConfig::from_json(j);
    } catch (const std::invalid_argument& e) {
      return e.what();
    }
    return "(no error)";
  };
  auto has = [](const std::string& what, const std::string& needle) { return what.find(needle) != std::string::npos; };
  EXPECT_PRED2(has, error_of({{"lm", {{"hidden", 3e9}}}}), "model.lm.hidden: an integer from -2147483648");
  EXPECT_PRED2(has, error_of({{"lm", {{"hidden", 3000000000u}}}}), "model.lm.hidden: an integer");
  EXPECT_PRED2(has, error_of({{"lm", {{"hidden", 64.5}}}}), "model.lm.hidden: an integer");
  EXPECT_PRED2(has, error_of({{"lm", {{"hidden", "wide"}}}}), "model.lm.hidden");
  EXPECT_PRED2(has, error_of({{"lm", {{"tie_embeddings", 1}}}}), "model.lm.tie_embeddings: true or false");
  EXPECT_PRED2(has, error_of({{"vision", 5}}), "model.vision: an object");
  EXPECT_PRED2(has, error_of(json::array()), "model: an object");
  EXPECT_PRED2(has, error_of({{"lm", {{"max_positions", 0}}}}), "lm.max_positions 0 must be positive");
  EXPECT_PRED2(has, error_of({{"lm", {{"rope_theta", 0}}}}), "lm.rope_theta 0");
  EXPECT_PRED2(has, error_of({{"lm", {{"rms_eps", -1}}}}), "lm.rms_eps -1");
  EXPECT_PRED2(has, error_of({{"vision", {{"ln_eps", 0}}}}), "vision.ln_eps 0");
  EXPECT_PRED2(has, error_of({{"vocab_size", 10}, {"pad_id", 10}}), "pad_id 10 must be a token id");
  EXPECT_PRED2(has, error_of({{"vocab_size", 10}, {"image_token_id", -7}}), "image_token_id -7");
  EXPECT_PRED2(has, error_of({{"vocab_size", -1}}), "vocab_size -1");
  // integral floats are integers; -1 is "no image token"; every preset and its JSON round trip load
  EXPECT_EQ(idm::ModelConfig::from_json({{"lm", {{"hidden", 512.0}, {"heads", 8}}}}).lm.hidden, 512);
  EXPECT_EQ(idm::ModelConfig::from_json({{"vocab_size", 10}, {"image_token_id", -1}}).image_token_id, -1);
  for (const auto& name : idm::ModelConfig::preset_names()) {
    auto c = idm::ModelConfig::preset(name);
    c.vocab_size = 300, c.pad_id = 3, c.image_token_id = 299;
    EXPECT_EQ(idm::ModelConfig::from_json(c.to_json()).to_json(), c.to_json()) << name;
  }
  try {
    idm::TrainConfig::from_json({{"lr", "fast"}});
    ADD_FAILURE() << "expected an error";
  } catch (const std::invalid_argument& e) {
    EXPECT_PRED2(has, e.what(), "train.lr: a number expected");
  }
  EXPECT_THROW(idm::TrainConfig::from_json({{"micro_batch", 1e10}}), std::invalid_argument);
  // the auxiliary loss: new runs "mse" in the targets' RMS (0 = measured at the start); a config.json written
  // before the field trained with smooth-L1 and keeps it on --resume
  EXPECT_EQ(idm::TrainConfig::preset("tiny").action_loss, "mse");
  EXPECT_EQ(idm::TrainConfig::preset("tiny").action_loss_scale, 0.0);
  EXPECT_EQ(idm::TrainConfig::from_json(json::object()).action_loss, "smooth_l1");
  EXPECT_EQ(idm::TrainConfig::from_json(idm::TrainConfig::preset("tiny").to_json()).action_loss, "mse");
  EXPECT_EQ(idm::TrainConfig::from_json({{"action_loss_scale", 12.5}}).action_loss_scale, 12.5);
  EXPECT_THROW(idm::TrainConfig::from_json({{"action_loss", "l2"}}), std::invalid_argument);
  EXPECT_THROW(idm::TrainConfig::from_json({{"action_loss_scale", -1}}), std::invalid_argument);
  EXPECT_EQ(idm::TrainConfig::preset("tiny").action_loss_scale_by, "episode");
  EXPECT_EQ(idm::TrainConfig::from_json(json::object()).action_loss_scale_by, "all");
  EXPECT_EQ(idm::TrainConfig::from_json(idm::TrainConfig::preset("tiny").to_json()).action_loss_scale_by, "episode");
  EXPECT_THROW(idm::TrainConfig::from_json({{"action_loss_scale_by", "game"}}), std::invalid_argument);
  // action-history dropout: off unless asked for, a probability, and it travels through config.json
  EXPECT_EQ(idm::TrainConfig::from_json(json::object()).history_dropout, 0.0);
  EXPECT_EQ(idm::TrainConfig::from_json({{"history_dropout", 0.5}}).history_dropout, 0.5);
  EXPECT_EQ(
      idm::TrainConfig::from_json(idm::TrainConfig::from_json({{"history_dropout", 0.25}}).to_json()).history_dropout,
      0.25);
  EXPECT_THROW(idm::TrainConfig::from_json({{"history_dropout", 1.5}}), std::invalid_argument);
  EXPECT_THROW(idm::TrainConfig::from_json({{"history_dropout", -0.1}}), std::invalid_argument);
  EXPECT_EQ(idm::TrainConfig::from_json(json::object()).key_loss_weight, 1.0);
  EXPECT_EQ(
      idm::TrainConfig::from_json(idm::TrainConfig::from_json({{"key_loss_weight", 4}}).to_json()).key_loss_weight,
      4.0);
  EXPECT_THROW(idm::TrainConfig::from_json({{"key_loss_weight", 0}}), std::invalid_argument);
  // the key head's weight: >= 0, through config.json
  EXPECT_EQ(idm::TrainConfig::from_json(json::object()).key_head_weight, 0.05);
  EXPECT_EQ(
      idm::TrainConfig::from_json(idm::TrainConfig::from_json({{"key_head_weight", 0.5}}).to_json()).key_head_weight,
      0.5);
  EXPECT_THROW(idm::TrainConfig::from_json({{"key_head_weight", -1}}), std::invalid_argument);
}

// The training-only key head: 512 outputs (press and release per virtual key) on a frame's mean features, its
// bias started at a rare event's odds, in the parameter count and the expected safetensors shapes; a config.json
// without the field has none.
TEST(IdmModel, KeyHead) {
  Seq s = make_seq(4);
  auto c = micro(s.vocab);
  json old_run = c.to_json();
  old_run.erase("key_head");
  EXPECT_FALSE(idm::ModelConfig::from_json(old_run).key_head);
  c.key_head = true;
  EXPECT_TRUE(idm::ModelConfig::from_json(c.to_json()).key_head);
  torch::manual_seed(3);
  idm::IdmModel model(c);
  int64_t n = 0;
  for (const auto& p : model->parameters()) n += p.numel();
  EXPECT_EQ(n, c.parameter_count());
  auto shapes = idm::expected_parameter_shapes(c);
  EXPECT_EQ(shapes.at("key_head.weight"), (std::vector<int64_t>{idm::kKeyHeadOutputs, c.lm.hidden}));
  EXPECT_EQ(shapes.at("key_head.bias"), (std::vector<int64_t>{idm::kKeyHeadOutputs}));
  EXPECT_EQ(model->key_head->bias.min().item<float>(), -6.0f);
  EXPECT_EQ(model->key_head->bias.max().item<float>(), -6.0f);
  const int S = c.vision.image_size;
  auto f = model->encode_frames(torch::randint(0, 256, {3, S, S, 3}, torch::kByte));
  EXPECT_EQ(model->predict_keys(f).sizes().vec(), (std::vector<int64_t>{3, idm::kKeyHeadOutputs}));
  c.key_head = false;
  idm::IdmModel plain(c);
  EXPECT_FALSE(idm::expected_parameter_shapes(c).count("key_head.weight"));
  EXPECT_THROW(plain->predict_keys(f), std::invalid_argument);
}

// Issue 28 item 23: a safetensors header's __metadata__ and entries are checked by type; a header alone reads.
TEST(IdmSafetensors, HeaderChecksAndHeaderOnlyRead) {
  const fs::path dir = fs::path(D2E_BINARY_DIR) / "test-output" / "idm_safetensors_header";
  fs::remove_all(dir);
  fs::create_directories(dir);
  std::vector<float> a(6, 1.5f);
  idm::write_safetensors(dir / "ok.safetensors", {{"a", "F32", {2, 3}, a.data(), 24}}, {{"k", "v"}});
  auto h = idm::SafetensorsFile::read(dir / "ok.safetensors", false);
  EXPECT_TRUE(h.data.empty());
  ASSERT_EQ(h.tensors.count("a"), 1u);
  EXPECT_EQ(h.tensors["a"].shape, (std::vector<int64_t>{2, 3}));
  EXPECT_EQ(h.metadata["k"], "v");
  EXPECT_EQ(idm::SafetensorsFile::read(dir / "ok.safetensors").data.size(), 24u);
  auto craft = [&](const std::string& name, const json& header) {
    std::string hs = header.dump();
    while (hs.size() % 8) hs.push_back(' ');
    std::string out(8, '\0');
    for (int i = 0; i < 8; ++i) out[size_t(i)] = char((hs.size() >> (8 * i)) & 0xff);
    std::ofstream(dir / name, std::ios::binary) << out << hs << std::string(24, '\0');
    return dir / name;
  };
  auto error_of = [](const fs::path& p) -> std::string {
    try {
      idm::SafetensorsFile::read(p, false);
    } catch (const std::runtime_error& e) {
      return e.what();
    }
    return "(no error)";
  };
  const json entry = {{"dtype", "F32"}, {"shape", {2, 3}}, {"data_offsets", {0, 24}}};
  EXPECT_NE(error_of(craft("m.safetensors", {{"a", entry}, {"__metadata__", "x"}})).find("__metadata__ is string"),
            std::string::npos);
  EXPECT_NE(error_of(craft("m2.safetensors", {{"a", entry}, {"__metadata__", {1, 2}}})).find("__metadata__ is array"),
            std::string::npos);
  EXPECT_NE(error_of(craft("e.safetensors", {{"a", "x"}})).find("tensor a: its entry is string"), std::string::npos);
  EXPECT_NE(
      error_of(
          craft("big.safetensors",
                {{"a",
                  {{"dtype", "F32"}, {"shape", {int64_t(1) << 40, int64_t(1) << 40, 16}}, {"data_offsets", {0, 24}}}}}))
          .find("larger than the file"),
      std::string::npos);
  // an element count x dtype size that wraps around 2^64 to 0 bytes (found by fuzz_safetensors_reader)
  EXPECT_NE(error_of(craft("wrap.safetensors",
                           {{"a", {{"dtype", "F64"}, {"shape", {int64_t(1) << 61}}, {"data_offsets", {0, 0}}}}}))
                .find("do not hold"),
            std::string::npos);
  // a dimension or offset literal past 2^64 is stored by the parser as a double; converting it to an
  // integer was undefined behaviour (found by fuzz_safetensors_reader in CI); now each is refused by name
  auto raw = [&](const std::string& name, const std::string& header) {
    std::string out(8, '\0');
    for (int i = 0; i < 8; ++i) out[size_t(i)] = char((header.size() >> (8 * i)) & 0xff);
    std::ofstream(dir / name, std::ios::binary) << out << header;
    return dir / name;
  };
  auto refused = [&](const std::string& name, const std::string& header, const std::string& expected) {
    const std::string e = error_of(raw(name, header));
    EXPECT_NE(e.find(expected), std::string::npos) << e;
  };
  refused("huge-dim.safetensors", R"({"a":{"dtype":"F64","shape":[115292150460684604606846976],"data_offsets":[0,0]}})",
          "tensor a: dimension 1.1529215046068461e+26 is not an integer");
  refused("float-dim.safetensors", R"({"a":{"dtype":"U8","shape":[2.5],"data_offsets":[0,0]}})",
          "tensor a: dimension 2.5 is not an integer");
  refused("huge-off.safetensors", R"({"a":{"dtype":"U8","shape":[0],"data_offsets":[0,1e30]}})",
          "tensor a: data_offsets [0,1e+30] are not two byte offsets");
  refused("neg-off.safetensors", R"({"a":{"dtype":"U8","shape":[0],"data_offsets":[-8,0]}})",
          "are not two byte offsets");
}

// Issue 28 item 18: files replaced with record_checksum verify; a changed file does not, at any point of a
// replacement.
TEST(IdmChecksums, RecordedOnReplaceAndVerified) {
  const fs::path dir = fs::path(D2E_BINARY_DIR) / "test-output" / "idm_checksums";
  fs::remove_all(dir);
  fs::create_directories(dir);
  const fs::path f = dir / "checkpoint.pt";
  auto put = [&](const std::string& text) {
    idm::replace_file_atomically(
        f, [&](const fs::path& tmp) { std::ofstream(tmp, std::ios::binary) << text; }, true);
  };
  EXPECT_FALSE(idm::verify_checksum(f.string() + ".other"));  // nothing recorded
  put("first version");
  EXPECT_TRUE(idm::verify_checksum(f));
  json sums = json::parse(std::ifstream(dir / "checksums.json"));
  ASSERT_EQ(sums["files"]["checkpoint.pt"].size(), 1u);
  EXPECT_EQ(sums["files"]["checkpoint.pt"][0]["size"], 13);
  EXPECT_EQ(sums["files"]["checkpoint.pt"][0]["crc32"], "d9e03c03");  // zlib.crc32(b"first version")
  put("second version");
  EXPECT_TRUE(idm::verify_checksum(f));
  EXPECT_EQ(json::parse(std::ifstream(dir / "checksums.json"))["files"]["checkpoint.pt"].size(), 1u);
  // a crash between the record's two writes leaves both entries: either file verifies, and the next write goes on
  {
    json two = json::parse(std::ifstream(dir / "checksums.json"));
    two["files"]["checkpoint.pt"].push_back({{"size", 11}, {"crc32", "00000000"}});
    std::ofstream(dir / "checksums.json") << two.dump();
  }
  EXPECT_TRUE(idm::verify_checksum(f));
  put("second version");
  EXPECT_TRUE(idm::verify_checksum(f));
  EXPECT_EQ(json::parse(std::ifstream(dir / "checksums.json"))["files"]["checkpoint.pt"].size(), 1u);
  // a write that fails leaves the previous file, which still verifies
  EXPECT_THROW(idm::replace_file_atomically(
                   f, [](const fs::path&) { throw std::runtime_error("disk full"); }, true),
               std::runtime_error);
  EXPECT_TRUE(idm::verify_checksum(f));
  // changed after writing: refused, naming the file
  std::ofstream(f, std::ios::binary) << "second versioN";
  try {
    idm::verify_checksum(f);
    ADD_FAILURE() << "expected an error";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find(f.string() + ": corrupt"), std::string::npos) << e.what();
  }
  // a record that is not a checksums file cannot vouch for anything
  std::ofstream(dir / "checksums.json") << "{";
  EXPECT_THROW(idm::verify_checksum(f), std::runtime_error);
  // ... and is replaced by the next write
  put("third version");
  EXPECT_TRUE(idm::verify_checksum(f));
}

// A process told --threads N uses N cores for torch: set_cpu_threads also sizes OpenBLAS's own pool, which
// at::set_num_threads leaves at the core count (its spinning extra thread made `owl idm label --threads 1` ~7x
// slower beside one other busy process on 2 cores). Opening a model for labeling with 1 thread does the same.
TEST(IdmThreads, ThreadCountAlsoSizesOpenBlasPool) {
  if (d2e::idm::openblas_threads() < 0) GTEST_SKIP() << "this libtorch's BLAS is not OpenBLAS";
  d2e::idm::set_cpu_threads(2);
  if (d2e::idm::openblas_threads() != 2) GTEST_SKIP() << "OpenBLAS here runs fewer than 2 threads";
  d2e::idm::set_cpu_threads(1);
  EXPECT_EQ(at::get_num_threads(), 1);
  EXPECT_EQ(d2e::idm::openblas_threads(), 1);
  d2e::idm::set_cpu_threads(2);
  const std::filesystem::path shipped = std::filesystem::path(D2E_SOURCE_DIR) / "models" / "generalist-idm";
  if (!std::filesystem::exists(shipped / "config.json")) GTEST_SKIP() << "no shipped model in " << shipped;
  auto model = d2e::idm::open_inference_model(shipped, "cpu", 1, "fp32");
  EXPECT_EQ(at::get_num_threads(), 1);
  EXPECT_EQ(d2e::idm::openblas_threads(), 1) << "labeling with 1 thread left OpenBLAS's pool at 2";
  d2e::idm::set_cpu_threads(2);
}
