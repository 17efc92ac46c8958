// The interface between the IDM inference loop (d2e_idm_core: Algorithm 1, labeling, no libtorch)
// and a trained model (d2e_idm: libtorch). Shared verbatim by both libraries.
#pragma once

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <span>
#include <string>
#include <vector>

namespace d2e::idm {

// Opaque per-frame vision features, computed once per frame and cached by the caller while the frame
// is in the context window. Concrete type is the model's.
struct FrameFeatures {
  virtual ~FrameFeatures() = default;
};

// A trained causal IDM as inference sees it.
class InferenceModel {
 public:
  virtual ~InferenceModel() = default;
  virtual int image_tokens() const = 0;  // K placeholder tokens per screen event
  virtual int image_size() const = 0;    // square input side in pixels (frames are resized by the caller)
  virtual int vocab_size() const = 0;
  virtual const std::filesystem::path& vocab_path() const = 0;  // the vocab.json the model was trained with
  virtual int64_t tau_ns() const = 0;                           // NEP-τ the model was trained with
  virtual bool true_timestamps() const = 0;  // d2e datasets: true (reference "format 3"): the loop adds τ back
  // RGB24, image_size x image_size, row-major. Frames of one stream come in time order: a model that
  // also sees the previous frame (frame_pair) keeps the last one a session encoded.
  virtual std::shared_ptr<const FrameFeatures> encode_frame(const uint8_t* rgb) = 0;
  // Replaces the whole context by `tokens` (positions restart at 0); each run of K image placeholder
  // tokens is bound, in order, to frames[i]. Returns the logits (vocab_size floats) for the next token.
  virtual std::vector<float> prefill(std::span<const int32_t> tokens,
                                     std::span<const std::shared_ptr<const FrameFeatures>> frames) = 0;
  // Appends tokens to the current context (using a KV cache where the model has one). Image placeholder
  // runs among them are bound to `frames` in order. Returns the next-token logits after the last one.
  virtual std::vector<float> append(std::span<const int32_t> tokens,
                                    std::span<const std::shared_ptr<const FrameFeatures>> frames) = 0;
  // Appends tokens without image placeholders and returns the next-token logits after each of them: tokens.size()
  // rows of vocab_size floats, row i after tokens[i]. The labeler uses it where the tokens to feed are known before
  // their logits are (a blind model's <pad> deltas). Default: one append per token.
  virtual std::vector<float> append_each(std::span<const int32_t> tokens) {
    std::vector<float> rows;
    for (size_t i = 0; i < tokens.size(); ++i) {
      auto l = append(tokens.subspan(i, 1), {});
      rows.insert(rows.end(), l.begin(), l.end());
    }
    return rows;
  }
  // Keeps only the first n tokens of the current context (n <= its length), discarding the rest and
  // their cache entries: the loop calls it to take back generated tokens that are not kept (a gap that
  // stopped, or a generated event whose re-encoding differs). The next append continues at the position
  // after the last kept token.
  virtual void truncate(size_t n) = 0;
  // Drops the first n tokens of the context (cache entries evicted; positions are NOT renumbered:
  // this is the "fast" mode; exact mode calls prefill instead). May throw if unsupported (the loop
  // then falls back to prefill).
  virtual void evict_front(size_t n) = 0;

  // --- optional, with defaults -------------------------------------------------------------------
  // The next encode_frame starts a new stream: its frame has no previous one (called before a few-shot
  // prefix and before the first frame labeled after it).
  virtual void reset_frame_history() {}
  // The model was trained with every mouse delta of its input replaced by <pad> (train.history_dropout 1):
  // the loop then feeds <pad> in place of the deltas it generates and of those in its window, so that labeling
  // sees the input training did; the labels keep the decoded deltas.
  virtual bool blind_mouse_history() const { return false; }
  // Largest position id the model can take (its trained/max context), 0 = unlimited. Fast mode keeps
  // appending at growing positions after evict_front; before it would pass this, the loop re-prefills.
  virtual size_t max_positions() const { return 0; }
  // The longest sequence (tokens) the model was trained on, 0 when unknown: the labeler's default
  // window (a window longer than training made a probe model write malformed events).
  virtual size_t training_seq_len() const { return 0; }
  // For the output file's metadata: what the model is (run dir / checkpoint, size name) and a hash of
  // its config (any stable string; empty if unknown).
  virtual std::string description() const { return {}; }
  virtual std::string config_hash() const { return {}; }
  // Another session over the same weights with its own, empty context (KV cache), so that segments of
  // one video can be labeled concurrently (each thread uses one session). nullptr: not supported.
  virtual std::unique_ptr<InferenceModel> new_session() { return nullptr; }
  // Called on each labeling thread before it uses its session: how many intra-op threads that thread's
  // model calls may use (segment-parallel labeling splits --threads between the segments).
  virtual void set_thread_budget(int /*threads*/) {}
  // The intra-op threads the calling thread's model calls use now (0: unknown).
  virtual int thread_budget() const { return 0; }
};

// Implemented by the model engineer in d2e_idm (libtorch): opens a run directory or a checkpoint file.
// precision: fp32, bf16 (forward passes under bfloat16 autocast, weights fp32) or auto (bf16 on CUDA and
// on CPUs that multiply bf16 natively, as owl idm train --precision).
std::unique_ptr<InferenceModel> open_inference_model(const std::filesystem::path& run_or_checkpoint,
                                                     const std::string& device = "cpu", int threads = 0,
                                                     const std::string& precision = "fp32");

}  // namespace d2e::idm
