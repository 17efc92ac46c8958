#include "idm/model.hpp"

#include <ATen/autocast_mode.h>
#include <fmt/format.h>

#include <cmath>
#include <optional>
#include <stdexcept>

namespace d2e::idm {

namespace F = torch::nn::functional;
using torch::indexing::Slice;

RMSNormImpl::RMSNormImpl(int64_t dim, double e) : eps(e) { weight = register_parameter("weight", torch::ones({dim})); }

torch::Tensor RMSNormImpl::forward(const torch::Tensor& x) {
  auto var = x.pow(2).mean(-1, true);
  return x * torch::rsqrt(var + eps) * weight;
}

VitBlockImpl::VitBlockImpl(const VisionConfig& c) : heads(c.heads) {
  auto ln = torch::nn::LayerNormOptions({c.hidden}).eps(c.ln_eps);
  norm1 = register_module("norm1", torch::nn::LayerNorm(ln));
  qkv = register_module("qkv", torch::nn::Linear(c.hidden, 3 * c.hidden));
  proj = register_module("proj", torch::nn::Linear(c.hidden, c.hidden));
  norm2 = register_module("norm2", torch::nn::LayerNorm(ln));
  fc1 = register_module("fc1", torch::nn::Linear(c.hidden, c.mlp));
  fc2 = register_module("fc2", torch::nn::Linear(c.mlp, c.hidden));
}

torch::Tensor VitBlockImpl::forward(const torch::Tensor& x) {
  const auto N = x.size(0), T = x.size(1), d = x.size(2), hd = d / heads;
  auto qkv_ = qkv(norm1(x)).view({N, T, 3, heads, hd}).permute({2, 0, 3, 1, 4});  // [3, N, H, T, hd]
  auto q = qkv_[0], k = qkv_[1], v = qkv_[2];
  auto att = torch::softmax(torch::matmul(q, k.transpose(-2, -1)) * (1.0 / std::sqrt(double(hd))), -1);
  auto o = torch::matmul(att, v).transpose(1, 2).reshape({N, T, d});
  auto h = x + proj(o);
  return h + fc2(F::gelu(fc1(norm2(h))));
}

VisionImpl::VisionImpl(const VisionConfig& c) : cfg(c) {
  // Registered only when present: an empty submodule would make archives of stem-less models unreadable by
  // their own loaders (torch::load expects every registered submodule in the archive).
  if (c.conv_stem > 0) stem = register_module("stem", torch::nn::ModuleList());
  for (int i = 0; i < c.conv_stem; ++i)
    stem->push_back(torch::nn::Conv2d(
        torch::nn::Conv2dOptions(i ? c.stem_channels(i - 1) : c.input_channels(), c.stem_channels(i), 3)
            .stride(2)
            .padding(1)));
  patch_embed = register_module(
      "patch_embed",
      torch::nn::Conv2d(
          torch::nn::Conv2dOptions(c.patch_input_channels(), c.hidden, c.patch_kernel()).stride(c.patch_kernel())));
  pos_embed = register_parameter("pos_embed", torch::zeros({1, int64_t(c.grid()) * c.grid(), c.hidden}));
  mean = register_buffer("mean", torch::tensor({0.485f, 0.456f, 0.406f}).view({1, 3, 1, 1}));
  stdev = register_buffer("std", torch::tensor({0.229f, 0.224f, 0.225f}).view({1, 3, 1, 1}));
  blocks = register_module("blocks", torch::nn::ModuleList());
  for (int i = 0; i < c.layers; ++i) blocks->push_back(VitBlock(c));
}

torch::Tensor VisionImpl::forward(const torch::Tensor& pixels_u8, const torch::Tensor& previous_u8) {
  if (pixels_u8.dim() != 4 || pixels_u8.size(1) != cfg.image_size || pixels_u8.size(2) != cfg.image_size ||
      pixels_u8.size(3) != 3)
    throw std::invalid_argument(fmt::format("vision: expected frames [F, {0}, {0}, 3] RGB, got {1}", cfg.image_size,
                                            fmt::join(pixels_u8.sizes().vec(), "x")));
  if (previous_u8.defined() && previous_u8.sizes() != pixels_u8.sizes())
    throw std::invalid_argument(fmt::format("vision: previous frames {} do not match the frames {}",
                                            fmt::join(previous_u8.sizes().vec(), "x"),
                                            fmt::join(pixels_u8.sizes().vec(), "x")));
  auto unit = [&](const torch::Tensor& u8) {  // [F, 3, S, S] in [0, 1]
    return u8.to(pos_embed.device(), torch::kFloat).permute({0, 3, 1, 2}).div(255.0);
  };
  const bool by_image = cfg.pixel_norm == "image_mean";
  auto norm = [&](const torch::Tensor& f) {
    return by_image ? f - f.mean({2, 3}, /*keepdim=*/true) : (f - mean) / stdev;
  };
  const auto f = unit(pixels_u8);
  auto x = norm(f);
  if (cfg.frame_pair) {
    // [frame, frame - previous]: exactly zero motion channels for a still (or first) frame; image_mean's difference
    // is in [0, 1] units, ImageNet's the difference of the normalised frames
    torch::Tensor d = !previous_u8.defined() ? torch::zeros_like(x)
                      : by_image             ? f - unit(previous_u8)
                                             : x - norm(unit(previous_u8));
    x = torch::cat({x, d}, 1);
  }
  if (stem)
    for (auto& conv : *stem) x = F::gelu(conv->as<torch::nn::Conv2d>()->forward(x));
  x = patch_embed(x).flatten(2).transpose(1, 2) + pos_embed;  // [F, P, d]
  for (auto& b : *blocks) x = b->as<VitBlock>()->forward(x);
  return x;
}

ProjectorImpl::ProjectorImpl(const VisionConfig& v, int64_t out) : cfg(v) {
  const int64_t in = int64_t(v.hidden) * v.downsample * v.downsample;
  norm = register_module("norm", torch::nn::LayerNorm(torch::nn::LayerNormOptions({in}).eps(v.ln_eps)));
  fc1 = register_module("fc1", torch::nn::Linear(in, out));
  fc2 = register_module("fc2", torch::nn::Linear(out, out));
}

torch::Tensor ProjectorImpl::forward(const torch::Tensor& x) {
  const int64_t N = x.size(0), g = cfg.grid(), r = cfg.downsample, d = x.size(2), h = g / r;
  // pixel shuffle: each r x r block of patches becomes one token of r*r*d channels
  auto y = x.view({N, h, r, h, r, d}).permute({0, 1, 3, 2, 4, 5}).reshape({N, h * h, r * r * d});
  return fc2(F::gelu(fc1(norm(y))));
}

DecoderLayerImpl::DecoderLayerImpl(const LmConfig& c) : cfg(c) {
  const int64_t D = c.hidden, kv = int64_t(c.kv_heads) * c.head_dim();
  input_norm = register_module("input_layernorm", RMSNorm(D, c.rms_eps));
  q_proj = register_module("q_proj", torch::nn::Linear(torch::nn::LinearOptions(D, D).bias(true)));
  k_proj = register_module("k_proj", torch::nn::Linear(torch::nn::LinearOptions(D, kv).bias(true)));
  v_proj = register_module("v_proj", torch::nn::Linear(torch::nn::LinearOptions(D, kv).bias(true)));
  o_proj = register_module("o_proj", torch::nn::Linear(torch::nn::LinearOptions(D, D).bias(false)));
  post_norm = register_module("post_attention_layernorm", RMSNorm(D, c.rms_eps));
  gate_proj = register_module("gate_proj", torch::nn::Linear(torch::nn::LinearOptions(D, c.ffn).bias(false)));
  up_proj = register_module("up_proj", torch::nn::Linear(torch::nn::LinearOptions(D, c.ffn).bias(false)));
  down_proj = register_module("down_proj", torch::nn::Linear(torch::nn::LinearOptions(c.ffn, D).bias(false)));
}

namespace {
// One token at a time (a cached append) without autograd, on the CPU: every GEMM call of OpenBLAS packs the whole
// weight matrix, which for a single row costs about three times the product itself; a matrix-vector product reads
// the weights once. Elsewhere (training, prefill, several rows, autocast) this is the module's own product.
bool one_row(const torch::Tensor& x, const torch::Tensor& w) {
  return x.numel() == x.size(-1) && x.device().is_cpu() && x.scalar_type() == w.scalar_type() &&
         !torch::GradMode::is_enabled() && !at::autocast::is_cpu_enabled();
}
torch::Tensor linear(torch::nn::Linear& l, const torch::Tensor& x) {
  if (!one_row(x, l->weight)) return l->forward(x);
  const auto v = x.reshape({x.size(-1)});
  const auto y = l->bias.defined() ? torch::addmv(l->bias, l->weight, v) : torch::mv(l->weight, v);
  auto shape = x.sizes().vec();
  shape.back() = y.size(0);
  return y.view(shape);
}
torch::Tensor rotate_half(const torch::Tensor& x) {
  const int64_t h = x.size(-1) / 2;
  return torch::cat({-x.index({"...", Slice(h, torch::indexing::None)}), x.index({"...", Slice(0, h)})}, -1);
}
}  // namespace

torch::Tensor DecoderLayerImpl::forward(const torch::Tensor& x, const torch::Tensor& cos, const torch::Tensor& sin,
                                        const torch::Tensor& mask, torch::Tensor* past_k, torch::Tensor* past_v) {
  const int64_t B = x.size(0), T = x.size(1), H = cfg.heads, KV = cfg.kv_heads, hd = cfg.head_dim();
  auto h = input_norm(x);
  auto q = linear(q_proj, h).view({B, T, H, hd}).transpose(1, 2);
  auto k = linear(k_proj, h).view({B, T, KV, hd}).transpose(1, 2);
  auto v = linear(v_proj, h).view({B, T, KV, hd}).transpose(1, 2);
  q = q * cos + rotate_half(q) * sin;
  k = k * cos + rotate_half(k) * sin;
  if (past_k) {
    if (past_k->defined()) {
      k = torch::cat({*past_k, k}, 2);
      v = torch::cat({*past_v, v}, 2);
    }
    *past_k = k;
    *past_v = v;
  }
  torch::Tensor o;
  if (T == 1 && !mask.defined() && H != KV && !torch::GradMode::is_enabled()) {
    // One query token (a cached append): the G = H / KV query heads of each key/value head attend together, as
    // rows of one product, instead of copying every cached key and value G times. Head h uses key head h / G,
    // as repeat_interleave below.
    const int64_t G = H / KV;
    auto qg = q.reshape({B, KV, G, hd});
    // in fp32 under bf16 autocast too, as the masked path's scores are (the float mask promotes them)
    auto att = torch::softmax(torch::matmul(qg, k.transpose(-2, -1)) * (1.0 / std::sqrt(double(hd))), -1,
                              torch::kFloat);
    o = torch::matmul(att, v).reshape({B, 1, H * hd});
  } else {
    if (H != KV) {
      k = k.repeat_interleave(H / KV, 1);
      v = v.repeat_interleave(H / KV, 1);
    }
    auto scores = torch::matmul(q, k.transpose(-2, -1)) * (1.0 / std::sqrt(double(hd)));
    if (mask.defined()) scores = scores + mask;
    auto att = torch::softmax(scores, -1, torch::kFloat);  // a no-op cast in fp32 and where the mask promoted them
    o = torch::matmul(att, v).transpose(1, 2).reshape({B, T, H * hd});
  }
  auto r = x + linear(o_proj, o);
  auto m = post_norm(r);
  return r + linear(down_proj, F::silu(linear(gate_proj, m)) * linear(up_proj, m));
}

LanguageModelImpl::LanguageModelImpl(const LmConfig& c, int64_t vocab) : cfg(c) {
  embed_tokens = register_module("embed_tokens", torch::nn::Embedding(vocab, c.hidden));
  layers = register_module("layers", torch::nn::ModuleList());
  for (int i = 0; i < c.layers; ++i) layers->push_back(DecoderLayer(c));
  norm = register_module("norm", RMSNorm(c.hidden, c.rms_eps));
  if (!c.tie_embeddings)
    lm_head = register_module("lm_head", torch::nn::Linear(torch::nn::LinearOptions(c.hidden, vocab).bias(false)));
  const int64_t hd = c.head_dim();
  auto idx = torch::arange(0, hd, 2, torch::kDouble) / double(hd);
  inv_freq = torch::pow(c.rope_theta, -idx).to(torch::kFloat);  // not a parameter: moved to the device per call
}

IdmModelImpl::IdmModelImpl(const ModelConfig& c) : cfg_(c) {
  c.validate();
  if (c.vocab_size <= 0) throw std::invalid_argument("model config: vocab_size is not set (bind a vocabulary)");
  vision = register_module("vision", Vision(c.vision));
  projector = register_module("projector", Projector(c.vision, c.lm.hidden));
  lm = register_module("lm", LanguageModel(c.lm, c.vocab_size));
  if (c.action_head) action_head = register_module("action_head", torch::nn::Linear(c.lm.hidden, 2));
  if (c.key_head) key_head = register_module("key_head", torch::nn::Linear(c.lm.hidden, kKeyHeadOutputs));
  init_weights();
}

torch::Tensor IdmModelImpl::predict_actions(const torch::Tensor& features) {
  if (!action_head) throw std::invalid_argument("this model has no action_head");
  return action_head(features.mean(1)) * kMotionScale;
}

torch::Tensor IdmModelImpl::predict_keys(const torch::Tensor& features) {
  if (!key_head) throw std::invalid_argument("this model has no key_head");
  return key_head(features.mean(1));
}

std::map<std::string, std::vector<int64_t>> expected_parameter_shapes(const ModelConfig& c) {
  c.validate();
  std::map<std::string, std::vector<int64_t>> p;
  const auto& v = c.vision;
  const int64_t d = v.hidden, G = int64_t(v.grid()) * v.grid();
  for (int i = 0; i < v.conv_stem; ++i) {
    p[fmt::format("vision.stem.{}.weight", i)] = {v.stem_channels(i), i ? v.stem_channels(i - 1) : v.input_channels(),
                                                  3, 3};
    p[fmt::format("vision.stem.{}.bias", i)] = {v.stem_channels(i)};
  }
  p["vision.patch_embed.weight"] = {d, v.patch_input_channels(), v.patch_kernel(), v.patch_kernel()};
  p["vision.patch_embed.bias"] = {d};
  p["vision.pos_embed"] = {1, G, d};
  for (int i = 0; i < v.layers; ++i) {
    const std::string b = fmt::format("vision.blocks.{}.", i);
    for (const char* n : {"norm1", "norm2"}) p[b + n + ".weight"] = p[b + n + ".bias"] = {d};
    p[b + "qkv.weight"] = {3 * d, d};
    p[b + "qkv.bias"] = {3 * d};
    p[b + "proj.weight"] = {d, d};
    p[b + "proj.bias"] = {d};
    p[b + "fc1.weight"] = {v.mlp, d};
    p[b + "fc1.bias"] = {v.mlp};
    p[b + "fc2.weight"] = {d, v.mlp};
    p[b + "fc2.bias"] = {d};
  }
  const int64_t in = d * v.downsample * v.downsample, D = c.lm.hidden;
  p["projector.norm.weight"] = p["projector.norm.bias"] = {in};
  p["projector.fc1.weight"] = {D, in};
  p["projector.fc1.bias"] = {D};
  p["projector.fc2.weight"] = {D, D};
  p["projector.fc2.bias"] = {D};
  const int64_t kv = int64_t(c.lm.kv_heads) * c.lm.head_dim(), V = c.vocab_size, ffn = c.lm.ffn;
  p["lm.embed_tokens.weight"] = {V, D};
  for (int i = 0; i < c.lm.layers; ++i) {
    const std::string b = fmt::format("lm.layers.{}.", i);
    p[b + "input_layernorm.weight"] = p[b + "post_attention_layernorm.weight"] = {D};
    p[b + "q_proj.weight"] = {D, D};
    p[b + "q_proj.bias"] = {D};
    p[b + "k_proj.weight"] = p[b + "v_proj.weight"] = {kv, D};
    p[b + "k_proj.bias"] = p[b + "v_proj.bias"] = {kv};
    p[b + "o_proj.weight"] = {D, D};
    p[b + "gate_proj.weight"] = p[b + "up_proj.weight"] = {ffn, D};
    p[b + "down_proj.weight"] = {D, ffn};
  }
  p["lm.norm.weight"] = {D};
  if (!c.lm.tie_embeddings) p["lm.lm_head.weight"] = {V, D};
  if (c.action_head) p["action_head.weight"] = {2, D}, p["action_head.bias"] = {2};
  if (c.key_head) p["key_head.weight"] = {kKeyHeadOutputs, D}, p["key_head.bias"] = {kKeyHeadOutputs};
  return p;
}

void IdmModelImpl::init_weights() {
  torch::NoGradGuard ng;
  for (auto& p : named_parameters()) {
    const auto& name = p.key();
    auto& t = p.value();
    const bool norm_w = name.find("norm") != std::string::npos;
    if (norm_w && name.ends_with(".weight")) t.fill_(1.0);
    else if (name.ends_with(".bias")) t.zero_();
    else t.normal_(0.0, 0.02);
  }
  // A conv stem keeps its signal: fan-in scaled weights (He for the GELU layers), as N(0, 0.02) through three
  // small convolutions would leave the patch embedding a near-zero input.
  if (cfg_.vision.conv_stem > 0) {
    for (auto& m : vision->stem->children()) {
      auto& w = m->as<torch::nn::Conv2d>()->weight;
      w.normal_(0.0, std::sqrt(2.0 / double(w.size(1) * w.size(2) * w.size(3))));
    }
    auto& w = vision->patch_embed->weight;
    w.normal_(0.0, std::sqrt(1.0 / double(w.size(1) * w.size(2) * w.size(3))));
  }
  // The key head starts at a rare event's odds (p ~ 0.0025 for each of its 512 outputs): from 0 its summed
  // cross-entropy would be 512 ln 2 per frame, and Adam moves a bias ~lr a step.
  if (key_head) key_head->bias.fill_(-6.0);
}

torch::Tensor IdmModelImpl::previous_in_sequences(const torch::Tensor& pixels_u8, const std::vector<int64_t>& firsts) {
  const int64_t F = pixels_u8.size(0);
  if (F == 0) return pixels_u8;
  std::vector<int64_t> idx(static_cast<size_t>(F));
  for (int64_t f = 0; f < F; ++f) idx[size_t(f)] = f == 0 ? 0 : f - 1;
  for (int64_t s : firsts)
    if (s >= 0 && s < F) idx[size_t(s)] = s;
  return pixels_u8.index_select(0, torch::tensor(idx, torch::kLong).to(pixels_u8.device()));
}

torch::Tensor IdmModelImpl::encode_frames(const torch::Tensor& pixels_u8, const torch::Tensor& previous_u8) {
  return projector(vision(pixels_u8, previous_u8));
}

torch::Tensor IdmModelImpl::hidden(const torch::Tensor& tokens, const torch::Tensor& features, KvCache* cache) {
  const int64_t B = tokens.size(0), T = tokens.size(1), D = cfg_.lm.hidden, K = cfg_.image_tokens();
  auto dev = lm->embed_tokens->weight.device();
  auto tok = tokens.to(dev, torch::kLong);
  auto x = lm->embed_tokens(tok);
  if (cfg_.image_token_id >= 0) {
    auto img = tok.eq(cfg_.image_token_id);
    const int64_t n = img.sum().item<int64_t>();
    const int64_t have = features.defined() ? features.size(0) * features.size(1) : 0;
    if (n != have)
      throw std::invalid_argument(fmt::format("{} image-context tokens in the input but {} frame features ({} x {})", n,
                                              have, features.defined() ? features.size(0) : 0, K));
    if (n > 0) x = x.masked_scatter(img.unsqueeze(-1), features.to(x.dtype()).reshape({n, D}));
  }
  const int64_t pos0 = cache ? cache->next_position : 0;
  auto pos = torch::arange(pos0, pos0 + T, torch::TensorOptions().dtype(torch::kFloat).device(dev));
  auto freqs = torch::outer(pos, lm->inv_freq.to(dev));
  auto emb = torch::cat({freqs, freqs}, -1);
  auto cos = emb.cos(), sin = emb.sin();
  const int64_t past = cache ? cache->length() : 0;
  torch::Tensor mask;
  if (T > 1) {  // one token sees every key: no mask
    // query i (absolute index past + i among the cached keys) sees keys j <= past + i
    auto qi = torch::arange(past, past + T, torch::TensorOptions().dtype(torch::kLong).device(dev)).unsqueeze(1);
    auto kj = torch::arange(0, past + T, torch::TensorOptions().dtype(torch::kLong).device(dev)).unsqueeze(0);
    mask = torch::zeros({T, past + T}, x.options()).masked_fill(kj > qi, -std::numeric_limits<float>::infinity());
  }
  if (cache) {
    if (B != 1) throw std::invalid_argument("KV cache needs batch size 1");
    cache->k.resize(cfg_.lm.layers);
    cache->v.resize(cfg_.lm.layers);
  }
  int i = 0;
  for (auto& l : *lm->layers) {
    x = l->as<DecoderLayer>()->forward(x, cos, sin, mask, cache ? &cache->k[i] : nullptr,
                                       cache ? &cache->v[i] : nullptr);
    ++i;
  }
  if (cache) cache->next_position = pos0 + T;
  return lm->norm(x);
}

torch::Tensor IdmModelImpl::decode_embeddings(const torch::Tensor& embeds, const torch::Tensor& mask_in) {
  const int64_t T = embeds.size(1);
  auto dev = embeds.device();
  auto pos = torch::arange(0, T, torch::TensorOptions().dtype(torch::kFloat).device(dev));
  auto freqs = torch::outer(pos, lm->inv_freq.to(dev));
  auto emb = torch::cat({freqs, freqs}, -1);
  auto cos = emb.cos(), sin = emb.sin();
  torch::Tensor mask = mask_in;
  if (!mask.defined() && T > 1) {
    auto i = torch::arange(0, T, torch::TensorOptions().dtype(torch::kLong).device(dev));
    mask = torch::zeros({T, T}, embeds.options())
               .masked_fill(i.unsqueeze(0) > i.unsqueeze(1), -std::numeric_limits<float>::infinity());
  } else if (mask.defined()) {
    mask = mask.to(dev, embeds.scalar_type());
  }
  auto x = embeds;
  for (auto& l : *lm->layers) x = l->as<DecoderLayer>()->forward(x, cos, sin, mask, nullptr, nullptr);
  return lm->norm(x);
}

torch::Tensor IdmModelImpl::logits(const torch::Tensor& h) {
  if (lm->lm_head) return linear(lm->lm_head, h);
  const auto& w = lm->embed_tokens->weight;
  if (one_row(h, w)) {
    auto shape = h.sizes().vec();
    shape.back() = w.size(0);
    return torch::mv(w, h.reshape({h.size(-1)})).view(shape);
  }
  return torch::matmul(h, w.t());
}

LossSums next_token_loss(const torch::Tensor& logits, const torch::Tensor& tokens, const torch::Tensor& mask,
                         const torch::Tensor& kind, const torch::Tensor& role, double key_weight) {
  const int64_t B = logits.size(0), L = logits.size(1), V = logits.size(2);
  auto dev = logits.device();
  auto lg = logits.index({Slice(), Slice(0, L - 1)}).reshape({B * (L - 1), V});
  auto tgt = tokens.index({Slice(), Slice(1, L)}).to(dev, torch::kLong).reshape({-1});
  auto m = mask.to(dev, torch::kFloat).reshape({-1});
  auto ce = F::cross_entropy(lg.to(torch::kFloat), tgt, F::CrossEntropyFuncOptions().reduction(torch::kNone));
  LossSums r;
  if (key_weight != 1) {
    auto is_key = kind.to(dev).reshape({-1}).eq(static_cast<int>(TargetKind::Keyboard)).to(torch::kFloat);
    r.sum = (ce * m * (1 + (key_weight - 1) * is_key)).sum();
  } else {
    r.sum = (ce * m).sum();
  }
  auto ce_c = (ce.detach() * m).to(torch::kCPU, torch::kDouble).contiguous();
  auto ok_c = lg.detach().argmax(-1).eq(tgt).to(torch::kCPU, torch::kByte).contiguous();
  const uint8_t* okp = ok_c.data_ptr<uint8_t>();
  auto m_c = m.to(torch::kCPU).contiguous();
  auto k_c = kind.to(torch::kCPU, torch::kByte).reshape({-1}).contiguous();
  auto r_c = role.to(torch::kCPU, torch::kByte).reshape({-1}).contiguous();
  const double* cp = ce_c.data_ptr<double>();
  const float* mp = m_c.data_ptr<float>();
  const uint8_t* kp = k_c.data_ptr<uint8_t>();
  const uint8_t* rp = r_c.data_ptr<uint8_t>();
  for (int64_t i = 0; i < ce_c.numel(); ++i) {
    if (mp[i] == 0) continue;
    r.total += cp[i];
    r.count += 1;
    r.kind_sum[kp[i] & 3] += cp[i];
    r.kind_count[kp[i] & 3] += 1;
    const int ro = rp[i] < kTargetRoles ? rp[i] : 0;
    r.role_sum[ro] += cp[i];
    r.role_count[ro] += 1;
    r.role_correct[ro] += okp[i];
  }
  return r;
}

void check_device(const std::string& device) {
  std::optional<torch::Device> d;
  try {
    d.emplace(device);
  } catch (const c10::Error&) {
    throw std::invalid_argument(fmt::format("--device '{}': not a device (cpu, cuda or cuda:N)", device));
  }
  if (d->is_cuda()) {
    if (!torch::cuda::is_available())
      throw std::invalid_argument(fmt::format(
          "--device {}: this libtorch has no CUDA support or no GPU is visible (Debian's libtorch-dev is CPU-only; "
          "a CUDA build of libtorch runs the same code on GPUs); use --device cpu",
          device));
    if (d->has_index() && d->index() >= static_cast<int>(torch::cuda::device_count()))
      throw std::invalid_argument(
          fmt::format("--device {}: only {} CUDA device(s) visible", device, torch::cuda::device_count()));
  } else if (!d->is_cpu()) {
    throw std::invalid_argument(fmt::format("--device '{}': d2e runs on cpu or cuda", device));
  }
}

}  // namespace d2e::idm
