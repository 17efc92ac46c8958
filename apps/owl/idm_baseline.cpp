// owl idm baseline noop|motion INPUT... -o OUT: the IDM's non-learned baselines (issue 16, item 5).
//
//   owl idm baseline noop INPUT... -o OUT
//   owl idm baseline motion INPUT... -o OUT (--fit TRAIN.mcap... | --params P.json) [--save-params P.json]
//
// Inputs and outputs as `owl idm label` (videos, OWAMcap recordings or directories; OUT.mcap for one
// input, else a directory), so `owl idm eval GT PRED` scores the result. One command with two
// subcommands of its own (the registry has two levels: group "idm", name "baseline").
#include "command.hpp"

#include "idm/baseline.hpp"
#include "idm/label_batch.hpp"
#include "util/same_file.hpp"

#include <fmt/format.h>

#include <cstdio>
#include <memory>

using namespace d2e;

namespace {

std::string fmt_opt(const std::optional<double>& v) { return v ? fmt::format("{:.3f}", *v) : "null"; }

int finish(const idm::BaselineBatchResult& r) {
  std::fprintf(stderr, "%zu written, %zu failed\n", r.written, r.failed);
  return r.failed ? 1 : 0;
}

}  // namespace

static owl::Command baseline_cmd{
    "idm", "baseline",
    "Non-learned baselines to score IDMs against: noop (no actions), motion (mouse from image shift)",
    [](CLI::App& app) {
      app.require_subcommand(1);
      struct Opts {
        std::vector<std::string> inputs;
        std::string output, params_path, save_params, dump_shifts, region = "auto";
        std::vector<std::string> fit;
        double max_duration = 0;
        idm::MotionSettings settings;
        bool quiet = false;
      };
      auto noop = std::make_shared<Opts>();
      auto motion = std::make_shared<Opts>();

      auto* n = app.add_subcommand("noop", "Predict no actions: an OWAMcap with only the input's 20 Hz screens");
      n->add_option("INPUT", noop->inputs, "videos, .mcap recordings, or directories of them")->required();
      n->add_option("-o,--output", noop->output, "output directory (or OUT.mcap for a single input)")->required();
      n->add_option("--max-duration", noop->max_duration, "only the first S seconds of each input")
          ->check(CLI::NonNegativeNumber);
      n->add_flag("-q,--quiet", noop->quiet, "no progress");

      auto* m = app.add_subcommand(
          "motion",
          "Predict mouse/raw moves from the global image shift between consecutive frames (phase correlation), "
          "scaled by a least-squares fit on ground-truth recordings");
      m->add_option("INPUT", motion->inputs,
                    "videos, .mcap recordings, or directories of them (give them before --fit, or repeat --fit)");
      m->add_option("-o,--output", motion->output, "output directory (or OUT.mcap for a single input)");
      auto* fit = m->add_option("--fit", motion->fit,
                                "fit the parameters on these OWAMcap recordings (with video and mouse/raw moves)");
      auto* params = m->add_option("--params", motion->params_path, "use the parameters of this JSON file");
      fit->excludes(params);
      m->add_option("--save-params", motion->save_params, "write the parameters (fitted or loaded) as JSON");
      m->add_option("--max-duration", motion->max_duration, "only the first S seconds of each input and recording")
          ->check(CLI::NonNegativeNumber);
      auto* size = m->add_option("--size", motion->settings.size,
                                 "working resolution: frames are correlated at SIZE x SIZE (a power of two)")
                       ->capture_default_str();
      auto* region = m->add_option("--region", motion->region,
                                   "the part of the frame correlated, X0,Y0,X1,Y1 as fractions (0,0,1,0.6: the upper "
                                   "60 %, without a status bar); auto: the fit tries the whole frame, its centre and "
                                   "its upper part and keeps the best")
                         ->capture_default_str();
      auto* min_shift = m->add_option("--min-shift", motion->settings.min_shift_px,
                                      "no event when the shift is below this many source pixels")
                            ->check(CLI::NonNegativeNumber)
                            ->capture_default_str();
      auto* min_peak = m->add_option("--min-peak", motion->settings.min_peak,
                                     "no event when the correlation peak is below this (0..1)")
                           ->check(CLI::Range(0.0, 1.0))
                           ->capture_default_str();
      m->add_option("--dump-shifts", motion->dump_shifts,
                    "also write each input's estimated shifts as NAME.shifts.csv into this directory");
      m->add_flag("-q,--quiet", motion->quiet, "no progress");

      return owl::Run([=] {
        if (n->parsed()) {
          idm::BaselineBatchOptions b;
          b.inputs = noop->inputs, b.output = noop->output, b.kind = "noop";
          b.config.max_duration_s = noop->max_duration;
          b.progress = !noop->quiet;
          return finish(idm::run_baseline_batch(b));
        }
        auto& o = *motion;
        if (o.fit.empty() && o.params_path.empty())
          throw owl::UsageError("idm baseline motion: give --fit TRAIN.mcap... or --params P.json");
        if (!o.inputs.empty() && o.output.empty())
          throw owl::UsageError("idm baseline motion: INPUT given without -o OUT");
        if (o.inputs.empty() && !o.output.empty()) throw owl::UsageError("idm baseline motion: -o given without INPUT");
        if (o.inputs.empty() && o.save_params.empty())
          throw owl::UsageError("idm baseline motion: nothing to do (give INPUT... -o OUT, or --save-params)");
        {
          // what is read (inputs, --fit recordings, --params) is never written over: checked before any work
          std::vector<std::filesystem::path> read_files(o.fit.begin(), o.fit.end());
          if (!o.params_path.empty()) read_files.emplace_back(o.params_path);
          std::vector<std::pair<std::string, std::string>> plan;
          if (!o.inputs.empty()) plan = idm::plan_outputs(o.inputs, o.output);
          for (const auto& [in, out] : plan) read_files.emplace_back(in);
          if (!o.save_params.empty()) {
            d2e::ensure_output_distinct(o.save_params, read_files, "--save-params file");
            d2e::ensure_output_distinct(o.save_params + ".tmp", read_files, "temporary --save-params file");
          }
          if (!o.save_params.empty()) read_files.emplace_back(o.save_params);
          for (const auto& [in, out] : plan) {
            d2e::ensure_output_distinct(out, read_files, "output");
            d2e::ensure_output_distinct(out + ".tmp", read_files, "temporary output");
          }
        }
        const int sz = o.settings.size;
        if (sz < 8 || sz > 2048 || (sz & (sz - 1)) != 0)
          throw owl::UsageError(fmt::format("--size {}: must be a power of two from 8 to 2048", sz));
        std::vector<idm::MotionRegion> regions;  // the fit's candidates
        try {
          if (o.region == "auto") regions = idm::default_fit_regions();
          else o.settings.region = idm::MotionRegion::parse(o.region);
        } catch (const std::invalid_argument& e) {
          throw owl::UsageError(std::string("--region: ") + e.what());
        }
        idm::LabelConfig cfg;
        cfg.max_duration_s = o.max_duration;
        idm::MotionParams p;
        std::string source;
        if (!o.fit.empty()) {
          p = idm::fit_motion(o.fit, o.settings, cfg, !o.quiet, regions);
          source = "fit";
          for (auto& f : o.fit) source += " " + f;
          std::fprintf(
              stderr,
              "fit on %zu recording(s), region %s, %llu of %llu frame pairs above the thresholds: lag %.0f "
              "ms, dx = %.4g * sx + %.4g (pearson %s; of the predictions %s), dy = %.4g * sy + %.4g (pearson %s; %s)\n",
              o.fit.size(), p.settings.region.text().c_str(), static_cast<unsigned long long>(p.fit->samples),
              static_cast<unsigned long long>(p.fit->intervals), p.lag_ms, p.a_x, p.b_x,
              fmt_opt(p.fit->pearson_x).c_str(), fmt_opt(p.fit->predicted_pearson_x).c_str(), p.a_y, p.b_y,
              fmt_opt(p.fit->pearson_y).c_str(), fmt_opt(p.fit->predicted_pearson_y).c_str());
        } else {
          p = idm::MotionParams::load(o.params_path);
          source = o.params_path;
          // settings given on the command line win over the file's
          if (size->count()) p.settings.size = o.settings.size;
          if (region->count() && o.region != "auto") p.settings.region = o.settings.region;
          if (min_shift->count()) p.settings.min_shift_px = o.settings.min_shift_px;
          if (min_peak->count()) p.settings.min_peak = o.settings.min_peak;
        }
        if (!o.save_params.empty()) {
          p.save(o.save_params);
          if (!o.quiet) std::fprintf(stderr, "parameters written to %s\n", o.save_params.c_str());
        }
        if (o.inputs.empty()) return 0;
        idm::BaselineBatchOptions b;
        b.inputs = o.inputs, b.output = o.output, b.kind = "motion";
        b.params = p, b.params_source = source;
        b.dump_shifts = o.dump_shifts;
        b.config = cfg;
        b.progress = !o.quiet;
        return finish(idm::run_baseline_batch(b));
      });
    }};
