// InferenceModel (src/idm/inference_model.hpp) over the libtorch IDM, with a KV cache.
#include "idm/autocast.hpp"
#include "idm/inference_model.hpp"
#include "idm/model.hpp"
#include "idm/train.hpp"

#include <fmt/format.h>

#include <stdexcept>

namespace d2e::idm {

namespace fs = std::filesystem;

namespace {

struct TorchFrameFeatures : FrameFeatures {
  torch::Tensor features;  // [K, D]
};

class TorchInferenceModel : public InferenceModel {
 public:
  TorchInferenceModel(LoadedRun run, const std::string& device, bool bf16)
      : run_(std::move(run)), cfg_(run_.model->config()), device_(device), bf16_(bf16) {
    vocab_ = run_.dir / run_.run_config.at("vocab").value("file", std::string("vocab.json"));
    tau_ = run_.run_config.value("tau_ns", int64_t(0));
    true_ts_ = run_.run_config.value("true_timestamps", true);
    if (auto t = run_.run_config.find("train"); t != run_.run_config.end() && t->is_object())
      blind_ = t->value("history_dropout", 0.0) >= 1.0;
    if (auto it = run_.run_config.find("datasets"); it != run_.run_config.end() && it->is_array())
      for (const auto& d : *it)
        if (d.is_object() && d.contains("seq_len") && d["seq_len"].is_number_unsigned())
          train_len_ = std::max(train_len_, d["seq_len"].get<size_t>());
  }
  size_t training_seq_len() const override { return train_len_; }
  int image_tokens() const override { return cfg_.image_tokens(); }
  int image_size() const override { return cfg_.vision.image_size; }
  int vocab_size() const override { return cfg_.vocab_size; }
  const fs::path& vocab_path() const override { return vocab_; }
  int64_t tau_ns() const override { return tau_; }
  bool true_timestamps() const override { return true_ts_; }
  bool blind_mouse_history() const override { return blind_; }
  size_t max_positions() const override { return size_t(cfg_.lm.max_positions); }
  std::string description() const override {
    return fmt::format("d2e-idm {} ({}{})", cfg_.name, run_.weights.string(), bf16_ ? ", bf16" : "");
  }
  std::string config_hash() const override { return fnv1a_hex(run_.run_config.at("model").dump()); }
  // The module is only read during inference (no lazy state), so sessions share its weights and differ
  // in their KV cache.
  std::unique_ptr<InferenceModel> new_session() override {
    auto s = std::make_unique<TorchInferenceModel>(*this);
    s->cache_.clear();
    s->previous_ = torch::Tensor();
    return s;
  }
  void set_thread_budget(int threads) override {
    // OpenMP: the calling thread's parallel regions; OpenBLAS keeps its own pool (one for the process): with
    // several labeling threads it gets the same budget, so that concurrent GEMMs do not oversubscribe the cores.
    set_cpu_threads(threads);
  }
  int thread_budget() const override { return at::get_num_threads(); }

  std::shared_ptr<const FrameFeatures> encode_frame(const uint8_t* rgb) override {
    torch::NoGradGuard ng;
    Autocast ac(bf16_, device_);
    const int64_t S = cfg_.vision.image_size;
    auto px = torch::from_blob(const_cast<uint8_t*>(rgb), {1, S, S, 3}, torch::kByte);
    auto f = std::make_shared<TorchFrameFeatures>();
    if (cfg_.vision.frame_pair) {
      auto cur = px.to(device_).clone();
      f->features = run_.model->encode_frames(cur, previous_.defined() ? previous_ : cur)[0].contiguous();
      previous_ = cur;
    } else {
      f->features = run_.model->encode_frames(px.to(device_))[0].contiguous();
    }
    return f;
  }
  void reset_frame_history() override { previous_ = torch::Tensor(); }

