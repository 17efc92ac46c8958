#include "idm/labeler.hpp"

#include "data/errors.hpp"
#include "data/owa_events.hpp"
#include "media/video_reader.hpp"
#include "owa/media_ref.hpp"
#include "owa/reader.hpp"
#include "owa/writer.hpp"
#include "util/error.hpp"

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <mutex>
#include <numeric>
#include <stdexcept>
#include <thread>

namespace fs = std::filesystem;

namespace d2e::idm {

const char* to_string(CacheMode m) {
  switch (m) {
    case CacheMode::Exact: return "exact";
    case CacheMode::Fast: return "fast";
    case CacheMode::Chunked: return "chunked";
    case CacheMode::Recompute: return "recompute";
  }
  return "?";
}

CacheMode parse_cache_mode(const std::string& s) {
  if (s == "exact") return CacheMode::Exact;
  if (s == "fast") return CacheMode::Fast;
  if (s == "chunked") return CacheMode::Chunked;
  if (s == "recompute") return CacheMode::Recompute;
  throw std::invalid_argument("unknown cache mode '" + s + "' (exact, fast, chunked, recompute)");
}

// ---------------------------------------------------------------------------------------------
// Inputs

namespace {

// Frames of (uri, pts) requests, decoded in batches with playback semantics, resized to size x size.
class BatchedFrames : public FrameSource {
 public:
  BatchedFrames(std::vector<std::string> uris, std::vector<ScreenInput> screens, int size)
      : uris_(std::move(uris)), screens_(std::move(screens)), size_(size) {}
  std::vector<uint8_t> next_frame(size_t i) override {
    if (i < base_ || i >= base_ + batch_.size()) load(i);
    return std::move(batch_[i - base_]);
  }
  size_t failed() const override { return failed_; }
  std::unique_ptr<FrameSource> clone() const override {
    return std::make_unique<BatchedFrames>(uris_, screens_, size_);
  }

 private:
  std::vector<std::string> uris_;
  std::vector<ScreenInput> screens_;
  int size_;
  std::map<uint32_t, std::unique_ptr<media::VideoReader>> readers_;
  std::vector<std::vector<uint8_t>> batch_;
  size_t base_ = 0, failed_ = 0;

