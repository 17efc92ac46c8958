// d2e::policy — an openvla-oft style policy for the d2e sim tasks, trained from the expert demos
// (docs/sim.md). libtorch stays inside policy.cpp; this header is torch-free.
//
// Network (idm.md section 6, Stage B): the backbone is a Generalist-IDM (d2e::idm::IdmModel): its vision encoder
// and projector turn the current camera image (resized to the backbone's input size) into K image tokens (with
// demos of two views, owl sim demos --second-view: each camera's K tokens plus a learned view embedding), then its
// decoder runs over [image tokens, task token (learned embedding of the task index), proprio token (2-layer MLP),
// chunk x A_max action placeholders (chunk = 8, A_max = 4)], causal over the prefix as the backbone was pretrained
// and bidirectional among the placeholders, which see the whole prefix: the whole chunk comes out of one forward
// pass. The placeholder states go through openvla-oft's L1 regression head (reshape to (chunk, A*D), LayerNorm,
// Linear, ReLU, 2 residual MLP blocks, LayerNorm, Linear to A). Loss: mean L1 to the normalised chunk. Actions and
// proprio are normalised per task with 1st/99th percentile bounds to [-1, 1]. The chunk is executed open-loop; the
// gripper action is binarised to +-1.
//
// The backbone's parameters are "backbone.*" under the IDM's own names (vision.*, projector.*, lm.*). Its
// architecture is a preset or model config (TrainOptions::backbone), or, by default, that of TrainOptions::init:
// a Generalist-IDM run (owl idm train: run folder, model.safetensors or checkpoint.pt), whose weights are copied in
// (VAPT), or another policy run (policy.pt). A tensor missing or of another shape is refused, both shapes named.
#pragma once

#include "sim/policy.hpp"

#include <cstdint>
#include <functional>
#include <memory>
#include <random>
#include <string>

