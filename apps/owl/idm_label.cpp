// owl idm label INPUT... [--model RUN_DIR|CHECKPOINT] -o OUT: pseudo-label gameplay videos (or the
// screen topic of OWAMcap recordings) with a trained IDM into OWAMcap files; without --model, the model
// shipped in the repository (models/generalist-idm) or $D2E_IDM_MODEL.
//
// Needs a real model: open_inference_model() from the libtorch library d2e_idm. apps/owl/CMakeLists.txt
// defines D2E_HAVE_IDM_TORCH when the target d2e_idm exists; without it this command is not built
// (the loop itself, d2e_idm_core's label_batch(), takes any InferenceModel&).
#ifdef D2E_HAVE_IDM_TORCH
#include "command.hpp"

#include "idm/config.hpp"
#include "idm/inference_model.hpp"
#include "idm/label_batch.hpp"
#include "idm_options.hpp"

#include <fmt/format.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>

using namespace d2e;

namespace {
constexpr size_t kMaxTokens = size_t(1) << 24;  // --window, --trim-chunk, --prefix-tokens

#ifndef D2E_MODELS_DIR
#define D2E_MODELS_DIR "models"
#endif

// The shipped model: models/generalist-idm of the source tree this owl was built from.
std::filesystem::path shipped_model() { return std::filesystem::path(D2E_MODELS_DIR) / "generalist-idm"; }

// The model used without --model: $D2E_IDM_MODEL, else the shipped one.
std::string default_model() {
  if (const char* e = std::getenv("D2E_IDM_MODEL"); e && *e) return e;
  const std::filesystem::path shipped = shipped_model();
  if (!std::filesystem::exists(shipped / "config.json"))
    throw owl::UsageError(fmt::format(
        "no --model given and no shipped model at {} (set D2E_IDM_MODEL or pass --model RUN_DIR)", shipped.string()));
  return shipped.string();
}
}  // namespace

