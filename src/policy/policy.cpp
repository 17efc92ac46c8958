#include "policy/policy.hpp"

#include "data/npy.hpp"
#include "idm/autocast.hpp"
#include "idm/model.hpp"
#include "idm/train.hpp"

#include <fmt/format.h>
#include <nlohmann/json.hpp>
#include <torch/torch.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <deque>
#include <filesystem>
#include <fstream>
#include <limits>
#include <numeric>
#include <optional>
#include <random>
#include <set>
#include <sstream>

namespace d2e::policy {

namespace fs = std::filesystem;
using sim::SimError;

namespace {

constexpr int kAmax = 4;  // widest action (the arm's); narrower ones are zero-padded and masked
constexpr int kAux = sim::kOracleGoalDim + sim::kOracleObjectDim;  // TrainOptions::aux_oracle's targets
constexpr int kPmax = 4;  // widest proprio (without the oracle goal; with it, kPmax + sim::kOracleGoalDim)

// The padded proprio width of demos / runs with the oracle goal and the oracle object in proprio.
int proprio_width_with(bool oracle_goal, bool oracle_object) {
  return kPmax + (oracle_goal ? sim::kOracleGoalDim : 0) + (oracle_object ? sim::kOracleObjectDim : 0);
}

// An optional boolean field of dataset.json / config.json (`path`): false when missing, SimError when not a bool.
bool optional_flag(const nlohmann::json& j, const char* key, const std::string& path) {
  const auto it = j.find(key);
  if (it == j.end()) return false;
  if (!it->is_boolean()) throw SimError(fmt::format("{}: {} is {}, expected true or false", path, key, it->dump()));
  return it->get<bool>();
}

// ------------------------------------------------------------------ .npy reading
// data::npy::Array checks the header against the file (version, dtype, shape x item size = the data's size);
// here the dtype and the number of dimensions the demos layout has (sim/demos.hpp).
data::npy::Array read_npy(const fs::path& path, const char* descr, size_t dims) {
  data::npy::Array a(path.string());
  if (a.descr() != descr)
    throw SimError(
        fmt::format("{}: dtype {}, expected {} (the layout of owl sim demos)", path.string(), a.descr(), descr));
  if (a.shape().size() != dims)
    throw SimError(fmt::format("{}: shape ({}) has {} dimensions, expected {}", path.string(),
                               fmt::join(a.shape(), ", "), a.shape().size(), dims));
  return a;
}

// ------------------------------------------------------------------ normalisation (q01/q99 to [-1, 1])
struct Bounds {
  std::vector<float> lo, hi;
  float norm(int i, float v) const {
    float r = hi[i] - lo[i];
    return r < 1e-6f ? 0.0f : std::clamp(2 * (v - lo[i]) / r - 1, -1.0f, 1.0f);
  }
  float denorm(int i, float v) const { return lo[i] + (std::clamp(v, -1.0f, 1.0f) + 1) / 2 * (hi[i] - lo[i]); }
  nlohmann::json to_json() const { return {{"q01", lo}, {"q99", hi}}; }
  static Bounds from_json(const nlohmann::json& j) {
    return {j.at("q01").get<std::vector<float>>(), j.at("q99").get<std::vector<float>>()};
  }
  static Bounds of(const std::vector<float>& rows, int dim) {
    Bounds b;
    size_t n = rows.size() / dim;
    for (int d = 0; d < dim; ++d) {
      std::vector<float> col(n);
      for (size_t i = 0; i < n; ++i) col[i] = rows[i * dim + d];
      std::sort(col.begin(), col.end());
      b.lo.push_back(col[static_cast<size_t>(0.01 * (n - 1))]);
      b.hi.push_back(col[static_cast<size_t>(0.99 * (n - 1))]);
    }
    return b;
  }
};

// ------------------------------------------------------------------ the network
struct Config {
  int image_size = 64;  // the demos' image size (frames are resized to the backbone's vision.image_size)
  int chunk = 8, tasks = 0;
  int proprio_width = kPmax;  // the proprio MLP's input: kPmax, + 3 with the oracle goal (runs before it: 4)
  int views = 1;              // 2: also the task's second camera (demos --second-view; runs before it: 1)
  int aux = 0;  // TrainOptions::aux_oracle: the auxiliary head's outputs (the goal's and the object's positions)
  bool aux_input = false;   // TrainOptions::aux_input: the proprio MLP also reads the auxiliary head's prediction
  bool motion = false;      // TrainOptions::motion: the backbone also sees the previous frame
  nlohmann::json backbone;  // d2e::idm::ModelConfig (to_json) of the backbone
  idm::ModelConfig model() const { return idm::ModelConfig::from_json(backbone); }
  nlohmann::json to_json() const {
    nlohmann::json j = {{"image_size", image_size},       {"chunk", chunk}, {"tasks", tasks},
                        {"proprio_width", proprio_width}, {"views", views}, {"backbone", backbone}};
    if (aux > 0) j["aux"] = aux;           // absent: none, so the runs and checkpoints from before it read the same
    if (aux_input) j["aux_input"] = true;  // absent: false
    if (motion) j["motion"] = true;        // absent: false
    return j;
  }
  static Config from_json(const nlohmann::json& j) {
    Config c;
    c.image_size = j.at("image_size");
    c.chunk = j.at("chunk");
    c.tasks = j.at("tasks");
    c.backbone = j.at("backbone");
    c.proprio_width = j.value("proprio_width", kPmax);
    c.views = j.value("views", 1);
    c.aux = j.value("aux", 0);
    c.motion = j.value("motion", false);
    c.aux_input = j.value("aux_input", false);
    if (c.aux_input && c.aux == 0) throw SimError("model: aux_input true without the auxiliary head (aux 0)");
    if (c.aux != 0 && c.aux != kAux)
      throw SimError(
          fmt::format("model: aux {}: expected 0 or {} (the goal's and the object's positions)", c.aux, kAux));
    if (c.views != 1 && c.views != 2)
      throw SimError(fmt::format("model: views {}: expected 1 or 2 (with the second camera)", c.views));
    if (c.proprio_width != kPmax && c.proprio_width != kPmax + sim::kOracleGoalDim &&
        c.proprio_width != kPmax + sim::kOracleObjectDim + sim::kOracleGoalDim)
      throw SimError(fmt::format(
          "model: proprio_width {}: expected {}, {} (with the oracle goal) or {} (and the object)", c.proprio_width,
          kPmax, kPmax + sim::kOracleGoalDim, kPmax + sim::kOracleGoalDim + sim::kOracleObjectDim));
    if (c.image_size < 8 || c.image_size > 1024 || c.chunk < 1 || c.chunk > policy::kMaxChunk ||
        c.tasks != static_cast<int>(sim::tasks().size()))
      throw SimError(fmt::format("model: image_size {}, chunk {}, tasks {}: expected 8..1024, 1..{} and {}",
                                 c.image_size, c.chunk, c.tasks, policy::kMaxChunk, sim::tasks().size()));
    return c;
  }
};

struct ResBlockImpl : torch::nn::Module {
  explicit ResBlockImpl(int64_t d)
      : ln(register_module("ln", torch::nn::LayerNorm(torch::nn::LayerNormOptions({d})))),
        fc(register_module("fc", torch::nn::Linear(d, d))) {}
  torch::Tensor forward(const torch::Tensor& x) { return x + torch::relu(fc(ln(x))); }
  torch::nn::LayerNorm ln;
  torch::nn::Linear fc;
};
TORCH_MODULE(ResBlock);

// uint8 [B, S, S, 3] -> uint8 [B, size, size, 3] (bilinear; unchanged when S == size).
torch::Tensor resize_u8(const torch::Tensor& img, int size) {
  if (img.size(1) == size && img.size(2) == size) return img;
  auto x = img.permute({0, 3, 1, 2}).to(torch::kFloat32);
  x = torch::nn::functional::interpolate(x, torch::nn::functional::InterpolateFuncOptions()
                                                .size(std::vector<int64_t>{size, size})
                                                .mode(torch::kBilinear)
                                                .align_corners(false));
  return x.round().clamp(0, 255).to(torch::kUInt8).permute({0, 2, 3, 1}).contiguous();
}

struct NetImpl : torch::nn::Module {
  explicit NetImpl(const Config& c) : cfg(c), mc(c.model()) {
    backbone = register_module("backbone", idm::IdmModel(mc));
    const int64_t d = mc.lm.hidden;
    task_embed = register_module("task_embed", torch::nn::Embedding(c.tasks, d));
    proprio = register_module("proprio",
                              torch::nn::Sequential(torch::nn::Linear(c.proprio_width + (c.aux_input ? c.aux : 0), d),
                                                    torch::nn::GELU(), torch::nn::Linear(d, d)));
    placeholders = register_parameter("placeholders", torch::randn({c.chunk * kAmax, d}) * 0.02);
    // Which camera an image token came from (the vision encoder's position embeddings are the same for both).
    if (c.views == 2) view_embed = register_parameter("view_embed", torch::randn({2, d}) * 0.02);
    head_in = register_module("head_in",
                              torch::nn::Sequential(torch::nn::LayerNorm(torch::nn::LayerNormOptions({kAmax * d})),
                                                    torch::nn::Linear(kAmax * d, d), torch::nn::ReLU()));
    if (c.aux > 0)  // from every image token, so where on the image a token sits stays known
      aux_head = register_module("aux_head", torch::nn::Linear(c.views * mc.image_tokens() * d, c.aux));
    res1 = register_module("res1", ResBlock(d));
    res2 = register_module("res2", ResBlock(d));
    head_out = register_module("head_out", torch::nn::Sequential(torch::nn::LayerNorm(torch::nn::LayerNormOptions({d})),
                                                                 torch::nn::Linear(d, kAmax)));
  }
  int prefix() const { return cfg.views * mc.image_tokens() + 2; }
  // Causal over the prefix (as the backbone was pretrained), bidirectional among the placeholders, which see the
  // whole prefix; the prefix does not see them.
  torch::Tensor mask(torch::Device dev) const {
    const int64_t n = prefix(), T = n + cfg.chunk * kAmax;
    auto i = torch::arange(0, T, torch::TensorOptions().dtype(torch::kLong).device(dev));
    auto blocked = (i.unsqueeze(0) > i.unsqueeze(1)) & (i.unsqueeze(1) < n);
    return torch::zeros({T, T}, torch::TensorOptions().dtype(torch::kFloat).device(dev))
        .masked_fill(blocked, -std::numeric_limits<float>::infinity());
  }
  // pixels [B,S,S,3] u8 at the backbone's size (pixels2: the second camera's, with views 2), proprio
  // [B, proprio_width], task [B] i64 -> normalised chunk [B, K, 4] (fp32). bf16: the backbone runs under
  // bfloat16 autocast; the head stays fp32 (its LayerNorms take their weights' type, so autocast's bf16
  // activations would not pass them). aux_out: with the auxiliary head, its prediction [B, aux] (fp32). With
  // Config::aux_input the proprio MLP reads that prediction after proprio, detached: the head learns from its
  // target alone, and the action head learns to use its estimate.
  // prev / prev2: with Config::motion, the frames before pixels / pixels2 (the same frame at an episode's start).
  torch::Tensor forward(const torch::Tensor& pixels, const torch::Tensor& pixels2, const torch::Tensor& prop,
                        const torch::Tensor& task, bool bf16 = false, torch::Tensor* aux_out = nullptr,
                        const torch::Tensor& prev = {}, const torch::Tensor& prev2 = {}) {
    const int64_t B = pixels.size(0), d = mc.lm.hidden, KA = cfg.chunk * kAmax;
    torch::Tensor x;
    {
      idm::Autocast ac(bf16, pixels.device());
      torch::Tensor img;  // [B, views x image tokens, d]
      if (cfg.views == 2) {
        if (!pixels2.defined() || pixels2.sizes() != pixels.sizes())
          throw SimError("the policy reads two camera views; the second is missing or of another size");
        auto both = backbone->encode_frames(torch::cat({pixels, pixels2}, 0),
                                            prev.defined() ? torch::cat({prev, prev2}, 0) : torch::Tensor());
        img = torch::cat({both.slice(0, 0, B) + view_embed[0], both.slice(0, B) + view_embed[1]}, 1);
      } else {
        img = backbone->encode_frames(pixels, prev);  // no previous frame: zero motion channels
      }
      torch::Tensor a;
      if ((aux_out || cfg.aux_input) && aux_head)
        a = aux_head->forward(img.to(torch::kFloat).reshape({B, -1})).to(torch::kFloat);
      if (aux_out) *aux_out = a;
      auto t = task_embed(task).unsqueeze(1);
      auto p = proprio->forward(cfg.aux_input ? torch::cat({prop, a.detach()}, 1) : prop).unsqueeze(1);
      auto ph = placeholders.unsqueeze(0).expand({B, -1, -1});
      x = backbone->decode_embeddings(torch::cat({img, t, p, ph}, 1), mask(pixels.device()));
    }
    auto h = x.slice(1, x.size(1) - KA).to(torch::kFloat).reshape({B, cfg.chunk, kAmax * d});
    h = res2(res1(head_in->forward(h)));
    return head_out->forward(h);
  }
  Config cfg;
  idm::ModelConfig mc;
  idm::IdmModel backbone{nullptr};
  torch::nn::Embedding task_embed{nullptr};
  torch::nn::Linear aux_head{nullptr};
  torch::nn::Sequential proprio{nullptr}, head_in{nullptr}, head_out{nullptr};
  torch::Tensor placeholders, view_embed;
  ResBlock res1{nullptr}, res2{nullptr};
};
TORCH_MODULE(Net);

std::string shape(const torch::Tensor& t) { return fmt::format("{}", fmt::join(t.sizes(), "x")); }

// A message on one line (libtorch's without its backtrace).
std::string first_line(std::string m) {
  if (auto nl = m.find('\n'); nl != std::string::npos) m.resize(nl);
  return m;
}
std::string first_line(const c10::Error& e) { return first_line(e.what_without_backtrace()); }

// Loads the "backbone.*" tensors of another policy run's archive (policy.pt) into the net; every one the net has
// must be present with the same shape.
void load_policy_backbone(Net& net, const std::string& path) {
  torch::serialize::InputArchive ar;
  try {
    ar.load_from(path);
  } catch (const c10::Error& e) {
    throw SimError(path + ": not a torch archive: " + first_line(e));
  }
  torch::NoGradGuard ng;
  int loaded = 0;
  // torch::save nests one archive per submodule: "backbone.lm.layers.0.q_proj.weight" is the tensor
  // "weight" in archive backbone / lm / layers / 0 / q_proj.
  auto load = [&](const std::string& name, torch::Tensor& dst, bool buffer) {
    if (name.rfind("backbone.", 0) != 0) return;
    std::vector<std::string> parts;
    for (size_t a = 0, b; a <= name.size(); a = b + 1) {
      b = name.find('.', a);
      if (b == std::string::npos) b = name.size();
      parts.push_back(name.substr(a, b - a));
    }
    std::vector<torch::serialize::InputArchive> chain(parts.size());
    torch::serialize::InputArchive* cur = &ar;
    bool found = true;
    for (size_t i = 0; i + 1 < parts.size() && found; ++i) {
      found = cur->try_read(parts[i], chain[i]);
      cur = &chain[i];
    }
    torch::Tensor src;
    if (!found || !cur->try_read(parts.back(), src, buffer))
      throw SimError(fmt::format("{}: backbone tensor '{}' missing", path, name));
    if (src.sizes() != dst.sizes())
      throw SimError(fmt::format("{}: backbone tensor '{}' has shape {}, the policy needs {}", path, name, shape(src),
                                 shape(dst)));
    dst.copy_(src);
    ++loaded;
  };
  for (auto& p : net->named_parameters()) load(p.key(), p.value(), false);
  for (auto& b : net->named_buffers()) load(b.key(), b.value(), true);
  if (!loaded) throw SimError(path + ": no backbone tensors loaded");
}

// Copies a Generalist-IDM's weights (vision encoder, projector, LM) into the policy's backbone; every tensor must
// exist with the same shape (the error names the tensor and both shapes).
void load_idm_backbone(Net& net, idm::IdmModelImpl& idm_model, const std::string& path) {
  torch::NoGradGuard ng;
  auto src = idm_model.named_parameters();
  for (auto& p : net->backbone->named_parameters()) {
    const torch::Tensor* s = src.find(p.key());
    if (!s)
      throw SimError(fmt::format("{}: the IDM has no tensor '{}' (the policy's backbone needs it)", path, p.key()));
    if (s->sizes() != p.value().sizes())
      throw SimError(
          fmt::format("{}: backbone tensor '{}' has shape {} in the IDM, the policy needs {} (model '{}' "
                      "vs the policy's '{}'; leave --backbone out to take the IDM's architecture)",
                      path, p.key(), shape(*s), shape(p.value()), idm_model.config().name, net->mc.name));
    p.value().copy_(*s);
  }
}

// ------------------------------------------------------------------ the demos in memory
struct Demos {
  int image_size = 0;
  bool oracle_goal = false;           // dataset.json: proprio ends with the goal's position
  bool oracle_object = false;         // dataset.json: and then with the moved object's
  int proprio_width = kPmax;          // padded proprio per step
  std::vector<std::string> task_ids;  // tasks present
  std::map<std::string, Bounds> act_bounds, prop_bounds;
  bool second_view = false;                          // dataset.json second_view: images2 holds the second camera
  torch::Tensor images, images2;                     // [N, S, S, 3] u8
  std::vector<float> proprio, actions;               // normalised, padded to proprio_width / kAmax per step
  std::vector<int> task, episode_end, t_in_episode;  // per step: task index, global end index (exclusive)
  std::vector<int> phase;                            // per step: the expert's phase (phases.npy), -1 if unknown
  int aux_width = 0;       // aux_oracle: the oracle columns split off proprio (goal, object), normalised
  std::vector<float> aux;  // aux_width per step
  int episodes = 0;
};

// aux_oracle: the demos' oracle goal and object become d.aux, and proprio keeps the task's own values (the run
// then reads what a camera-only run reads).
Demos load_demos(const std::string& dir, bool aux_oracle = false) {
  fs::path meta_path = fs::path(dir) / "dataset.json";
  std::ifstream mf(meta_path);
  if (!mf) throw SimError(meta_path.string() + ": not found (write demos with owl sim demos)");
  auto meta = nlohmann::json::parse(mf, nullptr, false);
  if (meta.is_discarded() || !meta.is_object() || meta.value("format", "") != "d2e-sim-demos")
    throw SimError(meta_path.string() + ": not a d2e-sim-demos dataset");
  Demos d;
  const auto size_it = meta.find("image_size");
  if (size_it == meta.end() || !size_it->is_number_integer() || size_it->get<int64_t>() < 8 ||
      size_it->get<int64_t>() > 1024)
    throw SimError(fmt::format("{}: image_size is {}, expected an integer 8..1024 (owl sim demos --size)",
                               meta_path.string(), size_it == meta.end() ? "missing" : size_it->dump()));
  d.image_size = size_it->get<int>();
  d.oracle_goal = optional_flag(meta, "oracle_goal", meta_path.string());
  d.oracle_object = optional_flag(meta, "oracle_object", meta_path.string());
  d.proprio_width = proprio_width_with(d.oracle_goal, d.oracle_object);
  d.second_view = optional_flag(meta, "second_view", meta_path.string());
  if (aux_oracle && !(d.oracle_goal && d.oracle_object))
    throw SimError(
        fmt::format("{}: --aux-oracle needs demos with the goal and the object in proprio (owl sim demos "
                    "--oracle-goal --oracle-object); these have oracle_goal {}, oracle_object {}",
                    meta_path.string(), d.oracle_goal, d.oracle_object));
  if (!meta.contains("tasks") || !meta["tasks"].is_object())
    throw SimError(meta_path.string() + ": tasks is missing or not an object");
  struct Ep {
    std::string task;
    fs::path dir;
    data::npy::Array img, pro, act;
    int64_t steps = 0;
    std::optional<data::npy::Array> img2;
    std::optional<data::npy::Array> phases;  // phases.npy: the expert's phase per step (older demos have none)
  };
  std::vector<Ep> eps;
  const int64_t S = d.image_size;
  for (auto& [id, info] : meta["tasks"].items()) {
    const auto& task = sim::find_task(id);
    const int P = static_cast<int>(sim::proprio_names(task, d.oracle_goal, d.oracle_object).size());
    for (auto& entry : fs::directory_iterator(fs::path(dir) / id)) {
      if (!entry.is_directory() || !fs::exists(entry.path() / "actions.npy")) continue;
      Ep e{id,
           entry.path(),
           read_npy(entry.path() / "images.npy", "|u1", 4),
           read_npy(entry.path() / "proprio.npy", "<f4", 2),
           read_npy(entry.path() / "actions.npy", "<f4", 2),
           0,
           std::nullopt,
           std::nullopt};
      // Every array has one row per step; images are S x S RGB, proprio and actions the task's widths.
      const auto &is = e.img.shape(), &ps = e.pro.shape(), &as = e.act.shape();
      e.steps = as[0];
      auto bad = [&](const char* file, const std::vector<int64_t>& got, const std::string& want) {
        throw SimError(fmt::format("{}: shape ({}), expected {} (the episode's actions.npy has {} steps; task {})",
                                   (e.dir / file).string(), fmt::join(got, ", "), want, e.steps, id));
      };
      if (e.steps < 1)
        throw SimError(fmt::format("{}: no steps (shape ({}))", (e.dir / "actions.npy").string(), fmt::join(as, ", ")));
      if (as[1] != task.action_dim()) bad("actions.npy", as, fmt::format("(steps, {})", task.action_dim()));
      if (ps[0] != e.steps || ps[1] != P)
        bad("proprio.npy", ps,
            fmt::format("({}, {}) (dataset.json: oracle_goal {})", e.steps, P, d.oracle_goal ? "true" : "false"));
      if (is[0] != e.steps || is[1] != S || is[2] != S || is[3] != 3)
        bad("images.npy", is, fmt::format("({}, {}, {}, 3) (image_size {} in dataset.json)", e.steps, S, S, S));
      if (d.second_view) {
        if (!fs::exists(e.dir / "images2.npy"))
          throw SimError(fmt::format("{}: missing (dataset.json: second_view true)", (e.dir / "images2.npy").string()));
        e.img2.emplace(read_npy(e.dir / "images2.npy", "|u1", 4));
        if (e.img2->shape() != is) bad("images2.npy", e.img2->shape(), fmt::format("the shape of images.npy"));
      }
      if (fs::exists(e.dir / "phases.npy")) {
        e.phases.emplace(read_npy(e.dir / "phases.npy", "<i4", 1));
        if (e.phases->shape()[0] != e.steps) bad("phases.npy", e.phases->shape(), fmt::format("({})", e.steps));
      }
      for (auto* arr : {&e.pro, &e.act}) {
        auto v = arr->as<float>("<f4");
        auto it = std::find_if(v.begin(), v.end(), [](float x) { return !std::isfinite(x); });
        if (it != v.end())
          throw SimError(fmt::format("{}: value {} at index {} is not a finite number",
                                     (e.dir / (arr == &e.act ? "actions.npy" : "proprio.npy")).string(), *it,
                                     it - v.begin()));
      }
      eps.push_back(std::move(e));
    }
    d.task_ids.push_back(id);
  }
  if (eps.empty()) throw SimError(dir + ": no episodes");
  std::sort(eps.begin(), eps.end(), [](const Ep& a, const Ep& b) { return a.task < b.task; });
  // Bounds per task from the raw values.
  std::map<std::string, std::vector<float>> raw_a, raw_p;
  size_t steps = 0;
  for (auto& e : eps) {
    auto a = e.act.as<float>("<f4");
    auto p = e.pro.as<float>("<f4");
    raw_a[e.task].insert(raw_a[e.task].end(), a.begin(), a.end());
    raw_p[e.task].insert(raw_p[e.task].end(), p.begin(), p.end());
    steps += static_cast<size_t>(e.steps);
  }
  for (auto& [id, v] : raw_a) {
    d.act_bounds[id] = Bounds::of(v, sim::find_task(id).action_dim());
    d.prop_bounds[id] = Bounds::of(
        raw_p[id], static_cast<int>(sim::proprio_names(sim::find_task(id), d.oracle_goal, d.oracle_object).size()));
  }
  d.images = torch::empty({static_cast<int64_t>(steps), S, S, 3}, torch::kUInt8);
  if (d.second_view) d.images2 = torch::empty_like(d.images);
  size_t at = 0;
  for (auto& e : eps) {
    const auto& t = sim::find_task(e.task);
    const int T = static_cast<int>(e.steps), A = t.action_dim();
    const int P = static_cast<int>(sim::proprio_names(t, d.oracle_goal, d.oracle_object).size());
    auto img = e.img.as<uint8_t>("|u1");
    std::memcpy(d.images.data_ptr<uint8_t>() + at * S * S * 3, img.data(), img.size());
    if (d.second_view) {
      auto img2 = e.img2->as<uint8_t>("|u1");
      std::memcpy(d.images2.data_ptr<uint8_t>() + at * S * S * 3, img2.data(), img2.size());
    }
    const float* a = e.act.as<float>("<f4").data();
    const float* p = e.pro.as<float>("<f4").data();
    std::vector<int32_t> ph(static_cast<size_t>(T), -1);
    if (e.phases) {
      const auto v = e.phases->as<int32_t>("<i4");
      ph.assign(v.begin(), v.end());
    }
    const int input_p = aux_oracle ? P - kAux : P;  // the proprio values that are an input
    for (int s = 0; s < T; ++s) {
      for (int i = 0; i < kAmax; ++i) d.actions.push_back(i < A ? d.act_bounds[e.task].norm(i, a[s * A + i]) : 0.0f);
      for (int i = 0; i < (aux_oracle ? kPmax : d.proprio_width); ++i)
        d.proprio.push_back(i < input_p ? d.prop_bounds[e.task].norm(i, p[s * P + i]) : 0.0f);
      if (aux_oracle)
        for (int i = input_p; i < P; ++i) d.aux.push_back(d.prop_bounds[e.task].norm(i, p[s * P + i]));
      d.task.push_back(sim::task_index(e.task));
      d.episode_end.push_back(static_cast<int>(at + T));
      d.t_in_episode.push_back(s);
      d.phase.push_back(ph[s]);
    }
    at += T;
  }
  d.episodes = static_cast<int>(eps.size());
  if (aux_oracle) {  // the run's inputs: the task's own proprio, and only its bounds go to config.json
    d.aux_width = kAux;
    d.oracle_goal = d.oracle_object = false;
    d.proprio_width = kPmax;
    for (auto& [id, b] : d.prop_bounds) {
      const size_t own = sim::proprio_names(sim::find_task(id), false, false).size();
      b.lo.resize(own);
      b.hi.resize(own);
    }
  }
  return d;
}

void check_run(const fs::path& dir) {
  if (!fs::exists(dir / "config.json") || !fs::exists(dir / "policy.pt"))
    throw SimError(dir.string() + ": not a policy run (needs config.json and policy.pt from owl sim train)");
}

nlohmann::json read_run_config(const fs::path& dir) {
  check_run(dir);
  std::ifstream f(dir / "config.json");
  auto j = nlohmann::json::parse(f, nullptr, false);
  if (j.is_discarded() || j.value("format", "") != "d2e-sim-policy")
    throw SimError((dir / "config.json").string() + ": not a d2e-sim-policy config");
  if (j.value("version", 0) != 2)
    throw SimError(fmt::format("{}: policy run format {} (before the IDM backbone); train it again with owl sim train",
                               dir.string(), j.value("version", 0)));
  return j;
}

// The "model" of a run's config.json (read_run_config), its errors naming the file.
Config run_model_config(const fs::path& dir, const nlohmann::json& j) {
  const std::string path = (dir / "config.json").string();
  try {
    Config c = Config::from_json(j.at("model"));
    c.model();  // the backbone's config parses
    return c;
  } catch (const nlohmann::json::exception& e) {
    throw SimError(path + ": " + e.what());
  } catch (const d2e::Error& e) {
    throw SimError(path + ": " + e.what());
  } catch (const std::invalid_argument& e) {
    throw SimError(path + ": " + e.what());
  }
}

// The backbone architecture named by --backbone: a preset (tiny, small, internvl3-1b) or a JSON file holding an
// idm::ModelConfig, or {"model": {...}} as `owl idm train --config` takes it.
idm::ModelConfig backbone_config(const std::string& spec) {
  if (spec.size() > 5 && spec.substr(spec.size() - 5) == ".json") {
    std::ifstream f(spec);
    if (!f) throw SimError(spec + ": cannot open the backbone config");
    auto j = nlohmann::json::parse(f, nullptr, false);
    if (j.is_discarded() || !j.is_object()) throw SimError(spec + ": not a JSON object");
    nlohmann::json m = j.contains("model") ? j["model"] : j;
    if (!m.contains("preset")) m["preset"] = j.value("preset", std::string("tiny"));
    try {
      return idm::ModelConfig::from_json(m);
    } catch (const std::exception& e) {
      throw SimError(spec + ": " + e.what());
    }
  }
  return idm::ModelConfig::preset(spec);
}

class LearnedPolicy : public sim::Policy {
 public:
  explicit LearnedPolicy(const fs::path& dir) {
    auto j = read_run_config(dir);
    const std::string config_path = (dir / "config.json").string();
    cfg_ = run_model_config(dir, j);
    run_ = dir.string();
    oracle_goal_ = optional_flag(j, "oracle_goal", config_path);
    oracle_object_ = optional_flag(j, "oracle_object", config_path);
    if (const auto p = j.find("precision"); p != j.end()) {  // runs before it was recorded: fp32
      if (!p->is_string() || (*p != "bf16" && *p != "fp32"))
        throw SimError(fmt::format("{}: precision is {}, expected \"bf16\" or \"fp32\"", config_path, p->dump()));
      bf16_ = *p == "bf16";
    }
    if (cfg_.proprio_width != proprio_width_with(oracle_goal_, oracle_object_))
      throw SimError(fmt::format("{}: model.proprio_width {} does not fit oracle_goal {} and oracle_object {}",
                                 config_path, cfg_.proprio_width, oracle_goal_ ? "true" : "false",
                                 oracle_object_ ? "true" : "false"));
    try {
      for (auto& [id, b] : j.at("actions").items()) act_[id] = Bounds::from_json(b);
      for (auto& [id, b] : j.at("proprio").items()) prop_[id] = Bounds::from_json(b);
    } catch (const nlohmann::json::exception& e) {
      throw SimError(config_path + ": " + e.what());
    }
    // act() indexes the bounds by the task's action and proprio widths.
    for (auto* m : {&act_, &prop_})
      for (auto& [id, b] : *m) {
        const auto& t = sim::find_task(id);
        const size_t n = m == &act_ ? t.action_dim() : sim::proprio_names(t, oracle_goal_, oracle_object_).size();
        if (b.lo.size() != n || b.hi.size() != n || !prop_.count(id) || !act_.count(id))
          throw SimError(fmt::format("{}: {}.{}: expected q01 and q99 of {} values, in both actions and proprio",
                                     config_path, m == &act_ ? "actions" : "proprio", id, n));
      }
    try {
      net_ = Net(cfg_);
    } catch (const c10::Error& e) {
      throw SimError(config_path + ": the model it describes cannot be built: " + first_line(e));
    }
    const std::string archive = (dir / "policy.pt").string();
    std::map<std::string, std::vector<int64_t>> want;  // torch::load replaces tensors without comparing shapes
    for (const auto& p : net_->named_parameters()) want[p.key()] = p.value().sizes().vec();
    for (const auto& b : net_->named_buffers()) want[b.key()] = b.value().sizes().vec();
    try {
      torch::load(net_, archive);
    } catch (const c10::Error& e) {  // a damaged archive, or tensors other than config.json's model has
      throw SimError(archive + ": not a readable policy archive of this run (" + first_line(e) + ")");
    } catch (const std::exception& e) {
      throw SimError(archive + ": not a readable policy archive of this run (" + first_line(e.what()) + ")");
    }
    auto same = [&](const std::string& name, const torch::Tensor& t) {
      if (t.sizes().vec() != want[name])
        throw SimError(fmt::format("{}: tensor '{}' has shape {}, {} needs {} (the archive is of another model)",
                                   archive, name, shape(t), config_path, fmt::join(want[name], "x")));
    };
    for (const auto& p : net_->named_parameters()) same(p.key(), p.value());
    for (const auto& b : net_->named_buffers()) same(b.key(), b.value());
    net_->eval();
  }
  std::string name() const override { return "learned"; }
  int image_size() const override { return cfg_.image_size; }
  bool wants_second_view() const override { return cfg_.views == 2; }
  std::optional<bool> oracle_goal() const override { return oracle_goal_; }
  bool oracle_object() const override { return oracle_object_; }
  int chunk() const override { return cfg_.chunk; }
  void set_execute(int steps) override {
    if (steps < 0 || steps > cfg_.chunk)
      throw SimError(fmt::format("policy run {}: execute {} actions of a chunk of {}: expected 0 (all) to {}", run_,
                                 steps, cfg_.chunk, cfg_.chunk));
    execute_ = steps;
  }
  void reset(const sim::Env& env) override {
    queue_.clear();
    last_ = last2_ = torch::Tensor();
    if (!act_.count(env.task().id)) throw SimError("the policy was not trained on task " + env.task().id);
  }
  std::vector<float> act(const sim::Observation& obs) override {
    const std::string& id = obs.task->id;
    const int S = cfg_.image_size;
    // The frame at the backbone's size; with motion a copy, kept as the next step's previous frame (the
    // observation's pixels live only during this call).
    auto frame = [&](const sim::Image* im) {
      auto f = resize_u8(torch::from_blob(const_cast<uint8_t*>(im->rgb.data()), {1, S, S, 3}, torch::kUInt8),
                         net_->mc.vision.image_size);
      return cfg_.motion ? f.clone() : f;
    };
    torch::Tensor img, img2;
    if (queue_.empty() || cfg_.motion) img = frame(obs.image);
    if (cfg_.views == 2 && (queue_.empty() || cfg_.motion)) {
      if (!obs.image2)
        throw SimError(fmt::format("policy run {} reads the second camera too; the observation has none", run_));
      img2 = frame(obs.image2);
    }
    if (queue_.empty()) {
      torch::NoGradGuard ng;
      const Bounds& pb = prop_[id];
      if (obs.proprio.size() != pb.lo.size())
        throw SimError(fmt::format(
            "policy run {} was trained {} the oracle goal in proprio ({} values for task {}), the environment gives "
            "{} values; evaluate it with the run's setting (owl sim eval follows config.json's oracle_goal)",
            run_, oracle_goal_ ? "with" : "without", pb.lo.size(), id, obs.proprio.size()));
      std::vector<float> p(cfg_.proprio_width, 0.0f);
      for (size_t i = 0; i < pb.lo.size(); ++i) p[i] = pb.norm(static_cast<int>(i), obs.proprio[i]);
      auto prop = torch::from_blob(p.data(), {1, cfg_.proprio_width}, torch::kFloat32);
      auto task = torch::full({1}, obs.task_index, torch::kInt64);
      torch::Tensor prev, prev2;  // motion: the previous step's frames (this one's at the episode's first step)
      if (cfg_.motion) {
        prev = last_.defined() ? last_ : img;
        if (img2.defined()) prev2 = last2_.defined() ? last2_ : img2;
      }
      auto out = net_->forward(img, img2, prop, task, bf16_, nullptr, prev, prev2).contiguous();
      const float* o = out.data_ptr<float>();
      for (int k = 0; k < (execute_ > 0 ? execute_ : cfg_.chunk); ++k) {
        std::vector<float> a(obs.task->action_dim());
        for (int i = 0; i < obs.task->action_dim(); ++i) a[i] = act_[id].denorm(i, o[k * kAmax + i]);
        if (obs.task->family == "manipulation") a[3] = a[3] >= 0 ? 1.0f : -1.0f;
        queue_.push_back(std::move(a));
      }
    }
    if (cfg_.motion) {
      last_ = img;
      last2_ = img2;
    }
    auto a = std::move(queue_.front());
    queue_.pop_front();
    return a;
  }

