// owl idm train: train the Generalist-IDM on FSL datasets (docs/idm.md).
#include "command.hpp"

#include "idm/config.hpp"
#include "idm/train.hpp"
#include "idm_options.hpp"
#include "util/allocator.hpp"

#include <arpa/inet.h>
#include <fmt/format.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <sys/wait.h>

#include <cstdlib>
#include <fstream>
#include <iterator>
#include <signal.h>
#include <spawn.h>
#include <string>
#include <unistd.h>
#include <vector>

extern char** environ;

using namespace d2e;

namespace {

std::vector<std::string> own_command_line() {
  std::ifstream in("/proc/self/cmdline", std::ios::binary);
  std::string all((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  std::vector<std::string> args;
  std::string cur;
  for (char c : all) {
    if (c == '\0') {
      args.push_back(cur);
      cur.clear();
    } else {
      cur.push_back(c);
    }
  }
  return args;
}

int free_port() {
  int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  a.sin_port = 0;
  socklen_t len = sizeof(a);
  if (fd < 0 || ::bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof(a)) != 0 ||
      ::getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len) != 0)
    throw std::runtime_error("cannot find a free loopback port for --nproc");
  int port = ntohs(a.sin_port);
  ::close(fd);
  return port;
}

// Starts `n` copies of this command (without --nproc) as ranks of one local job and waits.
int spawn_local(int n) {
  auto args = own_command_line();
  std::vector<std::string> child;
  for (size_t i = 0; i < args.size(); ++i) {
    if (args[i] == "--nproc") {
      ++i;
      continue;
    }
    if (args[i].rfind("--nproc=", 0) == 0) continue;
    child.push_back(args[i]);
  }
  const int port = free_port();
  std::vector<pid_t> pids;
  ::signal(SIGINT, SIG_IGN);  // the children get Ctrl-C themselves, checkpoint and exit
  for (int r = 0; r < n; ++r) {
    std::vector<std::string> env;
    for (char** e = environ; *e; ++e) {
      std::string s = *e;
      for (const char* k : {"RANK=", "WORLD_SIZE=", "LOCAL_RANK=", "LOCAL_WORLD_SIZE=", "MASTER_ADDR=", "MASTER_PORT="})
        if (s.rfind(k, 0) == 0) s.clear();
      if (!s.empty()) env.push_back(s);
    }
    env.push_back(fmt::format("RANK={}", r));
    env.push_back(fmt::format("LOCAL_RANK={}", r));
    env.push_back(fmt::format("WORLD_SIZE={}", n));
    env.push_back(fmt::format("LOCAL_WORLD_SIZE={}", n));
    env.push_back("MASTER_ADDR=127.0.0.1");
    env.push_back(fmt::format("MASTER_PORT={}", port));
    std::vector<char*> argv, envp;
    for (auto& s : child) argv.push_back(s.data());
    argv.push_back(nullptr);
    for (auto& s : env) envp.push_back(s.data());
    envp.push_back(nullptr);
    posix_spawnattr_t attr;
    posix_spawnattr_init(&attr);
    sigset_t def;
    sigemptyset(&def);
    sigaddset(&def, SIGINT);
    posix_spawnattr_setsigdefault(&attr, &def);
    posix_spawnattr_setflags(&attr, POSIX_SPAWN_SETSIGDEF);
    pid_t pid = 0;
    int rc = posix_spawn(&pid, "/proc/self/exe", nullptr, &attr, argv.data(), envp.data());
    posix_spawnattr_destroy(&attr);
    if (rc != 0) {
      for (pid_t p : pids) ::kill(p, SIGTERM);
      throw std::runtime_error(fmt::format("cannot start worker {}: {}", r, std::strerror(rc)));
    }
    pids.push_back(pid);
  }
  int result = 0;
  for (size_t left = pids.size(); left > 0; --left) {
    int status = 0;
    pid_t p = ::wait(&status);
    if (p < 0) break;
    int code = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + (WIFSIGNALED(status) ? WTERMSIG(status) : 0);
    if (code != 0 && result == 0) {
      result = code;
      if (code != 130)  // a failed rank would leave the others blocked in an all-reduce
        for (pid_t q : pids)
          if (q != p) ::kill(q, SIGTERM);
    }
  }
  return result;
}

}  // namespace

