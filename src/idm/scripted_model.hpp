// A scripted token source implementing InferenceModel, for tests and for the labeling benchmark
// before a trained model exists. It is a real InferenceModel as far as the loop can tell: it holds
// its context (tokens, positions, bound frames), and its next token is a pure function of that
// context, so any difference in what the loop feeds it shows up in what it emits.
//
// Policies:
//   Script  per gap (keyed by the wrapped timestamp of the last screen in the context), a list of
//           token sequences emitted one after another; then <EVENT_START><SCREEN> (end of gap).
//   Hash    events derived from a hash of the context tokens (and, with hash_positions, of the
//           absolute position of the first held token, which fast mode changes): mouse moves,
//           key presses/releases, clicks, scrolls, occasional invalid tokens and early <SCREEN>s.
//           With frame_policy the hash covers only the last screen event, its frame's pixels and the
//           events generated after it: a model without memory beyond the current gap, whose labels
//           do not depend on the window (segment-parallel labeling must then equal sequential).
// Cost emulation (benchmark): every token processed at context length L costs mlp_work + L *
// attn_work multiply-adds, every encode_frame frame_work, so prefill ~ L^2/2 and append ~ L.
#pragma once

#include "data/factorized.hpp"
#include "idm/inference_model.hpp"

#include <map>
#include <memory>
#include <vector>

namespace d2e::idm {

struct ScriptedModelConfig {
  std::filesystem::path vocab_path;  // a vocab.json (owl data vocab); the model's vocab_size follows it
  int image_tokens = 4;
  int image_size = 32;
  int64_t tau_ns = 100'000'000;
  bool true_timestamps = true;
  size_t max_positions = 0;
  size_t training_seq_len = 0;  // what training_seq_len() reports (0: unknown)
  bool supports_evict = true;
  bool blind_mouse_history = false;  // what blind_mouse_history() reports
  // cost emulation
  uint64_t mlp_work = 0, attn_work = 0, frame_work = 0;
  // Hash policy
  bool hash_policy = false;
  bool hash_positions = false;
  bool frame_policy = false;
  uint64_t hash_seed = 1;
};

class ScriptedModel : public InferenceModel {
 public:
  explicit ScriptedModel(ScriptedModelConfig cfg);
  // Script policy: the events to emit in the gap after the screen whose wrapped timestamp is key_ns
  // (token sequences, usually encoded events; anything can be scripted, e.g. invalid tokens).
  void script_gap(int64_t screen_ts_ns, std::vector<std::vector<int32_t>> outputs);
  const data::FactorizedIds& ids() const { return *ids_; }

  int image_tokens() const override { return cfg_.image_tokens; }
  int image_size() const override { return cfg_.image_size; }
  int vocab_size() const override { return vocab_size_; }
  const std::filesystem::path& vocab_path() const override { return cfg_.vocab_path; }
  int64_t tau_ns() const override { return cfg_.tau_ns; }
  bool true_timestamps() const override { return cfg_.true_timestamps; }
  bool blind_mouse_history() const override { return cfg_.blind_mouse_history; }
  std::shared_ptr<const FrameFeatures> encode_frame(const uint8_t* rgb) override;
  std::vector<float> prefill(std::span<const int32_t> tokens,
                             std::span<const std::shared_ptr<const FrameFeatures>> frames) override;
  std::vector<float> append(std::span<const int32_t> tokens,
                            std::span<const std::shared_ptr<const FrameFeatures>> frames) override;
  void truncate(size_t n) override;
  void evict_front(size_t n) override;
  size_t max_positions() const override { return cfg_.max_positions; }
  size_t training_seq_len() const override { return cfg_.training_seq_len; }
  std::string description() const override { return "scripted"; }
  std::string config_hash() const override { return "scripted-0"; }
  // Same config and script, empty context, zero counters.
  std::unique_ptr<InferenceModel> new_session() override;

  // Observations.
  const std::vector<int32_t>& context() const { return ctx_; }
  size_t first_position() const { return first_pos_; }
  uint64_t prefills = 0, appends = 0, evictions = 0, frames = 0, tokens_processed = 0;
  // Every context a next token was produced for (with record_contexts).
  bool record_contexts = false;
  std::vector<std::vector<int32_t>> contexts;

 private:
  ScriptedModelConfig cfg_;
  std::unique_ptr<data::FactorizedIds> ids_;
  int vocab_size_ = 0;
  std::vector<int32_t> ctx_;
  std::vector<uint64_t> ctx_frames_;  // per context token: the bound frame's checksum (image tokens), else 0
  size_t first_pos_ = 0;              // absolute position of ctx_[0]
  std::map<int64_t, std::vector<std::vector<int32_t>>> script_;
  volatile float sink_ = 0;

  void work(uint64_t n);
  void bind_frames(std::span<const int32_t> tokens, std::span<const std::shared_ptr<const FrameFeatures>> frames);
  void process(size_t count);  // cost of processing `count` new tokens at the end of the context
  std::vector<float> next_logits();
  int32_t next_token() const;
  int32_t script_token() const;
  int32_t hash_token() const;
};

}  // namespace d2e::idm
