#include "idm/scripted_model.hpp"

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <fstream>
#include <stdexcept>

namespace d2e::idm {

namespace {

struct ScriptedFeatures : FrameFeatures {
  uint64_t checksum = 0;
};

uint64_t mix(uint64_t h, uint64_t v) {
  h ^= v + 0x9e3779b97f4a7c15ULL + (h << 6) + (h >> 2);
  return h * 0xff51afd7ed558ccdULL;
}

}  // namespace

ScriptedModel::ScriptedModel(ScriptedModelConfig cfg) : cfg_(std::move(cfg)) {
  std::ifstream f(cfg_.vocab_path);
  if (!f) throw std::runtime_error(cfg_.vocab_path.string() + ": cannot read");
  auto vocab = data::Vocabulary::from_json(nlohmann::json::parse(f));
  auto img = data::ImageTokenConfig::internvl3();
  img.length = cfg_.image_tokens;
  ids_ = std::make_unique<data::FactorizedIds>(data::FactorizedEncoder(img), vocab);
  vocab_size_ = static_cast<int>(vocab.size_after_expansion());
}

std::unique_ptr<InferenceModel> ScriptedModel::new_session() {
  auto s = std::make_unique<ScriptedModel>(cfg_);
  s->script_ = script_;
  s->record_contexts = record_contexts;
  return s;
}

void ScriptedModel::bind_frames(std::span<const int32_t> tokens,
                                std::span<const std::shared_ptr<const FrameFeatures>> frames) {
  const int32_t img = ids_->image_token_id();
  size_t n = 0;
  for (auto t : tokens) {
    uint64_t c = 0;
    if (t == img) {
      const auto* f = dynamic_cast<const ScriptedFeatures*>(frames[n / static_cast<size_t>(cfg_.image_tokens)].get());
      if (!f) throw std::logic_error("scripted model: frame features of another model");
      c = f->checksum;
      ++n;
    }
    ctx_frames_.push_back(c);
  }
}

void ScriptedModel::script_gap(int64_t screen_ts_ns, std::vector<std::vector<int32_t>> outputs) {
  script_[data::wrap_timestamp(screen_ts_ns)] = std::move(outputs);
}

void ScriptedModel::work(uint64_t n) {
  float a = sink_, b = 1.0001f;
  for (uint64_t i = 0; i < n; ++i) a = a * b + 1e-7f;
  sink_ = a;
}

void ScriptedModel::process(size_t count) {
  const uint64_t L0 = ctx_.size() - count;  // context length before these tokens
  uint64_t attn = 0;
  for (size_t j = 1; j <= count; ++j) attn += L0 + j;
  tokens_processed += count;
  work(cfg_.mlp_work * count + cfg_.attn_work * attn);
}

std::shared_ptr<const FrameFeatures> ScriptedModel::encode_frame(const uint8_t* rgb) {
  auto f = std::make_shared<ScriptedFeatures>();
  const size_t n = static_cast<size_t>(cfg_.image_size) * cfg_.image_size * 3;
  for (size_t i = 0; i < n; i += 97) f->checksum = mix(f->checksum, rgb[i]);
  ++frames;
  work(cfg_.frame_work);
  return f;
}

static void check_frames(std::span<const int32_t> tokens, size_t frames, int32_t img, int k, const char* what) {
  size_t n = 0;
  for (auto t : tokens) n += t == img;
  if (n % static_cast<size_t>(k) != 0 || n / static_cast<size_t>(k) != frames)
    throw std::logic_error(
        fmt::format("scripted model: {} got {} image tokens (K = {}) but {} frames", what, n, k, frames));
}

std::vector<float> ScriptedModel::prefill(std::span<const int32_t> tokens,
                                          std::span<const std::shared_ptr<const FrameFeatures>> fr) {
  check_frames(tokens, fr.size(), ids_->image_token_id(), cfg_.image_tokens, "prefill");
  ctx_.assign(tokens.begin(), tokens.end());
  ctx_frames_.clear();
  bind_frames(tokens, fr);
  first_pos_ = 0;
  ++prefills;
  process(tokens.size());
  return next_logits();
}

std::vector<float> ScriptedModel::append(std::span<const int32_t> tokens,
                                         std::span<const std::shared_ptr<const FrameFeatures>> fr) {
  check_frames(tokens, fr.size(), ids_->image_token_id(), cfg_.image_tokens, "append");
  if (cfg_.max_positions && first_pos_ + ctx_.size() + tokens.size() > cfg_.max_positions)
    throw std::logic_error("scripted model: position beyond max_positions");
  ctx_.insert(ctx_.end(), tokens.begin(), tokens.end());
  bind_frames(tokens, fr);
  ++appends;
  process(tokens.size());
  return next_logits();
}

void ScriptedModel::truncate(size_t n) {
  if (n > ctx_.size()) throw std::logic_error("scripted model: truncate beyond the context");
  ctx_.resize(n);
  ctx_frames_.resize(n);
}

void ScriptedModel::evict_front(size_t n) {
  if (!cfg_.supports_evict) throw std::runtime_error("scripted model: evict_front not supported");
  if (n > ctx_.size()) throw std::logic_error("scripted model: evict beyond the context");
  ctx_.erase(ctx_.begin(), ctx_.begin() + static_cast<std::ptrdiff_t>(n));
  ctx_frames_.erase(ctx_frames_.begin(), ctx_frames_.begin() + static_cast<std::ptrdiff_t>(n));
  first_pos_ += n;
  ++evictions;
}

std::vector<float> ScriptedModel::next_logits() {
  if (record_contexts) contexts.push_back(ctx_);
  std::vector<float> l(static_cast<size_t>(vocab_size_), 0.0f);
  l[static_cast<size_t>(next_token())] = 1.0f;
  return l;
}

int32_t ScriptedModel::next_token() const { return cfg_.hash_policy ? hash_token() : script_token(); }

namespace {

// Wrapped timestamp units (10 ms) of the event starting at ctx[start] (<EVENT_START>), or -1.
int64_t units_at(const std::vector<int32_t>& ctx, size_t start, const data::Vocabulary& v) {
  if (start + 4 >= ctx.size()) return -1;
  int64_t u = 0;
  for (size_t i = start + 2; i < start + 5; ++i) {
    const std::string* t = v.token(ctx[i]);
    if (!t || t->size() != 3 || (*t)[1] < '0' || (*t)[1] > '9') return -1;
    u = u * 10 + ((*t)[1] - '0');
  }
  return u;
}

}  // namespace

int32_t ScriptedModel::script_token() const {
  const int32_t start = ids_->start_id(), end = ids_->end_id(), screen = ids_->vocabulary().id("<SCREEN>");
  // the last screen event, its end, and what follows it
  size_t s = ctx_.size();
  for (size_t i = ctx_.size(); i-- > 1;)
    if (ctx_[i] == screen && ctx_[i - 1] == start) {
      s = i - 1;
      break;
    }
  const std::vector<int32_t> stop = {start, screen};
  size_t partial_begin = 0, complete = 0;
  int64_t key = -1;
  if (s < ctx_.size()) {
    key = units_at(ctx_, s, ids_->vocabulary()) * data::kTimestampUnitNs;
    size_t i = s;
    while (i < ctx_.size() && ctx_[i] != end) ++i;  // the screen's own <EVENT_END>
    partial_begin = i + 1;
    for (size_t j = i + 1; j < ctx_.size(); ++j)
      if (ctx_[j] == end) ++complete, partial_begin = j + 1;
  } else {
    for (size_t j = 0; j < ctx_.size(); ++j)
      if (ctx_[j] == end) partial_begin = j + 1;
  }
  const size_t partial = ctx_.size() - std::min(partial_begin, ctx_.size());
  const std::vector<int32_t>* seq = &stop;
  if (auto it = script_.find(key); it != script_.end() && complete < it->second.size()) seq = &it->second[complete];
  if (partial < seq->size()) return (*seq)[partial];
  return end;
}

int32_t ScriptedModel::hash_token() const {
  const int32_t start = ids_->start_id(), end = ids_->end_id(), screen = ids_->vocabulary().id("<SCREEN>");
  size_t partial_begin = 0, last_start = ctx_.size();
  for (size_t j = 0; j < ctx_.size(); ++j) {
    if (ctx_[j] == end) partial_begin = j + 1;
  }
  for (size_t j = partial_begin; j-- > 0;)
    if (ctx_[j] == start) {
      last_start = j;
      break;
    }
  uint64_t h = mix(cfg_.hash_seed, cfg_.hash_positions ? first_pos_ : 0);
  size_t from = 0;
  if (cfg_.frame_policy) {
    // only the last screen event (its tokens and frame) and what follows it
    for (size_t j = partial_begin; j-- > 1;)
      if (ctx_[j] == screen && ctx_[j - 1] == start) {
        from = j - 1;
        break;
      }
    for (size_t j = from; j < partial_begin; ++j) h = mix(h, ctx_frames_[j]);
  }
  for (size_t j = from; j < partial_begin; ++j) h = mix(h, static_cast<uint64_t>(ctx_[j]));
  const size_t partial = ctx_.size() - partial_begin;
  // The last complete event's time on the screen axis (format 3 actions carry a = t - tau).
  const int64_t tau_units = cfg_.true_timestamps ? cfg_.tau_ns / data::kTimestampUnitNs : 0;
  int64_t u = last_start < ctx_.size() ? units_at(ctx_, last_start, ids_->vocabulary()) : 0;
  if (u < 0) u = 0;
  if (last_start + 1 < ctx_.size() && ctx_[last_start + 1] != screen) u += tau_units;
  const uint64_t r = h % 100;
  std::vector<int32_t> seq;
  const int64_t step = static_cast<int64_t>((h >> 20) % 4);        // 0..3 x 10 ms later
  const int64_t eff = u + step + ((h >> 30) % 23 == 0 ? 997 : 0);  // rarely a step back
  const int64_t ts = (((eff - tau_units) % 1000 + 1000) % 1000) * data::kTimestampUnitNs;
  auto sd = [&](int shift, int range) { return static_cast<int32_t>((h >> shift) % (2 * range + 1)) - range; };
  if (r < 22) {
    seq = {start, screen};
  } else if (r < 26) {
    seq = {start, ids_->vocabulary().id("<MOUSE>"), ids_->vocabulary().id("<VK_3>"), end};  // undecodable
  } else if (r < 66) {
    seq = ids_->encode(data::Event::mouse(ts, sd(8, 60), sd(16, 40)));
  } else if (r < 74) {
    seq = ids_->encode(data::Event::mouse(ts, 0, 0, (h >> 40) & 1 ? 0x1 : 0x2));
  } else if (r < 78) {
    seq = ids_->encode(data::Event::mouse(ts, sd(8, 5), 0, 0x400, sd(44, 3) * 120));
  } else {
    seq = ids_->encode(data::Event::keyboard(ts, 65 + static_cast<uint32_t>((h >> 36) % 4),
                                             (h >> 42) & 1 ? data::KeyAction::Release : data::KeyAction::Press));
  }
  if (partial < seq.size()) return seq[partial];
  return end;
}

}  // namespace d2e::idm
