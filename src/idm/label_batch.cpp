#include "idm/label_batch.hpp"

#include "owa/reader.hpp"
#include "util/progress.hpp"
#include "util/same_file.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <set>
#include <stdexcept>

#ifndef D2E_VERSION
#define D2E_VERSION "unknown"
#endif

namespace fs = std::filesystem;

namespace d2e::idm {

void parse_shard(const std::string& text, unsigned& index, unsigned& count) {
  unsigned i = 0, n = 0;
  char slash = 0, extra = 0;
  if (std::sscanf(text.c_str(), "%u%c%u%c", &i, &slash, &n, &extra) != 3 || slash != '/' || n == 0 || i >= n)
    throw std::invalid_argument("shard '" + text + "': expected I/N with 0 <= I < N");
  index = i, count = n;
}

bool shard_from_env(unsigned& index, unsigned& count, unsigned count_hint) {
  auto get = [](const char* name) -> const char* {
    const char* v = std::getenv(name);
    return v && *v ? v : nullptr;
  };
  auto num = [](const char* name, const char* v) {
    char* end = nullptr;
    const unsigned long x = std::strtoul(v, &end, 10);
    if (!end || *end) throw std::invalid_argument(fmt::format("{}='{}' is not a number", name, v));
    return static_cast<unsigned>(x);
  };
  if (const char* id = get("SLURM_ARRAY_TASK_ID")) {
    const char* n = get("SLURM_ARRAY_TASK_COUNT");
    if (!n && !count_hint) throw std::invalid_argument("SLURM_ARRAY_TASK_ID is set but SLURM_ARRAY_TASK_COUNT is not");
    unsigned i = num("SLURM_ARRAY_TASK_ID", id), c = n ? num("SLURM_ARRAY_TASK_COUNT", n) : count_hint;
    // arrays often start at 1 (--array=1-N): take the task id relative to SLURM_ARRAY_TASK_MIN
    if (const char* mn = get("SLURM_ARRAY_TASK_MIN")) i -= std::min(i, num("SLURM_ARRAY_TASK_MIN", mn));
    if (c == 0 || i >= c) throw std::invalid_argument(fmt::format("Slurm array task {} of {}: out of range", i, c));
    index = i, count = c;
    return true;
  }
  if (const char* id = get("JOB_COMPLETION_INDEX")) {
    unsigned c = count_hint;
    if (const char* n = get("D2E_SHARD_COUNT")) c = num("D2E_SHARD_COUNT", n);
    if (!c)
      throw std::invalid_argument("JOB_COMPLETION_INDEX is set: give the job count (--shard-count or D2E_SHARD_COUNT)");
    const unsigned i = num("JOB_COMPLETION_INDEX", id);
    if (i >= c) throw std::invalid_argument(fmt::format("JOB_COMPLETION_INDEX {} >= count {}", i, c));
    index = i, count = c;
    return true;
  }
  return false;
}

namespace {

bool labelable(const fs::path& p) {
  static const std::set<std::string> ext = {".mp4", ".mkv", ".webm", ".avi", ".mov", ".m4v", ".flv", ".ts", ".mcap"};
  auto e = p.extension().string();
  std::transform(e.begin(), e.end(), e.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return ext.count(e) > 0;
}

}  // namespace

std::vector<std::pair<std::string, std::string>> plan_outputs(const std::vector<std::string>& inputs,
                                                              const std::string& output) {
  std::vector<std::pair<std::string, std::string>> plan;  // input, path relative to the output root
  for (auto& in : inputs) {
    if (fs::is_directory(in)) {
      std::vector<fs::path> found;
      for (auto& e : fs::recursive_directory_iterator(in))
        if (e.is_regular_file() && labelable(e.path())) found.push_back(e.path());
      std::sort(found.begin(), found.end());
      for (auto& p : found) plan.emplace_back(p.string(), fs::relative(p, in).replace_extension(".mcap").string());
    } else {
      plan.emplace_back(in, fs::path(in).filename().replace_extension(".mcap").string());
    }
  }
  std::stable_sort(plan.begin(), plan.end());
  const bool single_file = plan.size() == 1 && output.ends_with(".mcap") && !fs::is_directory(output);
  std::set<std::string> seen;
  for (auto& [in, out] : plan) {
    out = single_file ? output : (fs::path(output) / out).string();
    if (!seen.insert(out).second)
      throw std::invalid_argument(fmt::format("two inputs map to the same output {} (e.g. a.mp4 and a.mkv)", out));
    if (fs::exists(in) && fs::exists(out) && fs::equivalent(in, out))
      throw std::invalid_argument(fmt::format("{}: the output would overwrite the input", in));
  }
  return plan;
}

void check_outputs(const BatchOptions& opt) {
  const auto plan = plan_outputs(opt.inputs, opt.output);
  std::vector<fs::path> protected_files;
  for (const auto& [in, out] : plan) protected_files.emplace_back(in);
  if (!opt.prefix_path.empty()) protected_files.emplace_back(opt.prefix_path);
  if (!opt.model_path.empty()) protected_files.emplace_back(opt.model_path);
  for (const auto& [in, out] : plan) {
    d2e::ensure_output_distinct(out, protected_files, "output");
    d2e::ensure_output_distinct(out + ".tmp", protected_files, "temporary output");
    if (opt.trace)
      d2e::ensure_output_distinct(fs::path(out).replace_extension(".trace.txt"), protected_files, "trace output");
  }
}

bool output_complete(const std::string& path) {
  if (!fs::is_regular_file(path)) return false;
  try {
    owa::Reader r(path);
    if (!r.has_summary()) return false;
    for (auto& m : r.metadata())
      if (m.name == "d2e/idm_label") return true;
  } catch (const std::exception&) {
  }
  return false;
}

std::map<std::string, std::string> label_metadata(const InferenceModel& model, const LabelConfig& cfg, int64_t tau_ns,
                                                  const std::string& model_path, const std::string& input,
                                                  const std::string& prefix) {
  std::map<std::string, std::string> m;
  m["d2e_version"] = D2E_VERSION;
  m["model"] = model_path.empty() ? model.description() : model_path;
  m["model_description"] = model.description();
  m["model_config_hash"] = model.config_hash();
  m["tau_ns"] = std::to_string(tau_ns);
  m["true_timestamps"] = model.true_timestamps() ? "true" : "false";
  m["image_size"] = std::to_string(model.image_size());
  m["image_tokens"] = std::to_string(model.image_tokens());
  m["max_context_tokens"] = std::to_string(cfg.max_context_tokens);
  m["max_new_tokens"] = std::to_string(cfg.reference_compat ? 20 : cfg.max_new_tokens);
  m["cache_mode"] = to_string(cfg.mode);
  m["constrained_decoding"] = cfg.constrained && !cfg.reference_compat ? "true" : "false";
  m["max_actions_per_gap"] = std::to_string(cfg.max_actions_per_gap);
  if (cfg.mode == CacheMode::Chunked) m["trim_chunk"] = std::to_string(cfg.trim_chunk);
  m["decoding"] = cfg.decoding.temperature <= 0
                      ? "greedy"
                      : fmt::format("sample temperature={} top_p={} seed={}", cfg.decoding.temperature,
                                    cfg.decoding.top_p, cfg.decoding.seed);
  if (cfg.mean_mouse_deltas) m["mouse_deltas"] = "mean";  // absent for greedy, so that output stays as it was
  if (cfg.key_bias != 0) m["key_bias"] = fmt::format("{}", cfg.key_bias);
  if (!cfg.batch_blind_deltas) m["batch_blind_deltas"] = "false";  // --sequential-deltas
  m["reference_compat"] = cfg.reference_compat ? "true" : "false";
  m["screen_hz"] = fmt::format("{}", cfg.screen_hz);
  if (cfg.max_duration_s > 0) m["max_duration_s"] = fmt::format("{}", cfg.max_duration_s);
  m["input"] = input;
  if (!prefix.empty()) {
    m["prefix"] = prefix;
    m["prefix_tokens"] = std::to_string(cfg.prefix_tokens);
  }
  if (cfg.segments > 1) {  // absent for one sequential run, so that output stays as it was
    m["segments"] = std::to_string(cfg.segments);
    m["segment_overlap_s"] = cfg.segment_overlap_s < 0 ? std::string("auto") : fmt::format("{}", cfg.segment_overlap_s);
  }
  // a hash of everything above but the input: outputs made with the same settings share it
  uint64_t h = 1469598103934665603ULL;
  for (auto& [k, v] : m) {
    if (k == "input") continue;
    for (char c : k + "=" + v + ";") h = (h ^ static_cast<unsigned char>(c)) * 1099511628211ULL;
  }
  m["label_config_hash"] = fmt::format("{:016x}", h);
  return m;
}

namespace {
// NAME.trace.txt beside the output NAME.mcap: one line per generation step (the tokens it generated, by name), so that
// a user can see what the model predicts between frames and why a gap stopped (a step that begins <EVENT_START>
// <SCREEN> is the model saying "no more actions here").
void write_trace(const std::string& output, const data::Vocabulary& vocab, const LabelOutput& out) {
  const std::string path = fs::path(output).replace_extension(".trace.txt").string();
  std::ofstream f(path);
  f << "# d2e idm label trace: one line per generation step; " << out.stats.gaps << " gaps, " << out.stats.actions
    << " actions, stops: " << out.stats.stop_decode << " decode/screen, " << out.stats.stop_time << " time, "
    << out.stats.no_time_left << " no time left, " << out.stats.stop_token_limit << " token limit\n"
    << "# after '  # ': the model's p(<KEYBOARD>) p(<MOUSE>) p(<SCREEN>) where the step chose its type\n";
  for (size_t s = 0; s < out.gap_tokens.size(); ++s) {
    const auto& step = out.gap_tokens[s];
    for (size_t i = 0; i < step.size(); ++i) {
      const std::string* t = vocab.token(step[i]);
      f << (i ? " " : "") << (t ? *t : fmt::format("<id {}>", step[i]));
    }
    if (s < out.gap_type_probs.size() && std::isfinite(out.gap_type_probs[s][0])) {
      const auto& p = out.gap_type_probs[s];
      f << fmt::format("  # {:.4f} {:.4f} {:.4f}", p[0], p[1], p[2]);
    }
    f << "\n";
  }
  if (!f) throw std::runtime_error(path + ": write failed");
}
}  // namespace

BatchResult label_batch(InferenceModel& model, const BatchOptions& opt) {
  BatchResult res;
  auto plan = plan_outputs(opt.inputs, opt.output);
  if (plan.empty()) throw std::invalid_argument("no inputs to label (videos or .mcap files)");
  if (opt.shard_count == 0 || opt.shard_index >= opt.shard_count) throw std::invalid_argument("bad shard");
  check_outputs(opt);
  Labeler lab(model, opt.config);
  std::optional<PrefixInput> prefix;
  if (!opt.prefix_path.empty()) prefix = load_prefix(opt.prefix_path, model, lab.ids(), opt.config.prefix_tokens);
  const auto t0 = std::chrono::steady_clock::now();
  for (size_t i = 0; i < plan.size(); ++i) {
    if (i % opt.shard_count != opt.shard_index) continue;
    BatchItem item;
    item.input = plan[i].first, item.output = plan[i].second;
    if (!opt.overwrite && output_complete(item.output)) {
      item.status = BatchItem::Skipped;
      ++res.skipped;
      if (opt.progress) std::fprintf(stderr, "%s: complete, skipped\n", item.output.c_str());
      res.items.push_back(std::move(item));
      continue;
    }
    try {
      auto in = open_input(item.input, model.image_size(), opt.config);
      Progress progress(fs::path(item.input).filename().string(), in.screens.size(), "frames");
      progress.set_enabled(opt.progress);
      LabelHooks hooks;
      hooks.on_screen = [&](size_t k, size_t) { progress.update(k + 1); };
      hooks.trace_tokens = opt.trace;
      auto out = opt.config.segments > 1 ? label_segments(model, opt.config, in, prefix ? &*prefix : nullptr, hooks)
                                         : lab.run(in, prefix ? &*prefix : nullptr, hooks);
      progress.finish();
      OutputMetadata meta;
      meta.values = label_metadata(model, lab.config(), lab.tau_ns(), opt.model_path, item.input, opt.prefix_path);
      if (out.stats.segments > 1) meta.values["segments_used"] = std::to_string(out.stats.segments);
      const auto& c = out.checks;
      meta.values["consistency"] = fmt::format(
          "release_without_press={} keys_never_released={} button_up_without_down={} buttons_never_released={} "
          "bad_vk={} scroll_fixed={} emptied_dropped={}",
          c.release_without_press, c.keys_never_released, c.button_up_without_down, c.buttons_never_released, c.bad_vk,
          c.scroll_fixed, c.emptied_dropped);
      write_label_mcap(item.output, in, out, meta);
      if (opt.trace) write_trace(item.output, lab.ids().vocabulary(), out);
      item.stats = out.stats, item.checks = out.checks;
      item.status = BatchItem::Labeled;
      ++res.labeled;
      res.media_s += out.stats.media_s;
      if (opt.progress)
        std::fprintf(
            stderr,
            "%s -> %s: %llu screens, %llu actions, %.1f s of video in %.1f s (real-time factor %.2f); "
            "consistency fixes %llu; black frames %llu; %llu gaps, stops: %llu decode/screen, %llu time, %llu no time "
            "left, %llu token limit%s\n",
            item.input.c_str(), item.output.c_str(), static_cast<unsigned long long>(out.stats.screens),
            static_cast<unsigned long long>(out.actions.size()), out.stats.media_s, out.stats.wall_s,
            out.stats.realtime_factor(), static_cast<unsigned long long>(c.total()),
            static_cast<unsigned long long>(out.stats.frames_failed), static_cast<unsigned long long>(out.stats.gaps),
            static_cast<unsigned long long>(out.stats.stop_decode),
            static_cast<unsigned long long>(out.stats.stop_time),
            static_cast<unsigned long long>(out.stats.no_time_left),
            static_cast<unsigned long long>(out.stats.stop_token_limit),
            out.stats.segments > 1
                ? fmt::format("; {} segments, {} warm-up screens", out.stats.segments, out.stats.warmup_screens).c_str()
                : "");
    } catch (const std::exception& e) {
      item.status = BatchItem::Failed;
      item.error = e.what();
      ++res.failed;
      std::fprintf(stderr, "error: %s\n", e.what());
    }
    res.items.push_back(std::move(item));
  }
  res.wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return res;
}

}  // namespace d2e::idm
