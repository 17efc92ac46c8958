#include "data/fsl.hpp"

#include "data/fsl_dataset.hpp"
#include "data/npy.hpp"
#include "data/output_file.hpp"
#include "util/progress.hpp"

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <atomic>
#include <cstring>
#include <exception>
#include <filesystem>
#include <fstream>
#include <limits>
#include <thread>

#ifdef __SSE2__
#include <emmintrin.h>
#endif

namespace d2e::data {

using nlohmann::json;

void EpisodeStats::operator+=(const EpisodeStats& o) {
  for (int k = 0; k < kEventKinds; ++k) events[k] += o.events[k];
  for (int k = 0; k < kEncodeProblems; ++k) skipped_bad[k] += o.skipped_bad[k];
  skipped_too_long += o.skipped_too_long;
  clamped_events += o.clamped_events;
  clamped_values += o.clamped_values;
  sequences += o.sequences;
  dropped_imageless += o.dropped_imageless;
  tokens += o.tokens;
}

namespace {

inline int64_t shifted(const Event& e, int64_t tau) {
  if (!e.is_action()) return e.timestamp_ns;
  return e.timestamp_ns > std::numeric_limits<int64_t>::max() - tau ? std::numeric_limits<int64_t>::max()
                                                                    : e.timestamp_ns + tau;
}

// The events of the sequence being built, split into screens and actions with their NEP-tau
// sort keys (timestamp, + tau for actions). Emitting merges the two lists, which gives
// sorted((key, original index)) when each list is key-sorted (the normal case: input sorted by
// time); otherwise it falls back to a full sort on (key, index).
struct SequenceBuilder {
  struct Item {
    int64_t key;
    uint32_t index;
  };
  std::vector<Item> screens, actions, scratch;
  bool keys_sorted = true;
  uint32_t tokens = 0;
  std::array<uint64_t, kEventKinds> kinds{};
  uint64_t clamped_values = 0, clamped_events = 0;

