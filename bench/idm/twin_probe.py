#!/usr/bin/env python3
"""A research twin of `owl idm train` for recipe ablations (docs/results/idm-pan-probe.md, round 2).

The `tiny` architecture of bench/idm/pytorch_step.py (the same model as src/idm/model.cpp) trained with
Debian's python3-torch on an FSL dataset written by `owl data fsl` (tokens.npy, attention_mask.npy,
sequences.jsonl; frames decoded with the ffmpeg command line), AdamW (0.9, 0.95, wd 0.1), warmup 3 %
then cosine to 0.1, clip 1.0, as the product's defaults. Variants the product does not have are flags
(--diff: the vision stem also sees the frame minus the previous one; --conv-stem; --sign-weight;
--aux-motion: an auxiliary regression of each frame's mouse delta, as the product's motion_head). Prints
validation loss/accuracy per role: struct, ts (timestamp digits), key, the mouse delta's sign, tens and
units digits, and type (the event type token after <EVENT_START>). Not used by d2e itself; a bench tool only.
  /usr/bin/python3 bench/idm/twin_probe.py TRAIN_FSL VAL_FSL [--steps N] [--batch B] [--bf16] [--diff]"""
import argparse, json, math, os, subprocess, sys, time
import numpy as np
import torch, torch.nn as nn, torch.nn.functional as F

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import pytorch_step as ps

ap = argparse.ArgumentParser()
ap.add_argument("train"); ap.add_argument("val")
ap.add_argument("--steps", type=int, default=1000)
ap.add_argument("--batch", type=int, default=4)
ap.add_argument("--lr", type=float, default=1e-3)
ap.add_argument("--vis-lr-mult", type=float, default=1.0)
ap.add_argument("--eval-every", type=int, default=250)
ap.add_argument("--img", type=int, default=64)
ap.add_argument("--diff", action="store_true", help="feed frame - previous frame as extra input")
ap.add_argument("--conv-stem", type=int, default=0,
                help="with --diff: a 5x5 convolution with this many channels and GELU before the patch embedding")
ap.add_argument("--bf16", action="store_true")
ap.add_argument("--action-weight", type=float, default=1.0,
                help="training-loss weight of the action targets (event type, key, delta) against the rest")
ap.add_argument("--oracle-keys", action="store_true",
                help="add the pan scene's key-block state (read off the pixels) to every image token: a perfect "
                     "key detector, to test the LM path alone")
ap.add_argument("--sign-weight", type=float, default=1.0,
                help="training-loss weight of the mouse delta sign tokens alone")
ap.add_argument("--aux-motion", type=float, default=0.0,
                help="weight of an auxiliary regression of each frame's mouse delta (read off the tokens: the mouse "
                     "event after it) from its mean-pooled image features; prints its Pearson at validation")
ap.add_argument("--threads", type=int, default=2)
ap.add_argument("--seed", type=int, default=0)
a = ap.parse_args()
torch.set_num_threads(a.threads); torch.manual_seed(a.seed); np.random.seed(a.seed)

vocab = {t["token"]: t["id"] for t in json.load(open(os.path.join(a.train, "vocab.json")))["tokens"]}
V = max(vocab.values()) + 1
IMG = vocab["<IMG_CONTEXT>"]; NOTGT = {IMG, vocab["<img>"], vocab["</img>"], 0}
ES, EE = vocab["<EVENT_START>"], vocab["<EVENT_END>"]
KB, MO, SC = vocab["<KEYBOARD>"], vocab["<MOUSE>"], vocab["<SCREEN>"]

cache = {}
def frames_of(root, uri):
    p = os.path.join(root, uri)
    if p not in cache:
        raw = subprocess.run(["ffmpeg", "-loglevel", "error", "-i", p, "-vf", f"scale={a.img}:{a.img}:flags=bicubic",
                              "-f", "rawvideo", "-pix_fmt", "rgb24", "-"], capture_output=True, check=True).stdout
        cache[p] = np.frombuffer(raw, np.uint8).reshape(-1, a.img, a.img, 3)
    return cache[p]

