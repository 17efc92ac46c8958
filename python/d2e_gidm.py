"""A d2e Generalist-IDM run in plain PyTorch: next-token logits equal to d2e's (fp32, up to float error).

Reads a run directory as `owl idm train` writes it:
  config.json        {"model": {...}, "vocab": {"file": "vocab.json"}, ...}  (the model section as
                     d2e's ModelConfig::to_json writes it; without config.json, the "config" entry of
                     model.safetensors' __metadata__ is used)
  vocab.json         the d2e vocabulary {"tokens": [{"id": .., "token": ..}, ...], ...}
  model.safetensors  the parameters, named as in d2e's named_parameters() (F32; BF16 and F16 read too)
Needs only torch, numpy and the standard library (no `safetensors` package).

  model = d2e_gidm.load("runs/tiny")
  logits = model.logits(tokens, frames)  # LongTensor [L], uint8 [F, S, S, 3] RGB -> float32 [L, vocab]

The k-th run of <IMG_CONTEXT> tokens in `tokens` takes the image features of frames[k]. A frame_pair
model sees each frame with its previous one: frames[k - 1] by default, frames[0] itself for the first
(as d2e's inference session on one stream), or `previous[k]` when given.

CLI: python3 d2e_gidm.py RUN_DIR TOKENS.npy FRAMES.npy OUT.npy  (OUT: float32 [L, vocab])
"""
import json
import math
import os
import sys

import numpy as np
import torch
import torch.nn.functional as F

# d2e's defaults (src/idm/config.hpp) for fields a config leaves out
VISION = dict(image_size=64, patch_size=8, hidden=128, layers=2, heads=4, mlp=512, downsample=2, ln_eps=1e-6,
              frame_pair=False, conv_stem=0, pixel_norm="imagenet")
LM = dict(hidden=256, layers=4, heads=4, kv_heads=2, ffn=704, rms_eps=1e-6, rope_theta=1e6, tie_embeddings=True)
MEAN, STD = (0.485, 0.456, 0.406), (0.229, 0.224, 0.225)


def read_safetensors(path):
    """-> ({name: float32 tensor}, metadata dict). Layout: u64 LE header size, JSON header, raw LE data."""
    with open(path, "rb") as f:
        buf = f.read()
    n = int.from_bytes(buf[:8], "little")
    header = json.loads(buf[8:8 + n])
    meta = header.pop("__metadata__", {})
    tensors = {}
    for name, e in header.items():
        begin, end = e["data_offsets"]
        raw = np.frombuffer(buf, np.uint8, count=end - begin, offset=8 + n + begin)
        if e["dtype"] == "F32":
            a = raw.view("<f4")
        elif e["dtype"] == "F16":
            a = raw.view("<f2").astype(np.float32)
        elif e["dtype"] == "BF16":  # the upper half of a float32
            a = (raw.view("<u2").astype(np.uint32) << 16).view(np.float32)
        else:
            raise ValueError(f"{path}: tensor {name} has dtype {e['dtype']} (F32, BF16 or F16 expected)")
        tensors[name] = torch.from_numpy(a.astype(np.float32).reshape(e["shape"]))
    return tensors, meta


def stem_channels(v, i):
    """Outputs of the conv stem's layer i (VisionConfig::stem_channels)."""
    return max(8, v["hidden"] >> (v["conv_stem"] - i))