namespace d2e::policy {

// Bounds of the training options (owl sim train's flags).
inline constexpr int kMaxBatch = 4096;
inline constexpr int kMaxChunk = 256;
inline constexpr int kMaxThreads = 1024;
inline constexpr int kMaxShift = 64;
inline constexpr int kMaxEventWeight = 1000;
inline constexpr double kMaxAuxOracle = 100;

struct TrainOptions {
  std::string demos;  // folder written by owl sim demos
  std::string out;    // run folder: policy.pt, config.json, loss.csv
  std::string init;   // empty or "scratch": random init; an IDM run / model.safetensors / checkpoint.pt; a policy run
  std::string backbone;  // empty: --init's architecture (tiny from scratch); a preset or a model-config .json
  int steps = 2000, batch = 32, chunk = 8;
  double lr = 3e-4;
  // The backbone's (vision encoder, projector and LM) own learning rate, under the same schedule; the heads, the
  // task embedding and the proprio projection keep `lr`. 0 (default): `lr` for everything, one parameter group.
  // The paper fine-tunes its pretrained backbones gently (LIBERO through LoRA; CANVAS at 2e-5 for the LM against
  // 5e-5 for the projector and vision); issue 26: a VAPT start at the heads' rate may lose what it brought.
  double backbone_lr = 0;
  uint64_t seed = 0;
  int threads = 0;  // 0: libtorch's default
  // How training steps are drawn: "task" (default) picks a task uniformly among those in the demos, then a
  // step of it; "uniform" picks any step (a task with short episodes is then rare: reach was 355 of
  // 11 780 demo steps, 3 %, against nav's 45.6 %; issue 26).
  std::string sampling = "task";
  // Steps at a gripper change or a change of the expert's phase (the step whose gripper command or phase differs
  // from the step before it in the same episode; event_steps) are drawn `event_weight` times as
  // often as the others (1: no weighting). Issue 26: a pick expert closes the gripper at the grasp point in about one
  // step per demo, so under plain sampling the state "at the block, gripper open" was seen about 0.4 times in 15 000 x
  // 32 draws; the policy learned the median there, "stay open", and hovered at the exact grasp point.
  int event_weight = 1;
  // Auxiliary target (privileged information, issue 26): > 0 needs demos made with --oracle-goal --oracle-object;
  // their goal and object positions are then not an input but what a linear head on the image tokens must predict
  // (mean L1 on the normalised positions, times aux_oracle, added to the action loss). The run's inputs are the
  // camera and the task's own proprio, as a camera-only run's; the head teaches the vision encoder where the
  // marker, the block and the goal are. 0: off.
  double aux_oracle = 0;
  // With aux_oracle: the policy also reads the head's prediction (the positions estimated from the image),
  // beside proprio, as the state oracle reads the true ones; the head's output is detached there, so it learns
  // from its target alone. Still camera-only at run time.
  bool aux_input = false;
  // The backbone's frame pair (a frame_pair IDM sees [frame, frame - previous frame]): true gives it the frame
  // before each step in its episode (the step itself at an episode's first step: zero motion), as the IDM was
  // pretrained; false (default) gives it no previous frame, so its motion channels are zero. Needs a backbone
  // with frame_pair; a shifted image (shift) and its previous frame move together.
  bool motion = false;
  // The forward passes: fp32, bf16 (autocast; weights, gradients and AdamW state stay fp32, the L1 loss is
  // taken in fp32) or auto (bf16 on CPUs that multiply bf16 natively, as owl idm train). The run keeps it in
  // config.json, and owl sim eval acts in the same precision. Default auto: bench/vapt/train_precision.sh
  // measured bf16 1.63x faster end to end here, with the same L1 curve.
  std::string precision = "auto";
  // Image augmentation (openvla-oft, DrQ): each training image is shifted by up to `shift` pixels in x and y at
  // the backbone's input size (edge pixels repeated), a new shift per sample and step. 0: none.
  int shift = 0;
  // Learning-rate schedule: "cosine" (linear warm-up over `warmup` steps, then cosine decay to 0.1 x lr at the
  // last step) or "constant". Default cosine: at a constant rate the camera-only policy never found reach's
  // marker (0/50 after 1500 and 6000 steps; with the warm-up and decay 14/50, docs/results/vapt-image.md).
  std::string schedule = "cosine";
  int warmup = -1;  // -1: min(200, steps / 10)
  // Checkpoints (checkpoint.pt, optimizer.pt, train_state.json in `out`) every `checkpoint_every` steps (0: none)
  // and when should_stop() turns true; resume continues from them: the same demos and options give the same
  // weights as a run without the interruption. stop_after > 0 ends this invocation after that many steps, with a
  // checkpoint, without the final policy.pt.
  int checkpoint_every = 1000;
  bool resume = false;
  int stop_after = 0;
  std::function<bool()> should_stop;  // polled after every step (e.g. SIGINT / SIGTERM seen)
  // every 25 steps: the mean action L1 and, with aux_oracle, the auxiliary head's (else NaN)
  std::function<void(int step, double loss, double aux)> on_log;
};

// Draws one training step index among `step_task.size()` steps (step_task[i] = the task of step i) as
// `sampling` says ("task" or "uniform"; by_task holds the step indices of each task, empty ones allowed).
// options.warmup, with -1 resolved to min(200, steps / 10).
int warmup_steps(const TrainOptions& options);

// The learning rate of step `step` (1-based) of `options.steps` under options.schedule and options.warmup.
double learning_rate(const TrainOptions& options, int step);

// The augmentation of TrainOptions::shift on one S x S RGB image (row-major, 3 bytes a pixel): dst's pixel
// (x, y) is src's (x + dx, y + dy), coordinates clamped to the image (edge pixels repeated).
void shift_image(const uint8_t* src, uint8_t* dst, int size, int dx, int dy);
int64_t sample_step(const std::vector<std::vector<int64_t>>& by_task, int64_t steps, const std::string& sampling,
                    std::mt19937_64& rng);

// TrainOptions::event_weight's steps: flags[i] is true when, within one episode, step i's gripper command differs
// from step i - 1's (by more than half the normalised range) or the expert's phase changes at step i (both known,
// >= 0, and different). gripper[i] is step i's normalised gripper command, NaN for a task without a gripper;
// phase[i] the expert's phase (phases.npy), -1 when unknown; episode_end[i] is one past the last step of step i's
// episode. Only the step of the change: with the step after it flagged as well, 27 % of the pick and stack demo
// steps were flagged, so at weight 10 they took 79 % of those tasks' draws.
std::vector<bool> event_steps(const std::vector<float>& gripper, const std::vector<int>& phase,
                              const std::vector<int>& episode_end);

// The draw lists of TrainOptions::event_weight: by_task with each flagged step repeated `weight` times in all.
std::vector<std::vector<int64_t>> weight_steps(std::vector<std::vector<int64_t>> by_task,
                                               const std::vector<bool>& flags, int weight);

struct TrainSummary {
  int samples = 0, episodes = 0;
  int resumed_from = 0;  // the checkpoint's step when resuming, else 0
  bool finished = true;  // false: stopped early (stop_after, should_stop) with a checkpoint at final_step
  int final_step = 0;
  bool oracle_goal = false;               // the demos' (and so the run's) proprio ends with the goal's position
  bool oracle_object = false;             // and then with the moved object's
  double first_loss = 0, final_loss = 0;  // mean over the first / last 25 steps (the action L1)
  bool aux = false;                       // TrainOptions::aux_oracle > 0: the positions were a target, not an input
  double first_aux = 0, final_aux = 0;    // its L1 (unweighted), mean over the first / last 25 steps
};

// What is wrong with the options ("--batch 0: must be 1..4096"), or "" when they are in range: steps >= 1,
// checkpoint_every >= 0, stop_after >= 0,
// batch 1..kMaxBatch, chunk 1..kMaxChunk, lr in (0, 1], backbone_lr 0 or in (0, 1], threads 0..kMaxThreads, shift
// 0..kMaxShift, schedule constant or cosine, warmup -1 (auto) or 0..steps, aux_oracle 0..kMaxAuxOracle.
std::string check_train_options(const TrainOptions& options);

// Throws std::invalid_argument (check_train_options) before any work when an option is out of range.
TrainSummary train(const TrainOptions& options);

// A trained run as a sim::Policy (throws sim::SimError when the folder is not a run).
std::unique_ptr<sim::Policy> load_policy(const std::string& run_dir);

}  // namespace d2e::policy
