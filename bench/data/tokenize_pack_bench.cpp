// Tokenization + NEP-tau + FSL packing throughput on 1,000,000 synthetic events of a realistic
// mix (20 Hz screen and mouse, clicks, wheel, keys), one core, against two baselines measured
// in the same run:
//   naive   - the reference's approach in C++: encode each event to text, expand the image
//             placeholder, split the text into tokens and look each up in a hash map, keep a
//             vector per event, then pack by copying vectors (greedy, NEP-tau stable sort)
//   memcpy  - writing the same output bytes (tokens + mask) with memcpy/memset plus one scan
//             over the events: a bandwidth bound no implementation can beat
// Usage: data_tokenize_pack_bench [EVENTS] [SEQ_LEN] [REPS]
#include "bench_clock.hpp"
#include "data/factorized.hpp"
#include "data/fsl.hpp"
#include "data/synthetic.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <unordered_map>

using namespace d2e;
using namespace data;
using Clock = std::chrono::steady_clock;
using d2e::bench::thread_cpu_seconds;

namespace {

// Best wall-clock time and best CPU time of this thread over `reps` runs. On a shared machine
// the CPU time leaves out the time the thread waited for a core; memory-bandwidth contention
// from other processes still shows in both.
struct Timing {
  double wall = 1e30, cpu = 1e30;
};

template <class F>
Timing best_of(int reps, F&& f) {
  Timing best;
  for (int i = 0; i < reps; ++i) {
    double c0 = thread_cpu_seconds();
    auto t0 = Clock::now();
    f();
    best.wall = std::min(best.wall, std::chrono::duration<double>(Clock::now() - t0).count());
    best.cpu = std::min(best.cpu, thread_cpu_seconds() - c0);
  }
  return best;
}

// The naive pipeline. Returns the packed rows (for checking against the fast path).
struct NaiveOut {
  std::vector<int32_t> tokens;
  std::vector<uint8_t> mask;
  size_t rows = 0;
};

void naive_pipeline(const std::vector<Episode>& eps, const FactorizedEncoder& enc,
                    const std::unordered_map<std::string, int32_t>& lookup, int32_t pad, int32_t L, int64_t tau,
                    NaiveOut& out) {
  out.tokens.clear();
  out.mask.clear();
  out.rows = 0;
  struct Tok {
    int64_t key;
    size_t index;
    std::vector<int32_t> ids;
  };
  auto finalize = [&](std::vector<Tok>& cur) {
    std::stable_sort(cur.begin(), cur.end(), [](const Tok& a, const Tok& b) { return a.key < b.key; });
    std::vector<int32_t> row;
    for (auto& t : cur) row.insert(row.end(), t.ids.begin(), t.ids.end());
    size_t n = row.size();
    row.resize(static_cast<size_t>(L), pad);
    out.tokens.insert(out.tokens.end(), row.begin(), row.end());
    out.mask.insert(out.mask.end(), n, 1);
    out.mask.insert(out.mask.end(), static_cast<size_t>(L) - n, 0);
    ++out.rows;
    cur.clear();
  };
  for (const auto& ep : eps) {
    std::vector<Tok> cur;
    size_t cur_tokens = 0;
    for (size_t i = 0; i < ep.events.size(); ++i) {
      const Event& e = ep.events[i];
      std::string text = enc.expand_images(enc.encode_text(e));
      std::vector<int32_t> ids;
      for (size_t p = 0; (p = text.find('<', p)) != std::string::npos;) {
        size_t q = text.find('>', p);
        ids.push_back(lookup.at(text.substr(p, q - p + 1)));
        p = q + 1;
      }
      if (ids.size() > static_cast<size_t>(L)) continue;
      if (cur_tokens + ids.size() > static_cast<size_t>(L)) {
        finalize(cur);
        cur_tokens = 0;
      }
      cur_tokens += ids.size();
      cur.push_back({e.timestamp_ns + (e.is_action() ? tau : 0), i, std::move(ids)});
    }
    if (!cur.empty()) finalize(cur);
  }
}

}  // namespace