 private:
  Config cfg_;
  std::string run_;
  bool oracle_goal_ = false, oracle_object_ = false;
  bool bf16_ = false;  // the run's precision (config.json): act() under bf16 autocast
  int execute_ = 0;    // actions of each chunk executed before the next query (0: all of them)
  Net net_{nullptr};
  std::map<std::string, Bounds> act_, prop_;
  std::deque<std::vector<float>> queue_;
  torch::Tensor last_, last2_;  // Config::motion: the frames of the step before (undefined at an episode's start)
};

}  // namespace

int64_t sample_step(const std::vector<std::vector<int64_t>>& by_task, int64_t steps, const std::string& sampling,
                    std::mt19937_64& rng) {
  if (sampling == "uniform") return static_cast<int64_t>(rng() % static_cast<uint64_t>(steps));
  size_t present = 0;
  for (const auto& t : by_task) present += !t.empty();
  size_t pick = static_cast<size_t>(rng() % present);
  for (const auto& t : by_task) {
    if (t.empty()) continue;
    if (pick-- == 0) return t[static_cast<size_t>(rng() % t.size())];
  }
  return 0;  // not reached: present > 0
}

std::vector<bool> event_steps(const std::vector<float>& gripper, const std::vector<int>& phase,
                              const std::vector<int>& episode_end) {
  const size_t n = gripper.size();
  std::vector<bool> flags(n, false);
  for (size_t i = 1; i < n; ++i)
    flags[i] = episode_end[i] == episode_end[i - 1] &&
               (std::abs(gripper[i] - gripper[i - 1]) > 1.0f ||
                (phase[i] >= 0 && phase[i - 1] >= 0 && phase[i] != phase[i - 1]));
  return flags;
}

std::vector<std::vector<int64_t>> weight_steps(std::vector<std::vector<int64_t>> by_task,
                                               const std::vector<bool>& flags, int weight) {
  for (auto& steps : by_task) {
    const size_t n = steps.size();
    for (size_t k = 0; k < n; ++k)
      if (flags[static_cast<size_t>(steps[k])])
        for (int w = 1; w < weight; ++w) steps.push_back(steps[k]);
  }
  return by_task;
}

int warmup_steps(const TrainOptions& o) { return o.warmup >= 0 ? o.warmup : std::min(200, o.steps / 10); }

double learning_rate(const TrainOptions& o, int step) {
  if (o.schedule != "cosine") return o.lr;
  const int warmup = warmup_steps(o);
  if (step <= warmup) return o.lr * step / std::max(1, warmup);
  const int rest = o.steps - warmup;
  const double t = rest <= 1 ? 1.0 : static_cast<double>(step - warmup - 1) / (rest - 1);  // 0 .. 1
  constexpr double kFloor = 0.1;
  return o.lr * (kFloor + (1 - kFloor) * 0.5 * (1 + std::cos(M_PI * t)));
}

void shift_image(const uint8_t* src, uint8_t* dst, int size, int dx, int dy) {
  for (int y = 0; y < size; ++y) {
    const int sy = std::clamp(y + dy, 0, size - 1);
    for (int x = 0; x < size; ++x) {
      const int sx = std::clamp(x + dx, 0, size - 1);
      std::memcpy(dst + (static_cast<size_t>(y) * size + x) * 3, src + (static_cast<size_t>(sy) * size + sx) * 3, 3);
    }
  }
}

std::string check_train_options(const TrainOptions& o) {
  if (o.steps < 1) return fmt::format("--steps {}: must be at least 1", o.steps);
  if (o.batch < 1 || o.batch > kMaxBatch) return fmt::format("--batch {}: must be 1..{}", o.batch, kMaxBatch);
  if (o.sampling != "task" && o.sampling != "uniform")
    return fmt::format("--sampling {}: must be task or uniform", o.sampling);
  if (o.chunk < 1 || o.chunk > kMaxChunk) return fmt::format("--chunk {}: must be 1..{}", o.chunk, kMaxChunk);
  if (!(o.lr > 0 && o.lr <= 1)) return fmt::format("--lr {}: must be in (0, 1]", o.lr);
  if (!(o.backbone_lr == 0 || (o.backbone_lr > 0 && o.backbone_lr <= 1)))
    return fmt::format("--backbone-lr {}: must be 0 (--lr's) or in (0, 1]", o.backbone_lr);
  if (o.threads < 0 || o.threads > kMaxThreads)
    return fmt::format("--threads {}: must be 0 (libtorch's default) .. {}", o.threads, kMaxThreads);
  if (o.precision != "auto" && o.precision != "bf16" && o.precision != "fp32")
    return fmt::format("--precision {}: must be auto, bf16 or fp32", o.precision);
  if (o.checkpoint_every < 0) return fmt::format("--checkpoint-every {}: must be 0 (none) or more", o.checkpoint_every);
  if (o.stop_after < 0) return fmt::format("--stop-after {}: must be 0 (none) or more", o.stop_after);
  if (o.shift < 0 || o.shift > kMaxShift) return fmt::format("--shift {}: must be 0..{} pixels", o.shift, kMaxShift);
  if (o.schedule != "constant" && o.schedule != "cosine")
    return fmt::format("--schedule {}: must be constant or cosine", o.schedule);
  if (o.event_weight < 1 || o.event_weight > kMaxEventWeight)
    return fmt::format("--event-weight {}: must be 1 (none) .. {}", o.event_weight, kMaxEventWeight);
  if (o.warmup < -1 || o.warmup > o.steps)
    return fmt::format("--warmup {}: must be -1 (auto) or 0..--steps ({})", o.warmup, o.steps);
  if (!(o.aux_oracle >= 0 && o.aux_oracle <= kMaxAuxOracle))
    return fmt::format("--aux-oracle {}: must be 0 (off) .. {}", o.aux_oracle, kMaxAuxOracle);
  if (o.aux_input && o.aux_oracle == 0)
    return "--aux-input: needs --aux-oracle W (the head whose prediction the policy would read)";
  return "";
}

TrainSummary train(const TrainOptions& o) {
  if (auto bad = check_train_options(o); !bad.empty()) throw std::invalid_argument(bad);
  idm::set_cpu_threads(o.threads);
  const std::string precision = idm::resolve_precision(o.precision, "cpu");
  const bool bf16 = precision == "bf16";
  torch::manual_seed(o.seed);
  Demos d = load_demos(o.demos, o.aux_oracle > 0);
  // The backbone: --init's IDM architecture unless --backbone names one; a policy run's when starting from one.
  enum class Init { Scratch, Idm, Policy } kind = Init::Scratch;
  std::string policy_archive;
  idm::LoadedRun idm_run;
  if (!o.init.empty() && o.init != "scratch") {
    const fs::path p(o.init);
    if (fs::is_directory(p) && fs::exists(p / "policy.pt")) policy_archive = (p / "policy.pt").string();
    else if (p.filename() == "policy.pt") policy_archive = p.string();
    if (!policy_archive.empty()) {
      kind = Init::Policy;
    } else {
      kind = Init::Idm;
      try {
        idm_run = idm::load_run(p);
      } catch (const std::exception& e) {
        throw SimError(fmt::format("--init {}: neither a policy run nor a Generalist-IDM run: {}", o.init, e.what()));
      }
    }
  }
  idm::ModelConfig mc;
  if (!o.backbone.empty()) {
    mc = backbone_config(o.backbone);
  } else if (kind == Init::Idm) {
    mc = idm_run.model->config();
  } else if (kind == Init::Policy) {
    const fs::path run = fs::path(policy_archive).parent_path();
    mc = run_model_config(run, read_run_config(run)).model();
  } else {
    mc = idm::ModelConfig::preset("tiny");
  }
  if (mc.vocab_size <= 0) {  // a scratch backbone: the policy never reads token embeddings, one row suffices
    mc.vocab_size = 1;
    mc.pad_id = 0;
    mc.image_token_id = -1;
  }
  mc.validate();
  Config cfg;
  cfg.image_size = d.image_size;
  cfg.chunk = o.chunk;
  cfg.tasks = static_cast<int>(sim::tasks().size());
  cfg.proprio_width = d.proprio_width;
  cfg.views = d.second_view ? 2 : 1;
  cfg.aux = d.aux_width;
  cfg.aux_input = o.aux_input;
  cfg.motion = o.motion;
  if (o.motion && !mc.vision.frame_pair)
    throw SimError(
        fmt::format("--motion: the backbone {} has no frame pair (model.vision.frame_pair false): it reads "
                    "one frame",
                    mc.name));
  cfg.backbone = mc.to_json();
  Net net(cfg);
  if (kind == Init::Idm) load_idm_backbone(net, *idm_run.model, o.init);
  if (kind == Init::Policy) load_policy_backbone(net, policy_archive);
  idm_run = {};
  d.images = resize_u8(d.images, mc.vision.image_size);
  if (d.second_view) d.images2 = resize_u8(d.images2, mc.vision.image_size);
  // One parameter group at --lr, or with --backbone-lr two: the backbone's, then everything else's.
  std::vector<double> group_lr = {o.lr};
  std::vector<torch::optim::OptimizerParamGroup> groups;
  if (o.backbone_lr > 0) {
    std::vector<torch::Tensor> backbone_params, rest;
    for (const auto& p : net->named_parameters())
      (p.key().rfind("backbone.", 0) == 0 ? backbone_params : rest).push_back(p.value());
    groups.emplace_back(backbone_params);
    groups.emplace_back(rest);
    group_lr = {o.backbone_lr, o.lr};
  } else {
    groups.emplace_back(net->parameters());
  }
  torch::optim::AdamW opt(groups, torch::optim::AdamWOptions(o.lr).weight_decay(1e-4));
  fs::create_directories(o.out);
  const fs::path out(o.out), ckpt = out / "checkpoint.pt", opt_path = out / "optimizer.pt",
                             state_path = out / "train_state.json";
  // What a resumed run must share with the one that wrote the checkpoint.
  nlohmann::json same = {{"demos", fs::weakly_canonical(o.demos).string()},
                         {"model", cfg.to_json()},
                         {"steps", o.steps},
                         {"batch", o.batch},
                         {"lr", o.lr},
                         {"sampling", o.sampling},
                         {"precision", precision},
                         {"schedule", o.schedule},
                         {"warmup", warmup_steps(o)},
                         {"shift", o.shift},
                         {"seed", o.seed},
                         {"samples", d.images.size(0)}};
  if (o.event_weight != 1) same["event_weight"] = o.event_weight;  // absent: 1, so older checkpoints still resume
  if (o.aux_oracle > 0) same["aux_oracle"] = o.aux_oracle;         // absent: 0
  if (o.motion) same["motion"] = true;                             // absent: false
  if (o.backbone_lr > 0) same["backbone_lr"] = o.backbone_lr;      // absent: --lr's
  const int64_t N = d.images.size(0), K = cfg.chunk, P = d.proprio_width;
  std::mt19937_64 rng(o.seed);
  std::vector<std::vector<int64_t>> by_task(sim::tasks().size());
  for (int64_t i = 0; i < N; ++i) by_task[static_cast<size_t>(d.task[static_cast<size_t>(i)])].push_back(i);
  std::string sampling = o.sampling;
  if (o.event_weight > 1) {
    std::vector<int> gripper_dim;  // per task: the gripper's action index, -1 without one
    for (const auto& t : sim::tasks()) {
      const auto at = std::find(t.action_names.begin(), t.action_names.end(), "gripper");
      gripper_dim.push_back(at == t.action_names.end() ? -1 : static_cast<int>(at - t.action_names.begin()));
    }
    std::vector<float> gripper(static_cast<size_t>(N), std::nanf(""));
    for (int64_t i = 0; i < N; ++i)
      if (const int g = gripper_dim[static_cast<size_t>(d.task[static_cast<size_t>(i)])]; g >= 0)
        gripper[static_cast<size_t>(i)] = d.actions[i * kAmax + g];
    if (sampling == "uniform") {  // one list of all steps, drawn from uniformly
      std::vector<int64_t> all(static_cast<size_t>(N));
      std::iota(all.begin(), all.end(), 0);
      by_task = {std::move(all)};
      sampling = "task";
    }
    by_task = weight_steps(std::move(by_task), event_steps(gripper, d.phase, d.episode_end), o.event_weight);
  }
  TrainSummary sum;
  sum.samples = static_cast<int>(N);
  sum.episodes = d.episodes;
  sum.oracle_goal = d.oracle_goal;
  sum.oracle_object = d.oracle_object;
  sum.aux = d.aux_width > 0;
  double window = 0, aux_window = 0;
  int first_step = 1;
  std::vector<std::string> loss_lines, aux_lines;  // loss.csv's and aux.csv's rows up to the checkpoint, resuming
  if (o.resume) {
    for (const auto& f : {ckpt, opt_path, state_path})
      if (!fs::exists(f))
        throw SimError(
            fmt::format("{}: no checkpoint to resume ({} is missing; owl sim train writes one every "
                        "--checkpoint-every steps)",
                        o.out, f.filename().string()));
    std::ifstream sf(state_path);
    auto st = nlohmann::json::parse(sf, nullptr, false);
    if (st.is_discarded() || !st.is_object() || !st.contains("same") || !st.contains("step"))
      throw SimError(state_path.string() + ": not a d2e sim train state");
    // Both ways: an option left at its default is absent from `same`, so a checkpoint trained with it set has a
    // key this run lacks (with only this run's keys checked, resuming without --event-weight 3 went unnoticed).
    std::set<std::string> keys;
    for (auto& [k, v] : same.items()) keys.insert(k);
    if (st["same"].is_object())
      for (auto& [k, v] : st["same"].items()) keys.insert(k);
    for (const auto& k : keys) {
      const auto was = st["same"].value(k, nlohmann::json()), now = same.value(k, nlohmann::json());
      if (was != now)
        throw SimError(
            fmt::format("{}: the checkpoint was trained with {} {}, this run has {} (resume with the "
                        "same demos and options)",
                        o.out, k, was.is_null() ? "(default)" : was.dump(), now.is_null() ? "(default)" : now.dump()));
    }
    try {
      torch::load(net, ckpt.string());
      torch::load(opt, opt_path.string());
    } catch (const c10::Error& e) {
      throw SimError(fmt::format("{}: cannot read the checkpoint: {}", o.out, first_line(e)));
    }
    std::istringstream(st.at("rng").get<std::string>()) >> rng;
    first_step = st.at("step").get<int>() + 1;
    sum.resumed_from = first_step - 1;
    window = st.value("window", 0.0);
    aux_window = st.value("aux_window", 0.0);
    sum.first_loss = st.value("first_loss", 0.0);
    sum.final_loss = st.value("final_loss", 0.0);
    sum.first_aux = st.value("first_aux", 0.0);
    sum.final_aux = st.value("final_aux", 0.0);
    for (auto [file, lines] : {std::pair{"loss.csv", &loss_lines}, std::pair{"aux.csv", &aux_lines}}) {
      std::ifstream old(out / file);
      for (std::string line; std::getline(old, line);) {
        const int step = std::atoi(line.c_str());
        if (step >= 1 && step < first_step) lines->push_back(line);
      }
    }
  }
  std::ofstream loss_csv(out / "loss.csv");
  loss_csv << "step,loss\n";
  for (const auto& line : loss_lines) loss_csv << line << "\n";
  std::ofstream aux_csv;  // the auxiliary head's L1 (unweighted), per step
  if (sum.aux) {
    aux_csv.open(out / "aux.csv");
    aux_csv << "step,aux_l1\n";
    for (const auto& line : aux_lines) aux_csv << line << "\n";
  }
  auto save_checkpoint = [&](int step) {
    torch::save(net, (out / "checkpoint.pt.tmp").string());
    torch::save(opt, (out / "optimizer.pt.tmp").string());
    std::ostringstream r;
    r << rng;
    nlohmann::json st = {{"format", "d2e-sim-train-state"},
                         {"step", step},
                         {"rng", r.str()},
                         {"window", window},
                         {"first_loss", sum.first_loss},
                         {"final_loss", sum.final_loss},
                         {"same", same}};
    if (sum.aux) {
      st["aux_window"] = aux_window;
      st["first_aux"] = sum.first_aux;
      st["final_aux"] = sum.final_aux;
      aux_csv.flush();
    }
    std::ofstream(out / "train_state.json.tmp") << st.dump(1) << "\n";
    loss_csv.flush();
    // A crash between the renames leaves a checkpoint older than the state: the state is renamed last.
    fs::rename(out / "checkpoint.pt.tmp", ckpt);
    fs::rename(out / "optimizer.pt.tmp", opt_path);
    fs::rename(out / "train_state.json.tmp", state_path);
  };
  int ran = 0;
  for (int step = first_step; step <= o.steps; ++step) {
    std::vector<int64_t> idx(o.batch);
    std::vector<float> prop(o.batch * P), target(o.batch * K * kAmax, 0.0f), mask(o.batch * K * kAmax, 0.0f);
    std::vector<float> aux_target(static_cast<size_t>(o.batch) * d.aux_width);
    std::vector<int64_t> task(o.batch);
    for (int b = 0; b < o.batch; ++b) {
      int64_t i = sample_step(by_task, N, sampling, rng);
      idx[b] = i;
      task[b] = d.task[i];
      std::copy_n(d.proprio.begin() + i * P, P, prop.begin() + b * P);
      std::copy_n(d.aux.begin() + i * d.aux_width, d.aux_width, aux_target.begin() + b * d.aux_width);
      const int A = sim::tasks()[d.task[i]].action_dim();
      for (int64_t k = 0; k < K && i + k < d.episode_end[i]; ++k)
        for (int a = 0; a < A; ++a) {
          target[(b * K + k) * kAmax + a] = d.actions[(i + k) * kAmax + a];
          mask[(b * K + k) * kAmax + a] = 1.0f;
        }
    }
    const auto rows = torch::tensor(idx);
    auto img = d.images.index_select(0, rows);
    torch::Tensor img2, prev, prev2;
    if (d.second_view) img2 = d.images2.index_select(0, rows);
    if (o.motion) {  // the step before in the same episode, or the step itself at the first
      std::vector<int64_t> before(idx);
      for (auto& i : before)
        if (d.t_in_episode[static_cast<size_t>(i)] > 0) --i;
      const auto prow = torch::tensor(before);
      prev = d.images.index_select(0, prow);
      if (d.second_view) prev2 = d.images2.index_select(0, prow);
    }
    if (o.shift > 0) {  // each view its own shift; a previous frame moves with its frame
      for (auto [t, p] : {std::pair{&img, &prev}, std::pair{&img2, &prev2}}) {
        if (!t->defined()) continue;
        const int S = static_cast<int>(t->size(1));
        auto shifted = torch::empty_like(*t);
        torch::Tensor pshifted;
        if (p->defined()) pshifted = torch::empty_like(*p);
        std::uniform_int_distribution<int> off(-o.shift, o.shift);
        for (int b = 0; b < o.batch; ++b) {
          const int dx = off(rng), dy = off(rng);
          shift_image((*t)[b].data_ptr<uint8_t>(), shifted[b].data_ptr<uint8_t>(), S, dx, dy);
          if (p->defined()) shift_image((*p)[b].data_ptr<uint8_t>(), pshifted[b].data_ptr<uint8_t>(), S, dx, dy);
        }
        *t = shifted;
        if (p->defined()) *p = pshifted;
      }
    }
    const double lr = learning_rate(o, step);  // the schedule, applied to each group's own rate
    for (size_t g = 0; g < opt.param_groups().size(); ++g)
      static_cast<torch::optim::AdamWOptions&>(opt.param_groups()[g].options())
          .lr(group_lr[g] == o.lr ? lr : group_lr[g] * (lr / o.lr));
    torch::Tensor aux_pred;
    auto pred = net->forward(img, img2, torch::from_blob(prop.data(), {o.batch, P}).clone(), torch::tensor(task), bf16,
                             sum.aux ? &aux_pred : nullptr, prev, prev2);
    auto tgt = torch::from_blob(target.data(), {o.batch, K, kAmax});
    auto m = torch::from_blob(mask.data(), {o.batch, K, kAmax});
    auto loss = ((pred - tgt).abs() * m).sum() / m.sum().clamp_min(1);
    torch::Tensor aux_loss;
    if (sum.aux) aux_loss = (aux_pred - torch::from_blob(aux_target.data(), {o.batch, d.aux_width})).abs().mean();
    opt.zero_grad();
    (sum.aux ? loss + o.aux_oracle * aux_loss : loss).backward();
    torch::nn::utils::clip_grad_norm_(net->parameters(), 1.0);
    opt.step();
    double l = loss.item<double>();
    loss_csv << step << "," << l << "\n";
    window += l;
    if (sum.aux) {
      const double la = aux_loss.item<double>();
      aux_csv << step << "," << la << "\n";
      aux_window += la;
    }
    if (step % 25 == 0 || step == o.steps) {
      int n = step % 25 == 0 ? 25 : step % 25;
      double mean = window / n;
      window = 0;
      if (step <= 25) sum.first_loss = mean;
      sum.final_loss = mean;
      double aux_mean = std::nan("");
      if (sum.aux) {
        aux_mean = aux_window / n;
        if (step <= 25) sum.first_aux = aux_mean;
        sum.final_aux = aux_mean;
        aux_window = 0;
      }
      if (o.on_log) o.on_log(step, mean, aux_mean);
    }
    ++ran;
    const bool stop = step < o.steps &&
                      ((o.stop_after > 0 && ran >= o.stop_after) || (o.should_stop && o.should_stop()));
    if (stop || (o.checkpoint_every > 0 && step % o.checkpoint_every == 0 && step < o.steps)) save_checkpoint(step);
    if (stop) {
      sum.finished = false;
      sum.final_step = step;
      break;
    }
  }
  if (!sum.finished) return sum;
  sum.final_step = o.steps;
  torch::save(net, (fs::path(o.out) / "policy.pt").string());
  for (const auto& f : {ckpt, opt_path, state_path}) fs::remove(f);  // the run is complete: nothing to resume
  nlohmann::json cfgj = {{"format", "d2e-sim-policy"},
                         {"version", 2},
                         {"model", cfg.to_json()},
                         {"demos", o.demos},
                         {"oracle_goal", d.oracle_goal},
                         {"oracle_object", d.oracle_object},
                         {"init", o.init.empty() ? "scratch" : o.init},
                         {"init_kind", kind == Init::Idm      ? "idm"
                                       : kind == Init::Policy ? "policy"
                                                              : "scratch"},
                         {"backbone_parameters", mc.parameter_count()},
                         {"steps", o.steps},
                         {"batch", o.batch},
                         {"sampling", o.sampling},
                         {"event_weight", o.event_weight},
                         {"aux_oracle", o.aux_oracle},
                         {"aux_input", o.aux_input},
                         {"motion", o.motion},
                         {"precision", precision},
                         {"lr", o.lr},
                         {"backbone_lr", o.backbone_lr > 0 ? o.backbone_lr : o.lr},
                         {"schedule", o.schedule},
                         {"warmup", warmup_steps(o)},
                         {"shift", o.shift},
                         {"seed", o.seed},
                         {"first_loss", sum.first_loss},
                         {"final_loss", sum.final_loss}};
  for (auto& [id, b] : d.act_bounds) cfgj["actions"][id] = b.to_json();
  for (auto& [id, b] : d.prop_bounds) cfgj["proprio"][id] = b.to_json();
  std::ofstream(fs::path(o.out) / "config.json") << cfgj.dump(1) << "\n";
  return sum;
}

std::unique_ptr<sim::Policy> load_policy(const std::string& run_dir) {
  return std::make_unique<LearnedPolicy>(run_dir);
}

}  // namespace d2e::policy
