// Internal to d2e_idm: not part of its API.
// (the training benchmark uses it too.)
// The Generalist-IDM network in libtorch.
//
//   vision:    uint8 RGB [F, S, S, 3] -> normalise (ImageNet mean/std) -> Conv patch embed (P x P)
//              + learned positions -> `layers` pre-LN ViT blocks (MHA + GELU MLP)
//   projector: pixel shuffle (downsample x downsample patches -> one token, InternVL's ratio 0.5)
//              -> LayerNorm -> Linear -> GELU -> Linear: K = (S/P/downsample)^2 tokens of lm.hidden
//   lm:        Qwen2.5-shaped decoder: embeddings, `layers` x [RMSNorm, GQA attention with RoPE
//              (q/k/v biases, no o bias), RMSNorm, SwiGLU MLP], RMSNorm, LM head (tied by default)
// The embeddings of image-context tokens are replaced, in order, by the K features of each frame.
#pragma once

#include "idm/config.hpp"
#include "idm/inference_model.hpp"
#include "idm/tokens.hpp"

#include <nlohmann/json.hpp>
#include <torch/torch.h>

#include <filesystem>
#include <map>
#include <string>
#include <vector>

namespace d2e::idm {

// Per-layer key/value cache for incremental decoding (batch 1). Keys are stored after RoPE,
// so evicting the front does not renumber positions.
struct KvCache {
  std::vector<torch::Tensor> k, v;  // per layer [1, kv_heads, S, head_dim]
  int64_t next_position = 0;        // position id of the next appended token
  int64_t length() const { return k.empty() || !k[0].defined() ? 0 : k[0].size(2); }
  void clear() {
    k.clear();
    v.clear();
    next_position = 0;
  }
};

struct RMSNormImpl : torch::nn::Module {
  RMSNormImpl(int64_t dim, double eps);
  torch::Tensor forward(const torch::Tensor& x);
  torch::Tensor weight;
  double eps;
};
TORCH_MODULE(RMSNorm);

struct VitBlockImpl : torch::nn::Module {
  explicit VitBlockImpl(const VisionConfig& c);
  torch::Tensor forward(const torch::Tensor& x);
  torch::nn::LayerNorm norm1{nullptr}, norm2{nullptr};
  torch::nn::Linear qkv{nullptr}, proj{nullptr}, fc1{nullptr}, fc2{nullptr};
  int heads;
};
TORCH_MODULE(VitBlock);

struct VisionImpl : torch::nn::Module {
  explicit VisionImpl(const VisionConfig& c);
  // -> [F, grid*grid, hidden]. previous_u8: each frame's previous frame, read only with cfg.frame_pair
  // (undefined: every frame is its own previous one, no motion).
  torch::Tensor forward(const torch::Tensor& pixels_u8, const torch::Tensor& previous_u8 = {});
  VisionConfig cfg;
  torch::nn::Conv2d patch_embed{nullptr};
  torch::nn::ModuleList stem{nullptr};  // cfg.conv_stem 3x3 stride-2 convolutions (null: none)
  torch::Tensor pos_embed, mean, stdev;
  torch::nn::ModuleList blocks;
};
TORCH_MODULE(Vision);

struct ProjectorImpl : torch::nn::Module {
  ProjectorImpl(const VisionConfig& v, int64_t out);
  torch::Tensor forward(const torch::Tensor& patches);  // [F, P, d] -> [F, K, out]
  VisionConfig cfg;
  torch::nn::LayerNorm norm{nullptr};
  torch::nn::Linear fc1{nullptr}, fc2{nullptr};
};
TORCH_MODULE(Projector);

struct DecoderLayerImpl : torch::nn::Module {
  explicit DecoderLayerImpl(const LmConfig& c);
  // x [B, T, D]; cos/sin [T, head_dim]; mask additive [T, S] or undefined (plain causal);
  // past k/v (batch 1) are extended in place when given.
  torch::Tensor forward(const torch::Tensor& x, const torch::Tensor& cos, const torch::Tensor& sin,
                        const torch::Tensor& mask, torch::Tensor* past_k, torch::Tensor* past_v);
  LmConfig cfg;
  RMSNorm input_norm{nullptr}, post_norm{nullptr};
  torch::nn::Linear q_proj{nullptr}, k_proj{nullptr}, v_proj{nullptr}, o_proj{nullptr};
  torch::nn::Linear gate_proj{nullptr}, up_proj{nullptr}, down_proj{nullptr};
};
TORCH_MODULE(DecoderLayer);

struct LanguageModelImpl : torch::nn::Module {
  LanguageModelImpl(const LmConfig& c, int64_t vocab);
  LmConfig cfg;
  torch::nn::Embedding embed_tokens{nullptr};
  torch::nn::ModuleList layers;
  RMSNorm norm{nullptr};
  torch::nn::Linear lm_head{nullptr};  // null when tied
  torch::Tensor inv_freq;
};
TORCH_MODULE(LanguageModel);

// The motion head's output scale (pixels per unit): its weights start small (normal 0.02), the deltas
// are pixels.
inline constexpr double kMotionScale = 8.0;

class IdmModelImpl : public torch::nn::Module {
 public:
  explicit IdmModelImpl(const ModelConfig& c);
  const ModelConfig& config() const { return cfg_; }
  // uint8 [F, S, S, 3] RGB -> projected features [F, K, lm.hidden]. previous_u8 (same shape): the frame
  // before each one, which a frame_pair model sees as well (undefined: none, as for a first frame).
  torch::Tensor encode_frames(const torch::Tensor& pixels_u8, const torch::Tensor& previous_u8 = {});
  // The previous frame of each of F frames stored sequence after sequence (sequence i's frames start at
  // firsts[i]): the frame before it, and the frame itself for each sequence's first frame.
  static torch::Tensor previous_in_sequences(const torch::Tensor& pixels_u8, const std::vector<int64_t>& firsts);
  // tokens int64 [B, T]; features [N, K, D] (N = image-context runs in tokens, in row-major order;
  // may be undefined when there are none). Without a cache positions are 0..T-1; with one (B = 1)
  // they continue at cache->next_position and the cache is extended. Returns hidden states [B, T, D].
  torch::Tensor hidden(const torch::Tensor& tokens, const torch::Tensor& features, KvCache* cache = nullptr);
  torch::Tensor logits(const torch::Tensor& hidden_states);
  // The decoder over given input embeddings [B, T, D] (positions 0..T-1) with an additive attention mask [T, T]
  // (undefined: causal); returns the final-normed hidden states [B, T, D]. The VAPT policy (src/policy) drives the
  // backbone this way: its own prefix (image features, task, proprio) and bidirectional action placeholders.
  torch::Tensor decode_embeddings(const torch::Tensor& embeds, const torch::Tensor& mask);
  torch::Tensor forward(const torch::Tensor& tokens, const torch::Tensor& features) {
    return logits(hidden(tokens, features));
  }
  // Weights initialised as HF does (normal 0.02, zero biases, unit norms), from torch's default generator.
  void init_weights();

