#!/usr/bin/env python3
"""Baseline for bench/idm: the d2e IDM architecture (src/idm/model.cpp) written in Python PyTorch,
one training step (forward, loss, backward, AdamW) on the same synthetic batch layout as
idm_train_bench, in fp32 or (--precision bf16) with the forward pass under torch.autocast("cpu", bfloat16),
the one line a PyTorch user adds. Prints one JSON line. Used only by the benchmark (Debian python3-torch)."""
import argparse
import json
import math
import resource
import time

import torch
import torch.nn as nn
import torch.nn.functional as F

PRESETS = {
    "tiny": dict(img=64, patch=8, vd=128, vl=2, vh=4, vm=512, d=256, l=4, h=4, kv=2, ffn=704),
    "small": dict(img=96, patch=8, vd=256, vl=4, vh=4, vm=1024, d=512, l=8, h=8, kv=2, ffn=1792),
}


class RMSNorm(nn.Module):
    def __init__(self, d, eps=1e-6):
        super().__init__()
        self.weight = nn.Parameter(torch.ones(d))
        self.eps = eps

    def forward(self, x):
        return x * torch.rsqrt(x.pow(2).mean(-1, keepdim=True) + self.eps) * self.weight


class VitBlock(nn.Module):
    def __init__(self, d, heads, mlp):
        super().__init__()
        self.heads = heads
        self.norm1, self.norm2 = nn.LayerNorm(d, eps=1e-6), nn.LayerNorm(d, eps=1e-6)
        self.qkv, self.proj = nn.Linear(d, 3 * d), nn.Linear(d, d)
        self.fc1, self.fc2 = nn.Linear(d, mlp), nn.Linear(mlp, d)

    def forward(self, x):
        n, t, d = x.shape
        hd = d // self.heads
        q, k, v = self.qkv(self.norm1(x)).view(n, t, 3, self.heads, hd).permute(2, 0, 3, 1, 4)
        att = torch.softmax(q @ k.transpose(-2, -1) * (1.0 / math.sqrt(hd)), -1)
        h = x + self.proj((att @ v).transpose(1, 2).reshape(n, t, d))
        return h + self.fc2(F.gelu(self.fc1(self.norm2(h))))


def rotate_half(x):
    h = x.shape[-1] // 2
    return torch.cat([-x[..., h:], x[..., :h]], -1)