  void load(size_t i) {
    constexpr size_t kBatch = 32;
    base_ = i;
    batch_.clear();
    const uint32_t uri = screens_[i].uri_index;
    std::vector<int64_t> pts;
    for (size_t k = i; k < screens_.size() && k < i + kBatch && screens_[k].uri_index == uri; ++k)
      pts.push_back(screens_[k].pts_ns);
    const size_t bytes = static_cast<size_t>(size_) * size_ * 3;
    media::VideoReader* reader = nullptr;
    std::string open_error;
    try {
      auto& r = readers_[uri];
      if (!r) r = std::make_unique<media::VideoReader>(uris_[uri]);
      reader = r.get();
    } catch (const std::exception& e) {
      open_error = e.what();
    }
    if (!reader) {
      for (size_t k = 0; k < pts.size(); ++k) batch_.emplace_back(bytes, 0);
      failed_ += pts.size();
      std::fprintf(stderr, "warning: %s: %zu frames black (%s)\n", uris_[uri].c_str(), pts.size(), open_error.c_str());
      return;
    }
    auto res = reader->try_frames_at(pts, {media::PixelFormat::RGB24, size_, size_});
    for (auto& r : res) {
      if (r.ok() && r.image->data.size() == bytes) {
        batch_.emplace_back(r.image->data.begin(), r.image->data.end());
      } else {
        if (failed_ < 5) std::fprintf(stderr, "warning: frame black: %s\n", r.error.c_str());
        ++failed_;
        batch_.emplace_back(bytes, 0);
      }
    }
  }
};

int64_t step_ns(double hz) { return static_cast<int64_t>(std::llround(1e9 / hz)); }

bool is_mcap_file(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  char magic[8] = {};
  f.read(magic, 8);
  return f.gcount() == 8 && std::string_view(magic + 1, 4) == "MCAP";
}

}  // namespace

LabelInput open_video_input(const std::string& path, int image_size, const LabelConfig& cfg) {
  if (!fs::is_regular_file(path)) throw d2e::Error("no such file", path);
  LabelInput in;
  in.path = path;
  in.uris.push_back(fs::absolute(path).lexically_normal().string());
  media::VideoInfo info;
  try {
    media::VideoReader r(path);
    info = r.info();
  } catch (const std::exception& e) {
    throw d2e::Error(std::string("cannot read as a video: ") + e.what(), path);
  }
  if (info.end_ns == INT64_MAX || info.end_ns <= info.begin_ns)
    throw d2e::Error("the video has no duration (empty or unseekable stream)", path);
  double duration = static_cast<double>(info.end_ns - info.begin_ns) / 1e9;
  if (cfg.max_duration_s > 0) duration = std::min(duration, cfg.max_duration_s);
  const int64_t n = static_cast<int64_t>(std::floor(duration * cfg.screen_hz));
  const int64_t step = step_ns(cfg.screen_hz);
  for (int64_t i = cfg.reference_compat ? 1 : 0; i < n; ++i) {
    ScreenInput s;
    s.timestamp_ns = i * step;
    s.pts_ns = info.begin_ns + i * step;
    in.screens.push_back(s);
  }
  if (in.screens.size() < 2)
    throw d2e::Error(
        fmt::format("too short to label ({:.3f} s: {} frame(s) at {} Hz)", duration, in.screens.size(), cfg.screen_hz),
        path);
  in.duration_s = static_cast<double>(in.screens.size()) / cfg.screen_hz;
  in.frames = std::make_unique<BatchedFrames>(in.uris, in.screens, image_size);
  return in;
}

LabelInput open_mcap_input(const std::string& path, int image_size, const LabelConfig& cfg) {
  LabelInput in;
  in.path = path;
  std::map<std::string, uint32_t> uri_index;
  try {
    owa::Reader r(path);
    const std::string base = owa::media_base_dir(path);
    auto cur = r.messages(owa::ReadFilter::only({"screen"}));
    owa::McapMessage m;
    // Stage 1's drop rule (training saw the same spacing); the reference's exact 1/hz with reference_compat.
    const int64_t step = cfg.reference_compat ? step_ns(cfg.screen_hz) : data::screen_min_gap_ns(cfg.screen_hz);
    bool have_last = cfg.reference_compat;  // the reference's resampler starts at "last = 0"
    int64_t last = 0;
    while (cur.next(m)) {
      auto sc = m.as<owa::ScreenCaptured>();
      const int64_t ts = static_cast<int64_t>(m.log_time);
      if (have_last && ts - last < step) continue;
      if (!sc.media_ref || !sc.media_ref->pts_ns)
        throw d2e::Error(fmt::format("screen at log_time {} is not a video frame (no media_ref.pts_ns)", m.log_time),
                         path);
      auto ref = sc.media_ref->resolved(base);
      auto local = ref.local_path();
      if (local.empty())
        throw d2e::Error(
            fmt::format("screen at log_time {}: media uri '{}' is not a local video", m.log_time, sc.media_ref->uri),
            path);
      auto abs = fs::absolute(local).lexically_normal().string();
      auto it = uri_index.find(abs);
      if (it == uri_index.end()) {
        it = uri_index.emplace(abs, static_cast<uint32_t>(in.uris.size())).first;
        in.uris.push_back(abs);
      }
      in.screens.push_back({ts, *ref.pts_ns, it->second});
      have_last = true, last = ts;
      if (cfg.max_duration_s > 0 &&
          static_cast<double>(ts - in.screens.front().timestamp_ns) / 1e9 >= cfg.max_duration_s) {
        in.screens.pop_back();
        break;
      }
    }
  } catch (const owa::Error& e) {  // named after the file unless the message already says it
    std::string w = e.what();
    if (w.find(path) == std::string::npos) throw d2e::Error(w, path);
    throw;
  } catch (const mcap::Error& e) {
    std::string w = e.what();
    if (w.find(path) == std::string::npos) throw d2e::Error(w, path);
    throw;
  }
  if (in.screens.empty()) throw d2e::Error("no 'screen' messages (nothing to label)", path);
  if (in.screens.size() < 2) throw d2e::Error("only one screen frame (nothing to label)", path);
  in.duration_s = static_cast<double>(in.screens.back().timestamp_ns - in.screens.front().timestamp_ns) / 1e9 +
                  1.0 / cfg.screen_hz;
  in.frames = std::make_unique<BatchedFrames>(in.uris, in.screens, image_size);
  return in;
}

LabelInput open_input(const std::string& path, int image_size, const LabelConfig& cfg) {
  if (!fs::is_regular_file(path)) throw d2e::Error("no such file", path);
  if (is_mcap_file(path)) return open_mcap_input(path, image_size, cfg);
  return open_video_input(path, image_size, cfg);
}

// ---------------------------------------------------------------------------------------------
// Prefix

PrefixInput load_prefix(const std::string& mcap_path, InferenceModel& model, const data::FactorizedIds& ids,
                        size_t tokens) {
  data::Stage1Config s1;
  s1.intervals = data::IntervalMode::All;
  s1.on_bad = data::BadEventPolicy::Skip;
  auto res = data::convert_recording(mcap_path, mcap_path, s1);
  auto& ev = res.episode.events;
  const int64_t tau = model.tau_ns();
  std::vector<size_t> order(ev.size());
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(), [&](size_t a, size_t b) {
    return ev[a].timestamp_ns + (ev[a].is_action() ? tau : 0) < ev[b].timestamp_ns + (ev[b].is_action() ? tau : 0);
  });
  PrefixInput p;
  size_t used = 0;
  const std::string base = owa::media_base_dir(mcap_path);
  std::map<uint32_t, std::unique_ptr<media::VideoReader>> readers;
  const int size = model.image_size();
  bool seen_screen = false;
  for (size_t idx : order) {
    data::Event e = ev[idx];
    if (!seen_screen && e.is_action()) continue;  // start at a frame
    if (data::FactorizedEncoder::check(e) != data::EncodeProblem::None) continue;
    const size_t n = ids.token_count(e);
    if (used + n > tokens) break;
    if (e.kind == data::EventKind::Screen) {
      seen_screen = true;
      auto& r = readers[e.uri_index];
      const auto uri = owa::MediaRef{res.episode.uris[e.uri_index], {}}.resolved(base).local_path();
      if (!r) r = std::make_unique<media::VideoReader>(uri);
      auto img = r->frame_at(e.pts_ns, {media::PixelFormat::RGB24, size, size});
      p.frames.emplace_back(img.data.begin(), img.data.end());
    } else if (!model.true_timestamps()) {
      e.timestamp_ns += tau;  // format 2: the tokens carry a + tau
    }
    used += n;
    p.events.push_back(e);
  }
  if (p.frames.empty()) throw d2e::Error("the prefix has no screen frames", mcap_path);
  return p;
}

// ---------------------------------------------------------------------------------------------
// Consistency checks

ConsistencyReport check_consistency(std::vector<data::Event>& actions, int64_t end_ns) {
  ConsistencyReport rep;
  std::vector<data::Event> out;
  out.reserve(actions.size());
  std::map<uint32_t, bool> down;  // vk -> held
  uint32_t buttons = 0;  // held mouse buttons as DOWN bits (LEFT 0x1, RIGHT 0x4, MIDDLE 0x10, X1 0x40, X2 0x100)
  for (auto e : actions) {
    if (e.kind == data::EventKind::Keyboard) {
      if (e.vk == 0 || e.vk >= 255) {
        ++rep.bad_vk;
        continue;
      }
      if (e.action == data::KeyAction::Press) {
        down[e.vk] = true;
      } else {
        if (!down[e.vk]) {
          ++rep.release_without_press;
          continue;
        }
        down[e.vk] = false;
      }
      out.push_back(e);
    } else if (e.kind == data::EventKind::MouseRaw) {
      const bool had_flags = e.button_flags != 0 || e.button_data != 0;
      const bool wheel_flag = e.button_flags & 0xC00;
      if ((e.button_data != 0) != wheel_flag) {
        ++rep.scroll_fixed;
        if (wheel_flag) e.button_flags &= ~0xC00u;
        else e.button_data = 0;
      } else if ((e.button_flags & 0xC00) == 0xC00) {
        ++rep.scroll_fixed;  // both wheels with one delta: keep the vertical one
        e.button_flags &= ~0x800u;
      }
      for (uint32_t downbit = 0x1; downbit <= 0x100; downbit <<= 2) {
        const uint32_t upbit = downbit << 1;
        const bool d = e.button_flags & downbit, u = e.button_flags & upbit;
        if (d && u) continue;  // a click inside one report
        if (d) buttons |= downbit;
        if (u) {
          if (!(buttons & downbit)) {
            ++rep.button_up_without_down;
            e.button_flags &= ~upbit;
          } else {
            buttons &= ~downbit;
          }
        }
      }
      if (e.button_flags == 0 && e.button_data == 0 && e.dx == 0 && e.dy == 0 && had_flags) {
        ++rep.emptied_dropped;  // nothing left of an event whose only content was removed
        continue;
      }
      out.push_back(e);
    } else {
      out.push_back(e);
    }
  }
  for (auto& [vk, held] : down)
    if (held) {
      ++rep.keys_never_released;
      out.push_back(data::Event::keyboard(end_ns, vk, data::KeyAction::Release));
    }
  for (uint32_t downbit = 0x1; downbit <= 0x100; downbit <<= 2)
    if (buttons & downbit) {
      ++rep.buttons_never_released;
      out.push_back(data::Event::mouse(end_ns, 0, 0, downbit << 1));
    }
  actions = std::move(out);
  return rep;
}

