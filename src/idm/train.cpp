// owl idm train: data mixing, the training loop, checkpoints, safetensors, c10d data parallelism.
// libtorch first: a header included by data/ (a macro) breaks c10/util/variant.h otherwise.
#include "idm/train.hpp"

#include "data/frame_loader.hpp"
#include "data/fsl_dataset.hpp"
#include "idm/autocast.hpp"
#include "idm/eval.hpp"
#include "idm/labeler.hpp"
#include "idm/model.hpp"
#include "idm/safetensors.hpp"
#include "idm/tokens.hpp"
#include "util/same_file.hpp"
#include "util/shared_library.hpp"

#include <ATen/autocast_mode.h>
#include <fmt/format.h>
#include <nlohmann/json.hpp>

#ifndef D2E_IDM_HAVE_GLOO
#define D2E_IDM_HAVE_GLOO 0
#endif
#ifndef D2E_IDM_HAVE_NCCL
#define D2E_IDM_HAVE_NCCL 0
#endif
#if D2E_IDM_HAVE_GLOO
#include <torch/csrc/distributed/c10d/ProcessGroupGloo.hpp>
#endif
#if D2E_IDM_HAVE_NCCL
#include <torch/csrc/distributed/c10d/ProcessGroupNCCL.hpp>
#endif
#if D2E_IDM_HAVE_GLOO || D2E_IDM_HAVE_NCCL
#include <torch/csrc/distributed/c10d/TCPStore.hpp>
#endif
#include <algorithm>
#include <array>
#include <atomic>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <csignal>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <functional>
#include <map>
#include <optional>
#include <random>
#include <sstream>
#include <thread>
#include <tuple>
#include <unistd.h>

namespace d2e::idm {

bool cpu_has_native_bf16() {
#if defined(__x86_64__) || defined(__i386__)
  __builtin_cpu_init();
  if (__builtin_cpu_supports("avx512bf16")) return true;
#endif
  // AMX-BF16 (no __builtin_cpu_supports name in GCC 12): the kernel's flag
  std::ifstream f("/proc/cpuinfo");
  for (std::string line; std::getline(f, line);)
    if (line.rfind("flags", 0) == 0) return line.find(" amx_bf16") != std::string::npos;
  return false;
}

void set_cpu_threads(int threads) {
  if (threads <= 0) return;
  at::set_num_threads(threads);
  using SetThreads = void (*)(int);  // looked up at run time, so that other BLAS builds need nothing
  if (auto f = reinterpret_cast<SetThreads>(d2e::global_symbol("openblas_set_num_threads"))) f(threads);
}

int openblas_threads() {
  using GetThreads = int (*)();
  auto f = reinterpret_cast<GetThreads>(d2e::global_symbol("openblas_get_num_threads"));
  return f ? f() : -1;
}

std::string resolve_precision(const std::string& precision, const std::string& device) {
  if (precision == "bf16" || precision == "fp32") return precision;
  if (precision != "auto")
    throw std::invalid_argument("--precision must be auto, bf16 or fp32, got '" + precision + "'");
  if (device.rfind("cuda", 0) == 0) return "bf16";
  return cpu_has_native_bf16() ? "bf16" : "fp32";
}

namespace fs = std::filesystem;
using nlohmann::json;
using Clock = std::chrono::steady_clock;

bool have_gloo() { return D2E_IDM_HAVE_GLOO != 0; }
bool have_nccl() { return D2E_IDM_HAVE_NCCL != 0; }

std::string resolve_dist_backend(const std::string& requested, const std::string& device) {
  const bool cuda = device.rfind("cuda", 0) == 0;
  std::string b = requested.empty() ? "auto" : requested;
  if (b == "auto") b = cuda && have_nccl() ? "nccl" : "gloo";
  if (b == "gloo") {
    if (!have_gloo()) throw std::invalid_argument("--dist-backend gloo: this libtorch has no c10d ProcessGroupGloo");
    return b;
  }
  if (b == "nccl") {
    if (!have_nccl())
      throw std::invalid_argument(
          "--dist-backend nccl: this libtorch has no c10d ProcessGroupNCCL (build d2e against a CUDA libtorch: "
          "-DTorch_DIR=.../libtorch/share/cmake/Torch)");
    if (!cuda) throw std::invalid_argument("--dist-backend nccl needs --device cuda (NCCL reduces GPU tensors)");
    return b;
  }
  throw std::invalid_argument(fmt::format("--dist-backend {}: expected auto, gloo or nccl", b));
}

// ------------------------------------------------------------------------------------------------
// safetensors <-> model

void export_safetensors(IdmModelImpl& model, const fs::path& path, const std::map<std::string, std::string>& meta,
                        bool record_checksum) {
  std::vector<torch::Tensor> keep;
  std::vector<SafeTensorView> views;
  for (const auto& p : model.named_parameters()) {
    auto t = p.value().detach().to(torch::kCPU, torch::kFloat).contiguous();
    keep.push_back(t);
    views.push_back({p.key(), "F32", t.sizes().vec(), t.data_ptr(), size_t(t.numel()) * 4});
  }
  write_safetensors(path, views, meta, record_checksum);
}

void import_safetensors(IdmModelImpl& model, const fs::path& path) {
  auto f = SafetensorsFile::read(path);
  torch::NoGradGuard ng;
  auto params = model.named_parameters();
  for (const auto& p : params) {
    auto it = f.tensors.find(p.key());
    if (it == f.tensors.end())
      throw std::runtime_error(fmt::format("{}: tensor {} is missing", path.string(), p.key()));
    const auto& e = it->second;
    if (e.dtype != "F32" || e.shape != p.value().sizes().vec())
      throw std::runtime_error(fmt::format("{}: tensor {} is {} [{}], the model expects F32 [{}]", path.string(),
                                           p.key(), e.dtype, fmt::join(e.shape, ","),
                                           fmt::join(p.value().sizes().vec(), ",")));
    auto src = torch::from_blob(f.data.data() + e.begin, e.shape, torch::kFloat);
    p.value().copy_(src);
  }
  if (f.tensors.size() != params.size()) {
    for (const auto& [name, e] : f.tensors)
      if (!params.contains(name))
        throw std::runtime_error(fmt::format("{}: unexpected tensor {} (not in this model)", path.string(), name));
  }
}

namespace {

// libtorch's errors carry a C++ backtrace in what(): keep the first line of the message only.
std::string torch_message(const c10::Error& e) {
  std::string m = e.what_without_backtrace();
  if (auto nl = m.find('\n'); nl != std::string::npos) m.resize(nl);
  return m;
}

// Reads a checkpoint archive; a damaged or foreign file is bad input naming the file (no backtrace).
void load_archive(torch::serialize::InputArchive& ar, const fs::path& path) {
  try {
    ar.load_from(path.string());
  } catch (const c10::Error& e) {
    throw std::runtime_error(
        fmt::format("{}: not a readable d2e checkpoint (truncated or damaged?): {}", path.string(), torch_message(e)));
  }
}

template <class F>
void from_archive(const fs::path& path, const char* what, F&& f) {
  try {
    f();
  } catch (const c10::Error& e) {
    throw std::runtime_error(
        fmt::format("{}: the checkpoint's {} cannot be read (damaged, or a checkpoint of another "
                    "model): {}",
                    path.string(), what, torch_message(e)));
  }
}

void verify_weights_file(const fs::path& weights) {
  if (!verify_checksum(weights))
    fmt::print(stderr, "warning: {}: no checksum recorded in {}; the file is not verified\n", weights.string(),
               ((weights.parent_path().empty() ? fs::path(".") : weights.parent_path()) / "checksums.json").string());
}

}  // namespace

void load_checkpoint_weights(IdmModelImpl& model, const fs::path& path) {
  torch::serialize::InputArchive ar, m;
  load_archive(ar, path);
  from_archive(path, "model weights", [&] {
    ar.read("model", m);
    model.load(m);
  });
}

void check_weights_match(const ModelConfig& mc, const fs::path& weights, const fs::path& config) {
  const auto expected = expected_parameter_shapes(mc);
  if (weights.extension() == ".safetensors") {
    const auto f = SafetensorsFile::read(weights, false);  // the header only
    for (const auto& [name, shape] : expected) {
      auto it = f.tensors.find(name);
      if (it == f.tensors.end())
        throw std::runtime_error(fmt::format("{}: tensor {} is missing (the model {} describes has it)",
                                             weights.string(), name, config.string()));
      if (it->second.dtype != "F32" || it->second.shape != shape)
        throw std::runtime_error(fmt::format("{}: tensor {} is {} [{}], the model {} describes expects F32 [{}]",
                                             weights.string(), name, it->second.dtype, fmt::join(it->second.shape, ","),
                                             config.string(), fmt::join(shape, ",")));
    }
    for (const auto& [name, e] : f.tensors)
      if (!expected.count(name))
        throw std::runtime_error(fmt::format("{}: unexpected tensor {} (not in the model {} describes)",
                                             weights.string(), name, config.string()));
    return;
  }
  // a checkpoint holds at least the float32 parameters (and the optimizer's state)
  double bytes = 0;
  for (const auto& [name, shape] : expected) {
    double n = 4;
    for (auto d : shape) n *= double(d);
    bytes += n;
  }
  std::error_code ec;
  const auto size = fs::file_size(weights, ec);
  if (ec) throw std::runtime_error(fmt::format("{}: cannot read: {}", weights.string(), ec.message()));
  if (bytes > double(size))
    throw std::runtime_error(fmt::format(
        "{}: {} bytes cannot hold the model {} describes ({:.0f} bytes of float32 parameters): the config does not "
        "match the weights",
        weights.string(), size, config.string(), bytes));
}

ModelConfig check_run_config(const json& j, const fs::path& path) {
  auto fail = [&](const std::string& what) { return std::runtime_error(fmt::format("{}: {}", path.string(), what)); };
  if (!j.is_object()) throw fail("not a JSON object (a d2e-idm run config expected)");
  if (!j.contains("model")) throw fail("no \"model\" (not a d2e-idm run config)");
  ModelConfig mc;
  try {
    mc = ModelConfig::from_json(j.at("model"));
  } catch (const std::exception& e) {
    throw fail(e.what());
  }
  if (mc.vocab_size <= 0) throw fail(fmt::format("model.vocab_size {} must be positive", mc.vocab_size));
  auto int_field = [&](const json& parent, const std::string& field, const char* key) -> std::optional<int64_t> {
    if (!parent.contains(key)) return std::nullopt;
    const json& v = parent.at(key);
    if (!v.is_number_integer() || (v.is_number_unsigned() && v.get<uint64_t>() > uint64_t(INT64_MAX)))
      throw fail(fmt::format("{}: an integer expected, got {}", field, v.dump()));
    return v.get<int64_t>();
  };
  if (j.contains("vocab")) {
    const json& v = j.at("vocab");
    if (!v.is_object()) throw fail(fmt::format("vocab: an object expected, got {}", v.dump()));
    if (v.contains("file") && (!v.at("file").is_string() || v.at("file").get<std::string>().empty()))
      throw fail(fmt::format("vocab.file: a file name expected, got {}", v.at("file").dump()));
    if (v.contains("hash") && !v.at("hash").is_string())
      throw fail(fmt::format("vocab.hash: a string expected, got {}", v.at("hash").dump()));
    if (auto n = int_field(v, "vocab.size", "size"); n && *n != mc.vocab_size)
      throw fail(fmt::format("vocab.size {} differs from model.vocab_size {}", *n, mc.vocab_size));
    if (auto n = int_field(v, "vocab.pad_id", "pad_id"); n && *n != mc.pad_id)
      throw fail(fmt::format("vocab.pad_id {} differs from model.pad_id {}", *n, mc.pad_id));
  } else {
    throw fail("no \"vocab\" (not a d2e-idm run config)");
  }
  if (auto t = int_field(j, "tau_ns", "tau_ns"); t && (*t < 0 || *t > kMaxTauNs))
    throw fail(fmt::format("tau_ns {} is outside 0 to {} (owl data fsl --tau takes 0 to 1e7 ms)", *t, kMaxTauNs));
  if (j.contains("true_timestamps") && !j.at("true_timestamps").is_boolean())
    throw fail(fmt::format("true_timestamps: true or false expected, got {}", j.at("true_timestamps").dump()));
  if (auto n = int_field(j, "image_size", "image_size"); n && *n != mc.vision.image_size)
    throw fail(fmt::format("image_size {} differs from model.vision.image_size {}", *n, mc.vision.image_size));
  if (auto n = int_field(j, "image_tokens", "image_tokens"); n && *n != mc.image_tokens())
    throw fail(
        fmt::format("image_tokens {} differs from the {} tokens per frame model.vision makes", *n, mc.image_tokens()));
  return mc;
}

json parse_run_config(const fs::path& path) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error(fmt::format("{}: cannot open the run's config.json", path.string()));
  try {
    return json::parse(in);
  } catch (const json::exception& e) {
    throw std::runtime_error(fmt::format("{}: not valid JSON (truncated?): {}", path.string(), e.what()));
  }
}