def expected_shapes(v, lm, vocab, action_head, key_head=False):
    """The parameters d2e's IdmModel has for this config (expected_parameter_shapes in src/idm/model.cpp)."""
    d, D, hd, g = v["hidden"], lm["hidden"], lm["hidden"] // lm["heads"], v["image_size"] // v["patch_size"]
    kv, c, P, r = lm["kv_heads"] * hd, 6 if v["frame_pair"] else 3, v["patch_size"], v["downsample"]
    s = {"vision.patch_embed.bias": [d], "vision.pos_embed": [1, g * g, d]}
    for i in range(v["conv_stem"]):  # 3x3 stride-2 convolutions before the patch embedding
        s.update({f"vision.stem.{i}.weight": [stem_channels(v, i), c, 3, 3], f"vision.stem.{i}.bias": [stem_channels(v, i)]})
        c, P = stem_channels(v, i), P // 2
    s["vision.patch_embed.weight"] = [d, c, P, P]
    for i in range(v["layers"]):
        b = f"vision.blocks.{i}."
        s.update({b + "norm1.weight": [d], b + "norm1.bias": [d], b + "norm2.weight": [d], b + "norm2.bias": [d],
                  b + "qkv.weight": [3 * d, d], b + "qkv.bias": [3 * d], b + "proj.weight": [d, d],
                  b + "proj.bias": [d], b + "fc1.weight": [v["mlp"], d], b + "fc1.bias": [v["mlp"]],
                  b + "fc2.weight": [d, v["mlp"]], b + "fc2.bias": [d]})
    s.update({"projector.norm.weight": [d * r * r], "projector.norm.bias": [d * r * r],
              "projector.fc1.weight": [D, d * r * r], "projector.fc1.bias": [D], "projector.fc2.weight": [D, D],
              "projector.fc2.bias": [D], "lm.embed_tokens.weight": [vocab, D], "lm.norm.weight": [D]})
    for i in range(lm["layers"]):
        b = f"lm.layers.{i}."
        s.update({b + "input_layernorm.weight": [D], b + "post_attention_layernorm.weight": [D],
                  b + "q_proj.weight": [D, D], b + "q_proj.bias": [D], b + "k_proj.weight": [kv, D],
                  b + "k_proj.bias": [kv], b + "v_proj.weight": [kv, D], b + "v_proj.bias": [kv],
                  b + "o_proj.weight": [D, D],
                  b + "gate_proj.weight": [lm["ffn"], D], b + "up_proj.weight": [lm["ffn"], D],
                  b + "down_proj.weight": [D, lm["ffn"]]})
    if not lm["tie_embeddings"]:
        s["lm.lm_head.weight"] = [vocab, D]
    if action_head:  # the training-only motion head: loaded, never used for logits
        s.update({"action_head.weight": [2, D], "action_head.bias": [2]})
    if key_head:  # the training-only key head (512 outputs: press and release per virtual key), likewise
        s.update({"key_head.weight": [512, D], "key_head.bias": [512]})
    return s


def rms_norm(x, w, eps):
    return x * torch.rsqrt(x.pow(2).mean(-1, keepdim=True) + eps) * w


def rotate_half(x):
    h = x.shape[-1] // 2
    return torch.cat([-x[..., h:], x[..., :h]], -1)