// ---------------------------------------------------------------------------------------------
// The loop

namespace {

data::ImageTokenConfig image_config(const data::Vocabulary& vocab, int k) {
  auto c = data::ImageTokenConfig::internvl3();
  c.length = k;
  int32_t id;
  if (!vocab.find(c.prefix, id)) c.prefix.clear();
  if (!vocab.find(c.suffix, id)) c.suffix.clear();
  if (!vocab.find(c.token, id)) throw std::runtime_error("the model's vocabulary has no " + c.token + " token");
  return c;
}

}  // namespace

Labeler::Labeler(InferenceModel& model, LabelConfig config) : model_(model), cfg_(std::move(config)) {
  std::ifstream f(model.vocab_path());
  if (!f) throw d2e::Error("cannot read the model's vocabulary", model.vocab_path().string());
  data::Vocabulary vocab;
  try {
    vocab = data::Vocabulary::from_json(nlohmann::json::parse(f));
  } catch (const std::exception& e) {
    throw d2e::Error(e.what(), model.vocab_path().string());
  }
  if (vocab.size_after_expansion() > model.vocab_size())
    throw std::runtime_error(fmt::format("model/config mismatch: {} needs {} token ids but the model has {} logits",
                                         model.vocab_path().string(), vocab.size_after_expansion(),
                                         model.vocab_size()));
  if (model.image_tokens() <= 0 || model.image_size() <= 0)
    throw std::runtime_error("model/config mismatch: image_tokens and image_size must be positive");
  data::FactorizedEncoder enc(image_config(vocab, model.image_tokens()));
  ids_ = std::make_unique<data::FactorizedIds>(enc, vocab);
  tau_ = cfg_.tau_ns.value_or(model.tau_ns());
  add_tau_back_ = model.true_timestamps();
  blind_ = model.blind_mouse_history();
  if (cfg_.reference_compat) cfg_.max_new_tokens = 20;
  if (cfg_.max_new_tokens < 1) throw std::invalid_argument("max_new_tokens must be positive");
  rng_.seed(cfg_.decoding.seed);
  constrained_ = cfg_.constrained && !cfg_.reference_compat;
  check_label_config(cfg_);
  if (cfg_.max_context_tokens == 0)  // the window training used (a longer one is out of distribution)
    cfg_.max_context_tokens = !cfg_.reference_compat && model.training_seq_len() > 0 ? model.training_seq_len() : 2048;
  const auto& v = ids_->vocabulary();
  g_.start = v.id("<EVENT_START>"), g_.end = v.id("<EVENT_END>"), g_.kbd = v.id("<KEYBOARD>");
  g_.mouse = v.id("<MOUSE>"), g_.screen = v.id("<SCREEN>"), g_.press = v.id("<press>"), g_.release = v.id("<release>");
  g_.plus = v.id("<SIGN_PLUS>"), g_.minus = v.id("<SIGN_MINUS>");
  for (int i = 0; i < 10; ++i) g_.digit[i] = v.id(fmt::format("<{}>", i));
  for (int i = 0; i < 16; ++i) g_.mb[i] = v.id(fmt::format("<MB_{}>", i));
  for (int i = 0; i < 256; ++i) g_.vk[i] = v.id(fmt::format("<VK_{}>", i));
}

void check_label_config(const LabelConfig& c) {
  if (c.mean_mouse_deltas &&
      (!c.constrained || c.reference_compat || c.decoding.temperature > 0 || c.mode == CacheMode::Recompute))
    throw std::invalid_argument(
        "--mouse-deltas mean needs constrained greedy decoding (no --unconstrained, --reference-compat or "
        "--temperature) and a cached --mode (not recompute)");
  if (c.key_bias != 0 && (!c.constrained || c.reference_compat || c.decoding.temperature > 0))
    throw std::invalid_argument(
        "--key-bias needs constrained greedy decoding (no --unconstrained, --reference-compat or --temperature)");
  if (!std::isfinite(c.key_bias)) throw std::invalid_argument("--key-bias must be a finite number of logits");
}

bool Labeler::blind_at(const std::vector<int32_t>& event_tokens, size_t i) const {
  return blind_ && i >= data::kMouseDeltaBegin && i < data::kMouseDeltaEnd && event_tokens.size() > 1 &&
         event_tokens[1] == g_.mouse;
}

std::vector<int32_t> Labeler::blinded(std::vector<int32_t> t) const {
  for (size_t i = 0; i < t.size(); ++i)
    if (blind_at(t, i)) t[i] = ids_->vocabulary().pad_id();
  return t;
}

// The factorized grammar (data/factorized.hpp), position by position:
//   0 <EVENT_START>  1 <KEYBOARD>|<MOUSE>|<SCREEN>  2..4 timestamp digits (hundreds first)
//   keyboard  5 <VK_n>  6 <press>|<release>  7 <EVENT_END>
//   mouse     5 sign  6 0|1  7..9 digits  10 sign  11 0|1  12..14 digits  15..17 <MB_h>
//             18 <EVENT_END>|sign  19 digit (scroll)  20 <EVENT_END>
void Labeler::allowed_next(const std::vector<int32_t>& gen, const std::vector<bool>& valid_time,
                           std::vector<int32_t>& out) const {
  out.clear();
  const size_t pos = gen.size();
  auto digits = [&](int from, int to) {
    for (int d = from; d <= to; ++d) out.push_back(g_.digit[d]);
  };
  auto digit_of = [&](int32_t id) {
    for (int d = 0; d < 10; ++d)
      if (g_.digit[d] == id) return d;
    return -1;
  };
  if (pos == 0) {
    out.push_back(g_.start);
    return;
  }
  if (pos == 1) {
    out = {g_.kbd, g_.mouse, g_.screen};
    return;
  }
  if (pos <= 4) {  // timestamp: the digits that still lead to a value inside the gap
    int prefix = 0;
    for (size_t i = 2; i < pos; ++i) prefix = prefix * 10 + digit_of(gen[i]);
    const int span = pos == 2 ? 100 : pos == 3 ? 10 : 1;
    const int base = prefix * span * 10;
    for (int d = 0; d < 10; ++d) {
      bool any = false;
      for (int k = 0; k < span && !any; ++k) any = valid_time[static_cast<size_t>(base + d * span + k)];
      if (any) out.push_back(g_.digit[d]);
    }
    return;
  }
  if (gen[1] == g_.kbd) {
    if (pos == 5) out.assign(std::begin(g_.vk), std::end(g_.vk));
    else if (pos == 6) out = {g_.press, g_.release};
    else out.push_back(g_.end);
    return;
  }
  // mouse
  if (pos == 5 || pos == 10) out = {g_.plus, g_.minus};
  else if (pos == 6 || pos == 11) digits(0, 1);
  else if (pos <= 14) digits(0, 9);
  else if (pos <= 17) out.assign(std::begin(g_.mb), std::end(g_.mb));
  else if (pos == 18) out = {g_.end, g_.plus, g_.minus};
  else if (pos == 19) digits(0, 9);
  else out.push_back(g_.end);
}

