// owl idm eval GT PRED: score predicted actions against ground truth (evaluate.py's metrics).
#include "command.hpp"

#include "idm/eval.hpp"
#include "idm/plot.hpp"
#include "util/same_file.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>

using namespace d2e;
namespace fs = std::filesystem;

static owl::Group idm_group{"idm", "Inverse dynamics model: train (libtorch), pseudo-label videos, score predictions"};

namespace {

void write_text(const std::string& path, const std::string& text) {
  std::ofstream f(path, std::ios::binary);
  f << text;
  if (!f.flush()) throw std::runtime_error(path + ": cannot write");
}

std::vector<std::string> read_list(const std::string& path) {
  std::ifstream f(path);
  if (!f) throw std::runtime_error(path + ": cannot read the list");
  std::vector<std::string> out;
  std::string line;
  const fs::path base = fs::path(path).parent_path();
  while (std::getline(f, line)) {
    while (!line.empty() && (line.back() == '\r' || line.back() == ' ')) line.pop_back();
    if (line.empty() || line[0] == '#') continue;
    fs::path p(line);
    out.push_back((p.is_relative() ? base / p : p).string());
  }
  return out;
}

// All .mcap files under dir, by path relative to dir.
std::map<std::string, std::string> mcaps_under(const std::string& dir) {
  std::map<std::string, std::string> out;
  for (auto& e : fs::recursive_directory_iterator(dir))
    if (e.is_regular_file() && e.path().extension() == ".mcap")
      out[fs::relative(e.path(), dir).string()] = e.path().string();
  return out;
}

std::string safe_name(std::string s) {
  for (auto& c : s)
    if (c == '/' || c == '\\' || c == ' ') c = '_';
  if (s.size() > 5 && s.ends_with(".mcap")) s.resize(s.size() - 5);
  return s;
}

}  // namespace