def load(d):
    meta = json.load(open(os.path.join(d, "meta.json")))
    T = np.load(os.path.join(d, "tokens.npy")); M = np.load(os.path.join(d, "attention_mask.npy"))
    seqs = [json.loads(l) for l in open(os.path.join(d, "sequences.jsonl"))]
    root = meta["media_root"]
    px = []
    for s in seqs:
        fr = [frames_of(root, f["uri"])[round(f["pts_ns"] / 50e6)] for f in s["frames"]]
        px.append(np.stack(fr) if fr else np.zeros((0, a.img, a.img, 3), np.uint8))
    # roles: 0 structure 1 timestamp 2 key 3 delta 4 button; and the type token after a screen
    L = T.shape[1]
    role = np.zeros_like(T, dtype=np.int8); mask = np.zeros_like(T, dtype=bool)
    for r in range(T.shape[0]):
        off = -1; kind = -1
        for i in range(L):
            t = T[r, i]
            if t == ES: off = 0; kind = T[r, i + 1] if i + 1 < L else -1
            elif off >= 0: off += 1
            mask[r, i] = M[r, i] and t not in NOTGT and i > 0
            ro = 0
            if 2 <= off <= 4: ro = 1
            elif kind == KB and off >= 5: ro = 2 if t != EE else 0
            elif kind == MO and 5 <= off <= 14:
                ro = {0: 6, 3: 7, 4: 3}.get((off - 5) % 5, 8)  # 6 sign, 7 tens, 3 units, 8 the two leading zeros
            elif off == 1: ro = 5  # event type
            role[r, i] = ro
    # per frame: the mouse delta of the first mouse event after it (before the next screen), NaN if none
    digit = {vocab[f"<{d}>"]: d for d in range(10)}
    PLUS, MINUS = vocab["<SIGN_PLUS>"], vocab["<SIGN_MINUS>"]
    motion = []
    for r in range(T.shape[0]):
        mo = np.full((len(px[r]), 2), np.nan, np.float32); f = -1; i = 0
        while i < L:
            if T[r, i] == ES and i + 1 < L and T[r, i + 1] == SC: f += 1
            if T[r, i] == ES and i + 15 < L and T[r, i + 1] == MO and 0 <= f < len(mo) and np.isnan(mo[f, 0]):
                v = []
                for a0 in (i + 5, i + 10):
                    sg = -1 if T[r, a0] == MINUS else 1
                    v.append(sg * int("".join(str(digit.get(int(t), 0)) for t in T[r, a0 + 1:a0 + 5])))
                mo[f] = v
            i += 1
        mo[np.isnan(mo[:, 0])] = 0.0  # no mouse event in the gap: no motion
        motion.append(mo)
    return T, mask, role, px, motion

t0 = time.time()
tr, va = load(a.train), load(a.val)
print(f"loaded {len(tr[0])} train / {len(va[0])} val sequences in {time.time()-t0:.0f} s", flush=True)