  void add(const Event& e, uint32_t index, uint32_t n, int64_t tau) {
    auto& list = e.is_action() ? actions : screens;
    int64_t key = shifted(e, tau);
    if (!list.empty() && list.back().key > key) keys_sorted = false;
    list.push_back({key, index});
    tokens += n;
    ++kinds[static_cast<int>(e.kind)];
    if (e.kind == EventKind::MouseRaw) {
      int c = (e.dx < -kMaxMouseDelta || e.dx > kMaxMouseDelta) + (e.dy < -kMaxMouseDelta || e.dy > kMaxMouseDelta);
      if (c) [[unlikely]] {
        clamped_values += c;
        ++clamped_events;
      }
    }
  }
  bool empty() const { return screens.empty() && actions.empty(); }
  size_t size() const { return screens.size() + actions.size(); }
  void clear() {
    screens.clear();
    actions.clear();
    keys_sorted = true;
    tokens = 0;
    kinds = {};
    clamped_values = clamped_events = 0;
  }
  void emit(std::vector<uint32_t>& out) {
    if (keys_sorted) {
      size_t s = 0, a = 0;
      const size_t ns = screens.size(), na = actions.size();
      while (s < ns && a < na) {
        const Item& x = screens[s];
        const Item& y = actions[a];
        if (y.key < x.key || (y.key == x.key && y.index < x.index)) {
          out.push_back(y.index);
          ++a;
        } else {
          out.push_back(x.index);
          ++s;
        }
      }
      for (; s < ns; ++s) out.push_back(screens[s].index);
      for (; a < na; ++a) out.push_back(actions[a].index);
      return;
    }
    scratch.assign(screens.begin(), screens.end());
    scratch.insert(scratch.end(), actions.begin(), actions.end());
    std::sort(scratch.begin(), scratch.end(),
              [](const Item& x, const Item& y) { return x.key != y.key ? x.key < y.key : x.index < y.index; });
    for (const Item& it : scratch) out.push_back(it.index);
  }
};

// The episode's NEP-tau order: the whole episode through one SequenceBuilder (the same keys, merge and
// fallback sort as each packed sequence's order).
void episode_nep_order(const Event* events, size_t n, int64_t tau, std::vector<uint32_t>& out) {
  SequenceBuilder all;
  for (size_t i = 0; i < n; ++i) all.add(events[i], static_cast<uint32_t>(i), 0, tau);
  out.clear();
  out.reserve(n);
  all.emit(out);
}

}  // namespace

const char* to_string(NepScope s) { return s == NepScope::Episode ? "episode" : "sequence"; }

NepScope parse_nep_scope(const std::string& s) {
  if (s == "episode") return NepScope::Episode;
  if (s == "sequence") return NepScope::Sequence;
  throw Error(fmt::format("NEP-tau scope must be 'episode' or 'sequence', got '{}'", s));
}

FslPlan plan_fsl(const std::vector<Episode>& episodes, const FactorizedEncoder& encoder, const FslConfig& config) {
  if (config.seq_len <= 0) throw Error(fmt::format("sequence length must be positive, got {}", config.seq_len));
  if (config.tau_ns < 0) throw Error(fmt::format("tau must be >= 0, got {} ns", config.tau_ns));
  if (episodes.size() > std::numeric_limits<uint32_t>::max()) throw Error("too many episodes");
  FslPlan plan;
  plan.seq_len = config.seq_len;
  plan.episodes.resize(episodes.size());
  plan.first_sequence.resize(episodes.size());
  size_t total_events = 0;
  for (const auto& ep : episodes) total_events += ep.events.size();
  plan.order.reserve(total_events);
  const auto L = static_cast<uint32_t>(config.seq_len);
  const int64_t tau = config.tau_ns;
  SequenceBuilder cur;
  std::vector<uint32_t> episode_order;
  for (size_t ei = 0; ei < episodes.size(); ++ei) {
    const auto& ep = episodes[ei];
    if (ep.events.size() > std::numeric_limits<uint32_t>::max()) throw Error(ep.path + ": too many events");
    auto& st = plan.episodes[ei];
    plan.first_sequence[ei] = static_cast<uint32_t>(plan.sequences.size());
    auto flush = [&] {
      if (cur.empty()) return;
      auto frames = static_cast<uint32_t>(cur.screens.size());
      if (frames == 0 && config.drop_imageless) {
        ++st.dropped_imageless;
      } else {
        PackedSequence s;
        s.episode = static_cast<uint32_t>(ei);
        s.first = static_cast<uint32_t>(plan.order.size());
        s.count = static_cast<uint32_t>(cur.size());
        s.num_tokens = cur.tokens;
        s.num_frames = frames;
        cur.emit(plan.order);
        for (int k = 0; k < kEventKinds; ++k) st.events[k] += cur.kinds[k];
        st.clamped_values += cur.clamped_values;
        st.clamped_events += cur.clamped_events;
        st.tokens += cur.tokens;
        ++st.sequences;
        plan.sequences.push_back(s);
      }
      cur.clear();
    };
    const Event* events = ep.events.data();
    const size_t n_events = ep.events.size();
    // Episode scope: visit the events in the episode's NEP-tau order (stable by original index).
    episode_order.clear();
    if (config.nep_scope == NepScope::Episode) episode_nep_order(events, n_events, tau, episode_order);
    for (size_t k = 0; k < n_events; ++k) {
      const size_t i = episode_order.empty() ? k : episode_order[k];
      const Event& e = events[i];
      if (auto p = FactorizedEncoder::check(e); p != EncodeProblem::None) [[unlikely]] {
        if (config.on_bad == BadEventPolicy::Error)
          throw InvalidInputError(
              fmt::format("episode {}: event {} (t={} ns): {}: {} (use --on-bad skip to skip and count)", ep.path, i,
                          e.timestamp_ns, describe(p), to_string(e)));
        ++st.skipped_bad[static_cast<int>(p)];
        continue;
      }
      uint32_t n = encoder.token_count(e);
      if (n > L) [[unlikely]] {
        ++st.skipped_too_long;
        continue;
      }
      if (cur.tokens + n > L) flush();
      cur.add(e, static_cast<uint32_t>(i), n, tau);
    }
    flush();
    plan.total += st;
  }
  return plan;
}

namespace {

// Rows are far larger than the caches, so they are written with non-temporal (streaming)
// stores: each row is encoded into a small cache-resident staging buffer and then streamed to
// its place, which avoids reading every destination cache line before writing it.
void stream_copy(void* dst, const void* src, size_t bytes) {
#ifdef __SSE2__
  auto* d = static_cast<char*>(dst);
  const auto* s = static_cast<const char*>(src);
  size_t head = (16 - reinterpret_cast<uintptr_t>(d) % 16) % 16;
  if (head > bytes) head = bytes;
  std::memcpy(d, s, head);
  d += head, s += head, bytes -= head;
  size_t blocks = bytes / 16;
  for (size_t i = 0; i < blocks; ++i)
    _mm_stream_si128(reinterpret_cast<__m128i*>(d + 16 * i),
                     _mm_loadu_si128(reinterpret_cast<const __m128i*>(s + 16 * i)));
  std::memcpy(d + 16 * blocks, s + 16 * blocks, bytes - 16 * blocks);
#else
  std::memcpy(dst, src, bytes);
#endif
}

void stream_fill(uint8_t* d, uint8_t value, size_t bytes) {
#ifdef __SSE2__
  size_t head = (16 - reinterpret_cast<uintptr_t>(d) % 16) % 16;
  if (head > bytes) head = bytes;
  std::memset(d, value, head);
  d += head, bytes -= head;
  const __m128i v = _mm_set1_epi8(static_cast<char>(value));
  size_t blocks = bytes / 16;
  for (size_t i = 0; i < blocks; ++i) _mm_stream_si128(reinterpret_cast<__m128i*>(d + 16 * i), v);
  std::memset(d + 16 * blocks, value, bytes - 16 * blocks);
#else
  std::memset(d, value, bytes);
#endif
}

void fill_rows(const std::vector<Episode>& episodes, const FslPlan& plan, const FactorizedIds& ids, int32_t* tokens,
               uint8_t* mask, size_t begin, size_t end, unsigned threads) {
  const size_t L = static_cast<size_t>(plan.seq_len);
  const int32_t pad = ids.vocabulary().pad_id();
  auto work = [&](size_t b, size_t e) {
    std::vector<int32_t> staging(L);
    for (size_t r = b; r < e; ++r) {
      const PackedSequence& s = plan.sequences[r];
      const auto& ev = episodes[s.episode].events;
      int32_t* row = staging.data();
      int32_t* p = row;
      for (uint32_t i : plan.events_of(s)) p = ids.encode(ev[i], p);
      size_t n = static_cast<size_t>(p - row);
      std::fill(p, row + L, pad);
      stream_copy(tokens + r * L, row, L * sizeof(int32_t));
      stream_fill(mask + r * L, 1, n);
      stream_fill(mask + r * L + n, 0, L - n);
    }
#ifdef __SSE2__
    _mm_sfence();
#endif
  };
  size_t rows = end - begin;
  threads = std::max(1u, std::min<unsigned>(threads, static_cast<unsigned>(std::max<size_t>(rows, 1))));
  if (threads == 1) {
    work(begin, end);
    return;
  }
  std::vector<std::thread> pool;
  std::vector<std::exception_ptr> errors(threads);
  for (unsigned t = 0; t < threads; ++t) {
    size_t b = begin + rows * t / threads, e = begin + rows * (t + 1) / threads;
    pool.emplace_back([&, t, b, e] {
      try {
        work(b, e);
      } catch (...) {
        errors[t] = std::current_exception();
      }
    });
  }
  for (auto& th : pool) th.join();
  for (auto& err : errors)
    if (err) std::rethrow_exception(err);
}

json kinds_json(const std::array<uint64_t, kEventKinds>& a) {
  json j = json::object();
  for (int k = 0; k < kEventKinds; ++k) j[std::string(topic_name(static_cast<EventKind>(k)))] = a[k];
  return j;
}

json problems_json(const std::array<uint64_t, kEncodeProblems>& a) {
  static const char* names[kEncodeProblems] = {"none", "vk_out_of_range", "button_flags_out_of_range",
                                               "scroll_out_of_range"};
  json j = json::object();
  for (int k = 1; k < kEncodeProblems; ++k) j[names[k]] = a[k];
  return j;
}

json stats_json(const EpisodeStats& s) {
  return {{"events", kinds_json(s.events)},           {"skipped_bad", problems_json(s.skipped_bad)},
          {"skipped_too_long", s.skipped_too_long},   {"clamped_values", s.clamped_values},
          {"clamped_events", s.clamped_events},       {"sequences", s.sequences},
          {"dropped_imageless", s.dropped_imageless}, {"tokens", s.tokens}};
}

}  // namespace

void fill_fsl(const std::vector<Episode>& episodes, const FslPlan& plan, const FactorizedIds& ids, int32_t* tokens,
              uint8_t* mask, unsigned threads) {
  fill_rows(episodes, plan, ids, tokens, mask, 0, plan.sequences.size(), threads);
}

std::vector<Frame> sequence_frames(const std::vector<Episode>& episodes, const FslPlan& plan, const PackedSequence& s) {
  std::vector<Frame> frames;
  frames.reserve(s.num_frames);
  const auto& ep = episodes[s.episode];
  for (uint32_t i : plan.events_of(s)) {
    const Event& e = ep.events[i];
    if (e.kind == EventKind::Screen) frames.push_back({ep.uris.at(e.uri_index), e.pts_ns});
  }
  return frames;
}

namespace {

// Encodes rows [b, e) of the plan into row-major buffers starting at row b (plain stores: the
// block is small enough to stay in cache until it is written out).
void fill_block(const std::vector<Episode>& episodes, const FslPlan& plan, const FactorizedIds& ids, int32_t* tokens,
                uint8_t* mask, size_t b, size_t e) {
  const size_t L = static_cast<size_t>(plan.seq_len);
  const int32_t pad = ids.vocabulary().pad_id();
  for (size_t r = b; r < e; ++r) {
    const PackedSequence& s = plan.sequences[r];
    const auto& ev = episodes[s.episode].events;
    int32_t* row = tokens + (r - b) * L;
    int32_t* p = row;
    for (uint32_t i : plan.events_of(s)) p = ids.encode(ev[i], p);
    size_t n = static_cast<size_t>(p - row);
    std::fill(p, row + L, pad);
    uint8_t* m = mask + (r - b) * L;
    std::memset(m, 1, n);
    std::memset(m + n, 0, L - n);
  }
}

// Fills the arrays block by block, each block written at its place with large writes. With
// threads > 1 the workers claim blocks in turn and write them themselves (page-cache copies
// then run in parallel too); the bytes do not depend on the thread count.
void write_fsl_arrays(const std::vector<Episode>& episodes, const FslPlan& plan, const FactorizedIds& ids,
                      npy::StreamWriter& tok, npy::StreamWriter& msk, unsigned threads, d2e::Progress* progress) {
  const size_t N = plan.sequences.size(), L = static_cast<size_t>(plan.seq_len);
  // About 1 MiB of tokens per block (cache-resident until written), at least one row.
  const size_t rows_per_block = std::max<size_t>(1, (size_t{1} << 20) / (L * sizeof(int32_t)));
  const size_t blocks = (N + rows_per_block - 1) / rows_per_block;
  threads = std::max(1u, std::min<unsigned>(threads, static_cast<unsigned>(std::max<size_t>(blocks, 1))));
  std::atomic<size_t> next{0}, done_rows{0};
  std::atomic<bool> failed{false};
  std::vector<std::exception_ptr> errors(threads);
  auto worker = [&](unsigned t) {
    try {
      std::vector<int32_t> tokens(rows_per_block * L);
      std::vector<uint8_t> mask(rows_per_block * L);
      for (;;) {
        size_t k = next.fetch_add(1);
        if (k >= blocks || failed.load()) return;
        size_t b = k * rows_per_block, e = std::min(N, b + rows_per_block);
        fill_block(episodes, plan, ids, tokens.data(), mask.data(), b, e);
        tok.write_data_at(b * L * sizeof(int32_t), tokens.data(), (e - b) * L * sizeof(int32_t));
        msk.write_data_at(b * L, mask.data(), (e - b) * L);
        size_t d = done_rows.fetch_add(e - b) + (e - b);
        if (progress && t == 0) progress->update(d);
      }
    } catch (...) {
      errors[t] = std::current_exception();
      failed = true;
    }
  };
  if (threads == 1) {
    worker(0);
  } else {
    std::vector<std::thread> pool;
    for (unsigned t = 0; t < threads; ++t) pool.emplace_back(worker, t);
    for (auto& th : pool) th.join();
  }
  for (auto& err : errors)
    if (err) std::rethrow_exception(err);
  if (progress) progress->update(N);
}

// A JSON string as nlohmann::json::dump() writes it (plain ASCII as is; anything else through the library).
std::string json_string(const std::string& s) {
  for (unsigned char c : s)
    if (c < 0x20 || c >= 0x80 || c == '"' || c == '\\') return json(s).dump();
  std::string out;
  out.reserve(s.size() + 2);
  out += '"';
  out += s;
  out += '"';
  return out;
}

// sequences.jsonl: per sequence {"episode","events":{kinds},"frames":[{"pts_ns","uri"}],"index",
// "num_events","num_tokens"} (the key order of nlohmann::json's dump, which earlier versions used).
void write_sequence_index(const std::vector<Episode>& episodes, const FslPlan& plan, OutputFile& out) {
  fmt::memory_buffer buf;
  buf.reserve(1 << 20);
  auto put = [&](std::string_view s) { buf.append(s.data(), s.data() + s.size()); };
  auto num = [&](auto v) {
    fmt::format_int f(v);
    buf.append(f.data(), f.data() + f.size());
  };
  std::vector<std::string> uris;
  uint32_t uris_of = UINT32_MAX;
  for (size_t r = 0; r < plan.sequences.size(); ++r) {
    const auto& s = plan.sequences[r];
    const auto& ep = episodes[s.episode];
    if (uris_of != s.episode) {
      uris.clear();
      for (const auto& u : ep.uris) uris.push_back(json_string(u));
      uris_of = s.episode;
    }
    std::array<uint64_t, kEventKinds> kinds{};
    for (uint32_t i : plan.events_of(s)) ++kinds[static_cast<int>(ep.events[i].kind)];
    put("{\"episode\":");
    num(s.episode);
    put(",\"events\":{\"keyboard\":");
    num(kinds[0]);
    put(",\"mouse/raw\":");
    num(kinds[1]);
    put(",\"screen\":");
    num(kinds[2]);
    put("},\"frames\":[");
    bool first = true;
    for (uint32_t i : plan.events_of(s)) {
      const Event& e = ep.events[i];
      if (e.kind != EventKind::Screen) continue;
      put(first ? "{\"pts_ns\":" : ",{\"pts_ns\":");
      first = false;
      num(e.pts_ns);
      put(",\"uri\":");
      put(uris.at(e.uri_index));
      put("}");
    }
    put("],\"index\":");
    num(r);
    put(",\"num_events\":");
    num(s.count);
    put(",\"num_tokens\":");
    num(s.num_tokens);
    put("}\n");
    if (buf.size() >= (1 << 20)) {
      out.write(buf.data(), buf.size());
      buf.clear();
    }
  }
  out.write(buf.data(), buf.size());
}

}  // namespace

FslBuildResult write_fsl_dataset(const std::vector<Episode>& episodes, const FactorizedEncoder& encoder,
                                 const Vocabulary& vocab, const FslConfig& config, const std::string& out_dir,
                                 const std::string& source_description, d2e::Progress* progress) {
  namespace fs = std::filesystem;
  fs::create_directories(out_dir);
  fs::remove(fs::path(out_dir) / "meta.json");  // an existing dataset becomes incomplete until we finish
  FactorizedIds ids(encoder, vocab);
  FslPlan plan = plan_fsl(episodes, encoder, config);
  const auto N = static_cast<int64_t>(plan.sequences.size());
  const int64_t L = config.seq_len;
  // Space for both arrays is reserved before any work: a full disk fails here.
  npy::StreamWriter tok(out_dir + "/tokens.npy", "<i4", {N, L}, 4);
  npy::StreamWriter msk(out_dir + "/attention_mask.npy", "|u1", {N, L}, 1);
  if (progress) progress->set_total(static_cast<uint64_t>(N));
  write_fsl_arrays(episodes, plan, ids, tok, msk, config.threads, progress);
  tok.commit();
  msk.commit();

  {
    // Streamed: the index can be large (one line per sequence, one object per frame).
    OutputFile out(out_dir + "/sequences.jsonl");
    write_sequence_index(episodes, plan, out);
    out.commit();
  }

  std::string ep_lines;
  for (size_t ei = 0; ei < episodes.size(); ++ei) {
    json line = stats_json(plan.episodes[ei]);
    line["index"] = ei;
    line["path"] = episodes[ei].path;
    line["first_sequence"] = plan.first_sequence[ei];
    line["num_sequences"] = plan.episodes[ei].sequences;
    ep_lines += line.dump();
    ep_lines += '\n';
  }
  write_file_atomically(out_dir + "/episodes.jsonl", ep_lines);
  write_file_atomically(out_dir + "/vocab.json", vocab.to_json().dump(1) + "\n");

  const auto& img = encoder.image();
  json meta = {{"format", kFslFormat},
               {"stage", "fsl"},
               {"num_sequences", N},
               {"seq_len", L},
               {"pad_token_id", vocab.pad_id()},
               {"tokens", "tokens.npy"},
               {"attention_mask", "attention_mask.npy"},
               {"source", source_description},
               {"media_root", config.media_root},
               {"config",
                {{"encoder", "factorized"},
                 {"tau_ns", config.tau_ns},
                 {"nep_scope", to_string(config.nep_scope)},
                 {"action_topics", {"keyboard", "mouse/raw"}},
                 {"drop_imageless", config.drop_imageless},
                 {"on_bad", config.on_bad == BadEventPolicy::Error ? "error" : "skip"},
                 {"image",
                  {{"prefix", img.prefix},
                   {"token", img.token},
                   {"length", img.length},
                   {"suffix", img.suffix},
                   {"placeholder", img.placeholder}}}}},
               {"stats", stats_json(plan.total)}};
  meta["stats"]["episodes"] = episodes.size();
  write_file_atomically(out_dir + "/meta.json", meta.dump(2) + "\n");
  return {plan.total, static_cast<uint64_t>(N), std::move(plan.episodes)};
}

}  // namespace d2e::data