int32_t Labeler::pick_among(const std::vector<float>& logits, const std::vector<int32_t>& allowed) {
  if (allowed.size() == 1) return allowed[0];
  if (cfg_.decoding.temperature <= 0) {
    int32_t best = allowed[0];
    for (int32_t id : allowed)
      if (logits[static_cast<size_t>(id)] > logits[static_cast<size_t>(best)]) best = id;
    return best;
  }
  std::vector<float> masked(logits.size(), -std::numeric_limits<float>::infinity());
  for (int32_t id : allowed) masked[static_cast<size_t>(id)] = logits[static_cast<size_t>(id)];
  return pick(masked);
}

std::vector<std::shared_ptr<const FrameFeatures>> Labeler::window_frames() const {
  std::vector<std::shared_ptr<const FrameFeatures>> f;
  for (auto& e : window_)
    if (e.frame) f.push_back(e.frame);
  return f;
}

std::vector<int32_t> Labeler::window_token_list() const {
  std::vector<int32_t> t;
  t.reserve(window_tokens_);
  for (auto& e : window_) t.insert(t.end(), e.tokens.begin(), e.tokens.end());
  return t;
}

int32_t Labeler::pick(const std::vector<float>& logits) {
  if (logits.empty()) throw std::runtime_error("the model returned no logits");
  if (cfg_.decoding.temperature <= 0)
    return static_cast<int32_t>(std::max_element(logits.begin(), logits.end()) - logits.begin());
  const double t = cfg_.decoding.temperature;
  const float mx = *std::max_element(logits.begin(), logits.end());
  std::vector<std::pair<double, int32_t>> p(logits.size());
  double sum = 0;
  for (size_t i = 0; i < logits.size(); ++i) {
    p[i] = {std::exp((static_cast<double>(logits[i]) - mx) / t), static_cast<int32_t>(i)};
    sum += p[i].first;
  }
  std::stable_sort(p.begin(), p.end(), [](auto& a, auto& b) { return a.first > b.first; });
  size_t keep = p.size();
  if (cfg_.decoding.top_p < 1.0) {
    double acc = 0;
    for (size_t i = 0; i < p.size(); ++i) {
      acc += p[i].first / sum;
      if (acc >= cfg_.decoding.top_p) {
        keep = i + 1;
        break;
      }
    }
  }
  double total = 0;
  for (size_t i = 0; i < keep; ++i) total += p[i].first;
  double u = std::uniform_real_distribution<double>(0, total)(rng_);
  for (size_t i = 0; i < keep; ++i) {
    u -= p[i].first;
    if (u <= 0) return p[i].second;
  }
  return p[keep - 1].second;
}

LabelOutput Labeler::run(LabelInput& input, const PrefixInput* prefix, const LabelHooks& hooks) {
  const auto t0 = std::chrono::steady_clock::now();
  std::function<void(size_t)> on_screen;
  if (hooks.on_screen) on_screen = [&](size_t i) { hooks.on_screen(i, input.screens.size()); };
  auto r = run_range(input, *input.frames, 0, 0, input.screens.size(), prefix, on_screen, hooks.trace_tokens);
  LabelOutput out;
  out.tau_ns = tau_;
  out.screens = std::move(r.screens);
  out.gap_tokens = std::move(r.gap_tokens);
  out.gap_type_probs = std::move(r.gap_type_probs);
  out.stats = r.stats;
  auto& actions = r.actions;
  std::stable_sort(actions.begin(), actions.end(), [](auto& a, auto& b) { return a.timestamp_ns < b.timestamp_ns; });
  out.checks = check_consistency(actions, out.screens.empty() ? 0 : out.screens.back().timestamp_ns);
  out.actions = std::move(actions);
  out.stats.frames_failed = input.frames->failed();
  out.stats.media_s = input.duration_s;
  out.stats.wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return out;
}

