// owl data events: OWAMcap recordings -> event dataset (Stage 1); owl data merge: join shards.
#include "command.hpp"

#include "data/event_dataset.hpp"
#include "util/allocator.hpp"
#include "util/progress.hpp"
#include "util/same_file.hpp"

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <thread>

using namespace d2e;

namespace {

void print_episode(const std::string& line) {
  auto j = nlohmann::json::parse(line);
  const auto& ev = j["events"];
  const auto& bad = j["bad"];
  uint64_t nbad = bad["unsupported"].get<uint64_t>() + bad["out_of_range"].get<uint64_t>() +
                  bad["missing_media"].get<uint64_t>();
  if (j.contains("error")) {
    fmt::print("  {} [{}]: SKIPPED: {}\n", j["path"].get<std::string>(), j["split"].get<std::string>(),
               j["error"].get<std::string>());
    return;
  }
  fmt::print(
      "  {} [{}]: {} interval(s), {:.1f} s kept; events {} keyboard / {} mouse/raw / {} screen; bad {} "
      "(unsupported {}, out of range {}, missing media {})\n",
      j["path"].get<std::string>(), j["split"].get<std::string>(), j["intervals"].size(),
      j["kept_ns"].get<int64_t>() / 1e9, ev["keyboard"].get<uint64_t>(), ev["mouse/raw"].get<uint64_t>(),
      ev["screen"].get<uint64_t>(), nbad, bad["unsupported"].get<uint64_t>(), bad["out_of_range"].get<uint64_t>(),
      bad["missing_media"].get<uint64_t>());
  for (const auto& ex : j["bad_examples"]) fmt::print("      skipped: {}\n", ex.get<std::string>());
}

void print_total(const std::string& out, const data::EventDatasetSummary& s) {
  const auto& t = s.total;
  fmt::print(
      "{}: {} episodes ({} train, {} test, {} skipped files), {:.1f} s kept, {} events ({} keyboard, {} mouse/raw, "
      "{} screen), bad input skipped: {} (unsupported {}, out of range {}, missing media {})\n",
      out, s.episodes, s.train, s.test, s.failed, t.kept_ns / 1e9, t.events[0] + t.events[1] + t.events[2], t.events[0],
      t.events[1], t.events[2], t.bad_total(), t.bad[0], t.bad[1], t.bad[2]);
  if (!t.ignored_topics.empty()) {
    std::string ig;
    for (auto& [k, v] : t.ignored_topics) ig += fmt::format("{}{} ({})", ig.empty() ? "" : ", ", k, v);
    fmt::print("  topics not kept: {}\n", ig);
  }
}

// A gameplay corpus folder (owl corpus record: manifest.json with "d2e_corpus") stands for the
// .mcap files of its usable episodes (status ok); failed or interrupted ones are left out. Their
// train/test split from the manifest goes into `splits` (path -> split).
std::vector<std::string> corpus_inputs(const std::vector<std::string>& inputs,
                                       std::map<std::string, std::string>& splits) {
  namespace fs = std::filesystem;
  std::vector<std::string> out;
  for (const auto& in : inputs) {
    const fs::path manifest = fs::path(in) / "manifest.json";
    std::ifstream f(manifest);
    nlohmann::json m;
    if (!fs::is_directory(in) || !f || !(m = nlohmann::json::parse(f, nullptr, false)).is_object() ||
        !m.contains("d2e_corpus")) {
      out.push_back(in);
      continue;
    }
    size_t used = 0, left = 0;
    for (const auto& e : m.value("episodes", nlohmann::json::array())) {
      if (e.value("status", "") != "ok") {
        ++left;
        continue;
      }
      out.push_back((fs::path(in) / e["files"].value("mcap", "")).lexically_normal().string());
      if (auto sp = e.value("split", ""); sp == "train" || sp == "test")
        splits[fs::weakly_canonical(fs::absolute(out.back())).generic_string()] = sp;  // as the recordings are found
      ++used;
    }
    fmt::print("{}: corpus manifest: {} usable episode(s), {} failed/interrupted left out\n", in, used, left);
  }
  return out;
}

}  // namespace