size_t reexport_safetensors(const fs::path& in, const fs::path& out) {
  auto run = load_run(in);
  export_safetensors(*run.model, out, {{"format", "d2e-idm/1"}, {"config", run.run_config.dump()}});
  return run.model->named_parameters().size();
}

LoadedRun load_run(const fs::path& p, const std::string& device) {
  check_device(device);
  LoadedRun r;
  std::error_code ec;
  if (!fs::exists(p, ec))
    throw std::runtime_error(fmt::format(
        "{}: no such model (a run directory of owl idm train, its model.safetensors or checkpoint.pt)", p.string()));
  if (fs::is_directory(p)) {
    r.dir = p;
    r.weights = fs::exists(p / "model.safetensors") ? p / "model.safetensors" : p / "checkpoint.pt";
  } else {
    r.weights = p;
    r.dir = p.parent_path().empty() ? fs::path(".") : p.parent_path();
  }
  const fs::path cfg = r.dir / "config.json";
  r.run_config = parse_run_config(cfg);
  const ModelConfig mc = check_run_config(r.run_config, cfg);
  if (!fs::exists(r.weights)) throw std::runtime_error(fmt::format("{}: no weights file", r.weights.string()));
  // everything that can be checked before the model is built (its memory is the config's to choose)
  check_weights_match(mc, r.weights, cfg);
  verify_weights_file(r.weights);
  r.model = IdmModel(mc);
  if (r.weights.extension() == ".safetensors") import_safetensors(*r.model, r.weights);
  else load_checkpoint_weights(*r.model, r.weights);
  r.model->to(torch::Device(device));
  r.model->eval();
  return r;
}

namespace {

// ------------------------------------------------------------------------------------------------
// Distributed (torchrun environment)

std::atomic<int> g_interrupted{0};
void on_sigint(int) { g_interrupted.store(1); }

int env_int(const char* name, int def) {
  const char* v = std::getenv(name);
  if (!v || !*v) return def;
  try {
    return std::stoi(v);
  } catch (...) {
    throw std::invalid_argument(fmt::format("environment variable {}={} is not an integer", name, v));
  }
}

// The torchrun environment and one c10d process group (Gloo on CPU, NCCL on CUDA devices). The group
// is held behind two functions so that the code does not depend on the class hierarchy of the
// libtorch version (ProcessGroup in 1.x, Backend in 2.x).
struct Dist {
  int rank = 0, world = 1, local_rank = 0, local_world = 1;
  std::string backend = "gloo";
  torch::Device comm_device{torch::kCPU};  // where collective operands live
  std::function<void(std::vector<torch::Tensor>&)> allreduce_fn, broadcast_fn;
  void init(const std::string& requested_backend, const std::string& device) {
    rank = env_int("RANK", 0);
    world = env_int("WORLD_SIZE", 1);
    local_rank = env_int("LOCAL_RANK", rank);
    local_world = env_int("LOCAL_WORLD_SIZE", world);
    if (world < 1 || rank < 0 || rank >= world)
      throw std::invalid_argument(fmt::format("RANK {} / WORLD_SIZE {} are inconsistent", rank, world));
    if (world == 1) return;
    backend = resolve_dist_backend(requested_backend, device);
#if D2E_IDM_HAVE_GLOO || D2E_IDM_HAVE_NCCL
    const char* addr = std::getenv("MASTER_ADDR");
    const int port = env_int("MASTER_PORT", 29500);
    std::string host = addr && *addr ? addr : "127.0.0.1";
    c10d::TCPStoreOptions so;
    so.port = static_cast<uint16_t>(port);
    so.isServer = rank == 0;
    so.numWorkers = world;
    so.timeout = std::chrono::seconds(300);
    auto store = c10::make_intrusive<c10d::TCPStore>(host, so);
#endif
#if D2E_IDM_HAVE_NCCL
    if (backend == "nccl") {
      comm_device = torch::Device(torch::kCUDA, static_cast<c10::DeviceIndex>(local_rank));
      auto opts = c10d::ProcessGroupNCCL::Options::create();
      auto pg = c10::make_intrusive<c10d::ProcessGroupNCCL>(store, rank, world, opts);
      allreduce_fn = [pg](std::vector<torch::Tensor>& v) { pg->allreduce(v)->wait(); };
      broadcast_fn = [pg](std::vector<torch::Tensor>& v) { pg->broadcast(v)->wait(); };
      return;
    }
#endif
#if D2E_IDM_HAVE_GLOO
    auto opts = c10d::ProcessGroupGloo::Options::create(std::chrono::seconds(300));
    // Gloo binds to the interface that reaches MASTER_ADDR's name resolution of this host; on
    // loopback jobs (127.0.0.1) use loopback, otherwise the host's own name.
    const bool loop = host == "127.0.0.1" || host == "localhost";
    opts->devices.push_back(loop ? c10d::ProcessGroupGloo::createDeviceForHostname("127.0.0.1")
                                 : c10d::ProcessGroupGloo::createDefaultDevice());
    auto pg = c10::make_intrusive<c10d::ProcessGroupGloo>(store, rank, world, opts);
    allreduce_fn = [pg](std::vector<torch::Tensor>& v) { pg->allreduce(v)->wait(); };
    broadcast_fn = [pg](std::vector<torch::Tensor>& v) { pg->broadcast(v)->wait(); };
#else
    throw std::runtime_error("WORLD_SIZE > 1 but this libtorch has no c10d ProcessGroupGloo");
#endif
  }
  // The device a rank trains on: with several ranks, "cuda" means this rank's GPU (LOCAL_RANK).
  torch::Device train_device(const std::string& device) const {
    torch::Device d(device);
    if (d.is_cuda() && !d.has_index() && world > 1)
      return torch::Device(torch::kCUDA, static_cast<c10::DeviceIndex>(local_rank));
    return d;
  }
  // In-place sum over ranks; the tensor is moved to the group's device and back if needed.
  void allreduce(torch::Tensor& t) { collective(t, allreduce_fn); }
  void broadcast(torch::Tensor& t) { collective(t, broadcast_fn); }
  void barrier() {
    torch::Tensor t = torch::zeros({1});
    allreduce(t);
  }