Labeler::RangeOutput Labeler::run_range(const LabelInput& input, FrameSource& frames, size_t first, size_t keep_from,
                                        size_t end, const PrefixInput* prefix,
                                        const std::function<void(size_t)>& on_screen, bool trace_tokens) {
  if (first > keep_from || keep_from > end || end > input.screens.size())
    throw std::invalid_argument(fmt::format("bad screen range [{}, {}) keeping from {} of {} screens", first, end,
                                            keep_from, input.screens.size()));
  RangeOutput out;
  auto& st = out.stats;
  stats_ = &st;
  window_.clear();
  window_tokens_ = model_len_ = model_positions_ = 0;
  model_synced_ = false;
  std::optional<std::vector<float>> logits;  // after the model's context, when it equals the window
  const bool recompute = cfg_.mode == CacheMode::Recompute;
  const size_t max_pos = model_.max_positions();

  auto prefill = [&] {
    auto toks = window_token_list();
    auto fr = window_frames();
    logits = model_.prefill(toks, fr);
    ++st.prefills, st.prefill_tokens += toks.size();
    model_len_ = model_positions_ = toks.size();
    model_synced_ = true;
  };
  auto model_append = [&](std::span<const int32_t> toks, std::span<const std::shared_ptr<const FrameFeatures>> fr) {
    logits = model_.append(toks, fr);
    st.appended_tokens += toks.size();
    model_len_ += toks.size(), model_positions_ += toks.size();
  };
  auto truncate_to = [&](size_t n) {
    model_.truncate(n);
    model_positions_ -= model_len_ - n;
    model_len_ = n;
  };
  // Mouse deltas by their mean (LabelConfig::mean_mouse_deltas), shared by mean_delta and blind_deltas:
  // p(<SIGN_PLUS>) against <SIGN_MINUS> from a sign's logits;
  auto p_plus_of = [&](const float* l) {
    return 1.0 / (1.0 + std::exp(static_cast<double>(l[g_.minus]) - static_cast<double>(l[g_.plus])));
  };
  // the expected value of the k-th digit of a magnitude (thousands first: 0 or 1, as |v| <= data::kMaxMouseDelta),
  // times its place, and the likeliest digit;
  auto digit_mean = [&](const float* l, int k, int& best) {
    static constexpr double kPlace[4] = {1000, 100, 10, 1};
    const int n = k == 0 ? 2 : 10;
    double mx = -std::numeric_limits<double>::infinity(), sum = 0, mean = 0;
    best = 0;
    for (int d = 0; d < n; ++d) {
      const double x = l[g_.digit[d]];
      if (x > mx) mx = x, best = d;
    }
    for (int d = 0; d < n; ++d) {
      const double e = std::exp(static_cast<double>(l[g_.digit[d]]) - mx);
      sum += e, mean += d * e;
    }
    return kPlace[k] * mean / sum;
  };
  // the axis's five tokens (sign, four digits) of v rounded, appended to g.
  auto append_axis = [&](std::vector<int32_t>& g, double v) {
    const int32_t iv = std::clamp(static_cast<int32_t>(std::lround(v)), -data::kMaxMouseDelta, data::kMaxMouseDelta);
    const int32_t a = std::abs(iv);
    const int32_t toks[5] = {iv < 0 ? g_.minus : g_.plus, g_.digit[a / 1000], g_.digit[a / 100 % 10],
                             g_.digit[a / 10 % 10], g_.digit[a % 10]};
    g.insert(g.end(), std::begin(toks), std::end(toks));
    ++stats_->mean_deltas;
  };
  // LabelConfig::mean_mouse_deltas: `gen` ends before a mouse axis's sign and `logits` are the sign's. Appends the
  // axis's five tokens (sign, four digits) of the rounded mean to gen and leaves the model holding them (<pad> for a
  // blind model), with `logits` after the last.
  auto mean_delta = [&](std::vector<int32_t>& g) {
    const size_t base = model_len_;
    const int32_t pad = ids_->vocabulary().pad_id();
    const double p_plus = p_plus_of(logits->data());
    // E[|v|] after feeding `sign`: each digit's expected value, the greedy digit fed for the next
    auto magnitude = [&](int32_t sign) {
      model_append(std::span<const int32_t>(&sign, 1), {});
      double mag = 0;
      for (int k = 0; k < 4; ++k) {
        int best = 0;
        mag += digit_mean(logits->data(), k, best);
        if (k < 3) {
          const int32_t fed = blind_ ? pad : g_.digit[best];
          model_append(std::span<const int32_t>(&fed, 1), {});
        }
      }
      return mag;
    };
    double v;
    if (blind_) {
      v = (2 * p_plus - 1) * magnitude(pad);  // the model reads <pad> for either sign: one pass
    } else {
      const double plus = magnitude(g_.plus);
      truncate_to(base);
      const double minus = magnitude(g_.minus);
      truncate_to(base);
      v = p_plus * plus - (1 - p_plus) * minus;
    }
    append_axis(g, v);
    if (blind_) {
      model_append(std::span<const int32_t>(&pad, 1), {});  // the fifth <pad>
    } else {
      model_append(std::span<const int32_t>(g.data() + g.size() - 5, 5), {});
    }
  };
  // LabelConfig::batch_blind_deltas: `gen` ends before a mouse event's deltas and `logits` are x's sign's. A blind
  // model reads <pad> at all ten delta positions whatever is chosen there, so the ten are fed in one call and each
  // position's token is chosen from the logits before it: greedy among the grammar's tokens, or each axis's rounded
  // mean (as mean_delta). Appends the ten tokens to gen; `logits` are then the first button nibble's.
  auto blind_deltas = [&](std::vector<int32_t>& g, const std::vector<bool>& valid_time, std::vector<int32_t>& allowed) {
    constexpr size_t n = data::kMouseDeltaEnd - data::kMouseDeltaBegin;
    const std::vector<int32_t> pads(n, ids_->vocabulary().pad_id());
    const std::vector<float> first = std::move(*logits);
    logits.reset();
    const size_t V = first.size();
    const auto rows = model_.append_each(pads);
    if (rows.size() != n * V)
      throw std::runtime_error(fmt::format("the model returned {} logits for {} tokens of {} ids", rows.size(), n, V));
    st.appended_tokens += n;
    model_len_ += n, model_positions_ += n;
    // the logits that choose the token at event position p
    auto row = [&](size_t p) {
      return p == data::kMouseDeltaBegin ? first.data() : rows.data() + (p - data::kMouseDeltaBegin - 1) * V;
    };
    if (cfg_.mean_mouse_deltas) {
      for (size_t axis = 0; axis < 2; ++axis) {
        const size_t base = data::kMouseDeltaBegin + axis * data::kMouseAxisTokens;
        double mag = 0;
        for (int k = 0, best = 0; k < 4; ++k) mag += digit_mean(row(base + 1 + static_cast<size_t>(k)), k, best);
        append_axis(g, (2 * p_plus_of(row(base)) - 1) * mag);
      }
    } else {
      for (size_t p = data::kMouseDeltaBegin; p < data::kMouseDeltaEnd; ++p) {
        allowed_next(g, valid_time, allowed);
        const float* l = row(p);
        int32_t best = allowed.at(0);
        for (int32_t id : allowed)
          if (l[id] > l[best]) best = id;
        g.push_back(best);
      }
    }
    logits.emplace(rows.end() - static_cast<std::ptrdiff_t>(V), rows.end());
  };
  // Adds an event to the window (the model already holds its first `held` tokens right after the
  // window), then trims FIFO.
  auto commit = [&](WindowEvent ev, size_t held) {
    const size_t total = window_tokens_ + ev.tokens.size();
    size_t drop_events = 0, drop_tokens = 0;
    if (total > cfg_.max_context_tokens) {
      size_t target = cfg_.max_context_tokens;
      if (cfg_.mode == CacheMode::Chunked) target -= std::min(cfg_.trim_chunk, target);
      while (total - drop_tokens > target && drop_events < window_.size()) {
        drop_tokens += window_[drop_events].tokens.size();
        ++drop_events;
      }
    }
    if (recompute) {
      model_synced_ = false;
    } else if (model_synced_) {
      if (drop_events > 0) {
        if (cfg_.mode == CacheMode::Fast) {
          try {
            model_.evict_front(drop_tokens);
            ++st.evictions;
            model_len_ -= drop_tokens;
          } catch (const std::exception&) {
            model_synced_ = false;  // not supported: prefill instead
          }
        } else {
          model_synced_ = false;
        }
      }
      if (model_synced_ && max_pos > 0 &&
          model_positions_ + (ev.tokens.size() - held) + static_cast<size_t>(cfg_.max_new_tokens) + 1 > max_pos)
        model_synced_ = false;
      if (model_synced_) {
        std::span<const int32_t> rest(ev.tokens.data() + held, ev.tokens.size() - held);
        std::vector<std::shared_ptr<const FrameFeatures>> fr;
        if (ev.frame && held == 0) fr.push_back(ev.frame);
        model_append(rest, fr);
      }
    }
    window_.erase(window_.begin(), window_.begin() + static_cast<std::ptrdiff_t>(drop_events));
    window_tokens_ = total - drop_tokens;
    window_.push_back(std::move(ev));
    if (!model_synced_) logits.reset();
  };

  const int32_t end_id = ids_->end_id(), img_id = ids_->image_token_id();
  const int32_t screen_id = ids_->vocabulary().id("<SCREEN>");

  // Few-shot prefix: fed as input events, re-timed to end one frame before the first screen.
  if (prefix && !prefix->events.empty() && first < end) {
    model_.reset_frame_history();
    int64_t last_screen = 0;
    for (auto& e : prefix->events)
      if (e.kind == data::EventKind::Screen) last_screen = e.timestamp_ns;
    const int64_t shift = input.screens[first].timestamp_ns - step_ns(cfg_.screen_hz) - last_screen;
    size_t f = 0;
    for (auto e : prefix->events) {
      e.timestamp_ns = std::max<int64_t>(0, e.timestamp_ns + shift);
      WindowEvent w;
      w.tokens = blinded(ids_->encode(e));
      if (e.kind == data::EventKind::Screen) {
        w.frame = model_.encode_frame(prefix->frames.at(f++).data());
        ++st.frames_encoded;
      }
      commit(std::move(w), 0);
    }
  }

  model_.reset_frame_history();  // the prefix's last frame is not the previous frame of the first one labeled
  Unwrapper uw;
  auto& actions = out.actions;
  std::vector<int32_t> gen, allowed;
  std::vector<bool> valid_time(static_cast<size_t>(data::kTimestampUnits));
  for (size_t i = first; i < end; ++i) {
    const auto& sc = input.screens[i];
    const bool keep = i >= keep_from;
    auto rgb = frames.next_frame(i);
    auto feat = model_.encode_frame(rgb.data());
    ++st.frames_encoded;
    if (i > first) {
      ++st.gaps;
      size_t gap_actions = 0;
      for (;;) {
        if (cfg_.max_actions_per_gap > 0 && gap_actions >= cfg_.max_actions_per_gap) {
          ++st.stop_action_limit;
          break;
        }
        if (recompute || !model_synced_ || !logits) prefill();
        gen.clear();
        constexpr float kNan = std::numeric_limits<float>::quiet_NaN();
        std::array<float, 3> type_p{kNan, kNan, kNan};
        bool eos = false, bad_token = false;
        if (constrained_) {
          // The 3-digit timestamp values whose time falls inside the gap: after the last event (the
          // unwrapper's last), at or before the next screen.
          bool any = false;
          for (int64_t u = 0; u < data::kTimestampUnits; ++u) {
            const int64_t d = u * data::kTimestampUnitNs + (add_tau_back_ ? tau_ : 0);
            valid_time[static_cast<size_t>(u)] = uw.peek(d) <= sc.timestamp_ns;
            any = any || valid_time[static_cast<size_t>(u)];
          }
          if (!any) {  // no time left in this gap for another action
            ++st.no_time_left;
            break;
          }
        }
        for (int k = 0; k < cfg_.max_new_tokens; ++k) {
          if (blind_ && cfg_.batch_blind_deltas && constrained_ && cfg_.decoding.temperature <= 0 && gen.size() > 1 &&
              gen[1] == g_.mouse && gen.size() == data::kMouseDeltaBegin &&
              k + static_cast<int>(data::kMouseDeltaEnd - data::kMouseDeltaBegin) < cfg_.max_new_tokens) {
            blind_deltas(gen, valid_time, allowed);
            k += static_cast<int>(data::kMouseDeltaEnd - data::kMouseDeltaBegin) - 1;
            continue;
          }
          if (cfg_.mean_mouse_deltas && gen.size() > 1 && gen[1] == g_.mouse &&
              (gen.size() == data::kMouseDeltaBegin || gen.size() == data::kMouseDeltaBegin + data::kMouseAxisTokens) &&
              k + static_cast<int>(data::kMouseAxisTokens) < cfg_.max_new_tokens) {
            mean_delta(gen);
            k += static_cast<int>(data::kMouseAxisTokens) - 1;
            continue;
          }
          if (trace_tokens && keep && gen.size() == 1) {
            const auto& l = *logits;
            const float mx = *std::max_element(l.begin(), l.end());
            double z = 0;
            for (float v : l) z += std::exp(static_cast<double>(v) - mx);
            const int32_t ids[3] = {g_.kbd, g_.mouse, g_.screen};
            for (int j = 0; j < 3; ++j)
              type_p[static_cast<size_t>(j)] = static_cast<float>(
                  std::exp(static_cast<double>(l[static_cast<size_t>(ids[j])]) - mx) / z);
          }
          int32_t tok;
          if (!constrained_) {
            tok = pick(*logits);
          } else {
            allowed_next(gen, valid_time, allowed);
            if (gen.size() == 1 && cfg_.decoding.temperature <= 0) {
              // "action or <SCREEN>" on p(any action): log(e^kbd + e^mouse) against the screen's logit
              const auto& l = *logits;
              const double a = l[static_cast<size_t>(g_.kbd)] + cfg_.key_bias, m = l[static_cast<size_t>(g_.mouse)];
              const double sc_l = l[static_cast<size_t>(g_.screen)];
              const double any_action = std::max(a, m) + std::log1p(std::exp(-std::fabs(a - m)));
              if (any_action > sc_l) {
                tok = a >= m ? g_.kbd : g_.mouse;
                if (std::max(a, m) <= sc_l) ++st.action_by_mass;
              } else {
                tok = g_.screen;
              }
            } else {
              tok = pick_among(*logits, allowed);
            }
          }
          gen.push_back(tok);
          if (tok == end_id || tok == screen_id) {
            eos = true;
            break;
          }
          if (tok == img_id || tok < 0 || tok >= model_.vocab_size()) {
            bad_token = true;  // quirk 6: an image token (or an id we cannot feed back) ends the gap
            break;
          }
          if (k + 1 < cfg_.max_new_tokens) {
            // a blind model reads <pad> where a mouse delta's sign or digit was generated
            const int32_t fed_tok = blind_at(gen, gen.size() - 1) ? ids_->vocabulary().pad_id() : gen.back();
            model_append(std::span<const int32_t>(&fed_tok, 1), {});
          }
        }
        logits.reset();
        st.generated_tokens += gen.size();
        if (trace_tokens && keep) {
          out.gap_tokens.push_back(gen);
          out.gap_type_probs.push_back(type_p);
        }
        // the model now holds the window plus the generated tokens that were fed back
        const size_t fed = gen.size() - 1;  // every token but the last was fed back
        auto take_back = [&] {
          if (!recompute && model_synced_ && model_len_ > window_tokens_) {
            model_.truncate(window_tokens_);
            model_positions_ -= model_len_ - window_tokens_;
            model_len_ = window_tokens_;
          }
          logits.reset();
        };
        data::Event ev;
        bool ok = eos && !bad_token;
        if (!eos && !bad_token) ++st.stop_token_limit;
        if (ok) {
          try {
            ev = ids_->decode(gen);
            if (ev.kind == data::EventKind::Screen) ok = false;
          } catch (const data::Error&) {
            ok = false;
          }
        }
        if (!ok) {
          ++st.stop_decode;
          take_back();
          break;
        }
        const int64_t d = ev.timestamp_ns + (add_tau_back_ ? tau_ : 0);
        const int64_t t_hat = uw.peek(d);
        if (sc.timestamp_ns < t_hat) {
          ++st.stop_time;
          take_back();
          break;
        }
        uw.accept(d);
        ++gap_actions;
        data::Event out_ev = ev;
        out_ev.timestamp_ns = std::max<int64_t>(0, t_hat - tau_);
        if (keep) {
          actions.push_back(out_ev);
          ++st.actions;
        } else {
          ++st.warmup_actions;
        }
        data::Event ctx_ev = ev;
        ctx_ev.timestamp_ns = add_tau_back_ ? t_hat - tau_ : t_hat;
        WindowEvent w;
        w.tokens = blinded(ids_->encode(ctx_ev));
        size_t held = fed;
        if (blind_ ? w.tokens != blinded(gen) : w.tokens != gen) {  // against what the model was fed
          ++st.reencoded_differs;
          take_back();
          held = 0;
        } else if (held > w.tokens.size()) {
          held = w.tokens.size();
        }
        commit(std::move(w), held);
      }
    }
    uw.input(sc.timestamp_ns);
    WindowEvent w;
    w.tokens = ids_->encode(data::Event::screen(sc.timestamp_ns, sc.uri_index, sc.pts_ns));
    w.frame = std::move(feat);
    commit(std::move(w), 0);
    if (keep) {
      out.screens.push_back(data::Event::screen(sc.timestamp_ns, sc.uri_index, sc.pts_ns));
      ++st.screens;
    } else {
      ++st.warmup_screens;
    }
    if (on_screen) on_screen(i);
  }
  stats_ = nullptr;
  return out;
}