  // With config().action_head: features [F, K, D] -> [F, 2]: the mouse delta the frame shows, in pixels (the
  // auxiliary action loss's head; inference does not use it).
  torch::Tensor predict_actions(const torch::Tensor& features);
  // With config().key_head: features [F, K, D] -> logits [F, kKeyHeadOutputs] of the key events the frame shows
  // (training only, as predict_actions).
  torch::Tensor predict_keys(const torch::Tensor& features);

  Vision vision{nullptr};
  Projector projector{nullptr};
  LanguageModel lm{nullptr};
  torch::nn::Linear action_head{nullptr};  // null without config().action_head
  torch::nn::Linear key_head{nullptr};     // null without config().key_head

 private:
  ModelConfig cfg_;
};
TORCH_MODULE(IdmModel);

// Result of the loss over a batch: `sum` is the summed cross-entropy over loss-carrying targets
// (a differentiable scalar), plus the detached split sums/counts by kind and role.
struct LossSums {
  torch::Tensor sum;
  double total = 0, count = 0;
  double kind_sum[4]{}, kind_count[4]{}, role_sum[kTargetRoles]{}, role_count[kTargetRoles]{};
  double role_correct[kTargetRoles]{};  // targets whose greedy (argmax) prediction is right
};
// logits [B, L, V]; tokens int64 [B, L]; mask/kind/role uint8 [B, L-1] (from classify_targets).
// key_weight (TrainConfig::key_loss_weight) multiplies the keyboard-kind targets' terms in `sum` only; the
// detached sums are plain.
LossSums next_token_loss(const torch::Tensor& logits, const torch::Tensor& tokens, const torch::Tensor& mask,
                         const torch::Tensor& kind, const torch::Tensor& role, double key_weight = 1);

// Weights as safetensors (parameters only, F32, named as in named_parameters(): docs/idm.md).
// Import checks that names and shapes match the model exactly (error names the first mismatch).
// With record_checksum the file's CRC-32 goes into checksums.json beside it (safetensors.hpp).
void export_safetensors(IdmModelImpl& model, const std::filesystem::path& path,
                        const std::map<std::string, std::string>& metadata, bool record_checksum = false);
void import_safetensors(IdmModelImpl& model, const std::filesystem::path& path);
// Loads only the model part of a training checkpoint (checkpoint.pt).
void load_checkpoint_weights(IdmModelImpl& model, const std::filesystem::path& path);

// The parameters IdmModel(c) has (names as in named_parameters(), shapes), computed from the config
// alone: weights files are checked against them before a model is built.
std::map<std::string, std::vector<int64_t>> expected_parameter_shapes(const ModelConfig& c);
// Throws std::runtime_error naming `weights` (and `config`, the file mc came from) when the weights
// cannot be the model's: a safetensors header whose tensors differ from expected_parameter_shapes(mc), a
// checkpoint smaller than the model's float32 parameters. Reads only a safetensors header.
void check_weights_match(const ModelConfig& mc, const std::filesystem::path& weights,
                         const std::filesystem::path& config);
// A run's config.json: parsed (errors name the file), and its fields that loading and inference read
// checked (model, vocab, tau_ns, true_timestamps, image_size, image_tokens): errors name the file and
// the field. Returns the model config.
nlohmann::json parse_run_config(const std::filesystem::path& path);
ModelConfig check_run_config(const nlohmann::json& run_config, const std::filesystem::path& path);

// A trained model with its run configuration, from a run directory or a weights file inside one
// (model.safetensors or checkpoint.pt; a directory prefers model.safetensors).
struct LoadedRun {
  IdmModel model{nullptr};
  nlohmann::json run_config;  // the run's config.json
  std::filesystem::path dir, weights;
};
LoadedRun load_run(const std::filesystem::path& run_or_weights, const std::string& device = "cpu");

// The inference interface over a model in memory (training's acts probe labels with the weights it is
// training; they are shared, not copied). `run.dir` must hold the run's vocab.json.
std::unique_ptr<InferenceModel> inference_model_of(LoadedRun run, const std::string& device = "cpu",
                                                   const std::string& precision = "fp32");

// Checks a --device string before any work: a device torch knows ("cpu", "cuda", "cuda:N"), and for
// CUDA a libtorch built with it and a visible GPU. Throws std::invalid_argument with one line
// (Debian's libtorch is CPU-only: "--device cuda: this libtorch has no CUDA ...").
void check_device(const std::string& device);

}  // namespace d2e::idm