int main(int argc, char** argv) {
  size_t n_events = argc > 1 ? std::strtoull(argv[1], nullptr, 10) : 1'000'000;
  int32_t L = argc > 2 ? std::atoi(argv[2]) : 8192;
  int reps = argc > 3 ? std::atoi(argv[3]) : 5;
  auto eps = synthetic_episodes(n_events, 6000, 42);
  FactorizedEncoder enc;  // InternVL3: 256 image tokens
  Vocabulary vocab = enc.make_vocabulary();
  FactorizedIds ids(enc, vocab);
  FslConfig cfg;
  cfg.seq_len = L;
  cfg.tau_ns = 100'000'000;
  cfg.threads = 1;

  uint64_t kinds[3] = {};
  for (auto& ep : eps)
    for (auto& e : ep.events) ++kinds[static_cast<int>(e.kind)];
  FslPlan plan = plan_fsl(eps, enc, cfg);
  size_t rows = plan.sequences.size();
  std::vector<int32_t> tokens(rows * static_cast<size_t>(L), 1);  // pre-faulted output buffers
  std::vector<uint8_t> mask(rows * static_cast<size_t>(L), 1);
  std::vector<int32_t> src(tokens.size(), 7);

  Timing t_plan = best_of(reps, [&] { plan = plan_fsl(eps, enc, cfg); });
  Timing t_fill = best_of(reps, [&] { fill_fsl(eps, plan, ids, tokens.data(), mask.data(), 1); });
  Timing t_total = best_of(reps, [&] {
    FslPlan p = plan_fsl(eps, enc, cfg);
    fill_fsl(eps, p, ids, tokens.data(), mask.data(), 1);
  });
  cfg.threads = 2;
  Timing t_total2 = best_of(reps, [&] {
    FslPlan p = plan_fsl(eps, enc, cfg);
    fill_fsl(eps, p, ids, tokens.data(), mask.data(), 2);
  });
  volatile int64_t sink = 0;
  Timing t_memcpy = best_of(reps, [&] {
    int64_t s = 0;
    for (auto& ep : eps)
      for (auto& e : ep.events) s += e.timestamp_ns;
    sink = s;
    std::memcpy(tokens.data(), src.data(), tokens.size() * sizeof(int32_t));
    std::memset(mask.data(), 1, mask.size());
  });
  // Restore the real output, then run and check the naive pipeline.
  fill_fsl(eps, plan, ids, tokens.data(), mask.data(), 1);
  std::unordered_map<std::string, int32_t> lookup;
  for (const auto& t : vocab.sorted_tokens()) lookup[t] = vocab.id(t);
  NaiveOut naive;
  Timing t_naive = best_of(std::min(reps, 2),
                           [&] { naive_pipeline(eps, enc, lookup, vocab.pad_id(), L, cfg.tau_ns, naive); });
  bool same = naive.rows == rows && naive.tokens == tokens && naive.mask == mask;

  double ev = static_cast<double>(n_events);
  fmt::print(
      "data_tokenize_pack_bench: {} events ({} keyboard, {} mouse/raw, {} screen) in {} episodes -> {} sequences x {} "
      "tokens ({:.1f} tokens/event, tau 100 ms, 256 image tokens), best of {}\n",
      n_events, kinds[0], kinds[1], kinds[2], eps.size(), rows, L, static_cast<double>(plan.total.tokens) / ev, reps);
  fmt::print("{:<34} {:>9} {:>12} {:>9} {:>10} | {:>9} {:>12} {:>9}\n", "pipeline", "wall ms", "events/s", "vs naive",
             "vs memcpy", "cpu ms", "events/s", "vs naive");
  auto row = [&](const char* name, const Timing& t, bool cpu_valid = true) {
    fmt::print("{:<34} {:>9.1f} {:>12.3e} {:>8.1f}x {:>9.2f}x | ", name, t.wall * 1e3, ev / t.wall,
               t_naive.wall / t.wall, t_memcpy.wall / t.wall);
    if (cpu_valid) fmt::print("{:>9.1f} {:>12.3e} {:>8.1f}x\n", t.cpu * 1e3, ev / t.cpu, t_naive.cpu / t.cpu);
    else fmt::print("{:>9} {:>12} {:>9}\n", "-", "-", "-");
  };
  row("naive (text + hash lookup)", t_naive);
  row("memcpy bound (same bytes)", t_memcpy);
  row("d2e plan (pack + NEP-tau)", t_plan);
  row("d2e fill (encode ids into rows)", t_fill);
  row("d2e total, 1 thread", t_total);
  row("d2e total, 2 threads", t_total2, false);
  fmt::print("naive output identical to d2e: {}\n", same ? "yes" : "NO");
  fmt::print("target >= 5M events/s on one core: {:.2f}M events/s by wall clock, {:.2f}M by CPU time: {}\n",
             ev / t_total.wall / 1e6, ev / t_total.cpu / 1e6,
             ev / t_total.wall >= 5e6 ? "met" : (ev / t_total.cpu >= 5e6 ? "met by CPU time only" : "NOT met"));
  return same ? 0 : 1;
}
