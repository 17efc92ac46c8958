#include "sim/demos.hpp"

#include "sim/policy.hpp"

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>

namespace d2e::sim {

namespace fs = std::filesystem;

void write_npy(const std::string& path, const std::string& descr, const std::vector<int64_t>& shape, const void* data,
               size_t bytes) {
  std::string dims;
  for (size_t i = 0; i < shape.size(); ++i) dims += fmt::format("{}{}", i ? ", " : "", shape[i]);
  if (shape.size() == 1) dims += ",";
  std::string header = fmt::format("{{'descr': '{}', 'fortran_order': False, 'shape': ({}), }}", descr, dims);
  // Magic (6) + version (2) + length (2) + header, padded with spaces and a newline to 64 bytes.
  size_t total = 10 + header.size() + 1;
  header.append((64 - total % 64) % 64, ' ');
  header += '\n';
  std::string tmp = path + ".tmp";
  std::ofstream f(tmp, std::ios::binary);
  if (!f) throw SimError(tmp + ": cannot create");
  const uint16_t len = static_cast<uint16_t>(header.size());
  f.write("\x93NUMPY\x01\x00", 8);
  const char lenb[2] = {static_cast<char>(len & 0xff), static_cast<char>(len >> 8)};
  f.write(lenb, 2);
  f.write(header.data(), static_cast<std::streamsize>(header.size()));
  f.write(static_cast<const char*>(data), static_cast<std::streamsize>(bytes));
  f.close();
  if (!f) throw SimError(tmp + ": write failed");
  fs::rename(tmp, path);
}

namespace {

void write_text(const fs::path& path, const std::string& text) {
  fs::path tmp = path;
  tmp += ".tmp";
  std::ofstream f(tmp);
  f << text;
  f.close();
  if (!f) throw SimError(tmp.string() + ": write failed");
  fs::rename(tmp, path);
}

}  // namespace

DemoSummary write_demos(const std::string& dir, const DemoOptions& options) {
  if (options.shards < 1 || options.shard < 0 || options.shard >= options.shards)
    throw SimError(fmt::format("bad shard {}/{} (expected 0 <= I < N)", options.shard, options.shards));
  std::vector<std::string> ids = options.tasks;
  if (ids.empty())
    for (const auto& t : tasks()) ids.push_back(t.id);
  for (const auto& id : ids) find_task(id);
  fs::create_directories(dir);

  // dataset.json describes every task in the folder; a run adds its tasks to what is there.
  const fs::path meta_path = fs::path(dir) / "dataset.json";
  nlohmann::json meta = {{"format", "d2e-sim-demos"},          {"version", 1},
                         {"image_size", options.image_size},   {"control_hz", 20},
                         {"oracle_goal", options.oracle_goal}, {"tasks", nlohmann::json::object()}};
  if (options.second_view) meta["second_view"] = true;
  if (options.oracle_object) meta["oracle_object"] = true;
  if (options.action_noise > 0) meta["action_noise"] = options.action_noise;
  if (fs::exists(meta_path)) {
    std::ifstream f(meta_path);
    nlohmann::json old = nlohmann::json::parse(f, nullptr, false);
    if (old.is_discarded() || old.value("format", "") != "d2e-sim-demos")
      throw SimError(meta_path.string() + ": not a d2e-sim-demos dataset.json; use another output folder");
    if (old.value("image_size", 0) != options.image_size)
      throw SimError(fmt::format("{}: holds {} px images, this run asks for {} px; use another output folder",
                                 meta_path.string(), old.value("image_size", 0), options.image_size));
    // A folder holds demos of one setting of each of these flags (a missing field: off).
    auto same_setting = [&](const char* key, bool want, const char* what, const char* flag) {
      const auto it = old.find(key);
      const bool had = it != old.end() && it->is_boolean() && it->get<bool>();
      if (had != want)
        throw SimError(fmt::format("{}: holds demos {} {}, this run asks for them {} ({}); use another output folder",
                                   meta_path.string(), had ? "with" : "without", what, want ? "with it" : "without it",
                                   flag));
    };
    same_setting("oracle_goal", options.oracle_goal, "the oracle goal in proprio", "--oracle-goal");
    same_setting("oracle_object", options.oracle_object, "the oracle object in proprio", "--oracle-object");
    same_setting("second_view", options.second_view, "the second view", "--second-view");
    if (const double had = old.value("action_noise", 0.0); had != options.action_noise)
      throw SimError(
          fmt::format("{}: holds demos with action noise {}, this run asks for {} (--noise); use another "
                      "output folder",
                      meta_path.string(), had, options.action_noise));
    if (old.contains("tasks") && old["tasks"].is_object()) meta["tasks"] = old["tasks"];
  }
  for (const auto& id : ids) {
    const TaskInfo& t = find_task(id);
    meta["tasks"][id] = {{"index", task_index(id)},
                         {"family", t.family},
                         {"instruction", t.instruction},
                         {"camera", t.camera},
                         {"step_limit", t.step_limit},
                         {"action_names", t.action_names},
                         {"proprio_names", proprio_names(t, options.oracle_goal, options.oracle_object)},
                         {"seed", options.seed},
                         {"episodes", options.episodes},
                         {"steps_after_success", options.steps_after_success}};
    if (options.second_view) meta["tasks"][id]["second_camera"] = t.second_camera;
  }
  write_text(meta_path, meta.dump(1) + "\n");

  auto policy = make_builtin_policy("expert");
  DemoSummary sum;
  int total = 0;
  for (int k = options.shard; k < options.episodes; k += options.shards) ++total;
  total *= static_cast<int>(ids.size());
  int done = 0;
  const int S = options.image_size;
  for (const auto& id : ids) {
    auto env = make_env(id, options.scenes);
    env->set_steps_after_success(options.steps_after_success);
    env->set_oracle_goal(options.oracle_goal);
    env->set_oracle_object(options.oracle_object);
    Renderer renderer(env->model(), S, S);
    const TaskInfo& t = env->task();
    fs::create_directories(fs::path(dir) / id);
    fs::path index_path = fs::path(dir) / id / fmt::format("episodes-{}-of-{}.jsonl", options.shard, options.shards);
    std::ofstream index(index_path);
    if (!index) throw SimError(index_path.string() + ": cannot create");
    for (int k = options.shard; k < options.episodes; k += options.shards) {
      std::vector<uint8_t> images, images2;
      std::vector<float> proprio, actions;
      std::vector<int32_t> phases;  // the expert's phase per step (-1: an expert without phases)
      uint64_t seed = episode_seed(options.seed, task_index(id), k);
      Rng noise(seed ^ 0xA5A5A5A55A5A5A5Aull);  // the episode's action noise
      EpisodeResult r = run_episode(
          *env, *policy, seed, &renderer,
          [&](const Observation& o, const std::vector<float>& a) {
            images.insert(images.end(), o.image->rgb.begin(), o.image->rgb.end());
            if (o.image2) images2.insert(images2.end(), o.image2->rgb.begin(), o.image2->rgb.end());
            proprio.insert(proprio.end(), o.proprio.begin(), o.proprio.end());
            actions.insert(actions.end(), a.begin(), a.end());
            phases.push_back(policy->phase());
          },
          options.second_view,
          [&](std::vector<float>& a) {
            if (!(options.action_noise > 0)) return;
            const size_t moves = t.family == "manipulation" ? 3 : a.size();  // the arm's gripper stays the expert's
            for (size_t i = 0; i < moves && i < a.size(); ++i)
              a[i] = static_cast<float>(std::clamp(a[i] + options.action_noise * noise.normal(), -1.0, 1.0));
          });
      ++done;
      if (options.on_episode) options.on_episode(id, done, total, r.success);
      if (!r.success) ++sum.failed;
      if (!r.success && !options.keep_failed) continue;
      std::string rel = fmt::format("{}/episode_{:06d}", id, k);
      fs::path ep = fs::path(dir) / rel;
      fs::create_directories(ep);
      const int64_t T = r.steps;
      write_npy((ep / "images.npy").string(), "|u1", {T, S, S, 3}, images.data(), images.size());
      if (options.second_view)
        write_npy((ep / "images2.npy").string(), "|u1", {T, S, S, 3}, images2.data(), images2.size());
      write_npy((ep / "proprio.npy").string(), "<f4", {T, env->proprio_dim()}, proprio.data(),
                proprio.size() * sizeof(float));
      write_npy((ep / "actions.npy").string(), "<f4", {T, t.action_dim()}, actions.data(),
                actions.size() * sizeof(float));
      if (std::any_of(phases.begin(), phases.end(), [](int32_t p) { return p >= 0; }))
        write_npy((ep / "phases.npy").string(), "<i4", {T}, phases.data(), phases.size() * sizeof(int32_t));
      nlohmann::json info = {
          {"task", id}, {"task_index", task_index(id)}, {"instruction", t.instruction}, {"episode", k}, {"seed", seed},
          {"steps", T}, {"success", r.success},         {"unstable", r.unstable},       {"path", rel}};
      write_text(ep / "episode.json", info.dump(1) + "\n");
      index << info.dump() << "\n";
      ++sum.written;
      sum.steps += r.steps;
    }
    index.close();
    if (!index) throw SimError(index_path.string() + ": write failed");
  }
  return sum;
}

}  // namespace d2e::sim
