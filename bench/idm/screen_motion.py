#!/usr/bin/env python3
"""Does a game's screen show its mouse motion at the IDM's resolution? (issue 25; docs/results/idm-corpus.md)

Reads an `owl data events` dataset (its events.jsonl) and the episodes' videos, and for one game measures, per
50 ms gap between consecutive screens, the raw mouse delta summed over the gap against what the picture did:
  1. phase correlation: the horizontal shift between the two frames (grey, the rows between 10 % and 70 % of the
     height, Hann window; at SIZE px wide) and its Pearson correlation with the summed raw dx, at lags -2..4 gaps
     and over windows of 1, 3 and 10 gaps, per episode (the first --episodes of them);
  2. with --steps N: a small CNN (four 3x3 stride-2 convolutions, 32-128 channels) trained for N steps to regress
     (dx, dy) from [frame, frame - previous] at SIZE x SIZE px (as the IDM's frame_pair sees them), the last fifth
     of the episodes held out; prints the held-out Pearson x / y every 250 steps.
A bench tool (Debian's python3-torch and ffmpeg); d2e itself does not use it.
  /usr/bin/python3 bench/idm/screen_motion.py EVENTS_DIR VIDEO_ROOT GAME [--size 64] [--episodes 4] [--steps 0]
      [--lag 0] [--model cnn|vit] [--lr 1e-3] [--diff-gain 1]
EVENTS_DIR: the events dataset (EVENTS_DIR/train/events.jsonl); VIDEO_ROOT: the folder the events' episode paths
are relative to (the corpus folders' parent, or the corpus itself when the paths start with the episode folder).
"""
import argparse, collections, json, os, subprocess, sys
import numpy as np

ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
ap.add_argument("events"); ap.add_argument("root"); ap.add_argument("game")
ap.add_argument("--size", type=int, default=64); ap.add_argument("--episodes", type=int, default=4)
ap.add_argument("--steps", type=int, default=0); ap.add_argument("--lag", type=int, default=0)
ap.add_argument("--split", default="train")
ap.add_argument("--model", choices=("cnn", "vit"), default="cnn",
                help="the probe: cnn, or vit (the tiny IDM vision's shapes: 8-px patches, 128 wide, 2 blocks)")
ap.add_argument("--lr", type=float, default=1e-3)
ap.add_argument("--raw-target", action="store_true",
                help="regress the raw units with smooth-L1 (as the IDM's action head did before 2026-12-24), not the "
                     "delta over its training std")
ap.add_argument("--runs", type=int, default=0,
                help="batches of N runs of consecutive pairs (as a micro-batch of N sequences gives the IDM) "
                     "instead of 32 random pairs")
ap.add_argument("--idm-optimizer", action="store_true",
                help="AdamW as owl idm train sets it (betas 0.9 / 0.95, weight decay 0.1, gradient clipping at 1.0) "
                     "and the head's output times 8 (kMotionScale)")
ap.add_argument("--diff-gain", type=float, default=1.0, help="CNN: the difference channels multiplied by this")
ap.add_argument("--fsl-dump", nargs=2, metavar=("TRAIN", "HELD_OUT"),
                help="train the probe on what owl idm train sees instead: two folders written by idm_fsl_frames "
                     "(frames.npy, targets.npy, firsts.npy), the first to train on, the second held out; EVENTS, "
                     "VIDEO_ROOT and GAME are then ignored")
a = ap.parse_args()

def load_dump(d):
    Fr, T, G = (np.load(os.path.join(d, f)) for f in ("frames.npy", "targets.npy", "firsts.npy"))
    keep = [i for i in range(1, len(Fr)) if not G[i] and T[i, 2] > 0]
    return np.stack([np.stack([Fr[i - 1], Fr[i]]) for i in keep]), T[keep, :2]
if a.fsl_dump:
    (Xa, Ya), (Xb, Yb) = load_dump(a.fsl_dump[0]), load_dump(a.fsl_dump[1])
    a.size = Xa.shape[2]
    dumped = (np.concatenate([Xa, Xb]), np.concatenate([Ya, Yb]), np.r_[np.zeros(len(Xa)), np.ones(len(Xb))])
    print(f"the IDM's frames and head targets: {len(Xa)} training pairs ({a.fsl_dump[0]}), {len(Xb)} held out "
          f"({a.fsl_dump[1]}), {a.size} px")
    a.episodes = 0
    a.steps = max(a.steps, 1)
