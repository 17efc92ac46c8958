// Scripted-expert demonstrations written as a dataset of NumPy arrays (layout in docs/sim.md):
//
//   DIR/dataset.json                        format, image size, control rate, per-task names
//   DIR/TASK/episodes-I-of-N.jsonl          one line per episode written by shard I of N
//   DIR/TASK/episode_KKKKKK/images.npy      uint8  [T, H, W, 3]  camera image before each action
//   DIR/TASK/episode_KKKKKK/proprio.npy     float32 [T, P]       P = 4, + 3 with the oracle goal, + 3 with the object
//   DIR/TASK/episode_KKKKKK/actions.npy     float32 [T, A]       action taken after seeing step t
//   DIR/TASK/episode_KKKKKK/episode.json    task, instruction, seed, steps, success
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

namespace d2e::sim {

struct DemoOptions {
  std::vector<std::string> tasks;  // empty: all
  int episodes = 10;               // per task, before sharding
  uint64_t seed = 0;
  int image_size = 64;
  int shard = 0, shards = 1;  // this process writes episodes k with k % shards == shard
  bool keep_failed = false;   // also write episodes whose expert failed
  // Control steps recorded after the expert has solved the task (the policy then sees states at and past the
  // goal, which demos that stop at success never hold; issue 26). The episode still counts as a success.
  int steps_after_success = 3;
  // Append the goal's world position to proprio (Env::set_oracle_goal; dataset.json "oracle_goal"). A folder holds
  // demos of one setting: adding to a folder written with the other is refused.
  bool oracle_goal = false;
  // Append the moved object's world position after that (Env::set_oracle_object; dataset.json "oracle_object"), the
  // same way.
  bool oracle_object = false;
  // Also record the task's second camera (TaskInfo::second_camera) as images2.npy (dataset.json "second_view").
  // A folder holds demos of one setting.
  bool second_view = false;
  // Action noise (DART-style): the executed action is the expert's plus Gaussian noise of this standard deviation
  // on every movement value (not the gripper), clipped to [-1, 1], while the demo records the expert's own action.
  // The demos then hold states off the expert's path with the expert's correction from each, so a policy that
  // drifts near a decision (close here, open there) has seen what to do. 0 = off; dataset.json "action_noise".
  double action_noise = 0;
  std::string scenes;
  std::function<void(const std::string& task, int done, int total, bool success)> on_episode;
};

struct DemoSummary {
  int written = 0, failed = 0, steps = 0;
};

DemoSummary write_demos(const std::string& dir, const DemoOptions& options);

// Writes a C-order .npy file (format 1.0). descr: "|u1", "<f4", ...
void write_npy(const std::string& path, const std::string& descr, const std::vector<int64_t>& shape, const void* data,
               size_t bytes);

}  // namespace d2e::sim
