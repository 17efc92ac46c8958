// Generalist-IDM architecture configuration (no libtorch here): a ViT encoder whose patch grid is
// pixel-shuffled and projected to K tokens per frame, and a Qwen2.5-shaped causal decoder.
// See docs/idm.md for the presets and the JSON form.
#pragma once

#include <nlohmann/json_fwd.hpp>

#include <algorithm>
#include <cstdint>
#include <string>
#include <vector>

namespace d2e::idm {

// The largest NEP-tau a run may have (owl data fsl --tau takes 0 to 1e7 ms).
inline constexpr int64_t kMaxTauNs = 10'000'000'000'000;

struct VisionConfig {
  int image_size = 64;  // square input side (frames are resized to it)
  int patch_size = 8;
  int hidden = 128;
  int layers = 2;
  int heads = 4;
  int mlp = 512;
  int downsample = 2;  // pixel shuffle factor (InternVL: ratio 0.5 -> 2x2 patches per token)
  double ln_eps = 1e-6;
  // The patch embedding also sees the frame minus the previous frame (6 input channels): motion is
  // then a local feature of one frame's patches instead of a comparison of two frames' tokens, which
  // a small model trained from scratch did not learn (docs/results/idm-pan-probe.md, round 3). The
  // previous frame of a sequence's (or a labeling session's) first frame is the frame itself.
  bool frame_pair = false;
  // A convolutional stem (Xiao et al. 2021, "Early convolutions help transformers see better"): conv_stem
  // 3x3 stride-2 convolutions (GELU after each) before the patch embedding, which then takes
  // patch_size / 2^conv_stem pixels of the stem's output per patch. 0: the plain patchify convolution. The
  // stem's layer i has stem_channels(i) outputs. A sim policy trained from scratch did not locate a small
  // marker with the plain patchify (docs/results/vapt-image.md).
  int conv_stem = 0;
  // How pixels become the patch embedding's input. "imagenet": [0, 1], then ImageNet mean/std (InternVL's; the
  // difference channels of frame_pair are differences of normalised frames). "image_mean": [0, 1] minus each
  // frame's own per-channel mean (a global brightness change leaves the input unchanged), and frame_pair's
  // difference channels in [0, 1] units. The IDM trained from scratch did not learn a game's motion from
  // ImageNet-normalised frame_pair input and did from per-image zero-mean frames
  // (docs/results/idm-corpus.md, round 2). Checkpoints without the field read it as "imagenet".
  std::string pixel_norm = "imagenet";
  int input_channels() const { return frame_pair ? 6 : 3; }
  int stem_channels(int i) const { return std::max(8, hidden >> (conv_stem - i)); }
  int patch_input_channels() const { return conv_stem ? stem_channels(conv_stem - 1) : input_channels(); }
  int patch_kernel() const { return patch_size >> conv_stem; }
  int grid() const { return image_size / patch_size; }
  int tokens_per_frame() const { return (grid() / downsample) * (grid() / downsample); }
};

struct LmConfig {
  int hidden = 256;
  int layers = 4;
  int heads = 4;
  int kv_heads = 2;
  int ffn = 704;
  double rms_eps = 1e-6;
  double rope_theta = 1e6;
  int max_positions = 32768;
  bool tie_embeddings = true;  // Qwen2.5-0.5B ties the LM head to the embeddings
  int head_dim() const { return hidden / heads; }
};

// The key head's outputs: virtual-key codes 0..255, press (2 vk) and release (2 vk + 1).
inline constexpr int kKeyHeadOutputs = 512;

struct ModelConfig {
  std::string name = "tiny";
  VisionConfig vision;
  LmConfig lm;
  int vocab_size = 0;  // from the dataset's vocab.json (0 until bound)
  int32_t pad_id = 0;
  int32_t image_token_id = -1;  // id of the image-context token (<IMG_CONTEXT>)
  // A linear head (training only, unused by inference) predicting from each frame's mean projected image
  // features the mouse delta the frame shows: the auxiliary action loss (TrainConfig::action_loss_weight,
  // docs/idm.md).
  bool action_head = false;
  // A second training-only head beside it: from the same mean features, one logit per (virtual key, press or
  // release) -- kKeyHeadOutputs -- for the key events the frame shows (frame_action_targets' key_events), a
  // binary cross-entropy weighted by TrainConfig::key_head_weight. It makes the vision encode what keys change
  // on the screen, as the motion head does for the mouse (docs/idm.md). A config.json without the field reads
  // false.
  bool key_head = false;
  int image_tokens() const { return vision.tokens_per_frame(); }