static owl::Command idm_train_cmd{
    "idm", "train", "Train the Generalist-IDM (ViT + Qwen2.5-shaped LM) on FSL datasets with NEP-tau",
    [](CLI::App& app) {
      auto o = std::make_shared<idm::TrainOptions>();
      auto nproc = std::make_shared<int>(1);
      auto seed = std::make_shared<int64_t>(-1);
      app.add_option("FSL_DIR", o->train_dirs, "training datasets (owl data fsl, train split); mixed")->required();
      app.add_option("-o,--output", o->run_dir,
                     "run directory (config.json, metrics.jsonl, loss.svg, checkpoint.pt, "
                     "model.safetensors)")
          ->required();
      app.add_option("-w,--weight", o->weights,
                     fmt::format("per dataset (in order): sequences per epoch = weight x its size (0 to {})",
                                 idm::kMaxDatasetWeight))
          ->expected(1, 1 << 20)
          ->check(owl::finite_range(0, idm::kMaxDatasetWeight));
      app.add_option("--val", o->val_dirs, "validation datasets (owl data fsl --split test)")->expected(1, 1 << 20);
      auto* preset = app.add_option("--preset", o->preset, "model preset: tiny, small, internvl3-1b")
                         ->check(CLI::IsMember(idm::ModelConfig::preset_names()))
                         ->capture_default_str();
      app.add_option("--config", o->config_file, "JSON {\"preset\":..,\"model\":{..},\"train\":{..}} (docs/idm.md)")
          ->excludes(preset);
      auto* ep = app.add_option("--epochs", o->epochs, "epochs (default 1)")->check(CLI::PositiveNumber);
      app.add_option("--steps", o->steps, "optimizer steps (instead of --epochs)")
          ->check(CLI::PositiveNumber)
          ->excludes(ep);
      app.add_option("--micro-batch", o->micro_batch, "sequences per forward pass per process")
          ->check(CLI::PositiveNumber);
      app.add_option("--grad-accum", o->grad_accum, "micro-batches per optimizer step per process")
          ->check(CLI::PositiveNumber);
      app.add_option("--global-batch", o->global_batch,
                     "sequences per optimizer step over all processes (sets grad-accum)")
          ->check(CLI::PositiveNumber);
      app.add_option("--lr", o->lr, "peak learning rate")->check(CLI::PositiveNumber);
      app.add_option("--weight-decay", o->weight_decay, "AdamW weight decay")->check(CLI::NonNegativeNumber);
      app.add_option("--grad-clip", o->grad_clip, "gradient norm clip (0 = off)")->check(CLI::NonNegativeNumber);
      app.add_option("--warmup-ratio", o->warmup_ratio, "warmup steps as a fraction of all steps")
          ->check(CLI::Range(0.0, 1.0));
      app.add_option("--warmup-steps", o->warmup_steps, "warmup steps (overrides --warmup-ratio)")
          ->check(CLI::NonNegativeNumber);
      app.add_option("--seed", *seed, "seed for initialisation and data order (default 42)")
          ->check(CLI::NonNegativeNumber);
      app.add_option("-j,--threads", o->threads, "torch threads per process (default: all cores / local processes)")
          ->check(CLI::PositiveNumber);
      app.add_option("--device", o->device, "cpu or cuda (cuda needs a CUDA libtorch; untested here)")
          ->check(CLI::IsMember({"cpu", "cuda"}))
          ->capture_default_str();
      app.add_option("--precision", o->precision,
                     "forward pass precision: bf16 (autocast; fp32 weights, gradients and optimizer state), fp32, or "
                     "auto: bf16 on CUDA and on CPUs with AVX512_BF16 or AMX (bf16 products ~3x fp32), else fp32")
          ->check(CLI::IsMember({"auto", "bf16", "fp32"}))
          ->capture_default_str();
      app.add_option("--dist-backend", o->dist_backend,
                     "c10d backend with several processes: auto (nccl for --device cuda when this libtorch has it, "
                     "else gloo), gloo, nccl")
          ->check(CLI::IsMember({"auto", "gloo", "nccl"}))
          ->capture_default_str();
      app.add_option("--workers", o->workers, "frame decoding threads per dataset")
          ->check(CLI::Range(1u, idm::kMaxWorkers))
          ->capture_default_str();
      app.add_option("--prefetch", o->prefetch, "sequences decoded ahead per dataset")
          ->check(CLI::Range(size_t(1), idm::kMaxPrefetch))
          ->capture_default_str();
      app.add_option("--media-root", o->media_root, "resolve relative frame uris here (default: each dataset's)");
      app.add_option("--checkpoint-every", o->checkpoint_every, "steps between checkpoints (0 = at the end only)")
          ->capture_default_str();
      app.add_option("--eval-every", o->eval_every, "steps between validation passes (0 = at the end only)")
          ->capture_default_str();
      app.add_option("--limit", o->limit, "use only the first N sequences of each training dataset (0 = all)");
      app.add_option("--val-sequences", o->val_sequences, "sequences per validation dataset")->capture_default_str();
      app.add_option("--plot-every", o->plot_every, "steps between loss.svg refreshes")->capture_default_str();
      app.add_option("--acts-probe", o->acts_probe,
                     "at every validation, greedily label this held-out recording (.mcap with its video) and write "
                     "the share of 50 ms bins where the model acted, where the player acted and where not, to "
                     "metrics.jsonl (\"split\":\"acts_probe\")")
          ->check(CLI::ExistingFile);
      app.add_option("--acts-probe-seconds", o->acts_probe_seconds, "seconds of the acts probe's recording to label")
          ->check(CLI::Range(0.5, 3600.0))
          ->capture_default_str();
      auto* resume = app.add_flag("--resume", o->resume, "continue the run in -o from its checkpoint (same datasets)");
      app.add_option("--init", o->init,
                     "start from these weights (RUN_DIR, model.safetensors or checkpoint.pt; its architecture, "
                     "fresh optimizer and schedule; vocabulary, image tokens and tau must match the data)")
          ->excludes(resume)
          ->excludes(preset);
      app.add_option("--stop-after", o->stop_after, "stop after this many steps of this invocation, with a checkpoint");
      app.add_option(
             "--nproc", *nproc,
             "start this many local data-parallel processes (c10d on loopback; one GPU each with --device cuda)")
          ->check(CLI::Range(1, 256))
          ->capture_default_str();
      app.add_flag("!--no-progress", o->progress, "no progress bar");
      return owl::Run([o, nproc, seed] {
        if (*seed >= 0) o->seed = uint64_t(*seed);
        if (*nproc > 1) {
          try {
            idm::resolve_dist_backend(o->dist_backend, o->device);  // an unavailable backend fails before spawning
          } catch (const std::invalid_argument& e) {
            throw std::runtime_error(std::string("--nproc: ") + e.what());
          }
          return spawn_local(*nproc);
        }
        // util/allocator.hpp: freed activations stay in the heap. A step allocates and frees the same
        // large blocks (a micro-batch of 2 x 1024 tokens: 32 MiB of attention scores per layer); with
        // glibc's defaults each is its own mmap, page-faulted in again every step.
        d2e::use_batch_allocator();
        try {
          return idm::train(*o);
        } catch (const std::invalid_argument& e) {
          throw std::runtime_error(e.what());
        }
      });
    }};