  std::vector<float> prefill(std::span<const int32_t> tokens,
                             std::span<const std::shared_ptr<const FrameFeatures>> frames) override {
    cache_.clear();
    return run(tokens, frames);
  }
  std::vector<float> append(std::span<const int32_t> tokens,
                            std::span<const std::shared_ptr<const FrameFeatures>> frames) override {
    return run(tokens, frames);
  }
  std::vector<float> append_each(std::span<const int32_t> tokens) override { return run(tokens, {}, true); }
  void truncate(size_t n) override {
    const int64_t len = cache_.length();
    if (int64_t(n) > len)
      throw std::invalid_argument(fmt::format("truncate({}) but the context holds {} tokens", n, len));
    if (int64_t(n) == len) return;
    for (size_t i = 0; i < cache_.k.size(); ++i) {
      cache_.k[i] = cache_.k[i].narrow(2, 0, int64_t(n)).contiguous();
      cache_.v[i] = cache_.v[i].narrow(2, 0, int64_t(n)).contiguous();
    }
    cache_.next_position -= len - int64_t(n);
  }
  void evict_front(size_t n) override {
    if (n == 0) return;
    const int64_t len = cache_.length();
    if (int64_t(n) > len)
      throw std::invalid_argument(fmt::format("evict_front({}) but the context holds {} tokens", n, len));
    for (size_t i = 0; i < cache_.k.size(); ++i) {
      cache_.k[i] = cache_.k[i].narrow(2, int64_t(n), len - int64_t(n)).contiguous();
      cache_.v[i] = cache_.v[i].narrow(2, int64_t(n), len - int64_t(n)).contiguous();
    }
  }

 private:
  // The logits after the last token, or with `each` after every one (row-major, tokens.size() rows).
  std::vector<float> run(std::span<const int32_t> tokens, std::span<const std::shared_ptr<const FrameFeatures>> frames,
                         bool each = false) {
    if (tokens.empty()) throw std::invalid_argument("no tokens to run");
    torch::NoGradGuard ng;
    Autocast ac(bf16_, device_);
    auto tok = torch::empty({1, int64_t(tokens.size())}, torch::kLong);
    auto* tp = tok.data_ptr<int64_t>();
    for (size_t i = 0; i < tokens.size(); ++i) {
      if (tokens[i] < 0 || tokens[i] >= cfg_.vocab_size)
        throw std::invalid_argument(
            fmt::format("token {} at {} is outside the vocabulary ({} ids)", tokens[i], i, cfg_.vocab_size));
      tp[i] = tokens[i];
    }
    torch::Tensor feats;
    if (!frames.empty()) {
      std::vector<torch::Tensor> fs;
      for (const auto& f : frames) {
        auto* tf = dynamic_cast<const TorchFrameFeatures*>(f.get());
        if (!tf) throw std::invalid_argument("frame features were not made by this model's encode_frame");
        fs.push_back(tf->features);
      }
      feats = torch::stack(fs);
    }
    auto h = run_.model->hidden(tok.to(device_), feats, &cache_);
    auto last = each ? h[0] : h.select(1, h.size(1) - 1)[0];
    auto lg = run_.model->logits(last).to(torch::kCPU, torch::kFloat).contiguous();
    return {lg.data_ptr<float>(), lg.data_ptr<float>() + lg.numel()};
  }

  LoadedRun run_;
  ModelConfig cfg_;
  torch::Device device_;
  bool bf16_ = false;  // forward passes under bfloat16 autocast (the KV cache then holds bf16)
  size_t train_len_ = 0;
  KvCache cache_;
  torch::Tensor previous_;  // frame_pair: the last frame this session encoded (undefined: none yet)
  fs::path vocab_;
  int64_t tau_ = 0;
  bool true_ts_ = true;
  bool blind_ = false;
};

}  // namespace

std::unique_ptr<InferenceModel> inference_model_of(LoadedRun run, const std::string& device,
                                                   const std::string& precision) {
  const bool bf16 = resolve_precision(precision, device) == "bf16";
  return std::make_unique<TorchInferenceModel>(std::move(run), device, bf16);
}

std::unique_ptr<InferenceModel> open_inference_model(const fs::path& run_or_checkpoint, const std::string& device,
                                                     int threads, const std::string& precision) {
  const bool bf16 = resolve_precision(precision, device) == "bf16";  // a bad value fails before the load
  set_cpu_threads(threads);
  auto run = load_run(run_or_checkpoint, device);
  return std::make_unique<TorchInferenceModel>(std::move(run), device, bf16);
}

}  // namespace d2e::idm