static owl::Command eval_cmd{
    "idm", "eval",
    "Score predicted keyboard/mouse events against ground truth with evaluate.py's metrics (idm.md section 4)",
    [](CLI::App& app) {
      struct Opts {
        std::string gt, pred, json, plot, markdown, csv;
        idm::EvalOptions opt;
        bool reference_only = false;
      };
      auto o = std::make_shared<Opts>();
      app.add_option("GT", o->gt,
                     "ground-truth .mcap, or a directory (matched to PRED's files by relative path), or a .txt list "
                     "(one path per line, matched by line)")
          ->required();
      app.add_option("PRED", o->pred, "predicted .mcap, directory or .txt list (same form as GT)")->required();
      app.add_option("--bin-ms", o->opt.bin_ms, "bin size in milliseconds")
          ->check(CLI::PositiveNumber)
          ->capture_default_str();
      app.add_flag("--empty-bins-as-correct", o->opt.empty_bins_as_correct,
                   "a bin without keyboard (button) events on either side scores one correct sample");
      auto* json_opt = app.add_option(
          "--json", o->json,
          "the result as JSON (evaluate.py's keys): --json alone (or --json -) prints it instead of the summary, "
          "--json FILE writes it to FILE");
      json_opt->expected(0, 1);
      app.add_option("--plot", o->plot, "write a PNG per pair into this directory (dx, dy, keyboard timeline)");
      app.add_option("--markdown", o->markdown, "several pairs: write the per-game table (Markdown) to this file");
      app.add_option("--csv", o->csv, "several pairs: write the per-game table (CSV) to this file");
      app.add_flag("--reference-only", o->reference_only,
                   "one pair: print only evaluate.py's keys (no \"extra\" object)");
      return owl::Run([o, json_opt] {
        const bool json_stdout = json_opt->count() > 0 && (o->json.empty() || o->json == "-");
        if (json_stdout) o->json.clear();
        const bool dirs = fs::is_directory(o->gt), pred_dir = fs::is_directory(o->pred);
        const bool lists = o->gt.ends_with(".txt"), pred_list = o->pred.ends_with(".txt");
        if (dirs != pred_dir || lists != pred_list)
          throw owl::UsageError("GT and PRED must both be files, both directories or both .txt lists");
        // The reports (--json, --markdown, --csv) must not overwrite what is scored: checked before any work.
        auto check_reports = [&](const std::vector<fs::path>& inputs) {
          for (const auto* out : {&o->json, &o->markdown, &o->csv})
            if (!out->empty()) d2e::ensure_output_distinct(*out, inputs, "report");
          d2e::ensure_distinct_inputs([&] {
            std::vector<fs::path> outs;
            for (const auto* out : {&o->json, &o->markdown, &o->csv})
              if (!out->empty()) outs.emplace_back(*out);
            return outs;
          }());
        };
        if (!dirs && !lists) check_reports({o->gt, o->pred});
        if (!o->plot.empty()) fs::create_directories(o->plot);
        if (!dirs && !lists) {
          auto gt = idm::load_track(o->gt);
          auto pred = idm::load_track(o->pred);
          auto r = idm::evaluate_pair(gt, pred, o->opt);
          auto text = idm::metrics_json(r.metrics, o->reference_only) + "\n";
          // people get the summary; scripts ask for --json
          std::fputs(json_stdout ? text.c_str() : idm::summary_text(gt, pred, r).c_str(), stdout);
          if (!o->json.empty()) write_text(o->json, text);
          if (!o->plot.empty()) {
            auto png = (fs::path(o->plot) / (safe_name(fs::path(o->pred).filename().string()) + ".png")).string();
            idm::plot_pair(gt, pred, r, o->opt, png, fs::path(o->pred).filename().string());
            std::fprintf(stderr, "plot: %s\n", png.c_str());
          }
          return 0;
        }
        // Several pairs.
        std::vector<idm::EpisodeResult> eps;
        if (dirs) {
          auto g = mcaps_under(o->gt), p = mcaps_under(o->pred);
          for (auto& [rel, path] : g) {
            idm::EpisodeResult e;
            e.name = rel, e.gt = path;
            auto parent = fs::path(rel).parent_path();
            e.game = parent.empty() ? "-" : parent.begin()->string();
            auto it = p.find(rel);
            if (it == p.end()) e.error = fmt::format("{}: no prediction {}", path, (fs::path(o->pred) / rel).string());
            else e.pred = it->second;
            eps.push_back(std::move(e));
          }
          for (auto& [rel, path] : p)
            if (!g.count(rel)) std::fprintf(stderr, "warning: %s has no ground truth; not scored\n", path.c_str());
        } else {
          auto g = read_list(o->gt), p = read_list(o->pred);
          if (g.size() != p.size())
            throw owl::UsageError(fmt::format("{} lists {} files but {} lists {}", o->gt, g.size(), o->pred, p.size()));
          for (size_t i = 0; i < g.size(); ++i) {
            idm::EpisodeResult e;
            e.name = fs::path(g[i]).filename().string(), e.gt = g[i], e.pred = p[i];
            e.game = fs::path(g[i]).parent_path().filename().string();
            if (e.game.empty()) e.game = "-";
            eps.push_back(std::move(e));
          }
        }
        if (eps.empty()) throw std::runtime_error("no ground-truth .mcap files found in " + o->gt);
        {
          std::vector<fs::path> inputs{o->gt, o->pred};
          for (const auto& e : eps) {
            inputs.emplace_back(e.gt);
            if (!e.pred.empty()) inputs.emplace_back(e.pred);
          }
          check_reports(inputs);
        }
        size_t failed = 0;
        for (auto& e : eps) {
          if (e.error.empty()) {
            try {
              auto gt = idm::load_track(e.gt);
              auto pred = idm::load_track(e.pred);
              e.result = idm::evaluate_pair(gt, pred, o->opt);
              if (!o->plot.empty())
                idm::plot_pair(gt, pred, *e.result, o->opt, (fs::path(o->plot) / (safe_name(e.name) + ".png")).string(),
                               e.name);
            } catch (const std::exception& ex) {
              e.error = ex.what();
            }
          }
          if (!e.result) {
            ++failed;
            std::fprintf(stderr, "error: %s\n", e.error.c_str());
          }
        }
        auto json = idm::batch_json(eps, o->opt);
        if (!o->json.empty()) write_text(o->json, json);
        if (json_stdout) {
          std::fputs(json.c_str(), stdout);
          return failed ? 1 : 0;
        }
        auto md = idm::games_table(eps, o->opt, false);
        if (!o->markdown.empty()) write_text(o->markdown, md);
        if (!o->csv.empty()) write_text(o->csv, idm::games_table(eps, o->opt, true));
        std::fputs(md.c_str(), stdout);
        std::fprintf(stdout, "\n%zu pairs scored, %zu failed\n", eps.size() - failed, failed);
        return failed ? 1 : 0;
      });
    }};