static owl::Command label_cmd{
    "idm", "label",
    "Pseudo-label videos (any container/codec) or OWAMcap screen topics with a trained IDM (Algorithm 1)",
    [](CLI::App& app) {
      struct Opts {
        idm::BatchOptions b;
        std::string model, device = "cpu", shard, mode = "fast", precision = "fp32", deltas = "greedy";
        unsigned shard_count = 0;
        int threads = 0;
        bool quiet = false, trace = false, unconstrained = false, sequential_deltas = false;
        double tau_ms = -1;
      };
      auto o = std::make_shared<Opts>();
      auto& c = o->b.config;
      app.add_option("INPUT", o->b.inputs, "videos, .mcap recordings, or directories of them")->required();
      app.add_option("--model", o->model,
                     "run directory or checkpoint of a trained IDM (default: $D2E_IDM_MODEL, else the shipped model " +
                         shipped_model().string() + ", models/generalist-idm/README.md)");
      app.add_option("-o,--output", o->b.output, "output directory (or OUT.mcap for a single input)")->required();
      app.add_option("--device", o->device, "cpu or cuda[:N]")->capture_default_str();
      app.add_option("--threads", o->threads, "CPU threads for the model, split between --segments (0: default)")
          ->check(CLI::Range(0, 4096));
      app.add_option("--precision", o->precision,
                     "forward passes: fp32, bf16 (bfloat16 autocast; weights stay fp32), or auto (bf16 on CUDA and on "
                     "CPUs with AVX512_BF16 or AMX); bench/idm/label_precision.sh compares the labels")
          ->check(CLI::IsMember({"auto", "bf16", "fp32"}))
          ->capture_default_str();
      app.add_option("--segments", c.segments,
                     "label each input as S time segments in parallel threads, stitched into one output (1: one "
                     "sequential run)")
          ->check(CLI::Range(1u, 256u))
          ->capture_default_str();
      app.add_option("--segment-overlap", c.segment_overlap_s,
                     "seconds of warm-up before each segment whose labels are discarded (default: the time a "
                     "window of screens spans)")
          ->check(owl::finite_range(0, 1e6));
      app.add_option("--window", c.max_context_tokens,
                     "context window in tokens (whole events, FIFO); default: the sequence length the model was "
                     "trained on (its run's config.json), else 2048")
          ->check(CLI::Range(size_t(1), kMaxTokens));
      app.add_flag("--unconstrained", o->unconstrained,
                   "decode as the reference does: plain argmax, and a gap ends at the first action whose time "
                   "lies past the next screen; default: constrained decoding (docs/idm-inference.md)");
      app.add_option("--max-actions-per-gap", c.max_actions_per_gap,
                     "constrained decoding: actions per 50 ms gap at most (0: no limit)")
          ->check(CLI::Range(size_t(0), size_t(1) << 20))
          ->capture_default_str();
      app.add_option("--max-new-tokens", c.max_new_tokens, "tokens generated per event at most (>= 21 fits scroll)")
          ->check(CLI::Range(1, 4096))
          ->capture_default_str();
      app.add_flag("--reference-compat", c.reference_compat,
                   "reproduce inference.py's limits: 20 new tokens (no scroll) and the first frame dropped");
      app.add_option("--mode", o->mode,
                     "KV-cache handling: fast (evict trimmed tokens, positions continue; ~3x real time for tiny on 2 "
                     "cores, and the same labels as exact in bench/idm/cache_modes.sh), exact (the tokens of "
                     "recomputing the window, the reference's semantics; once the window is full it re-prefills it "
                     "for every event, ~0.01-0.3x real time), chunked (trim --trim-chunk tokens at once), recompute "
                     "(the reference's cost); docs/idm-inference.md")
          ->check(CLI::IsMember({"exact", "fast", "chunked", "recompute"}))
          ->capture_default_str();
      app.add_option("--trim-chunk", c.trim_chunk, "chunked mode: tokens below the window a trim goes down to")
          ->check(CLI::Range(size_t(1), kMaxTokens))
          ->capture_default_str();
      app.add_option("--temperature", c.decoding.temperature, "sampling temperature (0: greedy)")
          ->check(owl::finite_range(0, 100))
          ->capture_default_str();
      app.add_option("--top-p", c.decoding.top_p, "nucleus sampling threshold")
          ->check(owl::finite_above(0, 1))
          ->capture_default_str();
      app.add_option("--seed", c.decoding.seed, "sampling seed")->capture_default_str();
      app.add_option("--mouse-deltas", o->deltas,
                     "greedy (the reference's: sign and digits by argmax, 0 whenever the sign is unsure) or mean (each "
                     "axis the model's expected value, rounded; ~2x the decoding work of a mouse event; "
                     "docs/idm-inference.md)")
          ->check(CLI::IsMember({"greedy", "mean"}))
          ->capture_default_str();
      app.add_option("--key-bias", c.key_bias,
                     "constrained greedy decoding: logits added to <KEYBOARD> where an action's type is decided (> 0: "
                     "keys likelier against mouse moves and screens; 0: the model's own odds; docs/idm-inference.md)")
          ->check(owl::finite_range(-100, 100))
          ->capture_default_str();
      app.add_flag("--sequential-deltas", o->sequential_deltas,
                   "blind models: feed a mouse event's ten <pad> deltas one call per token instead of in one call "
                   "(the same labels up to float rounding, slower; for comparisons, bench/idm/label_speed.sh)");
      app.add_option("--max-duration", c.max_duration_s, "label only the first S seconds of each input (0: all)")
          ->check(owl::finite_range(0, 1e9));
      app.add_option("--tau-ms", o->tau_ms, "override the model's tau (experiments only)")
          ->check(owl::finite_range(0, double(idm::kMaxTauNs) / 1e6));
      app.add_option("--prefix", o->b.prefix_path, "few-shot: ground-truth .mcap whose first events fill the window");
      app.add_option("--prefix-tokens", c.prefix_tokens, "few-shot prefix size in tokens")
          ->check(CLI::Range(size_t(0), kMaxTokens))
          ->capture_default_str();
      app.add_option("--shard", o->shard,
                     "I/N: label only inputs with index % N == I (default: SLURM_ARRAY_TASK_ID/COUNT or "
                     "JOB_COMPLETION_INDEX with --shard-count)");
      app.add_option("--shard-count", o->shard_count, "shard count for JOB_COMPLETION_INDEX (Kubernetes indexed jobs)");
      app.add_flag("--overwrite", o->b.overwrite, "relabel inputs whose output is already complete");
      app.add_flag("--trace", o->trace,
                   "also write NAME.trace.txt beside each output NAME.mcap: the tokens of every generation step (what "
                   "the model predicts between frames, and why each gap stopped)");
      app.add_flag("-q,--quiet", o->quiet, "no progress");
      return owl::Run([o] {
        auto& b = o->b;
        b.config.mode = idm::parse_cache_mode(o->mode);
        b.config.mean_mouse_deltas = o->deltas == "mean";
        b.config.constrained = !o->unconstrained;
        b.config.batch_blind_deltas = !o->sequential_deltas;
        try {
          idm::check_label_config(b.config);
        } catch (const std::invalid_argument& e) {
          throw owl::UsageError(e.what());
        }
        b.config.threads = o->threads;
        if (o->tau_ms >= 0) b.config.tau_ns = std::llround(o->tau_ms * 1e6);
        if (!b.config.reference_compat && b.config.max_new_tokens < 21)
          std::fprintf(stderr, "warning: --max-new-tokens %d < 21: scroll events cannot be produced\n",
                       b.config.max_new_tokens);
        try {
          if (!o->shard.empty()) idm::parse_shard(o->shard, b.shard_index, b.shard_count);
          else idm::shard_from_env(b.shard_index, b.shard_count, o->shard_count);
        } catch (const std::invalid_argument& e) {
          throw owl::UsageError(e.what());
        }
        b.progress = !o->quiet;
        b.trace = o->trace;
        if (o->model.empty()) o->model = default_model();
        b.model_path = o->model;
        idm::check_outputs(b);  // before the model is loaded
        auto model = idm::open_inference_model(o->model, o->device, o->threads, o->precision);
        auto r = idm::label_batch(*model, b);
        std::fprintf(
            stderr,
            "%zu labeled, %zu skipped (complete), %zu failed; %.1f s of video in %.1f s (real-time factor %.2f)\n",
            r.labeled, r.skipped, r.failed, r.media_s, r.wall_s, r.wall_s > 0 ? r.media_s / r.wall_s : 0.0);
        return r.failed ? 1 : 0;
      });
    }};
#endif
