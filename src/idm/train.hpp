// IDM training (`owl idm train`), with no libtorch in this header. See docs/idm.md.
#pragma once

#include "idm/config.hpp"

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

namespace d2e::idm {

// Limits on what one run may ask for (bad usage beyond them; docs/idm.md "Limits"): they bound the
// memory of the sample stream (8 bytes per sequence of an epoch and of a run) and of the frame loaders.
inline constexpr double kMaxDatasetWeight = 1000;              // -w: sequences per epoch = weight x dataset size
inline constexpr unsigned kMaxWorkers = 256;                   // --workers
inline constexpr size_t kMaxPrefetch = 1024;                   // --prefetch
inline constexpr int64_t kMaxRunSequences = int64_t(1) << 28;  // epoch length, and steps x global batch

struct TrainOptions {
  std::vector<std::string> train_dirs;  // FSL datasets (train split)
  std::vector<double> weights;          // per train dir (empty = all 1): samples per epoch = weight x size
  std::vector<std::string> val_dirs;    // FSL datasets (test split) for validation
  std::string run_dir;
  std::string preset = "tiny";
  std::string config_file;  // JSON {"model": {...}, "train": {...}} (overrides the preset)
  int epochs = 0;
  int64_t steps = 0;  // optimizer steps (wins over epochs)
  // Overrides of the train config (negative / empty = keep).
  int micro_batch = -1, grad_accum = -1, global_batch = -1;
  double lr = -1, weight_decay = -1, grad_clip = -1, warmup_ratio = -1;
  int warmup_steps = -2;
  std::optional<uint64_t> seed;
  int threads = 0;  // torch intra-op threads (0 = all cores / local world size)
  std::string device = "cpu";
  // Mixed precision of the forward pass: "bf16" (autocast to bfloat16; fp32 master weights, gradients and
  // optimizer state; the loss in fp32), "fp32", or "auto" (bf16 on CUDA and on CPUs with AVX512_BF16 or
  // AMX, where bf16 matrix products are ~3x fp32, else fp32).
  std::string precision = "auto";
  std::string dist_backend = "auto";  // c10d backend with WORLD_SIZE > 1: auto (nccl on cuda if built), gloo, nccl
  unsigned workers = 1;               // frame decoding threads per dataset
  size_t prefetch = 4;                // sequences decoded ahead, per dataset
  std::string media_root;             // default: each dataset's meta.json media_root
  int64_t checkpoint_every = 0;       // steps; 0 = only at the end (and on Ctrl-C)
  int64_t eval_every = 0;             // steps; 0 = only at the end
  size_t limit = 0;                   // use only the first N sequences of each training dataset (0 = all)
  int val_sequences = 32;             // per validation dataset
  // Acts probe (at every validation): greedy labeling of the first acts_probe_seconds of this recording
  // (an OWAMcap with screen and input topics, held out from training), scored against its own input:
  // the share of 50 ms bins where the model acted, where the player did and did not act.
  std::string acts_probe;
  double acts_probe_seconds = 10;
  int64_t plot_every = 10;  // steps between loss-plot refreshes
  bool resume = false;
  // Initial weights (a run directory, its model.safetensors or a checkpoint.pt): the architecture comes from
  // that run, the optimizer and schedule start fresh. Its vocabulary, image tokens and tau must match the data.
  std::string init;
  bool progress = true;
  int64_t stop_after = 0;  // stop (with a checkpoint) after this many steps of this run
  bool export_safetensors = true;
};

// Runs training in this process. Reads the torchrun environment (RANK, WORLD_SIZE, LOCAL_RANK,
// MASTER_ADDR, MASTER_PORT); with WORLD_SIZE > 1 gradients are all-reduced over a c10d process
// group: Gloo, or NCCL for --device cuda when libtorch was built with it (dist_backend "auto").
// Returns the process exit code (0 done, 1 bad input / NaN loss, 130 interrupted after a checkpoint).
int train(const TrainOptions& options);

// True when this libtorch build has c10d's ProcessGroupGloo.
bool have_gloo();
// True when this libtorch build has c10d's ProcessGroupNCCL (a CUDA libtorch).
bool have_nccl();
// The backend a job uses: "auto" picks nccl for a cuda device when available, else gloo; an
// unavailable or unsuitable choice is an std::invalid_argument naming what is missing.
std::string resolve_dist_backend(const std::string& requested, const std::string& device);

// Loads a run's weights from model.safetensors or a checkpoint.pt into a fresh model and re-exports
// them (the round trip used by tests). Returns the number of tensors.
size_t reexport_safetensors(const std::filesystem::path& in, const std::filesystem::path& out);

// "auto" resolved for a device: "bf16" or "fp32" (throws std::invalid_argument for anything else).
std::string resolve_precision(const std::string& precision, const std::string& device);
// Whether this CPU multiplies bfloat16 natively (AVX512_BF16 or AMX-BF16).
bool cpu_has_native_bf16();

// CPU threads for torch: its intra-op (OpenMP) threads and OpenBLAS's own pool, which at::set_num_threads leaves at
// the core count. A process told --threads 1 then uses one core: OpenBLAS's spinning second thread had made labeling
// ~7x slower beside one other busy process on 2 cores (docs/idm-inference.md). Without OpenBLAS, only torch's.
void set_cpu_threads(int threads);
// OpenBLAS's pool size, or -1 without OpenBLAS.
int openblas_threads();

}  // namespace d2e::idm