 private:
  void collective(torch::Tensor& t, const std::function<void(std::vector<torch::Tensor>&)>& fn) {
    if (world == 1 || !fn) return;
    if (t.device() == comm_device) {
      std::vector<torch::Tensor> v{t};
      fn(v);
      return;
    }
    std::vector<torch::Tensor> v{t.to(comm_device)};
    fn(v);
    torch::NoGradGuard ng;
    t.copy_(v[0]);
  }
};

// ------------------------------------------------------------------------------------------------
// Datasets and the sample stream

struct Source {
  std::unique_ptr<data::FslDataset> ds;
  std::string dir;
  double weight = 1;
  int image_tokens = 0;
  int64_t tau_ns = 0;
  std::vector<double> episode_scale;  // per episode, the "mse" action loss's unit (train.action_loss_scale_by)
};

Source open_source(const std::string& dir, double weight) {
  Source s;
  s.dir = dir;
  s.weight = weight;
  s.ds = std::make_unique<data::FslDataset>(dir);
  const json& m = s.ds->meta();
  const json& c = m.contains("config") ? m.at("config") : json::object();
  if (c.value("encoder", std::string("factorized")) != "factorized")
    throw std::invalid_argument(
        fmt::format("{}: encoder {} is not supported (factorized only)", dir, c.value("encoder", std::string())));
  s.image_tokens = c.contains("image") ? c.at("image").value("length", 0) : 0;
  s.tau_ns = c.value("tau_ns", int64_t(0));
  // Every frame is a run of image tokens in the sequence: a frame list longer than the tokens allow is a
  // damaged sequences.jsonl (its frames would be decoded, and held in memory, for nothing).
  const size_t per_frame = size_t(std::max(1, s.image_tokens));
  const size_t episodes = s.ds->episodes().size();
  for (size_t i = 0; i < s.ds->size(); ++i) {
    const auto& q = s.ds->sequence(i);
    if (q.frames.size() * per_frame > q.num_tokens)
      throw std::invalid_argument(
          fmt::format("{}/sequences.jsonl:{}: {} frames of {} image tokens do not fit the sequence's {} tokens", dir,
                      i + 1, q.frames.size(), per_frame, q.num_tokens));
    if (!q.frames.empty() && q.episode >= episodes)
      throw std::invalid_argument(fmt::format(
          "{}/sequences.jsonl:{}: episode {} is not in episodes.jsonl ({} episodes)", dir, i + 1, q.episode, episodes));
  }
  return s;
}

// --init: the initial run's config.json and its weights file (a run directory prefers model.safetensors).
json read_init_config(const std::string& init, fs::path& weights) {
  const fs::path p = init;
  fs::path dir;
  if (fs::is_directory(p)) {
    dir = p;
    weights = fs::exists(p / "model.safetensors") ? p / "model.safetensors" : p / "checkpoint.pt";
  } else {
    weights = p;
    dir = p.parent_path().empty() ? fs::path(".") : p.parent_path();
  }
  if (!fs::exists(weights)) throw std::invalid_argument(fmt::format("--init: {} does not exist", weights.string()));
  if (!fs::exists(dir / "config.json"))
    throw std::invalid_argument(fmt::format("--init: {} has no config.json", dir.string()));
  json c = parse_run_config(dir / "config.json");
  if (!c.is_object() || !c.contains("model") || !c.contains("vocab"))
    throw std::invalid_argument(fmt::format("--init: {} is not a d2e-idm run config", (dir / "config.json").string()));
  const ModelConfig mc = check_run_config(c, dir / "config.json");
  if (!c.at("vocab").contains("hash"))
    throw std::invalid_argument(fmt::format("--init: {}: vocab.hash is missing", (dir / "config.json").string()));
  check_weights_match(mc, weights, dir / "config.json");
  verify_weights_file(weights);
  return c;
}

struct Sample {
  uint32_t src = 0;
  uint32_t row = 0;
};

// The whole run's sample stream: epoch after epoch, each a seeded shuffle of every dataset's
// weighted share. Sample i of the stream depends only on (seed, i).
class Stream {
 public:
  Stream(const std::vector<Source>& srcs, uint64_t seed, size_t limit) : srcs_(srcs), seed_(seed), limit_(limit) {
    epoch_len_ = 0;
    for (const auto& s : srcs_) epoch_len_ += share(s);
    if (epoch_len_ == 0) throw std::invalid_argument("the training datasets hold no sequences");
    if (epoch_len_ > size_t(kMaxRunSequences))
      throw std::invalid_argument(fmt::format("an epoch of {} sequences (weights x dataset sizes) is more than {}",
                                              epoch_len_, kMaxRunSequences));
  }
  size_t epoch_len() const { return epoch_len_; }
  Sample at(uint64_t i) {
    const uint64_t e = i / epoch_len_;
    if (e != cached_epoch_) build(e);
    return epoch_[i % epoch_len_];
  }

 private:
  size_t rows(const Source& s) const { return limit_ ? std::min(limit_, s.ds->size()) : s.ds->size(); }
  size_t share(const Source& s) const {
    if (s.weight <= 0 || rows(s) == 0) return 0;
    return std::max<size_t>(1, static_cast<size_t>(std::llround(s.weight * double(rows(s)))));
  }
  void build(uint64_t e) {
    epoch_.clear();
    for (uint32_t d = 0; d < srcs_.size(); ++d) {
      const size_t n = rows(srcs_[d]), k = share(srcs_[d]);
      std::vector<uint32_t> perm(n);
      for (uint32_t r = 0; r < n; ++r) perm[r] = r;
      for (size_t taken = 0; taken < k;) {  // whole permutations, cut to k
        std::mt19937_64 g(seed_ * 0x9E3779B97F4A7C15ULL + e * 1000003ULL + d * 7919ULL + taken);
        std::shuffle(perm.begin(), perm.end(), g);
        for (size_t j = 0; j < n && taken < k; ++j, ++taken) epoch_.push_back({d, perm[j]});
      }
    }
    std::mt19937_64 g(seed_ * 0xD1B54A32D192ED03ULL + e);
    std::shuffle(epoch_.begin(), epoch_.end(), g);
    cached_epoch_ = e;
  }
  const std::vector<Source>& srcs_;
  uint64_t seed_;
  size_t limit_ = 0;
  size_t epoch_len_ = 0;
  uint64_t cached_epoch_ = ~0ULL;
  std::vector<Sample> epoch_;
};

// ------------------------------------------------------------------------------------------------
// Batches

struct HostBatch {
  torch::Tensor tokens, mask, kind, role, pixels;
  torch::Tensor input;  // the model's input when it differs from tokens (train.history_dropout), else undefined
  const torch::Tensor& model_input() const { return input.defined() ? input : tokens; }
  int64_t real_tokens = 0, frames = 0;
  std::vector<int64_t> firsts;  // per sequence, its first frame in pixels
  // per frame, the mouse delta it shows (frame_action_targets) [F, 2] and whether it has a target [F] bool
  torch::Tensor motion, action_valid;
  torch::Tensor key_events;   // per frame, the key events it shows as the key head's targets [F, kKeyHeadOutputs]
  int64_t action_frames = 0;  // frames with a target
  std::vector<std::pair<uint32_t, uint32_t>> episode;  // per frame, its sequence's (dataset, episode)
  torch::Tensor scale;  // per frame, the action loss's unit [F] (undefined: train.action_loss_scale)
};

// The action head's prediction [N, 2] and the target [N, 2] on the batch's N frames with a target (fp32, on
// the features' device); undefined without a head or such frames.
std::pair<torch::Tensor, torch::Tensor> head_predictions(IdmModelImpl& model, const torch::Tensor& feats,
                                                         const HostBatch& hb) {
  if (!model.action_head || !hb.frames || hb.action_frames == 0) return {};
  auto valid = hb.action_valid.to(feats.device());
  return {model.predict_actions(feats.to(torch::kFloat)).to(torch::kFloat).index({valid}),
          hb.motion.to(feats.device()).index({valid})};
}

// The auxiliary action loss of a batch, summed over the frames with a target (train.action_loss: the squared
// error in units of train.action_loss_scale, or smooth-L1 in the target's units); with the frame count.
std::pair<torch::Tensor, int64_t> action_loss(IdmModelImpl& model, const torch::Tensor& feats, const HostBatch& hb,
                                              const TrainConfig& tc) {
  namespace Fn = torch::nn::functional;
  auto [pred, motion] = head_predictions(model, feats, hb);
  if (!pred.defined()) return {torch::Tensor(), 0};
  if (tc.action_loss == "mse") {
    auto err = pred - motion;
    err = hb.scale.defined() ? err / hb.scale.to(pred.device()).index({hb.action_valid.to(pred.device())}).unsqueeze(1)
                             : err / tc.action_loss_scale;
    return {err.square().sum(), hb.action_frames};
  }
  return {Fn::smooth_l1_loss(pred, motion, Fn::SmoothL1LossFuncOptions().reduction(torch::kSum)), hb.action_frames};
}

// The key head's logits [N, kKeyHeadOutputs] and targets on the batch's N frames with a target (fp32, on the
// features' device), as head_predictions; undefined without a key head or such frames.
std::pair<torch::Tensor, torch::Tensor> key_head_predictions(IdmModelImpl& model, const torch::Tensor& feats,
                                                             const HostBatch& hb) {
  if (!model.key_head || !hb.frames || hb.action_frames == 0) return {};
  auto valid = hb.action_valid.to(feats.device());
  return {model.predict_keys(feats.to(torch::kFloat)).to(torch::kFloat).index({valid}),
          hb.key_events.to(feats.device()).index({valid})};
}

// The key head's loss given its logits and targets: binary cross-entropy over its outputs, summed over the frames.
torch::Tensor key_head_loss(const torch::Tensor& logits, const torch::Tensor& target) {
  namespace Fn = torch::nn::functional;
  return Fn::binary_cross_entropy_with_logits(logits, target,
                                              Fn::BinaryCrossEntropyWithLogitsFuncOptions().reduction(torch::kSum));
}

// The RMS of the head targets (both axes) of the training sets' first `limit` rows (0 = all): the unit of the
// "mse" action loss when the config leaves it to the data; 1 when no frame has a target. With per_episode each
// source's episode_scale gets its episodes' own RMS, at least a tenth of the overall one (an episode without a
// target gets the overall one).
double head_target_rms(std::vector<Source>& srcs, const TokenIds& ids, size_t limit, bool per_episode) {
  double sq = 0;
  int64_t n = 0;
  std::vector<std::vector<std::pair<double, int64_t>>> per(srcs.size());
  for (size_t d = 0; d < srcs.size(); ++d) {
    const auto& s = srcs[d];
    per[d].assign(s.ds->episodes().size(), {0.0, 0});
    const size_t rows = limit ? std::min(limit, s.ds->size()) : s.ds->size();
    for (size_t r = 0; r < rows; ++r) {
      const uint32_t e = s.ds->sequence(r).episode;
      if (e >= per[d].size())
        throw std::runtime_error(fmt::format("{}/sequences.jsonl: row {} names episode {}, but episodes.jsonl has {}",
                                             s.dir, r, e, per[d].size()));
      for (const auto& f : frame_action_targets(s.ds->tokens(r), ids, s.tau_ns / data::kTimestampUnitNs))
        if (f.valid) {
          const double q = double(f.dx) * f.dx + double(f.dy) * f.dy;
          sq += q, n += 2;
          per[d][e].first += q, per[d][e].second += 2;
        }
    }
  }
  const double all = n && sq > 0 ? std::sqrt(sq / double(n)) : 1.0;
  if (per_episode)
    for (size_t d = 0; d < srcs.size(); ++d) {
      srcs[d].episode_scale.clear();
      for (const auto& [q, c] : per[d])
        srcs[d].episode_scale.push_back(c ? std::max(std::sqrt(q / double(c)), 0.1 * all) : all);
    }
  return all;
}

// Each frame's action-loss unit: its sequence's episode's scale (train.action_loss_scale_by "episode").
torch::Tensor frame_scales(const std::vector<Source>& srcs, const HostBatch& hb) {
  std::vector<float> out;
  for (auto [d, e] : hb.episode) out.push_back(float(srcs.at(d).episode_scale.at(e)));
  return torch::tensor(out, torch::kFloat);
}

// The batch's frame features; a frame_pair model also sees each frame's previous one in its sequence.
torch::Tensor encode_batch_frames(IdmModelImpl& model, const torch::Tensor& pixels, const HostBatch& hb,
                                  const torch::Device& device) {
  if (!hb.frames) return {};
  if (!model.config().vision.frame_pair) return model.encode_frames(pixels.to(device));
  return model.encode_frames(pixels.to(device), IdmModelImpl::previous_in_sequences(pixels, hb.firsts).to(device));
}

// With history_dropout > 0 the batch's input is the tokens with mouse deltas dropped (drop_mouse_history), row i's
// generator seeded from dropout_seed and i.
HostBatch make_batch(const std::vector<const data::FslDataset*>& dss, const std::vector<Sample>& samples,
                     const std::vector<data::FrameBatch>& frames, const TokenIds& ids, int image_size, int vocab_size,
                     int64_t tau_ns, double history_dropout = 0, uint64_t dropout_seed = 0) {
  HostBatch b;
  int64_t L = 0, F = 0;
  for (size_t i = 0; i < samples.size(); ++i) {
    L = std::max<int64_t>(L, dss[samples[i].src]->seq_len());
    F += int64_t(frames[i].num_frames());
  }
  const int64_t B = int64_t(samples.size());
  b.tokens = torch::full({B, L}, int64_t(ids.pad), torch::kLong);
  b.mask = torch::zeros({B, L - 1}, torch::kByte);
  b.kind = torch::zeros({B, L - 1}, torch::kByte);
  b.role = torch::zeros({B, L - 1}, torch::kByte);
  b.pixels = torch::empty({F, image_size, image_size, 3}, torch::kByte);
  b.motion = torch::zeros({F, 2}, torch::kFloat);
  b.action_valid = torch::zeros({F}, torch::kBool);
  b.key_events = torch::zeros({F, kKeyHeadOutputs}, torch::kFloat);
  TargetInfo ti;
  int64_t f = 0;
  const size_t fb = size_t(image_size) * image_size * 3;
  for (int64_t i = 0; i < B; ++i) {
    const auto& ds = *dss[samples[i].src];
    auto tok = ds.tokens(samples[i].row);
    auto am = ds.mask(samples[i].row);
    int64_t* tp = b.tokens[i].data_ptr<int64_t>();
    for (size_t t = 0; t < tok.size(); ++t) {
      if (tok[t] < 0 || tok[t] >= vocab_size)
        throw std::runtime_error(
            fmt::format("{}/tokens.npy: row {} position {}: token id {} is outside the vocabulary "
                        "(0 to {}, vocab.json)",
                        ds.dir(), samples[i].row, t, tok[t], vocab_size - 1));
      tp[t] = tok[t];
    }
    for (auto m : am) b.real_tokens += m != 0;
    std::vector<int32_t> padded(tok.begin(), tok.end());
    std::vector<uint8_t> pm(am.begin(), am.end());
    padded.resize(L, ids.pad);
    pm.resize(L, 0);
    classify_targets(padded, pm, ids, ti);
    if (history_dropout > 0) {
      if (!b.input.defined()) b.input = b.tokens.clone();
      std::vector<int32_t> in(padded);
      drop_mouse_history(in, ids, history_dropout, dropout_seed + uint64_t(i) * 0x9E3779B97F4A7C15ull);
      std::copy(in.begin(), in.end(), b.input[i].data_ptr<int64_t>());
    }
    std::memcpy(b.mask[i].data_ptr<uint8_t>(), ti.mask.data(), ti.mask.size());
    std::memcpy(b.kind[i].data_ptr<uint8_t>(), ti.kind.data(), ti.kind.size());
    std::memcpy(b.role[i].data_ptr<uint8_t>(), ti.role.data(), ti.role.size());
    const auto& fr = frames[i];
    b.firsts.push_back(f);
    b.episode.insert(b.episode.end(), fr.num_frames(), {samples[i].src, ds.sequence(samples[i].row).episode});
    if (auto fm = frame_action_targets(padded, ids, tau_ns / data::kTimestampUnitNs); fm.size() == fr.num_frames()) {
      for (size_t j = 0; j < fm.size(); ++j)
        if (fm[j].valid) {
          b.motion[f + int64_t(j)][0] = fm[j].dx;
          b.motion[f + int64_t(j)][1] = fm[j].dy;
          b.action_valid[f + int64_t(j)] = true;
          float* ke = b.key_events[f + int64_t(j)].data_ptr<float>();
          for (auto o : fm[j].key_events) ke[o] = 1.0f;
          ++b.action_frames;
        }
    }
    if (fr.num_frames() && (fr.width != image_size || fr.height != image_size))
      throw std::runtime_error("frame loader returned the wrong frame size");
    std::memcpy(b.pixels.data_ptr<uint8_t>() + f * fb, fr.pixels.data(), fr.num_frames() * fb);
    f += int64_t(fr.num_frames());
  }
  b.frames = F;
  return b;
}

// Per-dataset frame loaders fed with the rows this rank will read, in order.
class Feeder {
 public:
  Feeder(const std::vector<Source>& srcs, const std::vector<Sample>& order, const TrainOptions& o, int image_size)
      : srcs_(srcs) {
    std::vector<std::vector<size_t>> rows(srcs.size());
    for (const auto& s : order) rows[s.src].push_back(s.row);
    for (size_t d = 0; d < srcs.size(); ++d) {
      if (rows[d].empty()) {
        loaders_.emplace_back(nullptr);
        continue;
      }
      data::FrameLoaderOptions fo;
      fo.width = fo.height = image_size;
      fo.batch_size = 1;
      fo.workers = std::max(1u, o.workers);
      fo.prefetch = std::max<size_t>(1, o.prefetch);
      if (!o.media_root.empty()) fo.media_root = o.media_root;
      loaders_.push_back(std::make_unique<data::FrameLoader>(*srcs[d].ds, fo, rows[d]));
    }
  }
  data::FrameBatch next(const Sample& s) {
    auto b = loaders_.at(s.src)->next();
    if (!b) throw std::runtime_error(fmt::format("{}: frame loader ended early", srcs_[s.src].dir));
    if (b->sequences.size() != 1 || b->sequences[0] != s.row)
      throw std::runtime_error(fmt::format("{}: frame loader out of order (row {} expected)", srcs_[s.src].dir, s.row));
    return std::move(*b);
  }