// ---------------------------------------------------------------------------------------------
// Segments

std::vector<Segment> plan_segments(const std::vector<ScreenInput>& screens, unsigned segments, int64_t warmup_ns) {
  const size_t n = screens.size();
  // every segment keeps at least 2 screens
  const size_t count = std::max<size_t>(1, std::min<size_t>(segments, n / 2));
  std::vector<Segment> plan;
  for (size_t k = 0; k < count; ++k) {
    Segment s;
    s.begin = k * n / count;
    s.end = (k + 1) * n / count;
    s.warmup_begin = s.begin;
    if (k > 0) {
      // the first screen at or after begin's time - warmup_ns, and at least one screen before begin (the
      // gap before screens[begin] is generated after screens[begin - 1])
      const int64_t from = screens[s.begin].timestamp_ns - std::max<int64_t>(0, warmup_ns);
      auto it = std::lower_bound(screens.begin(), screens.begin() + static_cast<std::ptrdiff_t>(s.begin), from,
                                 [](const ScreenInput& a, int64_t t) { return a.timestamp_ns < t; });
      s.warmup_begin = std::min(static_cast<size_t>(it - screens.begin()), s.begin - 1);
    }
    plan.push_back(s);
  }
  return plan;
}

int64_t auto_segment_overlap_ns(const data::FactorizedIds& ids, const LabelConfig& cfg) {
  const size_t per_screen = std::max<size_t>(1, ids.token_count(data::Event::screen(0, 0, 0)));
  const size_t frames = (cfg.max_context_tokens + per_screen - 1) / per_screen;
  return static_cast<int64_t>(frames) * step_ns(cfg.screen_hz);
}