eps = collections.defaultdict(lambda: {"scr": [], "mr": []})
path = os.path.join(a.events, a.split, "events.jsonl")
for line in ([] if a.fsl_dump else open(path)):
    e = json.loads(line)
    if not os.path.basename(e["episode"]).startswith(a.game + "-"): continue
    d = eps[e["episode"]]
    if e["topic"] == "screen": d["scr"].append((e["timestamp_ns"], e["pts_ns"], e["uri"]))
    elif e["topic"] == "mouse/raw": d["mr"].append((e["timestamp_ns"], e["dx"], e["dy"]))
if not eps and not a.fsl_dump: sys.exit(f"screen_motion.py: no episode of {a.game} in {path}")

def decode(p, w, h, fmt):
    vf = f"scale={w}:{h}:flags=area" + (",format=gray" if fmt == "gray" else "")
    raw = subprocess.run(["ffmpeg", "-loglevel", "error", "-i", p, "-vf", vf, "-f", "rawvideo", "-pix_fmt", fmt, "-"],
                         capture_output=True, check=True).stdout
    c = 1 if fmt == "gray" else 3
    return np.frombuffer(raw, np.uint8).reshape(-1, h, w, c)

def frame_times(p):
    o = subprocess.run(["ffprobe", "-loglevel", "error", "-select_streams", "v:0", "-show_entries", "frame=pts_time",
                        "-of", "csv=p=0", p], capture_output=True, check=True, text=True).stdout
    return [float(x.strip(",")) for x in o.split()]

def gaps(ep, d):
    """(frame index before, frame index after, summed dx, summed dy) per gap between consecutive screens."""
    vid = os.path.join(a.root, os.path.dirname(ep), d["scr"][0][2])
    idx = {int(round(t * 1000)): i for i, t in enumerate(frame_times(vid))}
    ts = [(t, idx.get(int(round(pn / 1e6)))) for t, pn, _ in d["scr"]]
    ts = [(t, i) for t, i in ts if i is not None]
    mr = np.array(d["mr"], dtype=np.float64) if d["mr"] else np.zeros((0, 3))
    out = []
    for (t0, i0), (t1, i1) in zip(ts, ts[1:]):
        m = (mr[:, 0] > t0) & (mr[:, 0] <= t1)
        out.append((i0, i1, mr[m, 1].sum(), mr[m, 2].sum()))
    return vid, out

def shift_x(p, q):
    h = p.shape[0]; p = p[int(.1 * h):int(.7 * h)]; q = q[int(.1 * h):int(.7 * h)]
    w = np.outer(np.hanning(p.shape[0]), np.hanning(p.shape[1]))
    A = np.fft.fft2((p - p.mean()) * w); B = np.fft.fft2((q - q.mean()) * w)
    R = A * np.conj(B); R /= np.abs(R) + 1e-9
    r = np.fft.ifft2(R).real
    y, x = np.unravel_index(np.argmax(r), r.shape)
    return x - r.shape[1] if x > r.shape[1] // 2 else x

def corr(u, v):
    return float(np.corrcoef(u, v)[0, 1]) if np.std(u) > 0 and np.std(v) > 0 else float("nan")