class Layer(nn.Module):
    def __init__(self, c):
        super().__init__()
        d, self.h, self.kv = c["d"], c["h"], c["kv"]
        self.hd = d // self.h
        self.n1, self.n2 = RMSNorm(d), RMSNorm(d)
        self.q, self.k, self.v = nn.Linear(d, d), nn.Linear(d, self.kv * self.hd), nn.Linear(d, self.kv * self.hd)
        self.o = nn.Linear(d, d, bias=False)
        self.g, self.u = nn.Linear(d, c["ffn"], bias=False), nn.Linear(d, c["ffn"], bias=False)
        self.dn = nn.Linear(c["ffn"], d, bias=False)

    def forward(self, x, cos, sin, mask):
        b, t, _ = x.shape
        h = self.n1(x)
        q = self.q(h).view(b, t, self.h, self.hd).transpose(1, 2)
        k = self.k(h).view(b, t, self.kv, self.hd).transpose(1, 2)
        v = self.v(h).view(b, t, self.kv, self.hd).transpose(1, 2)
        q = q * cos + rotate_half(q) * sin
        k = k * cos + rotate_half(k) * sin
        k = k.repeat_interleave(self.h // self.kv, 1)
        v = v.repeat_interleave(self.h // self.kv, 1)
        att = torch.softmax(q @ k.transpose(-2, -1) * (1.0 / math.sqrt(self.hd)) + mask, -1)
        r = x + self.o((att @ v).transpose(1, 2).reshape(b, t, -1))
        m = self.n2(r)
        return r + self.dn(F.silu(self.g(m)) * self.u(m))


class Idm(nn.Module):
    def __init__(self, c, vocab):
        super().__init__()
        self.c = c
        g = c["img"] // c["patch"]
        self.patch = nn.Conv2d(3, c["vd"], c["patch"], stride=c["patch"])
        self.pos = nn.Parameter(torch.zeros(1, g * g, c["vd"]))
        self.blocks = nn.ModuleList([VitBlock(c["vd"], c["vh"], c["vm"]) for _ in range(c["vl"])])
        self.pnorm = nn.LayerNorm(4 * c["vd"], eps=1e-6)
        self.p1, self.p2 = nn.Linear(4 * c["vd"], c["d"]), nn.Linear(c["d"], c["d"])
        self.embed = nn.Embedding(vocab, c["d"])
        self.layers = nn.ModuleList([Layer(c) for _ in range(c["l"])])
        self.norm = RMSNorm(c["d"])
        hd = c["d"] // c["h"]
        self.inv_freq = torch.pow(1e6, -torch.arange(0, hd, 2, dtype=torch.float64) / hd).float()
        self.register_buffer("mean", torch.tensor([0.485, 0.456, 0.406]).view(1, 3, 1, 1))
        self.register_buffer("std", torch.tensor([0.229, 0.224, 0.225]).view(1, 3, 1, 1))

    def encode(self, px):
        x = (px.float().permute(0, 3, 1, 2) / 255.0 - self.mean) / self.std
        x = self.patch(x).flatten(2).transpose(1, 2) + self.pos
        for b in self.blocks:
            x = b(x)
        n, p, d = x.shape
        g = int(math.isqrt(p))
        h = g // 2
        x = x.view(n, h, 2, h, 2, d).permute(0, 1, 3, 2, 4, 5).reshape(n, h * h, 4 * d)
        return self.p2(F.gelu(self.p1(self.pnorm(x))))

    def forward(self, tok, feats):
        x = self.embed(tok)
        img = tok.eq(1)
        x = x.masked_scatter(img.unsqueeze(-1), feats.reshape(-1, x.shape[-1]).to(x.dtype))
        t = tok.shape[1]
        freqs = torch.outer(torch.arange(t, dtype=torch.float32), self.inv_freq)
        emb = torch.cat([freqs, freqs], -1)
        cos, sin = emb.cos(), emb.sin()
        idx = torch.arange(t)
        mask = torch.zeros(t, t).masked_fill(idx[None, :] > idx[:, None], float("-inf"))
        for l in self.layers:
            x = l(x, cos, sin, mask)
        return self.norm(x) @ self.embed.weight.t()


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--preset", default="tiny")
    ap.add_argument("--batch", type=int, default=4)
    ap.add_argument("--seq", type=int, default=1024)
    ap.add_argument("--steps", type=int, default=5)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--memory", action="store_true")
    ap.add_argument("--precision", choices=["fp32", "bf16"], default="fp32")
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    torch.set_num_interop_threads(1)
    c = PRESETS[a.preset]
    vocab = 296
    k = (c["img"] // c["patch"] // 2) ** 2
    period = k + 34
    fps = a.seq // period
    tok = torch.empty(a.batch, a.seq, dtype=torch.long)
    for b in range(a.batch):
        for t in range(a.seq):
            tok[b, t] = 1 if (t % period < k and t // period < fps) else 2 + (b * 7919 + t * 104729) % (vocab - 2)
    mask = tok[:, 1:].ne(1).float()
    torch.manual_seed(0)
    px = torch.randint(0, 256, (a.batch * fps, c["img"], c["img"], 3), dtype=torch.uint8)
    model = Idm(c, vocab)
    opt = torch.optim.AdamW(model.parameters(), lr=1e-4, weight_decay=0.1)
    times = []
    for s in range(a.steps + 1):
        t0 = time.perf_counter()
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=a.precision == "bf16"):
            lg = model(tok, model.encode(px))
        ce = F.cross_entropy(lg[:, :-1].float().reshape(-1, vocab), tok[:, 1:].reshape(-1), reduction="none")
        ((ce * mask.reshape(-1)).sum() / mask.sum()).backward()
        opt.step()
        opt.zero_grad()
        if s > 0:
            times.append(time.perf_counter() - t0)
    times.sort()
    out = dict(impl="pytorch", torch=torch.__version__, preset=a.preset, batch=a.batch, seq=a.seq, threads=a.threads,
               precision=a.precision,
               parameters=sum(p.numel() for p in model.parameters()), step_s_best=times[0],
               step_s_median=times[len(times) // 2], tokens_per_s=a.batch * a.seq / times[0])
    if a.memory:
        out["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    print(json.dumps(out))


if __name__ == "__main__":
    main()