static owl::Command events_cmd{
    "data", "events",
    "Convert OWAMcap recordings into an event dataset (Stage 1: intervals, resampling, train/test split)",
    [](CLI::App& app) {
      struct Opts {
        std::vector<std::string> inputs;
        std::string output, intervals = "inactivity", on_bad = "error", shard;
        std::vector<std::string> topics = {"screen", "keyboard", "mouse/raw"}, given;
        bool from_abs = false, no_check_media = false, follow_symlinks = false;
        double screen_gap = 1.0, input_gap = 5.0, screen_hz = 20, mouse_hz = 20, test_fraction = 0.0;
        uint64_t seed = 42;
        unsigned threads = 0;
      };
      auto o = std::make_shared<Opts>();
      app.add_option("INPUT", o->inputs,
                     ".mcap files or directories (searched recursively; a corpus folder of `owl corpus record` gives "
                     "its usable episodes from manifest.json)")
          ->required();
      app.add_option("-o,--output", o->output, "output directory")->required();
      app.add_option("--topics", o->topics, "topics kept (screen, keyboard, mouse/raw)")->capture_default_str();
      app.add_flag(
          "--mouse-from-absolute", o->from_abs,
          "derive mouse/raw (relative movement, buttons, wheel) from the absolute `mouse` topic, for recordings "
          "without mouse/raw");
      app.add_option("--intervals", o->intervals,
                     "inactivity: split at screen gaps > --screen-gap or input gaps > --input-gap; all: whole file; "
                     "given: the --interval list")
          ->check(CLI::IsMember({"inactivity", "all", "given"}))
          ->capture_default_str();
      app.add_option("--screen-gap", o->screen_gap, "inactivity: screen gap (s) that ends an interval")
          ->check(CLI::PositiveNumber)
          ->capture_default_str();
      app.add_option("--input-gap", o->input_gap, "inactivity: keyboard/mouse gap (s) that ends an interval")
          ->check(CLI::PositiveNumber)
          ->capture_default_str();
      app.add_option("--interval", o->given, "given: START:END in seconds after the file's first message (repeatable)");
      app.add_option("--screen-hz", o->screen_hz, "screen rate after dropping (0 = keep all)")
          ->check(CLI::NonNegativeNumber)
          ->capture_default_str();
      app.add_option("--mouse-hz", o->mouse_hz, "mouse movement rate after summing (0 = keep all)")
          ->check(CLI::NonNegativeNumber)
          ->capture_default_str();
      auto* test_fraction_opt =
          app.add_option(
                 "--test-fraction", o->test_fraction,
                 "fraction of episodes in the test split (by path hash and seed); a corpus folder's episodes keep the "
                 "manifest's split unless this is given")
              ->check(CLI::Range(0.0, 1.0))
              ->capture_default_str();
      app.add_option("--seed", o->seed, "split seed")->capture_default_str();
      app.add_option(
             "--on-bad", o->on_bad,
             "bad input (unsupported messages, out-of-range values, missing/unreadable media, unreadable files): "
             "error (stop with file, topic, time) or skip (skip and count per episode)")
          ->check(CLI::IsMember({"error", "skip"}))
          ->capture_default_str();
      app.add_flag("--no-check-media", o->no_check_media, "do not open the videos to check that frames exist");
      app.add_flag("--follow-symlinks", o->follow_symlinks,
                   "search directories reached through symbolic links too (each directory once: loops are skipped)");
      app.add_option("--shard", o->shard,
                     "I/N: convert only the recordings with index % N == I (join with owl data merge)");
      app.add_option("-j,--threads", o->threads,
                     "worker threads (default: all cores); the output does not depend on it");
      return owl::Run([o, test_fraction_opt] {
        d2e::use_batch_allocator();  // util/allocator.hpp: no page-fault churn on large vectors
        data::EventDatasetConfig cfg;
        auto& s = cfg.stage1;
        s.topics = o->topics;
        for (const auto& t : s.topics)
          if (std::find(data::stage1_supported_topics().begin(), data::stage1_supported_topics().end(), t) ==
              data::stage1_supported_topics().end())
            throw owl::UsageError("--topics: '" + t + "' is not supported (supported: screen, keyboard, mouse/raw)");
        s.mouse_from_absolute = o->from_abs;
        s.intervals = o->intervals == "all"     ? data::IntervalMode::All
                      : o->intervals == "given" ? data::IntervalMode::Given
                                                : data::IntervalMode::Inactivity;
        if (s.intervals == data::IntervalMode::Given && o->given.empty())
          throw owl::UsageError("--intervals given needs at least one --interval START:END");
        for (const auto& g : o->given) {
          auto c = g.find(':');
          try {
            if (c == std::string::npos) throw std::invalid_argument("no ':'");
            double a = std::stod(g.substr(0, c)), b = std::stod(g.substr(c + 1));
            if (!(a >= 0 && b > a)) throw std::invalid_argument("need 0 <= START < END");
            s.given.push_back({a, b});
          } catch (const std::exception& e) {
            throw owl::UsageError("--interval '" + g + "': expected START:END seconds (" + e.what() + ")");
          }
        }
        s.screen_gap_s = o->screen_gap, s.input_gap_s = o->input_gap;
        s.screen_hz = o->screen_hz, s.mouse_hz = o->mouse_hz;
        s.on_bad = o->on_bad == "skip" ? data::BadEventPolicy::Skip : data::BadEventPolicy::Error;
        s.check_media = !o->no_check_media;
        cfg.test_fraction = o->test_fraction, cfg.seed = o->seed;
        cfg.follow_symlinks = o->follow_symlinks;
        cfg.threads = o->threads ? o->threads : std::max(1u, std::thread::hardware_concurrency());
        if (!o->shard.empty()) {
          unsigned i = 0, n = 0;
          char slash = 0;
          if (std::sscanf(o->shard.c_str(), "%u%c%u", &i, &slash, &n) != 3 || slash != '/' || n == 0 || i >= n)
            throw owl::UsageError("--shard '" + o->shard + "': expected I/N with 0 <= I < N");
          cfg.shard_index = i, cfg.shard_count = n;
        }
        d2e::ensure_output_distinct(o->output, {o->inputs.begin(), o->inputs.end()}, "output directory");
        d2e::Progress progress("converting", 0, "recordings");
        std::vector<std::string> lines;
        std::map<std::string, std::string> corpus_splits;
        auto inputs = corpus_inputs(o->inputs, corpus_splits);
        // A corpus keeps the train/test split it was recorded with, unless --test-fraction asks for another.
        if (test_fraction_opt->count() == 0) cfg.given_splits = std::move(corpus_splits);
        else if (!corpus_splits.empty())
          fmt::print("--test-fraction {}: the corpus manifest's train/test split is not used\n", o->test_fraction);
        auto sum = data::build_event_dataset(inputs, o->output, cfg, &progress,
                                             [&](const std::string& l) { lines.push_back(l); });
        progress.finish();
        for (const auto& sk : sum.skipped) std::fprintf(stderr, "owl: skipped %s\n", sk.c_str());
        size_t shown = 0;
        for (const auto& l : lines) {
          if (shown++ == 20) {
            fmt::print("  ... {} more episodes (see {}/episodes.jsonl)\n", lines.size() - 20, o->output);
            break;
          }
          print_episode(l);
        }
        print_total(o->output, sum);
        return 0;
      });
    }};

static owl::Command merge_cmd{
    "data", "merge", "Join the shards of `owl data events --shard I/N` into one event dataset", [](CLI::App& app) {
      auto dirs = std::make_shared<std::vector<std::string>>();
      auto out = std::make_shared<std::string>();
      auto partial = std::make_shared<bool>(false);
      app.add_option("SHARD", *dirs, "shard directories")->required();
      app.add_option("-o,--output", *out, "output directory")->required();
      app.add_flag("--allow-partial", *partial, "merge shards that are not one complete set (recorded in meta.json)");
      return owl::Run([dirs, out, partial] {
        d2e::ensure_output_distinct(*out, {dirs->begin(), dirs->end()}, "output directory");
        auto sum = data::merge_event_datasets(*dirs, *out, *partial);
        print_total(*out, sum);
        return 0;
      });
    }};