if not a.fsl_dump: print(f"{a.game}: {len(eps)} episodes in {path}; phase correlation at {a.size} px wide")
for ep, d in sorted(eps.items())[:a.episodes]:
    vid, g = gaps(ep, d)
    F = decode(vid, a.size, a.size * 3 // 4, "gray")[..., 0].astype(np.float32)
    sx = np.array([shift_x(F[i0], F[i1]) for i0, i1, _, _ in g], float)
    dx = np.array([x for _, _, x, _ in g], float)
    win = []
    for W in (1, 3, 10):
        n = len(sx) // W
        win.append(f"{W}:{corr(dx[:n * W].reshape(n, W).sum(1), sx[:n * W].reshape(n, W).sum(1)):+.2f}")
    lag = [f"{L}:{corr(dx[:len(dx) - L] if L >= 0 else dx[-L:], sx[L:] if L >= 0 else sx[:len(sx) + L]):+.2f}"
           for L in range(-2, 5)]
    print(f"  {os.path.basename(ep)}: {len(g)} gaps, raw dx RMS {np.sqrt((dx ** 2).mean()):.1f}, shift RMS "
          f"{np.sqrt((sx ** 2).mean()):.2f} px, moving {np.mean(sx != 0):.2f}; Pearson by window {' '.join(win)}; "
          f"by lag {' '.join(lag)}", flush=True)

if a.steps <= 0: sys.exit(0)
import torch, torch.nn as nn, torch.nn.functional as Fn
torch.set_num_threads(2); torch.manual_seed(0)
X, Y, E = [], [], []
for k, (ep, d) in enumerate([] if a.fsl_dump else sorted(eps.items())):
    vid, g = gaps(ep, d)
    Fr = decode(vid, a.size, a.size, "rgb24")
    for j in range(max(a.lag, 0), len(g)):  # lag L: the pair of gap j against the mouse of gap j - L
        i0, i1 = g[j][0], g[j][1]
        X.append(np.stack([Fr[i0], Fr[i1]])); Y.append((g[j - a.lag][2], g[j - a.lag][3])); E.append(k)
if a.fsl_dump:
    X, Y, E = dumped
    X = torch.from_numpy(X).permute(0, 1, 4, 2, 3).reshape(len(X), 6, a.size, a.size)
    Y = torch.from_numpy(Y).float(); va = torch.from_numpy(E > 0)
else:
    X = torch.from_numpy(np.stack(X)).permute(0, 1, 4, 2, 3).reshape(len(X), 6, a.size, a.size)
    Y = torch.tensor(Y, dtype=torch.float32); E = np.array(E)
    ne = int(E.max()) + 1
    va = torch.from_numpy(E >= ne - max(1, ne // 5))
tr = ~va
sd = Y[tr].std(0).clamp_min(1e-6); Yn = Y if a.raw_target else Y / sd
print(f"CNN: {len(Y)} frame pairs ({int(tr.sum())} train, {int(va.sum())} held out), raw delta std "
      f"{sd[0]:.1f} / {sd[1]:.1f}, lag {a.lag}, {a.model}, lr {a.lr:g}, difference gain {a.diff_gain:g}", flush=True)
class Block(nn.Module):
    def __init__(s, d):
        super().__init__(); s.n1 = nn.LayerNorm(d); s.att = nn.MultiheadAttention(d, 4, batch_first=True)
        s.n2 = nn.LayerNorm(d); s.mlp = nn.Sequential(nn.Linear(d, 4 * d), nn.GELU(), nn.Linear(4 * d, d))
    def forward(s, x):
        h = s.n1(x); x = x + s.att(h, h, h, need_weights=False)[0]
        return x + s.mlp(s.n2(x))
class Vit(nn.Module):
    def __init__(s, size, d=128, patch=8):
        super().__init__(); s.patch = nn.Conv2d(6, d, patch, patch)
        s.pos = nn.Parameter(torch.randn(1, (size // patch) ** 2, d) * 0.02)
        s.blocks = nn.Sequential(Block(d), Block(d)); s.norm = nn.LayerNorm(d); s.out = nn.Linear(d, 2)
    def forward(s, x):
        x = s.patch(x).flatten(2).transpose(1, 2) + s.pos
        return s.out(s.norm(s.blocks(x)).mean(1))
c = 32
net = Vit(a.size) if a.model == "vit" else nn.Sequential(nn.Conv2d(6, c, 3, 2, 1), nn.GELU(), nn.Conv2d(c, 2 * c, 3, 2, 1), nn.GELU(),
                    nn.Conv2d(2 * c, 4 * c, 3, 2, 1), nn.GELU(), nn.Conv2d(4 * c, 4 * c, 3, 2, 1), nn.GELU(),
                    nn.AdaptiveAvgPool2d(1), nn.Flatten(), nn.Linear(4 * c, 2))
opt = (torch.optim.AdamW(net.parameters(), a.lr, betas=(0.9, 0.95), weight_decay=0.1) if a.idm_optimizer
       else torch.optim.AdamW(net.parameters(), a.lr))
out_scale = 8.0 if a.idm_optimizer else 1.0
def prep(x):
    x = x.float() / 255; p, q = x[:, :3], x[:, 3:]
    return torch.cat([q, a.diff_gain * (q - p)], 1)
tri = torch.nonzero(tr).squeeze(1); vai = torch.nonzero(va).squeeze(1)
for s in range(1, a.steps + 1):
    if a.runs:  # N runs of 26 consecutive training pairs (about a 1024-token sequence's frames)
        st = torch.randint(len(tri) - 26, (a.runs,))
        b = tri[torch.cat([torch.arange(int(x), int(x) + 26) for x in st])]
    else:
        b = tri[torch.randint(len(tri), (32,))]
    loss = Fn.smooth_l1_loss(net(prep(X[b])) * out_scale, Yn[b]); opt.zero_grad(); loss.backward()
    if a.idm_optimizer: torch.nn.utils.clip_grad_norm_(net.parameters(), 1.0)
    opt.step()
    if s % 250 == 0 or s == a.steps:
        with torch.no_grad(): p = torch.cat([net(prep(X[vai[i:i + 256]])) for i in range(0, len(vai), 256)])
        t = Yn[vai]
        print(f"  step {s}: held-out Pearson x {corr(p[:, 0].numpy(), t[:, 0].numpy()):.3f} "
              f"y {corr(p[:, 1].numpy(), t[:, 1].numpy()):.3f}", flush=True)
