// Labeling speed (real-time factor = seconds of video per second of wall time) of the Algorithm 1
// loop in its cache modes, against recomputing the window for every generated event (the
// reference's method), best of N interleaved runs. Also how far each mode's labels are from exact
// mode's (owl idm eval metrics of MODE vs exact), and with --segments S the same modes labeled as S
// parallel segments (label_segments) against their sequential run: speed-up and label difference.
//
//   idm_label_bench [--video FILE] [--seconds 20] [--reps 3] [--window 2048]
//                   [--modes recompute,exact,fast,chunked] [--segments S] [--segment-overlap SEC]
//                   [--threads N] [--gt GT.mcap]
//                   [--model RUN_DIR]   (only when built with d2e_idm: a real model)
// --gt scores every row's labels against ground truth too (e.g. the recording the video comes from).
// Without --model it drives the scripted token source with an emulated transformer cost (per
// token: mlp_work + context_length x attn_work multiply-adds; per frame: frame_work), so the
// ratios show the loop's bookkeeping; absolute speeds need a real model.
#include "idm/eval.hpp"
#include "idm/label_batch.hpp"
#include "idm/labeler.hpp"
#include "idm/scripted_model.hpp"
#ifdef D2E_HAVE_IDM_TORCH
#include "idm/inference_model.hpp"
#endif

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <string>
#include <unistd.h>

using namespace d2e;
namespace fs = std::filesystem;