class GeneralistIDM:
    def __init__(self, model_cfg, weights, vocab=None, image_token="<IMG_CONTEXT>", source="model.safetensors"):
        self.v = {**VISION, **model_cfg.get("vision", {})}
        if self.v["pixel_norm"] not in ("imagenet", "image_mean"):
            raise ValueError(f"vision.pixel_norm {self.v['pixel_norm']!r} must be 'imagenet' or 'image_mean'")
        self.lm = {**LM, **model_cfg.get("lm", {})}
        self.vocab_size, self.image_token_id = model_cfg["vocab_size"], model_cfg.get("image_token_id", -1)
        self.vocab = vocab or {}  # token -> id
        if image_token in self.vocab and self.vocab[image_token] != self.image_token_id:
            raise ValueError(f"vocab.json has {image_token} = {self.vocab[image_token]} but the config's "
                             f"image_token_id is {self.image_token_id}")
        want = expected_shapes(self.v, self.lm, self.vocab_size, model_cfg.get("action_head", False),
                               model_cfg.get("key_head", False))
        for name, shape in want.items():
            if name not in weights:
                raise ValueError(f"{source}: tensor {name} is missing")
            if list(weights[name].shape) != shape:
                raise ValueError(f"{source}: tensor {name} is {list(weights[name].shape)}, the config needs {shape}")
        extra = sorted(set(weights) - set(want))
        if extra:
            raise ValueError(f"{source}: tensor {extra[0]} is not a parameter of this config")
        self.w = weights
        hd = self.lm["hidden"] // self.lm["heads"]
        self.inv_freq = torch.pow(self.lm["rope_theta"], -torch.arange(0, hd, 2, dtype=torch.float64) / hd).float()
        self.image_tokens = (self.v["image_size"] // self.v["patch_size"] // self.v["downsample"]) ** 2

    def _linear(self, x, name, bias=True):
        return F.linear(x, self.w[name + ".weight"], self.w[name + ".bias"] if bias else None)

    def encode_frames(self, frames, previous=None):
        """uint8 [F, S, S, 3] RGB (previous: the frame before each, or None: none) -> features [F, K, lm.hidden]."""
        v, w, S = self.v, self.w, self.v["image_size"]
        if frames.dim() != 4 or list(frames.shape[1:]) != [S, S, 3]:
            raise ValueError(f"frames must be uint8 [F, {S}, {S}, 3], got {list(frames.shape)}")
        unit = lambda u8: u8.float().permute(0, 3, 1, 2) / 255.0  # noqa: E731
        by_image = v["pixel_norm"] == "image_mean"  # else ImageNet mean/std
        mean, std = torch.tensor(MEAN).view(1, 3, 1, 1), torch.tensor(STD).view(1, 3, 1, 1)
        norm = lambda f: f - f.mean((2, 3), keepdim=True) if by_image else (f - mean) / std  # noqa: E731
        f = unit(frames)
        x = norm(f)
        if v["frame_pair"]:  # channels [frame, frame - previous] (image_mean: the difference in [0, 1] units)
            d = (torch.zeros_like(x) if previous is None else
                 f - unit(previous) if by_image else x - norm(unit(previous)))
            x = torch.cat([x, d], 1)
        for i in range(v["conv_stem"]):
            x = F.gelu(F.conv2d(x, w[f"vision.stem.{i}.weight"], w[f"vision.stem.{i}.bias"], stride=2, padding=1))
        k = v["patch_size"] >> v["conv_stem"]
        x = F.conv2d(x, w["vision.patch_embed.weight"], w["vision.patch_embed.bias"], stride=k)
        x = x.flatten(2).transpose(1, 2) + w["vision.pos_embed"]  # [F, P, d]
        N, T, d = x.shape
        H = v["heads"]
        for i in range(v["layers"]):  # pre-LN ViT block
            b = f"vision.blocks.{i}."
            h = F.layer_norm(x, (d,), w[b + "norm1.weight"], w[b + "norm1.bias"], v["ln_eps"])
            q, k, vv = self._linear(h, b + "qkv").view(N, T, 3, H, d // H).permute(2, 0, 3, 1, 4)
            att = torch.softmax(q @ k.transpose(-2, -1) * (1.0 / math.sqrt(d // H)), -1)
            x = x + self._linear((att @ vv).transpose(1, 2).reshape(N, T, d), b + "proj")
            h = F.layer_norm(x, (d,), w[b + "norm2.weight"], w[b + "norm2.bias"], v["ln_eps"])
            x = x + self._linear(F.gelu(self._linear(h, b + "fc1")), b + "fc2")
        # pixel shuffle: each r x r block of patches -> one token of r*r*d channels; then the MLP projector
        r, g = v["downsample"], v["image_size"] // v["patch_size"]
        y = x.view(N, g // r, r, g // r, r, d).permute(0, 1, 3, 2, 4, 5).reshape(N, (g // r) ** 2, r * r * d)
        y = F.layer_norm(y, (r * r * d,), w["projector.norm.weight"], w["projector.norm.bias"], v["ln_eps"])
        return self._linear(F.gelu(self._linear(y, "projector.fc1")), "projector.fc2")

    def logits_from_features(self, tokens, features):
        """tokens [L]; features [N, K, D] for the N image-context runs in order -> logits [L, vocab]."""
        lm, w = self.lm, self.w
        D, H, KV = lm["hidden"], lm["heads"], lm["kv_heads"]
        hd, L = D // H, tokens.shape[0]
        tokens = tokens.long()
        if L == 0 or tokens.min() < 0 or tokens.max() >= self.vocab_size:
            raise ValueError(f"tokens must be 1 or more ids in 0..{self.vocab_size - 1}")
        x = w["lm.embed_tokens.weight"][tokens]
        img = tokens == self.image_token_id
        if int(img.sum()) != features.shape[0] * features.shape[1]:
            raise ValueError(f"{int(img.sum())} image-context tokens but {features.shape[0]} frames x "
                             f"{features.shape[1]} features")
        x[img] = features.reshape(-1, D)  # in order: frame after frame
        freqs = torch.outer(torch.arange(L, dtype=torch.float32), self.inv_freq)
        emb = torch.cat([freqs, freqs], -1)
        cos, sin = emb.cos(), emb.sin()
        mask = torch.full((L, L), float("-inf")).triu(1)
        for i in range(lm["layers"]):  # Qwen2.5 decoder layer
            b = f"lm.layers.{i}."
            h = rms_norm(x, w[b + "input_layernorm.weight"], lm["rms_eps"])
            q = self._linear(h, b + "q_proj").view(L, H, hd).transpose(0, 1)
            k = self._linear(h, b + "k_proj").view(L, KV, hd).transpose(0, 1)
            vv = self._linear(h, b + "v_proj").view(L, KV, hd).transpose(0, 1)
            q, k = q * cos + rotate_half(q) * sin, k * cos + rotate_half(k) * sin
            k, vv = k.repeat_interleave(H // KV, 0), vv.repeat_interleave(H // KV, 0)  # GQA
            att = torch.softmax(q @ k.transpose(-2, -1) * (1.0 / math.sqrt(hd)) + mask, -1)
            x = x + self._linear((att @ vv).transpose(0, 1).reshape(L, D), b + "o_proj", bias=False)
            h = rms_norm(x, w[b + "post_attention_layernorm.weight"], lm["rms_eps"])
            gate, up = self._linear(h, b + "gate_proj", False), self._linear(h, b + "up_proj", False)
            x = x + self._linear(F.silu(gate) * up, b + "down_proj", bias=False)
        x = rms_norm(x, w["lm.norm.weight"], lm["rms_eps"])
        return x @ w["lm.embed_tokens.weight"].t() if lm["tie_embeddings"] else F.linear(x, w["lm.lm_head.weight"])

    @torch.no_grad()
    def logits(self, tokens, frames=None, previous=None):
        """tokens LongTensor [L]; frames uint8 [F, S, S, 3] -> float32 logits [L, vocab] at every position."""
        if frames is None or frames.shape[0] == 0:
            return self.logits_from_features(tokens, torch.zeros(0, self.image_tokens, self.lm["hidden"]))
        if self.v["frame_pair"] and previous is None:
            previous = torch.cat([frames[:1], frames[:-1]])  # the first frame is its own previous one
        if previous is not None and previous.shape != frames.shape:
            raise ValueError(f"previous {list(previous.shape)} does not match frames {list(frames.shape)}")
        return self.logits_from_features(tokens, self.encode_frames(frames, previous))


def load(run_dir):
    """A GeneralistIDM from a run directory (or its model.safetensors)."""
    path = os.path.join(run_dir, "model.safetensors") if os.path.isdir(run_dir) else run_dir
    run_dir = os.path.dirname(path)
    weights, meta = read_safetensors(path)
    cfg_path = os.path.join(run_dir, "config.json")
    if os.path.exists(cfg_path):
        with open(cfg_path) as f:
            cfg = json.load(f)
    elif "config" in meta:
        cfg = json.loads(meta["config"])
    else:
        raise FileNotFoundError(f"{cfg_path}: no run config (and {path} has none in its metadata)")
    vocab = None
    vocab_path = os.path.join(run_dir, cfg.get("vocab", {}).get("file", "vocab.json"))
    if os.path.exists(vocab_path):
        with open(vocab_path) as f:
            vocab = {t["token"]: t["id"] for t in json.load(f)["tokens"]}
    return GeneralistIDM(cfg["model"], weights, vocab, cfg.get("image_token", "<IMG_CONTEXT>"), source=path)


def main(argv):
    if len(argv) != 5:
        sys.exit("usage: d2e_gidm.py RUN_DIR TOKENS.npy FRAMES.npy OUT.npy")
    try:
        model = load(argv[1])
        tokens = torch.from_numpy(np.load(argv[2]).astype(np.int64).reshape(-1))
        frames = torch.from_numpy(np.ascontiguousarray(np.load(argv[3]), dtype=np.uint8))
        logits = model.logits(tokens, frames)
    except (OSError, ValueError) as e:
        sys.exit(f"d2e_gidm.py: {e}")
    np.save(argv[4], logits.numpy().astype(np.float32))


if __name__ == "__main__":
    main(sys.argv)