 private:
  const std::vector<Source>& srcs_;
  std::vector<std::unique_ptr<data::FrameLoader>> loaders_;
};

// ------------------------------------------------------------------------------------------------
// Metrics, plot, progress

constexpr int kStats = 2 + 2 * kTargetKinds + 3 * kTargetRoles + 3;  // ..., real tokens, frames, stop

void add_loss(std::vector<double>& st, const LossSums& l) {
  st[0] += l.total;
  st[1] += l.count;
  for (int k = 0; k < kTargetKinds; ++k) {
    st[2 + k] += l.kind_sum[k];
    st[2 + kTargetKinds + k] += l.kind_count[k];
  }
  const int r0 = 2 + 2 * kTargetKinds;
  for (int r = 0; r < kTargetRoles; ++r) {
    st[r0 + r] += l.role_sum[r];
    st[r0 + kTargetRoles + r] += l.role_count[r];
    st[r0 + 2 * kTargetRoles + r] += l.role_correct[r];
  }
}

json splits_json(const std::vector<double>& st) {
  json by_kind = json::object(), by_role = json::object(), acc_role = json::object();
  auto mean = [](double s, double c) { return c > 0 ? json(s / c) : json(nullptr); };
  for (int k = 0; k < kTargetKinds; ++k) by_kind[kKindNames[k]] = mean(st[2 + k], st[2 + kTargetKinds + k]);
  const int r0 = 2 + 2 * kTargetKinds;
  for (int r = 0; r < kTargetRoles; ++r) {
    by_role[kRoleNames[r]] = mean(st[r0 + r], st[r0 + kTargetRoles + r]);
    acc_role[kRoleNames[r]] = mean(st[r0 + 2 * kTargetRoles + r], st[r0 + kTargetRoles + r]);
  }
  return {{"loss_by_kind", by_kind}, {"loss_by_role", by_role}, {"accuracy_by_role", acc_role}};
}

struct Curve {
  using Series = std::vector<std::pair<int64_t, double>>;
  Series train, val;
  // The diagnostics in [0, 1] (issue 25 item 2), by name, in plot order: validation's greedy accuracy per
  // role and the acts probe's shares.
  std::vector<std::pair<std::string, Series>> diag;
  void add_diag(const std::string& name, int64_t step, double v) {
    if (!std::isfinite(v)) return;
    auto it = std::find_if(diag.begin(), diag.end(), [&](const auto& d) { return d.first == name; });
    if (it == diag.end()) it = diag.insert(diag.end(), {name, {}});
    it->second.emplace_back(step, v);
  }
  // What a metrics.jsonl line adds to the curves.
  void add(const json& j) {
    if (!j.is_object() || !j.contains("step") || !j["step"].is_number_integer()) return;
    const int64_t step = j["step"].get<int64_t>();
    const std::string split = j.value("split", std::string("train"));
    auto num = [](const json& o, const char* k) -> std::optional<double> {
      if (!o.is_object() || !o.contains(k) || !o[k].is_number()) return std::nullopt;
      return o[k].get<double>();
    };
    if (split == "acts_probe") {
      if (auto v = num(j, "acts_when_player_acted")) add_diag("acts probe: acted where the player did", step, *v);
      if (auto v = num(j, "acts_when_player_idle")) add_diag("acts probe: acted where the player idled", step, *v);
      return;
    }
    auto loss = num(j, "loss");
    if (!loss) return;
    (split == "val" ? val : train).emplace_back(step, *loss);
    if (split != "val" || !j.contains("accuracy_by_role")) return;
    const auto& acc = j["accuracy_by_role"];
    for (const char* role : {"event_type", "key", "delta", "timestamp"})
      if (auto v = num(acc, role)) add_diag(fmt::format("val accuracy: {}", role), step, *v);
  }
};

// One panel of the plot: series in a box at (top, height), y from ymin to ymax (or the data's range).
void plot_panel(std::string& s, double top, double height, int64_t xmax_step,
                const std::vector<std::tuple<std::string, const Curve::Series*, const char*, bool>>& lines,
                std::optional<std::pair<double, double>> yrange, const std::string& x_label) {
  const double W = 720, l = 60, r = 240, b = 45;
  const double xmax = std::max<double>(1, double(xmax_step));
  double ymin = 1e300, ymax = -1e300;
  if (yrange) std::tie(ymin, ymax) = *yrange;
  else
    for (const auto& ln : lines)
      for (auto& [x, y] : *std::get<1>(ln))
        if (std::isfinite(y)) ymin = std::min(ymin, y), ymax = std::max(ymax, y);
  if (ymin > ymax) ymin = 0, ymax = 1;
  if (!yrange) ymin = std::max(0.0, ymin - 0.05 * (ymax - ymin));
  if (ymax - ymin < 1e-9) ymax = ymin + 1;
  const double bottom = top + height - b;
  auto X = [&](double x) { return l + (W - l - r) * x / xmax; };
  auto Y = [&](double y) { return bottom - (bottom - top) * (std::clamp(y, ymin, ymax) - ymin) / (ymax - ymin); };
  s += fmt::format("<line x1=\"{0}\" y1=\"{1}\" x2=\"{2}\" y2=\"{1}\" stroke=\"black\"/>\n", l, bottom, W - r);
  s += fmt::format("<line x1=\"{0}\" y1=\"{1}\" x2=\"{0}\" y2=\"{2}\" stroke=\"black\"/>\n", l, top, bottom);
  for (int i = 0; i <= 5; ++i) {
    double yv = ymin + (ymax - ymin) * i / 5, xv = xmax * i / 5;
    s += fmt::format("<text x=\"{}\" y=\"{}\" text-anchor=\"end\">{:.3g}</text>\n", l - 5, Y(yv) + 4, yv);
    s += fmt::format("<line x1=\"{0}\" y1=\"{1}\" x2=\"{2}\" y2=\"{1}\" stroke=\"#ddd\"/>\n", l, Y(yv), W - r);
    s += fmt::format("<text x=\"{}\" y=\"{}\" text-anchor=\"middle\">{:.0f}</text>\n", X(xv), bottom + 16, xv);
  }
  s += fmt::format("<text x=\"{}\" y=\"{}\" text-anchor=\"middle\">{}</text>\n", (W - r + l) / 2, bottom + 34, x_label);
  int k = 0;
  for (const auto& [name, pts, color, dots] : lines) {
    if (pts->empty()) continue;
    std::string d;
    for (auto& [x, y] : *pts)
      if (std::isfinite(y)) d += fmt::format("{:.1f},{:.1f} ", X(double(x)), Y(y));
    s += fmt::format("<polyline fill=\"none\" stroke=\"{}\" stroke-width=\"1.5\" points=\"{}\"/>\n", color, d);
    if (dots)
      for (auto& [x, y] : *pts)
        if (std::isfinite(y))
          s += fmt::format("<circle cx=\"{:.1f}\" cy=\"{:.1f}\" r=\"3\" fill=\"{}\"/>\n", X(double(x)), Y(y), color);
    s += fmt::format("<text x=\"{}\" y=\"{}\" fill=\"{}\">{}</text>\n", W - r + 10, top + 10 + 16 * k++, color, name);
  }
}

// RUN/loss.svg: the train and validation losses; below them, when the run has validation passes, the
// validation's greedy accuracy per role and the acts probe's shares (0 to 1).
void write_plot(const fs::path& path, const Curve& c, const std::string& title) {
  const double W = 720, H1 = 420, H2 = c.diag.empty() ? 0 : 330;
  int64_t xmax = 1;
  for (const auto* sr : {&c.train, &c.val})
    for (auto& [x, y] : *sr) xmax = std::max(xmax, x);
  for (const auto& d : c.diag)
    for (auto& [x, y] : d.second) xmax = std::max(xmax, x);
  std::string s = fmt::format(
      "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{}\" height=\"{}\" font-family=\"sans-serif\" "
      "font-size=\"12\">\n<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n"
      "<text x=\"60\" y=\"18\" font-size=\"14\">{}</text>\n",
      W, H1 + H2, title);
  plot_panel(s, 30, H1 - 30, xmax,
             {{"train loss", &c.train, "#1f77b4", false}, {"validation loss", &c.val, "#d62728", true}}, std::nullopt,
             "optimizer step");
  if (!c.diag.empty()) {
    static const char* colors[] = {"#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#e377c2", "#17becf", "#7f7f7f"};
    std::vector<std::tuple<std::string, const Curve::Series*, const char*, bool>> lines;
    for (size_t i = 0; i < c.diag.size(); ++i)
      lines.emplace_back(c.diag[i].first, &c.diag[i].second, colors[i % std::size(colors)], true);
    plot_panel(s, H1 + 10, H2 - 10, xmax, lines, std::pair{0.0, 1.0},
               "optimizer step (validation: greedy next-token accuracy per role; acts probe: share of 50 ms bins)");
  }
  s += "</svg>\n";
  write_text_atomically(path, s);
}

std::string hms(double s) {
  if (!std::isfinite(s) || s < 0) return "--:--";
  int64_t x = std::llround(s);
  return x >= 3600 ? fmt::format("{}:{:02}:{:02}", x / 3600, x / 60 % 60, x % 60)
                   : fmt::format("{:02}:{:02}", x / 60, x % 60);
}

// ------------------------------------------------------------------------------------------------

std::vector<torch::Tensor> grads_of(const std::vector<torch::Tensor>& params) {
  std::vector<torch::Tensor> g;
  for (const auto& p : params) g.push_back(p.grad());
  return g;
}

}  // namespace