int64_t segment_overlap_ns(const data::FactorizedIds& ids, const LabelConfig& cfg) {
  if (cfg.segment_overlap_s < 0) return auto_segment_overlap_ns(ids, cfg);
  return static_cast<int64_t>(std::llround(cfg.segment_overlap_s * 1e9));
}

LabelOutput label_segments(InferenceModel& model, const LabelConfig& cfg, LabelInput& input, const PrefixInput* prefix,
                           const LabelHooks& hooks) {
  if (cfg.segments <= 1) {
    Labeler lab(model, cfg);
    return lab.run(input, prefix, hooks);
  }
  const auto t0 = std::chrono::steady_clock::now();
  // the plan needs the token count of a screen event: a Labeler for segment 0 knows it
  std::vector<std::unique_ptr<InferenceModel>> sessions;
  std::vector<InferenceModel*> models = {&model};
  Labeler first_lab(model, cfg);
  const auto plan = plan_segments(input.screens, cfg.segments, segment_overlap_ns(first_lab.ids(), first_lab.config()));
  const size_t S = plan.size();
  std::vector<std::unique_ptr<FrameSource>> sources;
  std::vector<FrameSource*> frames = {input.frames.get()};
  for (size_t k = 1; k < S; ++k) {
    auto m = model.new_session();
    if (!m) throw std::runtime_error("this model cannot open concurrent sessions: label with --segments 1");
    models.push_back(m.get());
    sessions.push_back(std::move(m));
    auto f = input.frames->clone();
    if (!f) throw std::runtime_error(input.path + ": this input's frames cannot be read concurrently (--segments 1)");
    frames.push_back(f.get());
    sources.push_back(std::move(f));
  }
  // --threads, else what the model uses now (libtorch's default), else the machine's cores; restored after
  const int before = model.thread_budget();
  const int total_threads = cfg.threads > 0
                                ? cfg.threads
                                : (before > 0 ? before
                                              : std::max(1, static_cast<int>(std::thread::hardware_concurrency())));
  const int per_segment = std::max(1, total_threads / static_cast<int>(S));

  // progress: screens processed (warm-ups included), scaled to the input's screen count
  size_t work = 0;
  for (auto& p : plan) work += p.end - p.warmup_begin;
  std::mutex progress_mu;
  size_t done = 0;
  std::function<void(size_t)> on_screen;
  if (hooks.on_screen)
    on_screen = [&](size_t) {
      std::lock_guard lk(progress_mu);
      ++done;
      const size_t n = input.screens.size();
      hooks.on_screen(std::min(n, std::max<size_t>(1, done * n / work)) - 1, n);
    };

  std::vector<Labeler::RangeOutput> parts(S);
  std::vector<std::exception_ptr> errors(S);
  auto work_on = [&](size_t k) {
    try {
      models[k]->set_thread_budget(per_segment);
      LabelConfig c = cfg;
      if (k > 0) c.decoding.seed = cfg.decoding.seed ^ (0x9e3779b97f4a7c15ULL * k);  // own sampling stream
      std::optional<Labeler> own;
      Labeler* lab = &first_lab;
      if (k > 0) lab = &own.emplace(*models[k], c);
      parts[k] = lab->run_range(input, *frames[k], plan[k].warmup_begin, plan[k].begin, plan[k].end, prefix, on_screen,
                                hooks.trace_tokens);
    } catch (...) {
      errors[k] = std::current_exception();
    }
  };
  {
    std::vector<std::thread> threads;
    for (size_t k = 1; k < S; ++k) threads.emplace_back(work_on, k);
    work_on(0);
    for (auto& t : threads) t.join();
  }
  model.set_thread_budget(before > 0 ? before : total_threads);
  for (auto& e : errors)
    if (e) std::rethrow_exception(e);

  // stitch: segments are consecutive in time, so concatenation keeps the order
  LabelOutput out;
  out.tau_ns = first_lab.tau_ns();
  std::vector<data::Event> actions;
  auto& st = out.stats;
  for (auto& p : parts) {
    out.screens.insert(out.screens.end(), p.screens.begin(), p.screens.end());
    actions.insert(actions.end(), p.actions.begin(), p.actions.end());
    for (auto& g : p.gap_tokens) out.gap_tokens.push_back(std::move(g));
    out.gap_type_probs.insert(out.gap_type_probs.end(), p.gap_type_probs.begin(), p.gap_type_probs.end());
    const auto& s = p.stats;
    st.screens += s.screens, st.actions += s.actions, st.gaps += s.gaps;
    st.stop_decode += s.stop_decode, st.stop_time += s.stop_time, st.stop_token_limit += s.stop_token_limit;
    st.action_by_mass += s.action_by_mass, st.no_time_left += s.no_time_left;
    st.stop_action_limit += s.stop_action_limit, st.mean_deltas += s.mean_deltas;
    st.reencoded_differs += s.reencoded_differs, st.generated_tokens += s.generated_tokens;
    st.prefills += s.prefills, st.prefill_tokens += s.prefill_tokens, st.appended_tokens += s.appended_tokens;
    st.evictions += s.evictions, st.frames_encoded += s.frames_encoded;
    st.warmup_screens += s.warmup_screens, st.warmup_actions += s.warmup_actions;
  }
  st.segments = S;
  std::stable_sort(actions.begin(), actions.end(), [](auto& a, auto& b) { return a.timestamp_ns < b.timestamp_ns; });
  out.checks = check_consistency(actions, out.screens.empty() ? 0 : out.screens.back().timestamp_ns);
  out.actions = std::move(actions);
  for (auto* f : frames) st.frames_failed += f->failed();
  st.media_s = input.duration_s;
  st.wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return out;
}