  // Throws std::invalid_argument naming the inconsistent field.
  void validate() const;
  nlohmann::json to_json() const;
  static ModelConfig from_json(const nlohmann::json& j);  // missing fields keep the defaults
  // "tiny", "small", "internvl3-1b"; throws on an unknown name.
  static ModelConfig preset(const std::string& name);
  static std::vector<std::string> preset_names();
  // Parameter count (vision + projector + LM) and forward FLOPs per token/frame, for MFU.
  int64_t parameter_count() const;
  double lm_flops_per_token(int context) const;  // forward, 2 * MACs, attention included
  double vision_flops_per_frame() const;         // forward, vision + projector
};

// Training hyper-parameters (the run's config.json "train" section).
struct TrainConfig {
  int micro_batch = 2;  // sequences per forward/backward on one rank
  int grad_accum = 1;   // micro-batches per optimizer step on one rank
  double lr = 1e-3;
  double min_lr_ratio = 0.1;  // cosine decays to lr * min_lr_ratio
  double warmup_ratio = 0.03;
  int warmup_steps = -1;  // overrides warmup_ratio when >= 0
  double weight_decay = 0.1;
  double beta1 = 0.9, beta2 = 0.95, eps = 1e-8;
  double grad_clip = 1.0;  // 0 = off
  uint64_t seed = 42;
  // the auxiliary action loss, for a model with action_head (0 = off). 0.05: at 1 its gradient norm was 6-23
  // against the LM's 0.3-0.8, so clipping slowed the LM tenfold (docs/results/idm-pan-probe.md, round 3 §7)
  double action_loss_weight = 0.05;
  // The auxiliary loss's form. "mse": the squared error of (prediction - target) / action_loss_scale, summed over
  // x and y; "smooth_l1": smooth-L1 in the target's own units (runs before 2026-12-24; a config.json without the
  // field reads it). On game data (raw mouse counts, heavy-tailed: RMS 77, mean |dx| 36 on freedoom) smooth-L1's
  // sign-only gradient drove the head to the median (0) and the vision learned no motion; MSE learned it
  // (docs/results/idm-corpus.md, round 3).
  std::string action_loss = "mse";
  // "mse"'s unit; 0 = measured when the run starts: the RMS of the training sets' head targets (both axes),
  // then written to config.json, so the loss of a predictor that ignores the screen is about 2 in any units.
  double action_loss_scale = 0;
  // "episode" divides each frame's error by its own episode's target RMS (at least a tenth of the RMS over all
  // the training targets), so that every episode, and so every game, weighs alike; "all" by action_loss_scale.
  // The corpus's raw mouse counts differ by game (openttd held 55 % of the squared deltas of six games). The
  // per-episode scales are measured at every start (and resume), not stored. A config.json without the field
  // reads "all".
  std::string action_loss_scale_by = "episode";
  // Action-history dropout: the probability that a training sequence's mouse event has its delta tokens
  // replaced by <pad> in the model's input (idm::drop_mouse_history; the targets stay), so that the deltas must
  // come from the screen rather than from the deltas before them. 0 = off; a config.json without the field
  // reads 0.
  double history_dropout = 0;
  // Keyboard events' loss weight: every target token of a keyboard event (its <KEYBOARD> type decision, times,
  // key and press/release) counts this many times in the training objective (the logged losses stay plain
  // means). Keys are ~6 % of a player's type decisions; at 1 a model trained on minetest put p(<KEYBOARD>) near
  // that rate in every gap and emitted no key (docs/results/idm-corpus.md, round 7). 1 = off; a config.json
  // without the field reads 1.
  double key_loss_weight = 1;
  // The key head's loss weight (a model with key_head): its binary cross-entropy summed over the head's outputs,
  // averaged over the frames with a target, times this. 0 = off.
  double key_head_weight = 0.05;
  nlohmann::json to_json() const;
  static TrainConfig from_json(const nlohmann::json& j);
  static TrainConfig preset(const std::string& model_preset);
};

// Learning rate at optimizer step `step` (0-based) of `total`: linear warmup, then cosine.
double learning_rate(const TrainConfig& t, int64_t step, int64_t total);

// FNV-1a 64 of a string, as 16 hex digits (vocabulary hashes).
std::string fnv1a_hex(const std::string& s);

}  // namespace d2e::idm