c = dict(ps.PRESETS["tiny"]); c["img"] = a.img
class Twin(ps.Idm):
    def __init__(s):
        super().__init__(c, V)
        if a.diff and a.conv_stem:
            s.patch = nn.Sequential(nn.Conv2d(6, a.conv_stem, 5, padding=2), nn.GELU(),
                                    nn.Conv2d(a.conv_stem, c["vd"], c["patch"], stride=c["patch"]))
        elif a.diff:
            s.patch = nn.Conv2d(6, c["vd"], c["patch"], stride=c["patch"])
        if a.oracle_keys:
            s.oracle = nn.Linear(4, c["d"])
        s.aux = nn.Linear(c["d"], 2)
    def enc(s, px, first):
        f = s.enc2(px, first)
        if a.oracle_keys:
            S = px.shape[1]; bh = max(2, S // 20)
            cy = S - 1 - bh // 2
            cols = [b * (S // 4) + S // 8 for b in range(4)]
            bits = torch.stack([px[:, cy, c, 1].float() / 255.0 for c in cols], -1)  # [F, 4]
            f = f + s.oracle(bits)[:, None, :]
        return f
    def enc2(s, px, first):
        if not a.diff: return s.encode(px)
        x = (px.float().permute(0, 3, 1, 2) / 255.0 - s.mean) / s.std
        prev = torch.cat([x[:1], x[:-1]]); first = first[first < x.shape[0]]; prev[first] = x[first]
        x = torch.cat([x, x - prev], 1)
        x = s.patch(x).flatten(2).transpose(1, 2) + s.pos
        for b in s.blocks: x = b(x)
        n, p, d = x.shape; g = int(math.isqrt(p)); h = g // 2
        x = x.view(n, h, 2, h, 2, d).permute(0, 1, 3, 2, 4, 5).reshape(n, h * h, 4 * d)
        return s.p2(F.gelu(s.p1(s.pnorm(x))))
    def fwd(s, tok, feats):
        x = s.embed(tok)
        x = x.masked_scatter(tok.eq(IMG).unsqueeze(-1), feats.reshape(-1, x.shape[-1]).to(x.dtype))
        t = tok.shape[1]
        freqs = torch.outer(torch.arange(t, dtype=torch.float32), s.inv_freq)
        emb = torch.cat([freqs, freqs], -1); cos, sin = emb.cos(), emb.sin()
        idx = torch.arange(t)
        mask = torch.zeros(t, t).masked_fill(idx[None, :] > idx[:, None], float("-inf"))
        for l in s.layers: x = l(x, cos, sin, mask)
        return s.norm(x) @ s.embed.weight.t()

m = Twin()
for n, p in m.named_parameters():
    with torch.no_grad():
        if n.endswith("bias"): p.zero_()
        elif p.dim() >= 2 and "pos" not in n: p.normal_(0, 0.02)
vis = [p for n, p in m.named_parameters() if n.startswith(("patch", "pos", "blocks", "pnorm", "p1", "p2"))]
lmp = [p for n, p in m.named_parameters() if not n.startswith(("patch", "pos", "blocks", "pnorm", "p1", "p2"))]
def groups(ps_, lr):
    dec = [p for p in ps_ if p.dim() >= 2]; nd = [p for p in ps_ if p.dim() < 2]
    return [dict(params=dec, weight_decay=0.1, lr=lr, base=lr), dict(params=nd, weight_decay=0.0, lr=lr, base=lr)]
opt = torch.optim.AdamW(groups(vis, a.lr * a.vis_lr_mult) + groups(lmp, a.lr), betas=(0.9, 0.95))

def batch(data, rows):
    T, mask, role, px, motion = data
    global last_motion
    last_motion = torch.from_numpy(np.concatenate([motion[r] for r in rows]))
    tok = torch.from_numpy(T[rows].astype(np.int64))
    pix = [px[r] for r in rows]
    first = np.cumsum([0] + [len(p) for p in pix])[:-1]
    pix = torch.from_numpy(np.concatenate(pix))
    return tok, torch.from_numpy(mask[rows]), torch.from_numpy(role[rows]), pix, torch.from_numpy(first)

def run(tok, msk, rol, pix, first):
    with torch.autocast("cpu", dtype=torch.bfloat16, enabled=a.bf16):
        feats = m.enc(pix, first)
        lg = m.fwd(tok, feats)
        global last_aux
        last_aux = m.aux(feats.float().mean(1)).float() * 8
    lg = lg[:, :-1].float(); tgt = tok[:, 1:]; mk = msk[:, 1:]; ro = rol[:, 1:]
    ce = F.cross_entropy(lg.reshape(-1, V), tgt.reshape(-1), reduction="none").view_as(tgt)
    acc = (lg.argmax(-1) == tgt)
    return ce, acc, mk, ro

names = {0: "struct", 1: "ts", 2: "key", 6: "sign", 7: "tens", 3: "units", 5: "type"}
def evaluate():
    m.eval(); sums = {}
    with torch.no_grad():
        rows = list(range(min(len(va[0]), 96)))
        P, Y = [], []
        for i in range(0, len(rows), 8):
            ce, acc, mk, ro = run(*batch(va, rows[i:i + 8]))
            P.append(last_aux.numpy()); Y.append(last_motion.numpy())
            for k in names:
                sel = mk & (ro == k)
                s = sums.setdefault(k, [0.0, 0.0, 0])
                s[0] += ce[sel].sum().item(); s[1] += acc[sel].sum().item(); s[2] += sel.sum().item()
            # the type token right after a screen event's end: acts or not
    m.train()
    P, Y = np.concatenate(P), np.concatenate(Y)
    aux = "aux pearson %.3f %.3f " % tuple(np.corrcoef(P[:, k], Y[:, k])[0, 1] for k in (0, 1)) if a.aux_motion else ""
    return aux + " ".join(f"{names[k]} {s[0]/max(1,s[2]):.3f}/{s[1]/max(1,s[2]):.2f}" for k, s in sums.items())

N = len(tr[0]); order = np.random.permutation(N); pos = 0
warm = max(1, int(0.03 * a.steps)); t0 = time.time()
for step in range(1, a.steps + 1):
    lr_f = step / warm if step <= warm else 0.1 + 0.9 * 0.5 * (1 + math.cos(math.pi * (step - warm) / max(1, a.steps - warm)))
    for g in opt.param_groups: g["lr"] = g["base"] * lr_f
    if pos + a.batch > N: order = np.random.permutation(N); pos = 0
    rows = order[pos:pos + a.batch]; pos += a.batch
    ce, acc, mk, ro = run(*batch(tr, rows))
    w = mk.float() * torch.where((ro == 2) | (ro == 3) | (ro == 5) | (ro >= 6), a.action_weight, 1.0)
    w = w * torch.where(ro == 6, a.sign_weight, 1.0)
    loss = (ce * w).sum() / w.sum()
    if a.aux_motion: loss = loss + a.aux_motion * F.smooth_l1_loss(last_aux, last_motion)
    opt.zero_grad(); loss.backward()
    torch.nn.utils.clip_grad_norm_(m.parameters(), 1.0); opt.step()
    if step % 50 == 0:
        print(f"step {step} loss {loss.item():.3f} {(time.time()-t0)/step:.3f} s/step", flush=True)
    if step % a.eval_every == 0 or step == a.steps:
        print(f"== val step {step}: {evaluate()}", flush=True)
