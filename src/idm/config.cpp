#include "idm/config.hpp"

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <numbers>
#include <stdexcept>

namespace d2e::idm {

using nlohmann::json;

namespace {
template <class T>
void get_if(const json& j, const char* key, T& v) {
  if (j.contains(key)) v = j.at(key).get<T>();
}
void need(bool ok, const std::string& what) {
  if (!ok) throw std::invalid_argument("model config: " + what);
}
}  // namespace

void ModelConfig::validate() const {
  const auto& v = vision;
  need(v.image_size > 0 && v.patch_size > 0 && v.image_size % v.patch_size == 0,
       fmt::format("vision.image_size {} must be a positive multiple of vision.patch_size {}", v.image_size,
                   v.patch_size));
  need(v.downsample > 0 && v.grid() % v.downsample == 0,
       fmt::format("patch grid {} must be divisible by vision.downsample {}", v.grid(), v.downsample));
  need(v.hidden > 0 && v.heads > 0 && v.hidden % v.heads == 0,
       fmt::format("vision.hidden {} must be divisible by vision.heads {}", v.hidden, v.heads));
  need(v.layers >= 0 && v.mlp > 0, "vision.layers >= 0 and vision.mlp > 0");
  need(lm.hidden > 0 && lm.heads > 0 && lm.hidden % lm.heads == 0,
       fmt::format("lm.hidden {} must be divisible by lm.heads {}", lm.hidden, lm.heads));
  need(lm.head_dim() % 2 == 0, fmt::format("lm head dim {} must be even (rotary)", lm.head_dim()));
  need(lm.kv_heads > 0 && lm.heads % lm.kv_heads == 0,
       fmt::format("lm.heads {} must be a multiple of lm.kv_heads {}", lm.heads, lm.kv_heads));
  need(lm.layers > 0 && lm.ffn > 0, "lm.layers > 0 and lm.ffn > 0");
  need(vocab_size >= 0, "vocab_size >= 0");
}

json ModelConfig::to_json() const {
  return {{"name", name},
          {"vision",
           {{"image_size", vision.image_size},
            {"patch_size", vision.patch_size},
            {"hidden", vision.hidden},
            {"layers", vision.layers},
            {"heads", vision.heads},
            {"mlp", vision.mlp},
            {"downsample", vision.downsample},
            {"ln_eps", vision.ln_eps},
            {"tokens_per_frame", vision.tokens_per_frame()}}},
          {"lm",
           {{"hidden", lm.hidden},
            {"layers", lm.layers},
            {"heads", lm.heads},
            {"kv_heads", lm.kv_heads},
            {"ffn", lm.ffn},
            {"rms_eps", lm.rms_eps},
            {"rope_theta", lm.rope_theta},
            {"max_positions", lm.max_positions},
            {"tie_embeddings", lm.tie_embeddings}}},
          {"vocab_size", vocab_size},
          {"pad_id", pad_id},
          {"image_token_id", image_token_id}};
}

ModelConfig ModelConfig::from_json(const json& j) {
  ModelConfig c;
  if (j.contains("preset")) c = preset(j.at("preset").get<std::string>());
  get_if(j, "name", c.name);
  if (j.contains("vision")) {
    const json& v = j.at("vision");
    get_if(v, "image_size", c.vision.image_size);
    get_if(v, "patch_size", c.vision.patch_size);
    get_if(v, "hidden", c.vision.hidden);
    get_if(v, "layers", c.vision.layers);
    get_if(v, "heads", c.vision.heads);
    get_if(v, "mlp", c.vision.mlp);
    get_if(v, "downsample", c.vision.downsample);
    get_if(v, "ln_eps", c.vision.ln_eps);
  }
  if (j.contains("lm")) {
    const json& l = j.at("lm");
    get_if(l, "hidden", c.lm.hidden);
    get_if(l, "layers", c.lm.layers);
    get_if(l, "heads", c.lm.heads);
    get_if(l, "kv_heads", c.lm.kv_heads);
    get_if(l, "ffn", c.lm.ffn);
    get_if(l, "rms_eps", c.lm.rms_eps);
    get_if(l, "rope_theta", c.lm.rope_theta);
    get_if(l, "max_positions", c.lm.max_positions);
    get_if(l, "tie_embeddings", c.lm.tie_embeddings);
  }
  get_if(j, "vocab_size", c.vocab_size);
  get_if(j, "pad_id", c.pad_id);
  get_if(j, "image_token_id", c.image_token_id);
  c.validate();
  return c;
}

std::vector<std::string> ModelConfig::preset_names() { return {"tiny", "small", "internvl3-1b"}; }

ModelConfig ModelConfig::preset(const std::string& name) {
  ModelConfig c;
  c.name = name;
  if (name == "tiny") {
    c.vision = {.image_size = 64, .patch_size = 8, .hidden = 128, .layers = 2, .heads = 4, .mlp = 512};
    c.lm = {.hidden = 256, .layers = 4, .heads = 4, .kv_heads = 2, .ffn = 704};
  } else if (name == "small") {
    c.vision = {.image_size = 96, .patch_size = 8, .hidden = 256, .layers = 4, .heads = 4, .mlp = 1024};
    c.lm = {.hidden = 512, .layers = 8, .heads = 8, .kv_heads = 2, .ffn = 1792};
  } else if (name == "internvl3-1b") {
    // InternViT-300M-448px (14-px patches, 1024 x 24) + pixel shuffle 0.5 -> 256 tokens; Qwen2.5-0.5B LM.
    c.vision = {.image_size = 448, .patch_size = 14, .hidden = 1024, .layers = 24, .heads = 16, .mlp = 4096};
    c.lm = {.hidden = 896, .layers = 24, .heads = 14, .kv_heads = 2, .ffn = 4864};
  } else {
    throw std::invalid_argument("unknown model preset '" + name + "' (tiny, small, internvl3-1b)");
  }
  c.validate();
  return c;
}

int64_t ModelConfig::parameter_count() const {
  const auto& v = vision;
  int64_t d = v.hidden, P = int64_t(v.grid()) * v.grid();
  int64_t vis = 3LL * v.patch_size * v.patch_size * d + d + P * d;
  vis += int64_t(v.layers) * (4 * d + (3 * d * d + 3 * d) + (d * d + d) + (d * v.mlp + v.mlp) + (v.mlp * d + d));
  int64_t pin = d * v.downsample * v.downsample, D = lm.hidden;
  int64_t proj = 2 * pin + pin * D + D + D * D + D;
  int64_t kv = int64_t(lm.kv_heads) * lm.head_dim();
  int64_t layer = 2 * D + (D * D + D) + 2 * (D * kv + kv) + D * D + 3 * D * lm.ffn;
  int64_t lmp = int64_t(vocab_size) * D + lm.layers * layer + D + (lm.tie_embeddings ? 0 : int64_t(vocab_size) * D);
  return vis + proj + lmp;
}

double ModelConfig::lm_flops_per_token(int context) const {
  double D = lm.hidden, kv = double(lm.kv_heads) * lm.head_dim();
  double mm = D * D * 2 + 2 * D * kv + 3 * D * lm.ffn;  // q, o, k, v, gate/up/down MACs
  double attn = 2.0 * D * context / 2.0;                // QK^T and AV, causal average
  return 2.0 * (lm.layers * (mm + attn) + D * vocab_size);
}

double ModelConfig::vision_flops_per_frame() const {
  const auto& v = vision;
  double d = v.hidden, P = double(v.grid()) * v.grid();
  double per_tok = 3.0 * v.patch_size * v.patch_size * d + v.layers * (4 * d * d + 2 * d * v.mlp + 2 * P * d);
  double pin = d * v.downsample * v.downsample;
  return 2.0 * (P * per_tok + image_tokens() * (pin * lm.hidden + double(lm.hidden) * lm.hidden));
}

json TrainConfig::to_json() const {
  return {{"micro_batch", micro_batch},
          {"grad_accum", grad_accum},
          {"lr", lr},
          {"min_lr_ratio", min_lr_ratio},
          {"warmup_ratio", warmup_ratio},
          {"warmup_steps", warmup_steps},
          {"weight_decay", weight_decay},
          {"beta1", beta1},
          {"beta2", beta2},
          {"eps", eps},
          {"grad_clip", grad_clip},
          {"seed", seed}};
}

TrainConfig TrainConfig::from_json(const json& j) {
  TrainConfig t;
  get_if(j, "micro_batch", t.micro_batch);
  get_if(j, "grad_accum", t.grad_accum);
  get_if(j, "lr", t.lr);
  get_if(j, "min_lr_ratio", t.min_lr_ratio);
  get_if(j, "warmup_ratio", t.warmup_ratio);
  get_if(j, "warmup_steps", t.warmup_steps);
  get_if(j, "weight_decay", t.weight_decay);
  get_if(j, "beta1", t.beta1);
  get_if(j, "beta2", t.beta2);
  get_if(j, "eps", t.eps);
  get_if(j, "grad_clip", t.grad_clip);
  get_if(j, "seed", t.seed);
  return t;
}

TrainConfig TrainConfig::preset(const std::string& model_preset) {
  TrainConfig t;
  if (model_preset == "small") t.lr = 5e-4;
  if (model_preset == "internvl3-1b") t.lr = 2e-5;  // the paper's
  return t;
}

double learning_rate(const TrainConfig& t, int64_t step, int64_t total) {
  int64_t warm = t.warmup_steps >= 0 ? t.warmup_steps : static_cast<int64_t>(std::llround(t.warmup_ratio * total));
  if (warm > 0 && step < warm) return t.lr * double(step + 1) / double(warm);
  int64_t span = std::max<int64_t>(1, total - warm);
  double p = std::clamp(double(step - warm) / double(span), 0.0, 1.0);
  double c = 0.5 * (1.0 + std::cos(std::numbers::pi * p));
  return t.lr * (t.min_lr_ratio + (1.0 - t.min_lr_ratio) * c);
}

std::string fnv1a_hex(const std::string& s) {
  uint64_t h = 1469598103934665603ULL;
  for (unsigned char c : s) {
    h ^= c;
    h *= 1099511628211ULL;
  }
  return fmt::format("{:016x}", h);
}

}  // namespace d2e::idm
