// One IDM training step (forward, loss, backward, AdamW) on synthetic sequences with the FSL
// layout, timed, in fp32 or with the forward pass under bf16 autocast as `owl idm train --precision bf16`
// runs it; and the CPU's float32 and bfloat16 matrix-multiply peaks, measured in the same process.
// bench/idm/run.sh runs this next to bench/idm/pytorch_step.py (the same architecture and batch in
// Python PyTorch) and prints the comparison.
//
//   idm_train_bench --preset tiny --batch 4 --seq 1024 --steps 5 --threads 2 [--precision fp32|bf16] [--peak]
//                   [--memory] [--glibc-malloc]
// Output: one JSON line.
#include "idm/autocast.hpp"
#include "idm/model.hpp"
#include "util/allocator.hpp"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <string>

using namespace d2e;
using Clock = std::chrono::steady_clock;

namespace {

double now_s() { return std::chrono::duration<double>(Clock::now().time_since_epoch()).count(); }

// Best-of-N GFLOP/s of a square matmul in `dtype` (what libtorch's BLAS or oneDNN reaches on this CPU).
double matmul_peak(int n, int reps, torch::ScalarType dtype) {
  auto a = torch::randn({n, n}).to(dtype), b = torch::randn({n, n}).to(dtype);
  auto c = torch::mm(a, b);
  double best = 1e30;
  for (int r = 0; r < reps; ++r) {
    double t0 = now_s();
    c = torch::mm(a, b);
    best = std::min(best, now_s() - t0);
  }
  return 2.0 * n * n * double(n) / best / 1e9;
}

long vm_hwm_kb() {
  std::ifstream in("/proc/self/status");
  std::string line;
  while (std::getline(in, line))
    if (line.rfind("VmHWM:", 0) == 0) return std::stol(line.substr(6));
  return -1;
}

}  // namespace

int main(int argc, char** argv) {
  std::string preset = "tiny";
  int batch = 4, seq = 1024, steps = 5, threads = 2, vocab = 296;
  std::string precision = "fp32";
  bool peak = false, memory = false, glibc_malloc = false;
  for (int i = 1; i < argc; ++i) {
    std::string a = argv[i];
    auto next = [&] { return std::string(argv[++i]); };
    if (a == "--preset") preset = next();
    else if (a == "--batch") batch = std::stoi(next());
    else if (a == "--seq") seq = std::stoi(next());
    else if (a == "--steps") steps = std::stoi(next());
    else if (a == "--threads") threads = std::stoi(next());
    else if (a == "--precision") precision = next();
    else if (a == "--peak") peak = true;
    else if (a == "--memory") memory = true;
    else if (a == "--glibc-malloc") glibc_malloc = true;
    else {
      std::fprintf(stderr,
                   "usage: idm_train_bench [--preset P] [--batch B] [--seq L] [--steps N] [--threads T] "
                   "[--precision fp32|bf16] [--peak] [--memory] [--glibc-malloc]\n");
      return 2;
    }
  }
  if (precision != "fp32" && precision != "bf16") {
    std::fprintf(stderr, "idm_train_bench: --precision must be fp32 or bf16, not '%s'\n", precision.c_str());
    return 2;
  }
  const bool bf16 = precision == "bf16";
  // as `owl idm train` runs (util/allocator.hpp); --glibc-malloc keeps glibc's defaults, for comparison
  if (!glibc_malloc) d2e::use_batch_allocator();
  at::set_num_threads(threads);
  at::set_num_interop_threads(1);
  nlohmann::json out = {{"impl", "d2e"}, {"preset", preset},   {"batch", batch},
                        {"seq", seq},    {"threads", threads}, {"precision", precision}};
  if (peak) {
    out["matmul_gflops"] = matmul_peak(1024, 10, torch::kFloat);
    out["matmul_gflops_bf16"] = matmul_peak(1024, 10, torch::kBFloat16);
  }

  auto cfg = idm::ModelConfig::preset(preset);
  cfg.vocab_size = vocab;
  cfg.pad_id = 0;
  cfg.image_token_id = 1;
  const int K = cfg.image_tokens(), period = K + 34, frames_per_seq = seq / period;
  // the same layout as pytorch_step.py: every `period` tokens a run of K image-context tokens (id 1)
  auto tokens = torch::empty({batch, seq}, torch::kLong);
  auto* tp = tokens.data_ptr<int64_t>();
  for (int b = 0; b < batch; ++b)
    for (int t = 0; t < seq; ++t) {
      const int p = t % period;
      tp[b * seq + t] = (p < K && t / period < frames_per_seq) ? 1 : 2 + (b * 7919 + t * 104729) % (vocab - 2);
    }
  auto mask = tokens.index({torch::indexing::Slice(), torch::indexing::Slice(1, torch::indexing::None)}).ne(1);
  torch::manual_seed(0);
  auto pixels = torch::randint(0, 256, {batch * frames_per_seq, cfg.vision.image_size, cfg.vision.image_size, 3},
                               torch::kByte);
  idm::IdmModel model(cfg);
  torch::optim::AdamW opt(model->parameters(), torch::optim::AdamWOptions(1e-4).weight_decay(0.1));
  std::vector<double> times;
  for (int s = 0; s < steps + 1; ++s) {  // the first step is warm-up
    double t0 = now_s();
    torch::Tensor lg;
    {
      idm::Autocast ac(bf16, torch::kCPU);
      lg = model->forward(tokens, model->encode_frames(pixels));
    }
    auto l = idm::next_token_loss(lg.to(torch::kFloat), tokens, mask.to(torch::kByte),
                                  torch::zeros_like(mask, torch::kByte), torch::zeros_like(mask, torch::kByte));
    (l.sum / l.count).backward();
    opt.step();
    opt.zero_grad();
    if (s > 0) times.push_back(now_s() - t0);
  }
  std::sort(times.begin(), times.end());
  const double best = times.front(), median = times[times.size() / 2];
  const double tok = double(batch) * seq;
  const double flops = 3.0 * (tok * cfg.lm_flops_per_token(seq) +
                              double(batch) * frames_per_seq * cfg.vision_flops_per_frame());
  out["parameters"] = cfg.parameter_count();
  out["frames"] = batch * frames_per_seq;
  out["step_s_best"] = best;
  out["step_s_median"] = median;
  out["tokens_per_s"] = tok / best;
  out["train_gflop_per_step"] = flops / 1e9;
  out["achieved_gflops"] = flops / best / 1e9;
  // against the peak of the precision the step's matrix products run in
  if (peak) out["mfu"] = flops / best / 1e9 / out[bf16 ? "matmul_gflops_bf16" : "matmul_gflops"].get<double>();
  if (memory) out["peak_rss_mb"] = double(vm_hwm_kb()) / 1024.0;
  std::printf("%s\n", out.dump().c_str());
  return 0;
}
