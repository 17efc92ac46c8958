// Labeling speed (real-time factor = seconds of video per second of wall time) of the Algorithm 1
// loop in its cache modes, against recomputing the window for every generated event (the
// reference's method), best of N interleaved runs. Also how far each mode's labels are from exact
// mode's (owl idm eval metrics of MODE vs exact).
//
//   idm_label_bench [--video FILE] [--seconds 20] [--reps 3] [--window 2048]
//                   [--model RUN_DIR]   (only when built with d2e_idm: a real model)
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
  std::string video, model_path;
  double seconds = 20;
  int reps = 3;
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
    else {
      std::fprintf(stderr, "usage: %s [--video FILE] [--seconds S] [--reps N] [--window T] [--model RUN_DIR]\n",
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
    model = idm::open_inference_model(model_path);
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
  const idm::CacheMode modes[] = {idm::CacheMode::Recompute, idm::CacheMode::Exact, idm::CacheMode::Fast,
                                  idm::CacheMode::Chunked};
  std::map<idm::CacheMode, double> best;
  std::map<idm::CacheMode, idm::LabelStats> stats;
  std::map<idm::CacheMode, std::string> outputs;
  for (int r = 0; r < reps; ++r)
    for (auto m : modes) {
      idm::LabelConfig cfg;
      cfg.mode = m;
      cfg.max_context_tokens = window;
      cfg.max_duration_s = seconds;
      idm::Labeler lab(*model, cfg);
      auto in = idm::open_input(video, model->image_size(), cfg);
      auto out = lab.run(in);
      const double rtf = out.stats.realtime_factor();
      if (rtf > best[m]) best[m] = rtf, stats[m] = out.stats;
      if (r == 0 && out.stats.frames_failed)
        std::fprintf(stderr, "warning: %llu frames could not be decoded (black)\n",
                     static_cast<unsigned long long>(out.stats.frames_failed));
      if (r == 0) {
        auto path = (tmp / (std::string(idm::to_string(m)) + ".mcap")).string();
        idm::OutputMetadata meta;
        meta.values = idm::label_metadata(*model, cfg, lab.tau_ns(), model_name, video, "");
        idm::write_label_mcap(path, in, out, meta);
        outputs[m] = path;
      }
    }
  std::printf("idm_label_bench: %s, %.0f s of video, window %zu tokens, best of %d interleaved runs\n",
              model_name.c_str(), seconds, window, reps);
  std::printf("%-10s %10s %12s %9s %9s %11s %9s %10s %10s %10s\n", "mode", "RTF", "vs recompute", "prefills",
              "evictions", "tokens_in", "actions", "key_acc", "pearson_x", "scale_x");
  for (auto m : modes) {
    const auto& s = stats[m];
    auto e = idm::evaluate_files(outputs[idm::CacheMode::Exact], outputs[m], {}).metrics;
    auto f = [](const std::optional<double>& v) { return v ? fmt::format("{:.3f}", *v) : std::string("null"); };
    std::printf("%-10s %10.2f %11.2fx %9llu %9llu %11llu %9llu %10s %10s %10s\n", idm::to_string(m), best[m],
                best[m] / best[idm::CacheMode::Recompute], static_cast<unsigned long long>(s.prefills),
                static_cast<unsigned long long>(s.evictions),
                static_cast<unsigned long long>(s.prefill_tokens + s.appended_tokens),
                static_cast<unsigned long long>(s.actions), f(e.key_accuracy).c_str(), f(e.pearson_x).c_str(),
                f(e.scale_ratio_x).c_str());
  }
  std::printf("(key_acc, pearson_x, scale_x: owl idm eval of the mode's labels against exact mode's)\n");
  fs::remove_all(tmp);
  return 0;
}