int main(int argc, char** argv) {
  std::string video, model_path, gt, modes_arg = "recompute,exact,fast,chunked";
  double seconds = 20, overlap = -1;
  int reps = 3, threads = 0;
  std::string precision = "fp32";
  unsigned segments = 1;
  size_t window = 2048;
  for (int i = 1; i < argc; ++i) {
    std::string a = argv[i];
    auto val = [&] {
      if (i + 1 >= argc) throw std::runtime_error(a + " needs a value");
      return std::string(argv[++i]);
    };
    if (a == "--video") video = val();
    else if (a == "--seconds") seconds = std::stod(val());
    else if (a == "--reps") reps = std::stoi(val());
    else if (a == "--window") window = std::stoul(val());
    else if (a == "--model") model_path = val();
    else if (a == "--modes") modes_arg = val();
    else if (a == "--segments") segments = static_cast<unsigned>(std::stoul(val()));
    else if (a == "--segment-overlap") overlap = std::stod(val());
    else if (a == "--threads") threads = std::stoi(val());
    else if (a == "--precision") precision = val();
    else if (a == "--gt") gt = val();
    else {
      std::fprintf(
          stderr,
          "usage: %s [--video FILE] [--seconds S] [--reps N] [--window T] [--modes LIST] [--segments S] "
          "[--segment-overlap SEC] [--threads N] [--precision fp32|bf16|auto] [--gt GT.mcap] [--model RUN_DIR]\n",
          argv[0]);
      return 2;
    }
  }
  const fs::path tmp = fs::temp_directory_path() / ("d2e_idm_bench_" + std::to_string(::getpid()));
  fs::create_directories(tmp);
  if (video.empty()) {
    // training layout (keyint 30, no B-frames, Matroska)
    video = (tmp / "bench.mkv").string();
    std::string cmd = fmt::format(
        "ffmpeg -nostdin -v error -y -f lavfi -i 'testsrc2=size=640x360:rate=30:duration={}' -c:v libx264 -preset "
        "veryfast -g 30 -bf 0 -pix_fmt yuv420p '{}'",
        seconds, video);
    if (std::system(cmd.c_str()) != 0) throw std::runtime_error("failed: " + cmd);
  }
  std::unique_ptr<idm::InferenceModel> model;
  std::string model_name;
  if (!model_path.empty()) {
#ifdef D2E_HAVE_IDM_TORCH
    model = idm::open_inference_model(model_path, "cpu", threads, precision);
    model_name = model_path;
#else
    std::fprintf(stderr, "this build has no libtorch model library (d2e_idm): --model is not available\n");
    return 2;
#endif
  } else {
    data::FactorizedEncoder enc;
    const auto vocab = (tmp / "vocab.json").string();
    std::ofstream(vocab) << enc.make_vocabulary().to_json().dump();
    idm::ScriptedModelConfig c;
    c.vocab_path = vocab;
    c.image_tokens = 64;
    c.image_size = 64;
    c.hash_policy = true;
    c.hash_positions = true;  // fast mode's growing positions change its output, as with RoPE
    c.mlp_work = 4000;
    c.attn_work = 8;
    c.frame_work = 400000;
    model = std::make_unique<idm::ScriptedModel>(c);
    model_name = "scripted (K=64, emulated cost mlp 4000 + 8/key per token, 400000 per frame)";
  }
  std::vector<idm::CacheMode> modes;
  for (size_t pos = 0; pos <= modes_arg.size();) {
    const size_t comma = std::min(modes_arg.find(',', pos), modes_arg.size());
    modes.push_back(idm::parse_cache_mode(modes_arg.substr(pos, comma - pos)));
    pos = comma + 1;
  }
  // rows: every mode sequentially, then (with --segments) every mode in segments
  struct Row {
    idm::CacheMode mode;
    unsigned segments;
    std::string name;
    double best = 0;
    idm::LabelStats stats;
    std::string output;
  };
  std::vector<Row> rows;
  auto add_row = [&](idm::CacheMode m, unsigned seg) {
    Row r;
    r.mode = m, r.segments = seg;
    r.name = seg > 1 ? fmt::format("{}/s{}", idm::to_string(m), seg) : std::string(idm::to_string(m));
    rows.push_back(std::move(r));
  };
  for (auto m : modes) add_row(m, 1);
  if (segments > 1)
    for (auto m : modes) add_row(m, segments);
  const auto has = [&](idm::CacheMode m) { return std::find(modes.begin(), modes.end(), m) != modes.end(); };
  const idm::CacheMode speed_base = has(idm::CacheMode::Recompute) ? idm::CacheMode::Recompute : modes.front();
  const idm::CacheMode label_base = has(idm::CacheMode::Exact) ? idm::CacheMode::Exact : modes.front();
  std::string load_before;
  std::ifstream("/proc/loadavg") >> load_before;
  for (int r = 0; r < reps; ++r)
    for (auto& row : rows) {
      idm::LabelConfig cfg;
      cfg.mode = row.mode;
      cfg.max_context_tokens = window;
      cfg.max_duration_s = seconds;
      cfg.segments = row.segments;
      cfg.segment_overlap_s = overlap;
      cfg.threads = threads;
      idm::Labeler lab(*model, cfg);
      auto in = idm::open_input(video, model->image_size(), cfg);
      auto out = row.segments > 1 ? idm::label_segments(*model, cfg, in) : lab.run(in);
      const double rtf = out.stats.realtime_factor();
      if (rtf > row.best) row.best = rtf, row.stats = out.stats;
      if (r == 0 && out.stats.frames_failed)
        std::fprintf(stderr, "warning: %llu frames could not be decoded (black)\n",
                     static_cast<unsigned long long>(out.stats.frames_failed));
      if (r == 0) {
        auto path =
            (tmp / (row.name.substr(0, row.name.find('/')) + (row.segments > 1 ? "_seg" : "") + ".mcap")).string();
        idm::OutputMetadata meta;
        meta.values = idm::label_metadata(*model, cfg, lab.tau_ns(), model_name, video, "");
        idm::write_label_mcap(path, in, out, meta);
        row.output = path;
      }
    }
  auto find_row = [&](idm::CacheMode m, unsigned seg) -> const Row& {
    for (auto& r : rows)
      if (r.mode == m && r.segments == seg) return r;
    throw std::logic_error("no row");
  };
  std::string load_after;
  std::ifstream("/proc/loadavg") >> load_after;
  std::printf(
      "idm_label_bench: %s, %.0f s of video, window %zu tokens, threads %d, best of %d interleaved runs; "
      "load %s -> %s\n",
      model_name.c_str(), seconds, window, threads, reps, load_before.c_str(), load_after.c_str());
  if (segments > 1) {
    idm::Labeler lab(*model, {});
    idm::LabelConfig c;
    c.max_context_tokens = window;
    c.segment_overlap_s = overlap;
    std::printf("segments: %u, warm-up %.2f s (%s)\n", segments, idm::segment_overlap_ns(lab.ids(), c) / 1e9,
                overlap < 0 ? "auto: the span of a window of screens" : "--segment-overlap");
  }
  std::printf("%-12s %8s %9s %8s %9s %10s %8s %7s %8s %9s %8s", "row", "RTF", "speed-up", "prefills", "evictions",
              "tokens_in", "warm-up", "actions", "key_acc", "pearson_x", "scale_x");
  if (!gt.empty()) std::printf(" | %8s %8s %9s %9s %8s", "GT:key", "GT:btn", "GT:pear_x", "GT:pear_y", "GT:acts");
  std::printf("\n");
  auto f = [](const std::optional<double>& v) { return v ? fmt::format("{:.3f}", *v) : std::string("null"); };
  for (auto& row : rows) {
    const auto& s = row.stats;
    const Row& speed_ref = row.segments > 1 ? find_row(row.mode, 1) : find_row(speed_base, 1);
    const Row& label_ref = row.segments > 1 ? find_row(row.mode, 1) : find_row(label_base, 1);
    auto e = idm::evaluate_files(label_ref.output, row.output, {}).metrics;
    std::printf("%-12s %8.2f %8.2fx %8llu %9llu %10llu %8llu %7llu %8s %9s %8s", row.name.c_str(), row.best,
                row.best / speed_ref.best, static_cast<unsigned long long>(s.prefills),
                static_cast<unsigned long long>(s.evictions),
                static_cast<unsigned long long>(s.prefill_tokens + s.appended_tokens),
                static_cast<unsigned long long>(s.warmup_screens), static_cast<unsigned long long>(s.actions),
                f(e.key_accuracy).c_str(), f(e.pearson_x).c_str(), f(e.scale_ratio_x).c_str());
    if (!gt.empty()) {
      auto g = idm::evaluate_files(gt, row.output, {}).metrics;
      std::printf(" | %8s %8s %9s %9s %8llu", f(g.key_accuracy).c_str(), f(g.button_accuracy).c_str(),
                  f(g.pearson_x).c_str(), f(g.pearson_y).c_str(), static_cast<unsigned long long>(s.actions));
    }
    std::printf("\n");
  }
  std::printf(
      "(speed-up: RTF over %s's, for a /sS row over the same mode's sequential run; key_acc, pearson_x, "
      "scale_x: owl idm eval of the row's labels against %s's, for a /sS row against the same mode's "
      "sequential labels; warm-up: screens labeled only as segment warm-up)\n",
      idm::to_string(speed_base), idm::to_string(label_base));
  fs::remove_all(tmp);
  return 0;
}