int train(const TrainOptions& o) {
  check_device(o.device);
  Dist dist;
  dist.init(o.dist_backend, o.device);
  const bool lead = dist.rank == 0;
  const fs::path run = o.run_dir;
  if (run.empty()) throw std::invalid_argument("no run directory (-o)");
  if (o.train_dirs.empty()) throw std::invalid_argument("no training datasets");
  if (!o.weights.empty() && o.weights.size() != o.train_dirs.size())
    throw std::invalid_argument(fmt::format("{} weights for {} datasets", o.weights.size(), o.train_dirs.size()));
  for (size_t i = 0; i < o.weights.size(); ++i)
    if (!std::isfinite(o.weights[i]) || o.weights[i] < 0 || o.weights[i] > kMaxDatasetWeight)
      throw std::invalid_argument(fmt::format("weight {} of {}: must be a number from 0 to {}", o.weights[i],
                                              o.train_dirs[i], kMaxDatasetWeight));
  if (o.workers < 1 || o.workers > kMaxWorkers)
    throw std::invalid_argument(fmt::format("workers {}: must be 1 to {}", o.workers, kMaxWorkers));
  if (o.prefetch < 1 || o.prefetch > kMaxPrefetch)
    throw std::invalid_argument(fmt::format("prefetch {}: must be 1 to {}", o.prefetch, kMaxPrefetch));
  // The run directory is written (config.json, vocab.json, checkpoints): never a dataset or the --init run.
  for (const auto* list : {&o.train_dirs, &o.val_dirs})
    for (const auto& d : *list)
      if (d2e::same_file(run, d))
        throw std::invalid_argument(fmt::format(
            "-o {} is the dataset {}: the run would overwrite its files (vocab.json); choose another run directory "
            "(nothing was written)",
            run.string(), d));
  if (!o.init.empty()) {
    const fs::path init_dir = fs::is_directory(o.init)                 ? fs::path(o.init)
                              : fs::path(o.init).parent_path().empty() ? fs::path(".")
                                                                       : fs::path(o.init).parent_path();
    if (d2e::same_file(run, init_dir))
      throw std::invalid_argument(fmt::format(
          "-o {} is the --init run {}: training would overwrite the initial weights; choose another run directory "
          "(nothing was written)",
          run.string(), init_dir.string()));
  }

  // ---- configuration (fresh, or the run's own on --resume)
  json run_cfg, init_cfg;
  fs::path init_weights;
  ModelConfig mc;
  TrainConfig tc;
  const fs::path ckpt = run / "checkpoint.pt";
  if (o.resume) {
    const fs::path cfg_path = run / "config.json";
    if (!fs::exists(cfg_path))
      throw std::invalid_argument(fmt::format("--resume: {} has no config.json", run.string()));
    run_cfg = parse_run_config(cfg_path);
    mc = check_run_config(run_cfg, cfg_path);
    try {
      if (!run_cfg.contains("train")) throw std::invalid_argument("no \"train\" section");
      tc = TrainConfig::from_json(run_cfg.at("train"));
      if (!run_cfg.at("vocab").contains("hash") || !run_cfg.at("vocab").at("hash").is_string())
        throw std::invalid_argument("vocab.hash: a string expected");
      for (const char* k : {"total_steps", "global_batch"})
        if (!run_cfg.contains(k) || !run_cfg.at(k).is_number_integer() || run_cfg.at(k).get<int64_t>() < 1 ||
            run_cfg.at(k).get<int64_t>() > kMaxRunSequences)
          throw std::invalid_argument(fmt::format("{}: an integer from 1 to {} expected, got {}", k, kMaxRunSequences,
                                                  run_cfg.value(k, json()).dump()));
      if (run_cfg.contains("limit") && !run_cfg.at("limit").is_number_unsigned())
        throw std::invalid_argument(fmt::format("limit: an integer >= 0 expected, got {}", run_cfg.at("limit").dump()));
    } catch (const std::exception& e) {
      throw std::invalid_argument(fmt::format("{}: {}", cfg_path.string(), e.what()));
    }
    if (!fs::exists(ckpt)) throw std::invalid_argument(fmt::format("--resume: {} does not exist", ckpt.string()));
    check_weights_match(mc, ckpt, cfg_path);
    verify_weights_file(ckpt);
  } else {
    json file = json::object();
    if (!o.config_file.empty()) {
      std::ifstream in(o.config_file);
      if (!in) throw std::invalid_argument(fmt::format("{}: cannot open", o.config_file));
      try {
        file = json::parse(in);
      } catch (const json::exception& e) {
        throw std::invalid_argument(fmt::format("{}: {}", o.config_file, e.what()));
      }
    }
    std::string preset = file.value("preset", o.preset);
    mc = file.contains("model") ? ModelConfig::from_json(file["model"].contains("preset") ? file["model"]
                                                                                         : [&] {
                                                                                             json m = file["model"];
                                                                                             m["preset"] = preset;
                                                                                             return m;
                                                                                           }())
                                : ModelConfig::preset(preset);
    tc = TrainConfig::preset(preset);
    if (!o.init.empty()) {
      // --init: the architecture and the training defaults (lr, batch, ...) come from the initial run
      if (file.contains("model"))
        throw std::invalid_argument(
            fmt::format("--init: {} sets a model; the architecture comes from {}", o.config_file, o.init));
      init_cfg = read_init_config(o.init, init_weights);
      mc = ModelConfig::from_json(init_cfg.at("model"));
      if (init_cfg.contains("train")) tc = TrainConfig::from_json(init_cfg.at("train"));
    }
    if (file.contains("train")) {
      json t = tc.to_json();
      t.update(file["train"]);
      tc = TrainConfig::from_json(t);
    }
    if (o.micro_batch > 0) tc.micro_batch = o.micro_batch;
    if (o.grad_accum > 0) tc.grad_accum = o.grad_accum;
    if (o.lr > 0) tc.lr = o.lr;
    if (o.weight_decay >= 0) tc.weight_decay = o.weight_decay;
    if (o.grad_clip >= 0) tc.grad_clip = o.grad_clip;
    if (o.warmup_ratio >= 0) tc.warmup_ratio = o.warmup_ratio;
    if (o.warmup_steps >= -1) tc.warmup_steps = o.warmup_steps;
    if (o.seed) tc.seed = *o.seed;
    if (o.global_batch > 0) {
      const int per = tc.micro_batch * dist.world;
      if (o.global_batch % per)
        throw std::invalid_argument(fmt::format("--global-batch {} is not a multiple of micro batch {} x world {}",
                                                o.global_batch, tc.micro_batch, dist.world));
      tc.grad_accum = o.global_batch / per;
    }
  }
  if (tc.micro_batch < 1 || tc.grad_accum < 1) throw std::invalid_argument("micro batch and grad accum must be >= 1");

  // ---- datasets: one vocabulary, one K, one tau
  std::vector<Source> srcs, vals;
  for (size_t i = 0; i < o.train_dirs.size(); ++i)
    srcs.push_back(open_source(o.train_dirs[i], o.weights.empty() ? 1.0 : o.weights[i]));
  for (const auto& d : o.val_dirs) vals.push_back(open_source(d, 1.0));
  const auto& vocab = srcs[0].ds->vocabulary();
  const std::string vocab_text = vocab.to_json().dump();
  const std::string vocab_hash = fnv1a_hex(vocab_text);
  const json& img = srcs[0].ds->meta().at("config").at("image");
  const std::string img_token = img.value("token", std::string("<IMG_CONTEXT>"));
  for (const auto* list : {&srcs, &vals})
    for (const auto& s : *list) {
      const std::string h = fnv1a_hex(s.ds->vocabulary().to_json().dump());
      if (h != vocab_hash)
        throw std::invalid_argument(
            fmt::format("{}: vocabulary {} differs from {}'s vocabulary {}", s.dir, h, srcs[0].dir, vocab_hash));
      if (s.tau_ns != srcs[0].tau_ns)
        throw std::invalid_argument(
            fmt::format("{}: tau {} ns differs from {}'s tau {} ns", s.dir, s.tau_ns, srcs[0].dir, srcs[0].tau_ns));
      if (s.image_tokens != mc.image_tokens())
        throw std::invalid_argument(fmt::format(
            "{}: the dataset has {} image tokens per frame (owl data fsl --image-tokens) but model '{}' produces {} "
            "(image {} px / patch {} / downsample {})",
            s.dir, s.image_tokens, mc.name, mc.image_tokens(), mc.vision.image_size, mc.vision.patch_size,
            mc.vision.downsample));
    }
  const TokenIds ids = TokenIds::from_vocabulary(vocab, img_token);
  int32_t max_id = ids.pad;
  for (const auto& t : vocab.sorted_tokens()) max_id = std::max(max_id, vocab.id(t));
  if (o.resume) {
    if (run_cfg.at("vocab").at("hash").get<std::string>() != vocab_hash)
      throw std::invalid_argument(fmt::format("--resume: the datasets' vocabulary {} differs from the run's {}",
                                              vocab_hash, run_cfg["vocab"]["hash"].get<std::string>()));
  } else {
    mc.vocab_size = max_id + 1;
    mc.pad_id = ids.pad;
    mc.image_token_id = ids.image_context;
  }
  if (mc.vocab_size != max_id + 1)
    throw std::invalid_argument(
        fmt::format("the datasets' vocabulary has {} ids but the model has {}", max_id + 1, mc.vocab_size));
  if (!init_cfg.is_null()) {
    const std::string ih = init_cfg.at("vocab").at("hash").get<std::string>();
    if (ih != vocab_hash)
      throw std::invalid_argument(
          fmt::format("--init {}: its vocabulary {} differs from the datasets' vocabulary {}", o.init, ih, vocab_hash));
    const int it = init_cfg.value("image_tokens", mc.image_tokens());
    if (it != srcs[0].image_tokens)
      throw std::invalid_argument(
          fmt::format("--init {}: it was trained with {} image tokens per frame, the datasets "
                      "have {}",
                      o.init, it, srcs[0].image_tokens));
    const int64_t itau = init_cfg.value("tau_ns", int64_t(0));
    if (itau != srcs[0].tau_ns)
      throw std::invalid_argument(fmt::format("--init {}: it was trained with tau {} ns, the datasets have tau {} ns",
                                              o.init, itau, srcs[0].tau_ns));
  }

  // ---- schedule
  const int64_t G = int64_t(tc.micro_batch) * tc.grad_accum * dist.world;
  const size_t limit = o.resume ? run_cfg.value("limit", size_t(0)) : o.limit;
  // "mse" in a measured unit: the overall RMS (written to config.json), per episode as well with scale_by "episode"
  const bool measured_scale = mc.action_head && tc.action_loss == "mse" && tc.action_loss_scale <= 0;
  const bool episode_scale = mc.action_head && tc.action_loss == "mse" && tc.action_loss_scale_by == "episode";
  if (measured_scale || episode_scale) {
    const double all = head_target_rms(srcs, ids, limit, episode_scale);
    if (measured_scale) tc.action_loss_scale = all;
  }
  Stream stream(srcs, tc.seed, limit);
  int64_t total = 0;
  if (o.resume) {
    total = run_cfg.at("total_steps").get<int64_t>();
    if (run_cfg.at("global_batch").get<int64_t>() != G)
      throw std::invalid_argument(
          fmt::format("--resume: global batch {} (micro x accum x world) differs from the run's {}", G,
                      run_cfg["global_batch"].get<int64_t>()));
  } else if (o.steps > 0) {
    total = o.steps;
  } else {
    const int epochs = o.epochs > 0 ? o.epochs : 1;
    total = std::max<int64_t>(1, int64_t(stream.epoch_len()) * epochs / G);
  }

  if (total > kMaxRunSequences / G)
    throw std::invalid_argument(
        fmt::format("{} steps x global batch {} is more than {} sequences in one run", total, G, kMaxRunSequences));

  // ---- torch setup
  const int threads = o.threads > 0
                          ? o.threads
                          : std::max(1, int(std::thread::hardware_concurrency()) / std::max(1, dist.local_world));
  set_cpu_threads(threads);
  try {
    at::set_num_interop_threads(1);
  } catch (...) {
  }
  const torch::Device device = dist.train_device(o.device);
  const std::string precision = resolve_precision(o.precision, o.device);
  const bool bf16 = precision == "bf16";
  torch::manual_seed(tc.seed);
  IdmModel model(mc);
  if (!init_weights.empty()) {
    if (init_weights.extension() == ".safetensors") import_safetensors(*model, init_weights);
    else load_checkpoint_weights(*model, init_weights);
  }
  model->to(device);
  std::vector<torch::Tensor> params = model->parameters(), decay, no_decay;
  for (const auto& p : model->named_parameters())
    (p.value().dim() >= 2 && p.key().find("embed") == std::string::npos ? decay : no_decay).push_back(p.value());
  for (auto& p : params) dist.broadcast(p);  // identical start on every rank (same seed anyway)
  auto aw = torch::optim::AdamWOptions(tc.lr).betas({tc.beta1, tc.beta2}).eps(tc.eps);
  std::vector<torch::optim::OptimizerParamGroup> groups;
  groups.emplace_back(decay, std::make_unique<torch::optim::AdamWOptions>(aw.weight_decay(tc.weight_decay)));
  groups.emplace_back(no_decay, std::make_unique<torch::optim::AdamWOptions>(aw.weight_decay(0.0)));
  torch::optim::AdamW opt(std::move(groups));

  int64_t step = 0;
  Curve curve;
  if (o.resume) {
    torch::serialize::InputArchive ar, m, op;
    load_archive(ar, ckpt);
    from_archive(ckpt, "model weights", [&] {
      ar.read("model", m);
      model->load(m);
    });
    from_archive(ckpt, "optimizer state", [&] {
      ar.read("optimizer", op);
      opt.load(op);
    });
    from_archive(ckpt, "step and random state", [&] {
      c10::IValue sv;
      ar.read("step", sv);
      step = sv.toInt();
      torch::Tensor gen;
      ar.read("torch_rng", gen);
      at::Generator cpu_gen = at::detail::getDefaultCPUGenerator();
      cpu_gen.set_state(gen);
    });
    if (step < 0 || step > total)
      throw std::runtime_error(
          fmt::format("{}: its step {} is outside the run's 0 to {} steps", ckpt.string(), step, total));
  }

  // ---- run directory (rank 0 writes)
  if (lead) {
    fs::create_directories(run);
    if (!o.resume) {
      run_cfg = {
          {"format", "d2e-idm-run/1"},
          {"model", mc.to_json()},
          {"train", tc.to_json()},
          {"parameters", mc.parameter_count()},
          {"total_steps", total},
          {"limit", limit},
          {"global_batch", G},
          {"world_size", dist.world},
          {"precision", precision},
          {"image_size", mc.vision.image_size},
          {"image_tokens", mc.image_tokens()},
          {"image_token", img_token},
          {"tau_ns", srcs[0].tau_ns},
          {"true_timestamps", true},
          {"timestamp_format", 3},
          {"timestamp_note",
           "d2e FSL datasets keep each action's true timestamp in its tokens and only reorder by t+tau "
           "(the reference's format 3): inference adds tau back to decoded action times"},
          {"vocab", {{"file", "vocab.json"}, {"hash", vocab_hash}, {"size", mc.vocab_size}, {"pad_id", ids.pad}}},
          {"datasets", json::array()},
          {"val_datasets", json::array()}};
      if (!init_cfg.is_null())
        run_cfg["init"] = {{"weights", fs::absolute(init_weights).string()},
                           {"step", init_cfg.value("total_steps", int64_t(0))}};
      for (const auto& s : srcs)
        run_cfg["datasets"].push_back({{"dir", fs::absolute(s.dir).string()},
                                       {"weight", s.weight},
                                       {"sequences", s.ds->size()},
                                       {"seq_len", s.ds->seq_len()}});
      for (const auto& s : vals)
        run_cfg["val_datasets"].push_back({{"dir", fs::absolute(s.dir).string()}, {"sequences", s.ds->size()}});
      write_text_atomically(run / "config.json", run_cfg.dump(2) + "\n");
      write_text_atomically(run / "vocab.json", vocab.to_json().dump(2) + "\n");
      write_text_atomically(run / "metrics.jsonl", "");
    } else {
      // keep only the metrics up to the checkpoint, so the curve continues seamlessly
      std::ifstream in(run / "metrics.jsonl");
      std::string line, kept;
      while (std::getline(in, line)) {
        if (line.empty()) continue;
        json j = json::parse(line, nullptr, false);
        if (j.is_discarded() || j.value("step", int64_t(0)) > step) continue;
        kept += line + "\n";
        curve.add(j);
      }
      write_text_atomically(run / "metrics.jsonl", kept);
    }
  }
  std::ofstream metrics;
  if (lead) metrics.open(run / "metrics.jsonl", std::ios::app);

  auto save_checkpoint = [&](int64_t at_step) {
    if (!lead) return;
    replace_file_atomically(
        ckpt,
        [&](const fs::path& tmp) {
          torch::serialize::OutputArchive ar, m, op;
          model->save(m);
          opt.save(op);
          ar.write("model", m);
          ar.write("optimizer", op);
          ar.write("step", c10::IValue(at_step));
          ar.write("torch_rng", at::detail::getDefaultCPUGenerator().get_state());
          ar.write("config", c10::IValue(run_cfg.dump()));
          // serialise in memory: libtorch's file writer aborts (throws from a destructor) on a full disk
          std::ostringstream buf;
          ar.save_to(buf);
          const std::string bytes = std::move(buf).str();
          std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
          out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
          out.flush();
          if (!out) throw std::runtime_error(fmt::format("{}: write failed: {}", tmp.string(), std::strerror(errno)));
        },
        /*record_checksum=*/true);
    if (o.export_safetensors)
      export_safetensors(*model, run / "model.safetensors",
                         {{"format", "d2e-idm/1"}, {"config", run_cfg.dump()}, {"step", std::to_string(at_step)}},
                         /*record_checksum=*/true);
  };

  // ---- this rank's samples from `step` to the end
  std::vector<Sample> order;
  order.reserve(size_t((total - step) * tc.grad_accum * tc.micro_batch));
  for (int64_t s = step; s < total; ++s)
    for (int a = 0; a < tc.grad_accum; ++a)
      for (int j = 0; j < tc.micro_batch; ++j)
        order.push_back(stream.at(uint64_t(s * G + (int64_t(a) * dist.world + dist.rank) * tc.micro_batch + j)));
  Feeder feeder(srcs, order, o, mc.vision.image_size);
  std::vector<const data::FslDataset*> train_ds;
  for (const auto& s : srcs) train_ds.push_back(s.ds.get());

  auto evaluate = [&](int64_t at_step) {
    if (!lead || vals.empty()) return;
    torch::NoGradGuard ng;
    std::vector<double> st(kStats, 0.0), st_moved(kStats, 0.0);
    std::vector<double> motion_pred[2], motion_true[2];  // the action head on frames with a target, per axis
    // the key head on frames with a target: its loss, and the frames where it or the truth names a key event
    // (all of whose outputs it gets right: logit > 0 exactly where the frame shows the event)
    double key_head_loss_sum = 0, key_head_frames = 0, key_head_cases = 0, key_head_right = 0;
    // and per held-out (validation set, episode): true x, true y, predicted x, predicted y
    std::map<std::pair<size_t, uint32_t>, std::array<std::vector<double>, 4>> motion_by_episode;
    for (size_t vi = 0; vi < vals.size(); ++vi) {
      const auto& v = vals[vi];
      // --val-sequences rows spread evenly over the set (its rows are in episode order: the first N would be
      // its first episodes, one game of a corpus)
      const size_t n = std::min<size_t>(v.ds->size(), size_t(std::max(1, o.val_sequences)));
      std::vector<size_t> rows(n);
      for (size_t i = 0; i < n; ++i) rows[i] = i * v.ds->size() / n;
      data::FrameLoaderOptions fo;
      fo.width = fo.height = mc.vision.image_size;
      fo.batch_size = size_t(tc.micro_batch);
      fo.workers = std::max(1u, o.workers);
      if (!o.media_root.empty()) fo.media_root = o.media_root;
      data::FrameLoader fl(*v.ds, fo, rows);
      while (auto fb = fl.next()) {
        std::vector<Sample> ss;
        std::vector<data::FrameBatch> fbs;
        for (size_t s = 0; s < fb->sequences.size(); ++s) {
          ss.push_back({0, uint32_t(fb->sequences[s])});
          data::FrameBatch x;
          x.width = fb->width;
          x.height = fb->height;
          x.frame_offset = {0, uint32_t(fb->num_frames(s))};
          auto fr0 = fb->frame_offset[s] * fb->frame_bytes();
          x.pixels.assign(fb->pixels.begin() + fr0, fb->pixels.begin() + fr0 + fb->num_frames(s) * fb->frame_bytes());
          fbs.push_back(std::move(x));
        }
        // a model blind to mouse deltas (history_dropout 1) is validated as it labels: deltas read as <pad>
        HostBatch hb = make_batch({v.ds.get()}, ss, fbs, ids, mc.vision.image_size, mc.vocab_size, srcs[0].tau_ns,
                                  tc.history_dropout >= 1 ? 1.0 : 0.0, 0);
        torch::Tensor lg;
        {
          Autocast ac(bf16, device);
          auto feats = encode_batch_frames(*model, hb.pixels, hb, device);
          lg = model->forward(hb.model_input().to(device), feats);
          if (auto [pd, td] = head_predictions(*model, feats, hb); pd.defined()) {
            auto p = pd.cpu().contiguous(), t = td.cpu().contiguous();
            const bool* valid = hb.action_valid.data_ptr<bool>();
            for (int64_t f = 0, i = 0; f < hb.frames; ++f) {  // pd, td: the frames with a target, in order
              if (!valid[f]) continue;
              auto& ep = motion_by_episode[{vi, hb.episode[size_t(f)].second}];
              for (int axis = 0; axis < 2; ++axis) {
                motion_pred[axis].push_back(p.data_ptr<float>()[i * 2 + axis]);
                motion_true[axis].push_back(t.data_ptr<float>()[i * 2 + axis]);
                ep[axis].push_back(motion_true[axis].back());
                ep[2 + axis].push_back(motion_pred[axis].back());
              }
              ++i;
            }
          }
          if (auto [logits, target] = key_head_predictions(*model, feats, hb); logits.defined()) {
            key_head_loss_sum += key_head_loss(logits, target).item<double>();
            key_head_frames += double(hb.action_frames);
            auto pred = (logits > 0).cpu(), truth = (target > 0.5).cpu();
            auto cases = pred.any(1).logical_or(truth.any(1));
            auto right = (pred == truth).all(1).logical_and(cases);
            key_head_cases += cases.sum().item<double>(), key_head_right += right.sum().item<double>();
          }
        }
        add_loss(st, next_token_loss(lg.to(torch::kFloat), hb.tokens, hb.mask, hb.kind, hb.role));
        if (hb.frames) {
          // The same targets with each sequence's frames rotated by half their number: real frames
          // in the right places (the input stays in distribution, unlike black frames, which upset
          // the structure tokens), each showing another moment. What the model takes from the
          // screen's content is the loss this costs.
          auto px = hb.pixels.clone();
          const int64_t fbytes = int64_t(mc.vision.image_size) * mc.vision.image_size * 3;
          uint8_t* base = px.data_ptr<uint8_t>();
          int64_t f0 = 0;
          for (const auto& x : fbs) {
            const int64_t n = int64_t(x.num_frames());
            if (n >= 2) std::rotate(base + f0 * fbytes, base + (f0 + n / 2) * fbytes, base + (f0 + n) * fbytes);
            f0 += n;
          }
          Autocast ac(bf16, device);
          auto lb = model->forward(hb.model_input().to(device), encode_batch_frames(*model, px, hb, device));
          add_loss(st_moved, next_token_loss(lb.to(torch::kFloat), hb.tokens, hb.mask, hb.kind, hb.role));
        }
      }
    }
    const double loss = st[1] > 0 ? st[0] / st[1] : std::nan("");
    json j = {{"step", at_step}, {"split", "val"}, {"loss", loss}, {"targets", st[1]}};
    j.update(splits_json(st));
    if (!motion_pred[0].empty()) {
      // the auxiliary head's Pearson x / y against the frames' mouse deltas (null where undefined)
      json pr = json::array();
      for (int axis = 0; axis < 2; ++axis) {
        const auto r = pearson(motion_true[axis], motion_pred[axis]);
        pr.push_back(r ? json(*r) : json());
      }
      j["motion_pearson"] = pr;
      // and the mean of each held-out episode's own Pearson (episodes with 20 frames or more): one game's large raw
      // deltas do not dominate it
      json pe = json::array();
      for (int axis = 0; axis < 2; ++axis) {
        double sum = 0;
        int count = 0;
        for (const auto& [key, xs] : motion_by_episode)
          if (xs[axis].size() >= 20)
            if (auto r = pearson(xs[axis], xs[2 + axis])) sum += *r, ++count;
        pe.push_back(count ? json(sum / count) : json());
      }
      j["motion_pearson_episodes"] = pe;
    }
    if (key_head_frames > 0) {
      j["key_head_loss"] = key_head_loss_sum / key_head_frames;
      j["key_head_accuracy"] = key_head_cases > 0 ? json(key_head_right / key_head_cases) : json();
    }
    if (st_moved[1] > 0) {
      json b = {{"loss", st_moved[0] / st_moved[1]}};
      b.update(splits_json(st_moved));
      j["misaligned_frames"] = b;
      j["image_gain"] = st_moved[0] / st_moved[1] - loss;
    }
    metrics << j.dump() << "\n" << std::flush;
    curve.add(j);
  };

  // The acts probe: label the held-out recording's first seconds with the weights as they are now and
  // score the labels against the recording (owl idm label + owl idm eval, in process).
  // The recording is read (and checked) once, before the first step.
  std::optional<EvalTrack> probe_gt;
  if (lead && !o.acts_probe.empty()) probe_gt = load_track(o.acts_probe);
  auto acts_probe = [&](int64_t at_step) {
    if (!probe_gt) return;
    torch::NoGradGuard ng;
    const auto t_probe = Clock::now();
    LoadedRun lr;
    lr.model = model;
    lr.run_config = parse_run_config(run / "config.json");  // as owl idm label --model RUN reads it
    lr.dir = run;
    lr.weights = run / "model.safetensors";
    auto im = inference_model_of(std::move(lr), o.device);
    LabelConfig lc;
    lc.max_duration_s = o.acts_probe_seconds;
    auto input = open_input(o.acts_probe, im->image_size(), lc);
    Labeler labeler(*im, lc);
    auto out = labeler.run(input);
    const fs::path labels = run / "acts_probe.mcap";
    write_label_mcap(labels.string(), input, out, {});
    auto r = evaluate_pair(*probe_gt, load_track(labels.string()), EvalOptions{});
    auto opt = [](const std::optional<double>& v) { return v ? json(*v) : json(nullptr); };
    json j = {{"step", at_step},
              {"split", "acts_probe"},
              {"recording", o.acts_probe},
              {"seconds", o.acts_probe_seconds},
              {"predicted_actions", out.actions.size()},
              {"acts_when_player_acted", opt(r.metrics.acts_when_player_acted)},
              {"acts_when_player_idle", opt(r.metrics.acts_when_player_idle)},
              {"player_acted_bins", r.metrics.player_acted_bins},
              {"player_idle_bins", r.metrics.player_idle_bins},
              {"pearson_x", opt(r.metrics.pearson_x)},
              {"pearson_y", opt(r.metrics.pearson_y)},
              {"keyboard_accuracy", opt(r.metrics.key_accuracy)},
              {"probe_s", std::chrono::duration<double>(Clock::now() - t_probe).count()}};
    metrics << j.dump() << "\n" << std::flush;
    curve.add(j);
  };

  std::signal(SIGINT, on_sigint);
  const bool tty = isatty(STDERR_FILENO);
  auto t_start = Clock::now(), last_print = t_start - std::chrono::hours(1);
  const int64_t first_step = step;
  int64_t consumed = 0;
  double sum_step_time = 0;
  int rc = 0;
  while (step < total) {
    auto t0 = Clock::now();
    double wait = 0;
    std::vector<double> st(kStats, 0.0);
    double motion_sum = 0, motion_n = 0;      // the auxiliary action loss on this rank
    double key_head_sum = 0, key_head_n = 0;  // the key head's loss on this rank
    // global count of loss targets in this step's batch, so every micro-batch on every rank is
    // scaled identically (the sum over the global batch / its target count)
    double global_targets = 0;
    for (int64_t i = 0; i < G; ++i) {
      auto s = stream.at(uint64_t(step * G + i));
      global_targets += double(count_targets(srcs[s.src].ds->tokens(s.row), srcs[s.src].ds->mask(s.row), ids));
    }
    for (int a = 0; a < tc.grad_accum; ++a) {
      std::vector<Sample> ss;
      std::vector<data::FrameBatch> fbs;
      auto w0 = Clock::now();
      for (int j = 0; j < tc.micro_batch; ++j) {
        ss.push_back(order[size_t(consumed++)]);
        fbs.push_back(feeder.next(ss.back()));
      }
      // the dropped events depend on the seed, the step, the micro-batch and the rank only (a resumed run drops the
      // same)
      const uint64_t dropout_seed = (tc.seed + 1) * 0x9E3779B97F4A7C15ull ^ (uint64_t(step) << 24) ^
                                    (uint64_t(a) << 12) ^ uint64_t(dist.rank);
      HostBatch hb = make_batch(train_ds, ss, fbs, ids, mc.vision.image_size, mc.vocab_size, srcs[0].tau_ns,
                                tc.history_dropout, dropout_seed);
      if (episode_scale) hb.scale = frame_scales(srcs, hb);
      wait += std::chrono::duration<double>(Clock::now() - w0).count();
      torch::Tensor lg, aux_motion, aux_keys;
      int64_t aux_frames = 0, key_frames = 0;
      {
        Autocast ac(bf16, device);
        torch::Tensor feats = encode_batch_frames(*model, hb.pixels, hb, device);
        if (tc.action_loss_weight > 0) std::tie(aux_motion, aux_frames) = action_loss(*model, feats, hb, tc);
        if (tc.key_head_weight > 0)
          if (auto [logits, target] = key_head_predictions(*model, feats, hb); logits.defined())
            aux_keys = key_head_loss(logits, target), key_frames = hb.action_frames;
        try {
          lg = model->forward(hb.model_input().to(device), feats);
        } catch (const std::invalid_argument& e) {
          throw std::runtime_error(fmt::format("{} row {}: {}", srcs[ss[0].src].dir, ss[0].row, e.what()));
        }
      }
      auto l = next_token_loss(lg.to(torch::kFloat), hb.tokens, hb.mask, hb.kind, hb.role, tc.key_loss_weight);
      auto objective = l.sum / std::max(1.0, global_targets);
      if (aux_motion.defined()) {
        // mean over this micro-batch's frames, averaged over the step's micro-batches on every rank
        objective = objective + aux_motion * (tc.action_loss_weight / double(aux_frames * tc.grad_accum * dist.world));
        motion_sum += aux_motion.item<double>();
        motion_n += double(aux_frames);
      }
      if (aux_keys.defined()) {
        objective = objective + aux_keys * (tc.key_head_weight / double(key_frames * tc.grad_accum * dist.world));
        key_head_sum += aux_keys.item<double>();
        key_head_n += double(key_frames);
      }
      objective.backward();
      add_loss(st, l);
      st[kStats - 3] += double(hb.real_tokens);
      st[kStats - 2] += double(hb.frames);
    }
    st[kStats - 1] = g_interrupted.load() ? 1.0 : 0.0;
    // all-reduce gradients (one flat buffer) and statistics
    auto stats = torch::tensor(st, torch::kDouble);
    if (dist.world > 1) {
      auto g = grads_of(params);
      std::vector<torch::Tensor> flat_parts;
      for (size_t i = 0; i < g.size(); ++i)
        flat_parts.push_back(g[i].defined() ? g[i].reshape({-1})
                                            : torch::zeros({params[i].numel()}, params[i].options()));
      auto flat = torch::cat(flat_parts).to(dist.comm_device);
      dist.allreduce(flat);
      int64_t off = 0;
      torch::NoGradGuard ng;
      for (size_t i = 0; i < params.size(); ++i) {
        const int64_t n = params[i].numel();
        auto part = flat.narrow(0, off, n).view(params[i].sizes()).to(params[i].device());
        if (params[i].grad().defined()) params[i].mutable_grad().copy_(part);
        else params[i].mutable_grad() = part.clone();
        off += n;
      }
      dist.allreduce(stats);
      std::memcpy(st.data(), stats.data_ptr<double>(), sizeof(double) * kStats);
    }
    const double loss = st[1] > 0 ? st[0] / st[1] : 0.0;
    if (!std::isfinite(loss)) {
      if (lead)
        fmt::print(stderr, "\nerror: the loss is {} at step {}; stopping. The last good checkpoint is {}\n", loss,
                   step + 1,
                   fs::exists(ckpt) ? ckpt.string() + " (not overwritten)" : std::string("(none written yet)"));
      rc = 1;
      break;
    }
    double gnorm = 0;
    {
      torch::NoGradGuard ng;
      double sq = 0;
      for (const auto& p : params)
        if (p.grad().defined()) sq += p.grad().pow(2).sum().item<double>();
      gnorm = std::sqrt(sq);
      if (tc.grad_clip > 0 && gnorm > tc.grad_clip)
        for (auto& p : params)
          if (p.grad().defined()) p.mutable_grad().mul_(tc.grad_clip / (gnorm + 1e-6));
    }
    const double lr = learning_rate(tc, step, total);
    for (auto& g : opt.param_groups()) static_cast<torch::optim::AdamWOptions&>(g.options()).lr(lr);
    opt.step();
    opt.zero_grad();
    ++step;
    const double dt = std::chrono::duration<double>(Clock::now() - t0).count();
    sum_step_time += dt;
    if (lead) {
      json j = {{"step", step},
                {"loss", loss},
                {"lr", lr},
                {"grad_norm", gnorm},
                {"targets", st[1]},
                {"tokens_per_s", st[kStats - 3] / dt},
                {"frames_per_s", st[kStats - 2] / dt},
                {"step_time_s", dt},
                {"data_wait_s", wait},
                {"epoch", double(step * G) / double(stream.epoch_len())}};
      j.update(splits_json(st));
      if (motion_n > 0) j["action_loss"] = motion_sum / motion_n;  // per frame with a target, this rank
      if (key_head_n > 0) j["key_head_loss"] = key_head_sum / key_head_n;
      metrics << j.dump() << "\n" << std::flush;
      curve.train.emplace_back(step, loss);
      const bool last = step == total;
      if (o.plot_every > 0 && (step % o.plot_every == 0 || last))
        write_plot(run / "loss.svg", curve,
                   fmt::format("{} ({}), global batch {}", mc.name, run.filename().string(), G));
      auto now = Clock::now();
      if (o.progress && (tty ? now - last_print > std::chrono::milliseconds(200)
                             : now - last_print > std::chrono::seconds(10) || last)) {
        last_print = now;
        const double per = sum_step_time / double(step - first_step);
        const int width = 24;
        const int filled = int(double(width) * double(step) / double(total));
        fmt::print(stderr, "{}training [{}{}] {}/{} loss {:.4f} lr {:.2e} {:.0f} tok/s ETA {}{}", tty ? "\r" : "",
                   std::string(filled, '#'), std::string(width - filled, '.'), step, total, loss, lr,
                   st[kStats - 3] / dt, hms(per * double(total - step)), tty ? "" : "\n");
        std::fflush(stderr);
      }
    }
    const bool stop = st[kStats - 1] > 0 || (o.stop_after > 0 && step - first_step >= o.stop_after);
    if (o.eval_every > 0 && step % o.eval_every == 0 && step != total) {
      evaluate(step);
      acts_probe(step);
    }
    if (step == total || stop || (o.checkpoint_every > 0 && step % o.checkpoint_every == 0)) {
      try {
        save_checkpoint(step);
      } catch (const std::exception& e) {
        if (lead) fmt::print(stderr, "\nwarning: checkpoint at step {} not written: {}\n", step, e.what());
        if (step == total || stop) rc = 1;
      }
    }
    if (stop && step != total) {
      if (lead)
        fmt::print(stderr, "\n{} at step {}/{}; checkpoint {} written; continue with --resume\n",
                   st[kStats - 1] > 0 ? "interrupted" : "stopped", step, total, ckpt.string());
      dist.barrier();
      return st[kStats - 1] > 0 ? 130 : rc;
    }
  }
  if (rc == 0 && step == total) {
    evaluate(step);
    acts_probe(step);
    if (lead) {
      write_plot(run / "loss.svg", curve, fmt::format("{} ({}), global batch {}", mc.name, run.filename().string(), G));
      if (o.progress) fmt::print(stderr, "\ndone: {} steps, run directory {}\n", step, run.string());
    }
  }
  dist.barrier();
  return rc;
}

}  // namespace d2e::idm
