#include "idm/config.hpp"

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <stdexcept>
#include <type_traits>

namespace d2e::idm {

using nlohmann::json;

namespace {
// A value for the messages: the JSON text, cut short.
std::string shown(const json& v) {
  std::string s = v.dump();
  if (s.size() > 40) s = s.substr(0, 37) + "...";
  return s;
}
[[noreturn]] void bad_field(const std::string& field, const json& v, const std::string& expected) {
  throw std::invalid_argument(fmt::format("{}: {} expected, got {}", field, expected, shown(v)));
}
// Typed, range-checked getters: a missing key keeps the default; a value of the wrong type or out of
// the type's range names the field (a JSON 3e9 never becomes a negative int).
template <class T>
void get_if(const json& j, const std::string& prefix, const char* key, T& v) {
  if (!j.contains(key)) return;
  const json& x = j.at(key);
  const std::string field = prefix + key;
  if constexpr (std::is_same_v<T, bool>) {
    if (!x.is_boolean()) bad_field(field, x, "true or false");
    v = x.get<bool>();
  } else if constexpr (std::is_same_v<T, std::string>) {
    if (!x.is_string()) bad_field(field, x, "a string");
    v = x.get<std::string>();
  } else if constexpr (std::is_floating_point_v<T>) {
    if (!x.is_number()) bad_field(field, x, "a number");
    v = x.get<T>();
  } else {
    static_assert(std::is_integral_v<T>);
    const auto lo = std::numeric_limits<T>::min();
    const auto hi = std::numeric_limits<T>::max();
    const std::string range = fmt::format("an integer from {} to {}", lo, hi);
    if (x.is_number_unsigned()) {
      if (x.get<uint64_t>() > static_cast<uint64_t>(hi)) bad_field(field, x, range);
      v = static_cast<T>(x.get<uint64_t>());
    } else if (x.is_number_integer()) {
      const int64_t i = x.get<int64_t>();
      if ((std::is_signed_v<T> && i < static_cast<int64_t>(lo)) || (!std::is_signed_v<T> && i < 0) ||
          (static_cast<uint64_t>(std::max<int64_t>(i, 0)) > static_cast<uint64_t>(hi)))
        bad_field(field, x, range);
      v = static_cast<T>(i);
    } else if (x.is_number_float()) {
      const double d = x.get<double>();
      // 2^63 and 2^64 are the first doubles past int64 / uint64
      if (!std::isfinite(d) || d != std::floor(d) || d < static_cast<double>(lo) || d >= static_cast<double>(hi) + 1.0)
        bad_field(field, x, range);
      v = static_cast<T>(d);
    } else {
      bad_field(field, x, range);
    }
  }
}
const json& section(const json& j, const char* key, const std::string& what) {
  const json& s = j.at(key);
  if (!s.is_object()) bad_field(std::string("model.") + key, s, "an object (" + what + ")");
  return s;
}
bool positive_finite(double x) { return std::isfinite(x) && x > 0; }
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
  need(v.conv_stem >= 0 && v.conv_stem <= 6 && v.patch_size % (1 << v.conv_stem) == 0,
       fmt::format("vision.conv_stem {} must be 0..6 with vision.patch_size {} divisible by 2^conv_stem", v.conv_stem,
                   v.patch_size));
  need(v.pixel_norm == "imagenet" || v.pixel_norm == "image_mean",
       fmt::format("vision.pixel_norm '{}' must be \"imagenet\" or \"image_mean\"", v.pixel_norm));
  need(positive_finite(v.ln_eps) && v.ln_eps <= 1,
       fmt::format("vision.ln_eps {} must be a positive number of at most 1", v.ln_eps));
  need(lm.hidden > 0 && lm.heads > 0 && lm.hidden % lm.heads == 0,
       fmt::format("lm.hidden {} must be divisible by lm.heads {}", lm.hidden, lm.heads));
  need(lm.head_dim() % 2 == 0, fmt::format("lm head dim {} must be even (rotary)", lm.head_dim()));
  need(lm.kv_heads > 0 && lm.heads % lm.kv_heads == 0,
       fmt::format("lm.heads {} must be a multiple of lm.kv_heads {}", lm.heads, lm.kv_heads));
  need(lm.layers > 0 && lm.ffn > 0, "lm.layers > 0 and lm.ffn > 0");
  need(positive_finite(lm.rms_eps) && lm.rms_eps <= 1,
       fmt::format("lm.rms_eps {} must be a positive number of at most 1", lm.rms_eps));
  need(positive_finite(lm.rope_theta), fmt::format("lm.rope_theta {} must be a positive number", lm.rope_theta));
  need(lm.max_positions > 0, fmt::format("lm.max_positions {} must be positive", lm.max_positions));
  need(vocab_size >= 0, fmt::format("vocab_size {} must be >= 0", vocab_size));
  if (vocab_size > 0) {
    need(pad_id >= 0 && pad_id < vocab_size,
         fmt::format("pad_id {} must be a token id (0 to vocab_size - 1 = {})", pad_id, vocab_size - 1));
    need(image_token_id == -1 || (image_token_id >= 0 && image_token_id < vocab_size),
         fmt::format("image_token_id {} must be a token id (0 to vocab_size - 1 = {}) or -1 (none)", image_token_id,
                     vocab_size - 1));
  }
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
            {"frame_pair", vision.frame_pair},
            {"conv_stem", vision.conv_stem},
            {"pixel_norm", vision.pixel_norm},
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
          {"image_token_id", image_token_id},
          {"action_head", action_head},
          {"key_head", key_head}};
}