// ---------------------------------------------------------------------------------------------
// Output

namespace {

std::string uri_for(const std::string& video, const std::string& out_path) {
  const fs::path out_dir = fs::absolute(out_path).parent_path().lexically_normal();
  const fs::path v = fs::path(video).lexically_normal();
  auto rel = v.lexically_relative(out_dir);
  if (rel.empty()) return video;
  int ups = 0;
  for (auto& part : rel)
    if (part == "..") ++ups;
  return ups <= 2 ? rel.string() : video;
}

}  // namespace

void write_label_mcap(const std::string& out_path, const LabelInput& input, const LabelOutput& out,
                      const OutputMetadata& meta) {
  const std::string tmp = out_path + ".tmp";
  if (auto dir = fs::path(out_path).parent_path(); !dir.empty()) fs::create_directories(dir);
  std::vector<std::string> uris;
  for (auto& u : input.uris) uris.push_back(uri_for(u, out_path));
  struct Item {
    int64_t ts;
    const data::Event* e;
  };
  std::vector<Item> items;
  for (auto& e : out.screens) items.push_back({e.timestamp_ns, &e});
  for (auto& e : out.actions) items.push_back({e.timestamp_ns, &e});
  std::stable_sort(items.begin(), items.end(), [](auto& a, auto& b) { return a.ts < b.ts; });
  {
    owa::Writer w(tmp);
    w.write_metadata("d2e/idm_label", meta.values);
    for (auto& it : items) {
      const auto& e = *it.e;
      const uint64_t t = static_cast<uint64_t>(std::max<int64_t>(0, e.timestamp_ns));
      switch (e.kind) {
        case data::EventKind::Screen: {
          owa::ScreenCaptured s;
          s.utc_ns = e.timestamp_ns;
          s.media_ref = owa::MediaRef{uris.at(e.uri_index), e.pts_ns};
          w.write("screen", t, s);
          break;
        }
        case data::EventKind::Keyboard: {
          owa::KeyboardEvent k;
          k.event_type = e.action == data::KeyAction::Press ? owa::KeyEventType::Press : owa::KeyEventType::Release;
          k.vk = e.vk;
          w.write("keyboard", t, k);
          break;
        }
        case data::EventKind::MouseRaw: {
          owa::RawMouseEvent m;
          m.last_x = e.dx, m.last_y = e.dy, m.us_flags = 0;
          m.button_flags = e.button_flags;
          m.button_data = static_cast<uint16_t>(static_cast<int16_t>(e.button_data));  // USHORT on disk
          w.write("mouse/raw", t, m);
          break;
        }
      }
    }
    w.close();
  }
  fs::rename(tmp, out_path);
}

}  // namespace d2e::idm
