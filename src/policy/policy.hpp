// d2e::policy — an openvla-oft style policy for the d2e sim tasks, trained from the expert demos
// (docs/sim.md). libtorch stays inside policy.cpp; this header is torch-free.
//
// Network: the current camera image as vision tokens (8x8 patches of a 64 px image, linear patch
// embedding + learned positions), the task as one token, proprio through a small MLP projector as
// one token, and K x A_max action placeholder positions (K = 8 chunk steps, A_max = 4); a
// bidirectional transformer over all of them predicts the whole chunk in one forward pass; the
// placeholder states go through openvla-oft's L1 regression head (reshape to (K, A*D), LayerNorm,
// Linear, ReLU, 2 residual MLP blocks, LayerNorm, Linear to A). Loss: mean L1 to the normalised
// chunk. Actions and proprio are normalised per task with 1st/99th percentile bounds to [-1, 1].
// The chunk is executed open-loop; the gripper action is binarised to +-1.
//
// The backbone (parameters named "backbone.*": patch embedding, positions, transformer blocks) is
// the part a pretrained model replaces: TrainOptions::init loads a torch archive's matching
// "backbone.*" tensors, and refuses one whose shapes differ (both shapes named).
#pragma once

#include "sim/policy.hpp"

#include <functional>
#include <memory>
#include <string>

namespace d2e::policy {

struct TrainOptions {
  std::string demos;  // folder written by owl sim demos
  std::string out;    // run folder: policy.pt, config.json, loss.csv
  std::string init;   // empty or "scratch": random init; else a torch archive holding backbone.* tensors
  int steps = 2000, batch = 32, chunk = 8, dim = 128, layers = 3, heads = 4;
  double lr = 3e-4;
  uint64_t seed = 0;
  int threads = 0;                                    // 0: libtorch's default
  std::function<void(int step, double loss)> on_log;  // every 25 steps
};

struct TrainSummary {
  int samples = 0, episodes = 0;
  double first_loss = 0, final_loss = 0;  // mean over the first / last 25 steps
};

TrainSummary train(const TrainOptions& options);

// A trained run as a sim::Policy (throws sim::SimError when the folder is not a run).
std::unique_ptr<sim::Policy> load_policy(const std::string& run_dir);

}  // namespace d2e::policy