ModelConfig ModelConfig::from_json(const json& j) {
  if (!j.is_object()) bad_field("model", j, "an object");
  ModelConfig c;
  if (j.contains("preset")) {
    std::string p;
    get_if(j, "model.", "preset", p);
    c = preset(p);
  }
  get_if(j, "model.", "name", c.name);
  if (j.contains("vision")) {
    const json& v = section(j, "vision", "the vision encoder");
    get_if(v, "model.vision.", "image_size", c.vision.image_size);
    get_if(v, "model.vision.", "patch_size", c.vision.patch_size);
    get_if(v, "model.vision.", "hidden", c.vision.hidden);
    get_if(v, "model.vision.", "layers", c.vision.layers);
    get_if(v, "model.vision.", "heads", c.vision.heads);
    get_if(v, "model.vision.", "mlp", c.vision.mlp);
    get_if(v, "model.vision.", "downsample", c.vision.downsample);
    get_if(v, "model.vision.", "ln_eps", c.vision.ln_eps);
    get_if(v, "model.vision.", "frame_pair", c.vision.frame_pair);
    get_if(v, "model.vision.", "conv_stem", c.vision.conv_stem);
    get_if(v, "model.vision.", "pixel_norm", c.vision.pixel_norm);
  }
  if (j.contains("lm")) {
    const json& l = section(j, "lm", "the language model");
    get_if(l, "model.lm.", "hidden", c.lm.hidden);
    get_if(l, "model.lm.", "layers", c.lm.layers);
    get_if(l, "model.lm.", "heads", c.lm.heads);
    get_if(l, "model.lm.", "kv_heads", c.lm.kv_heads);
    get_if(l, "model.lm.", "ffn", c.lm.ffn);
    get_if(l, "model.lm.", "rms_eps", c.lm.rms_eps);
    get_if(l, "model.lm.", "rope_theta", c.lm.rope_theta);
    get_if(l, "model.lm.", "max_positions", c.lm.max_positions);
    get_if(l, "model.lm.", "tie_embeddings", c.lm.tie_embeddings);
  }
  get_if(j, "model.", "vocab_size", c.vocab_size);
  get_if(j, "model.", "pad_id", c.pad_id);
  get_if(j, "model.", "image_token_id", c.image_token_id);
  get_if(j, "model.", "action_head", c.action_head);
  get_if(j, "model.", "key_head", c.key_head);
  c.validate();
  return c;
}

std::vector<std::string> ModelConfig::preset_names() { return {"tiny", "small", "internvl3-1b"}; }

