// owl sim train: the openvla-oft style policy (src/policy) trained on owl sim demos; also makes run
// folders usable as `owl sim eval --policy RUN`. Only built when libtorch is found.
#ifdef D2E_HAVE_POLICY
#include "command.hpp"

#include "policy/policy.hpp"

#include <fmt/format.h>

#include <atomic>
#include <cmath>
#include <csignal>
#include <filesystem>

using namespace d2e;

// A seed is a uint64_t, which CLI11 would fill from "-1" by wrapping it to 2^64 - 1.
static const CLI::Validator kSeedRange(
    [](std::string& v) {
      const auto at = v.find_first_not_of(" \t");
      return at != std::string::npos && v[at] == '-' ? std::string("must be 0 .. 2^64 - 1, got " + v) : std::string();
    },
    "0..2^64-1");

static const bool policy_loader_set = [] {
  sim::set_policy_loader([](const std::string& spec) -> std::unique_ptr<sim::Policy> {
    if (!std::filesystem::is_directory(spec))
      throw sim::SimError("unknown policy '" + spec + "' (built in: expert, random, noop; or a run folder)");
    return policy::load_policy(spec);
  });
  return true;
}();

static owl::Command train_cmd{
    "sim", "train", "Train the chunked L1-regression policy on sim demos (from scratch or a backbone)",
    [](CLI::App& app) {
      auto o = std::make_shared<policy::TrainOptions>();
      app.add_option("demos", o->demos, "folder from owl sim demos (its dataset.json's oracle_goal becomes the run's)")
          ->required();
      app.add_option("-o,--output", o->out, "run folder (policy.pt, config.json, loss.csv)")->required();
      app.add_option("--init", o->init,
                     "scratch; a Generalist-IDM run (owl idm train: folder, model.safetensors or checkpoint.pt) whose "
                     "vision encoder and LM become the backbone (VAPT); or another policy run")
          ->capture_default_str();
      app.add_option("--backbone", o->backbone,
                     "backbone architecture: a preset (tiny, small) or a model-config .json (default: --init's, tiny "
                     "from scratch)");
      app.add_option("--steps", o->steps, "optimizer steps")->capture_default_str();
      app.add_option("--batch", o->batch, "batch size (1..4096)")->capture_default_str();
      app.add_option("--lr", o->lr, "AdamW learning rate, in (0, 1]")->capture_default_str();
      app.add_option("--backbone-lr", o->backbone_lr,
                     "the backbone's (vision encoder, projector, LM) own AdamW rate under the same schedule, in "
                     "(0, 1]; the heads keep --lr (0: --lr for everything)")
          ->capture_default_str();
      app.add_option("--shift", o->shift,
                     "image augmentation: shift each training image by up to N pixels in x and y at the backbone's "
                     "input size (edges repeated; 0: none)")
          ->capture_default_str();
      app.add_option("--schedule", o->schedule,
                     "learning rate: cosine (linear warm-up over --warmup steps, then cosine decay to 0.1 x --lr) or "
                     "constant")
          ->check(CLI::IsMember({"constant", "cosine"}))
          ->capture_default_str();
      app.add_option("--warmup", o->warmup,
                     "warm-up steps of --schedule cosine (0..--steps; -1: min(200, --steps / 10))")
          ->capture_default_str();
      app.add_option("--chunk", o->chunk, "actions per chunk (K, 1..256)")->capture_default_str();
      app.add_option("--sampling", o->sampling,
                     "how training steps are drawn: task (a task uniformly, then one of its steps) or uniform (any "
                     "step; tasks with short episodes are then rare)")
          ->capture_default_str();
      app.add_option("--event-weight", o->event_weight,
                     "draw each step where the gripper command or the expert's phase (phases.npy) changes N times "
                     "as often (1..1000; 1: none): a pick expert closes in about one step per demo")
          ->capture_default_str();
      app.add_option("--aux-oracle", o->aux_oracle,
                     "auxiliary target (0..100; 0: off): demos made with --oracle-goal --oracle-object, whose goal "
                     "and object positions are then not an input but what a head on the image tokens predicts (L1, "
                     "this weight); the run reads the camera and the task's own proprio")
          ->capture_default_str();
      app.add_flag("--aux-input", o->aux_input,
                   "with --aux-oracle: the policy also reads the head's prediction (the positions it estimates from "
                   "the image) beside proprio, as a state-oracle run reads the true ones; still camera-only");
      app.add_flag("--motion", o->motion,
                   "give a frame-pair backbone (the IDM presets) the previous step's frame too, as the IDM was "
                   "pretrained ([frame, frame - previous]); without it the motion channels are zero");
      app.add_option("--seed", o->seed, "initialisation and sampling seed")->check(kSeedRange)->capture_default_str();
      app.add_option("--threads", o->threads, "CPU threads (0: libtorch default)")->capture_default_str();
      app.add_option("--checkpoint-every", o->checkpoint_every,
                     "steps between checkpoints (checkpoint.pt, optimizer.pt, train_state.json; 0: none); Ctrl-C "
                     "or SIGTERM also writes one and stops")
          ->capture_default_str();
      app.add_flag("--resume", o->resume,
                   "continue the run in -o from its checkpoint (the same demos and options; the result equals an "
                   "uninterrupted run's)");
      app.add_option("--stop-after", o->stop_after,
                     "stop after this many steps of this invocation, with a checkpoint (0: run to --steps)")
          ->capture_default_str();
      app.add_option("--precision", o->precision,
                     "forward passes: fp32, bf16 (bfloat16 autocast; weights and optimizer stay fp32), or auto (bf16 "
                     "on CPUs with AVX512_BF16 or AMX); the run keeps it, and owl sim eval acts in it")
          ->check(CLI::IsMember({"auto", "bf16", "fp32"}))
          ->capture_default_str();
      return owl::Run([o] {
        // Before any work or allocation (policy::train checks the same).
        if (auto bad = policy::check_train_options(*o); !bad.empty()) throw owl::UsageError(bad);
        o->on_log = [total = o->steps](int step, double loss, double aux) {
          if (std::isnan(aux)) fmt::print(stderr, "step {}/{}  L1 {:.4f}\n", step, total, loss);
          else fmt::print(stderr, "step {}/{}  L1 {:.4f}  aux L1 {:.4f}\n", step, total, loss, aux);
        };
        static std::atomic<bool> interrupted{false};
        auto on_signal = [](int) { interrupted = true; };
        std::signal(SIGINT, on_signal);
        std::signal(SIGTERM, on_signal);
        o->should_stop = [] { return interrupted.load(); };
        auto s = policy::train(*o);
        if (!s.finished) {
          fmt::print("{}: stopped at step {} of {} with a checkpoint; continue with --resume\n", o->out, s.final_step,
                     o->steps);
          return interrupted ? 130 : 0;
        }
        if (s.resumed_from > 0) fmt::print("{}: resumed from step {}\n", o->out, s.resumed_from);
        fmt::print("{}: {} episodes, {} samples{}, L1 {:.4f} (first 25 steps) -> {:.4f} (last 25){}\n", o->out,
                   s.episodes, s.samples,
                   s.oracle_object
                       ? (s.oracle_goal ? " (oracle goal and object in proprio)" : " (oracle object in proprio)")
                   : s.oracle_goal ? " (oracle goal in proprio)"
                                   : "",
                   s.first_loss, s.final_loss,
                   s.aux ? fmt::format("; aux L1 {:.4f} -> {:.4f} (the goal and the object from the image)",
                                       s.first_aux, s.final_aux)
                         : "");
        return 0;
      });
    }};
#endif