ModelConfig ModelConfig::preset(const std::string& name) {
  ModelConfig c;
  c.name = name;
  if (name == "tiny") {
    // frame_pair: the presets trained from scratch see motion (docs/results/idm-pan-probe.md, round 3), from
    // per-image zero-mean frames (pixel_norm; docs/results/idm-corpus.md, round 2)
    c.vision = {
        .image_size = 64, .patch_size = 8, .hidden = 128, .layers = 2, .heads = 4, .mlp = 512, .frame_pair = true};
    c.vision.pixel_norm = "image_mean";
    c.lm = {.hidden = 256, .layers = 4, .heads = 4, .kv_heads = 2, .ffn = 704};
    c.action_head = true;
    // the key head: keyboard accuracy on the pan scene 0.170 without it, 0.919-0.941 with it
    // (docs/results/idm-pan-probe.md, round 4)
    c.key_head = true;
  } else if (name == "small") {
    c.vision = {
        .image_size = 96, .patch_size = 8, .hidden = 256, .layers = 4, .heads = 4, .mlp = 1024, .frame_pair = true};
    c.vision.pixel_norm = "image_mean";
    c.lm = {.hidden = 512, .layers = 8, .heads = 8, .kv_heads = 2, .ffn = 1792};
    c.action_head = true;
    c.key_head = true;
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
  int64_t vis = int64_t(v.patch_input_channels()) * v.patch_kernel() * v.patch_kernel() * d + d + P * d;
  for (int i = 0; i < v.conv_stem; ++i)
    vis += int64_t(i ? v.stem_channels(i - 1) : v.input_channels()) * 9 * v.stem_channels(i) + v.stem_channels(i);
  vis += int64_t(v.layers) * (4 * d + (3 * d * d + 3 * d) + (d * d + d) + (d * v.mlp + v.mlp) + (v.mlp * d + d));
  int64_t pin = d * v.downsample * v.downsample, D = lm.hidden;
  int64_t proj = 2 * pin + pin * D + D + D * D + D;
  int64_t kv = int64_t(lm.kv_heads) * lm.head_dim();
  int64_t layer = 2 * D + (D * D + D) + 2 * (D * kv + kv) + D * D + 3 * D * lm.ffn;
  int64_t lmp = int64_t(vocab_size) * D + lm.layers * layer + D + (lm.tie_embeddings ? 0 : int64_t(vocab_size) * D);
  return vis + proj + lmp + (action_head ? 2 * D + 2 : 0) + (key_head ? int64_t(kKeyHeadOutputs) * (D + 1) : 0);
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
  double stem = 0;  // MACs of the conv stem over the whole frame
  for (int i = 0; i < v.conv_stem; ++i) {
    const double side = double(v.image_size) / (2 << i);
    stem += side * side * 9.0 * (i ? v.stem_channels(i - 1) : v.input_channels()) * v.stem_channels(i);
  }
  double per_tok = double(v.patch_input_channels()) * v.patch_kernel() * v.patch_kernel() * d +
                   v.layers * (4 * d * d + 2 * d * v.mlp + 2 * P * d);
  double pin = d * v.downsample * v.downsample;
  return 2.0 * (stem + P * per_tok + image_tokens() * (pin * lm.hidden + double(lm.hidden) * lm.hidden));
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
          {"seed", seed},
          {"action_loss_weight", action_loss_weight},
          {"action_loss", action_loss},
          {"action_loss_scale", action_loss_scale},
          {"action_loss_scale_by", action_loss_scale_by},
          {"history_dropout", history_dropout},
          {"key_loss_weight", key_loss_weight},
          {"key_head_weight", key_head_weight}};
}

TrainConfig TrainConfig::from_json(const json& j) {
  if (!j.is_object()) bad_field("train", j, "an object");
  TrainConfig t;
  get_if(j, "train.", "micro_batch", t.micro_batch);
  get_if(j, "train.", "grad_accum", t.grad_accum);
  get_if(j, "train.", "lr", t.lr);
  get_if(j, "train.", "min_lr_ratio", t.min_lr_ratio);
  get_if(j, "train.", "warmup_ratio", t.warmup_ratio);
  get_if(j, "train.", "warmup_steps", t.warmup_steps);
  get_if(j, "train.", "weight_decay", t.weight_decay);
  get_if(j, "train.", "beta1", t.beta1);
  get_if(j, "train.", "beta2", t.beta2);
  get_if(j, "train.", "eps", t.eps);
  get_if(j, "train.", "grad_clip", t.grad_clip);
  get_if(j, "train.", "seed", t.seed);
  get_if(j, "train.", "action_loss_weight", t.action_loss_weight);
  if (!(t.action_loss_weight >= 0)) bad_field("train.action_loss_weight", j.at("action_loss_weight"), "a number >= 0");
  t.action_loss = "smooth_l1";  // what a run's config.json without the field trained with
  get_if(j, "train.", "action_loss", t.action_loss);
  if (t.action_loss != "mse" && t.action_loss != "smooth_l1")
    bad_field("train.action_loss", j.at("action_loss"), "\"mse\" or \"smooth_l1\"");
  get_if(j, "train.", "action_loss_scale", t.action_loss_scale);
  t.action_loss_scale_by = "all";  // runs written before the field
  get_if(j, "train.", "action_loss_scale_by", t.action_loss_scale_by);
  if (t.action_loss_scale_by != "all" && t.action_loss_scale_by != "episode")
    bad_field("train.action_loss_scale_by", j.at("action_loss_scale_by"), "\"all\" or \"episode\"");
  get_if(j, "train.", "history_dropout", t.history_dropout);
  if (!(t.history_dropout >= 0 && t.history_dropout <= 1))
    bad_field("train.history_dropout", j.at("history_dropout"), "a number in [0, 1]");
  get_if(j, "train.", "key_loss_weight", t.key_loss_weight);
  if (!(t.key_loss_weight > 0 && std::isfinite(t.key_loss_weight)))
    bad_field("train.key_loss_weight", j.at("key_loss_weight"), "a number > 0 (1 = every target alike)");
  get_if(j, "train.", "key_head_weight", t.key_head_weight);
  if (!(t.key_head_weight >= 0 && std::isfinite(t.key_head_weight)))
    bad_field("train.key_head_weight", j.at("key_head_weight"), "a number >= 0 (0 = off)");
  if (!(t.action_loss_scale >= 0 && std::isfinite(t.action_loss_scale)))
    bad_field("train.action_loss_scale", j.at("action_loss_scale"), "a number >= 0 (0 = the targets' RMS)");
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
