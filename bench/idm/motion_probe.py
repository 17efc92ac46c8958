#!/usr/bin/env python3
"""Can the `tiny` vision stem learn the pan scene's motion at all? (docs/results/idm-pan-probe.md, round 3)

Direct regression, no language model: pairs of consecutive frames of `owl data synth --kind pan` videos
(resized to 64 px as the IDM sees them), the shift between them found exactly by brute force on the
128-px frames (the scene moves the view by the mouse delta; the key row is left out), and a ViT stem with
the `tiny` preset's shapes (8-px patches, 128 wide, 2 blocks) trained to predict (dx, dy) with a
smooth-L1 loss, batch 32, AdamW 1e-3. Variants of the stem:
  pair     the patch convolution sees both frames (6 channels), as `"frame_pair": true` does
  diff     the frame and the frame minus the previous one (what the product computes; linearly the same)
  siamese  each frame embedded alone (3 channels), the two frames' patches then attend to each other:
           what the IDM without frame_pair must do across the language model
  conv     diff with a 5x5 convolution (32 channels) before the patch convolution
Episodes 0-9 train, 10-11 validate; prints Pearson x / y and the mean absolute error every 250 steps.
  /usr/bin/python3 bench/idm/motion_probe.py PAN_DIR VARIANT STEPS [CACHE_DIR]
A bench tool (Debian's python3-torch); not used by d2e itself."""
import sys, os, subprocess, time, math, numpy as np, torch, torch.nn as nn, torch.nn.functional as F
torch.set_num_threads(1); torch.manual_seed(0)
if len(sys.argv) < 4: sys.exit(__doc__)
root = sys.argv[1]; variant = sys.argv[2]; steps = int(sys.argv[3]); IMG = 64
cache_dir = sys.argv[4] if len(sys.argv) > 4 else "/tmp"
assert variant in ("pair", "diff", "siamese", "conv"), variant
def frames(p, s):
    raw = subprocess.run(["ffmpeg","-loglevel","error","-i",p,"-vf",f"scale={s}:{s}:flags=bicubic","-f","rawvideo","-pix_fmt","rgb24","-"],capture_output=True,check=True).stdout
    return np.frombuffer(raw,np.uint8).reshape(-1,s,s,3)
def gt_shift(a, b, m=16):
    # b is a shifted by (dx, dy) of the view: b[y, x] = a[y + dy, x + dx]; brute force on the top 100 rows (keys below)
    a = a[:100].astype(np.float32); b = b[:100].astype(np.float32); best = None
    for dy in range(-m, m+1):
        for dx in range(-m, m+1):
            ys = slice(max(0,-dy), min(100,100-dy)); xs = slice(max(0,-dx), min(128,128-dx))
            ya = slice(ys.start+dy, ys.stop+dy); xa = slice(xs.start+dx, xs.stop+dx)
            e = np.mean(np.abs(b[ys, xs] - a[ya, xa]))
            if best is None or e < best[0]: best = (e, dx, dy)
    return best[1], best[2]
eps = sorted(f for f in os.listdir(root) if f.endswith(".mkv"))
cache = os.path.join(cache_dir, f"pan-pairs-{os.path.basename(os.path.abspath(root))}-{IMG}.npz")
if os.path.exists(cache):
    z = np.load(cache); X, Y, E = z["X"], z["Y"], z["E"]
else:
    Xs, Ys, Es = [], [], []
    for k, e in enumerate(eps[:12]):
        full = frames(os.path.join(root, e), 128); small = frames(os.path.join(root, e), IMG)
        for i in range(1, min(len(full), 300)):
            dx, dy = gt_shift(full[i-1], full[i]); Xs.append(np.stack([small[i-1], small[i]])); Ys.append((dx, dy)); Es.append(k)
        print("episode", e, len(Xs), flush=True)
    X, Y, E = np.stack(Xs), np.array(Ys, np.float32), np.array(Es)
    np.savez(cache, X=X, Y=Y, E=E)
print("pairs", X.shape, "moving share", np.mean(np.abs(Y).sum(1) > 0), "std", Y.std(0), flush=True)
tr = E < 10; va = ~tr
Xt = torch.from_numpy(X); Yt = torch.from_numpy(Y)
P, D = 8, 128
class Blk(nn.Module):
    def __init__(s):
        super().__init__(); s.n1 = nn.LayerNorm(D); s.a = nn.MultiheadAttention(D, 4, batch_first=True); s.n2 = nn.LayerNorm(D)
        s.m = nn.Sequential(nn.Linear(D, 512), nn.GELU(), nn.Linear(512, D))
    def forward(s, x):
        h = s.n1(x); x = x + s.a(h, h, h, need_weights=False)[0]; return x + s.m(s.n2(x))
class M(nn.Module):
    def __init__(s):
        super().__init__()
        cin = 6 if variant in ("pair", "diff") else 3
        if variant == "conv":
            s.stem = nn.Sequential(nn.Conv2d(6, 32, 5, padding=2), nn.GELU(), nn.Conv2d(32, D, P, stride=P))
        else:
            s.stem = nn.Conv2d(cin, D, P, stride=P)
        g = IMG // P; s.pos = nn.Parameter(torch.randn(1, g*g*(2 if variant=="siamese" else 1), D) * 0.02)
        s.blocks = nn.ModuleList([Blk() for _ in range(2)]); s.head = nn.Linear(D, 2)
    def forward(s, x):
        x = x.float().permute(0, 1, 4, 2, 3) / 127.5 - 1  # [B, 2, 3, H, W]
        a, b = x[:, 0], x[:, 1]
        if variant == "pair": z = s.stem(torch.cat([a, b], 1)).flatten(2).transpose(1, 2)
        elif variant in ("diff", "conv"): z = s.stem(torch.cat([b, b - a], 1)).flatten(2).transpose(1, 2)
        else: z = torch.cat([s.stem(a).flatten(2).transpose(1, 2), s.stem(b).flatten(2).transpose(1, 2)], 1)
        z = z + s.pos
        for bl in s.blocks: z = bl(z)
        return s.head(z.mean(1)) * 8
m = M(); opt = torch.optim.AdamW(m.parameters(), 1e-3, weight_decay=0.05)
idx_tr = np.nonzero(tr)[0]; idx_va = np.nonzero(va)[0]; t0 = time.time()
def ev():
    m.eval()
    with torch.no_grad(): p = torch.cat([m(Xt[idx_va[i:i+256]]) for i in range(0, len(idx_va), 256)]).numpy()
    m.train(); y = Y[idx_va]
    return [np.corrcoef(p[:, k], y[:, k])[0, 1] for k in (0, 1)], np.mean(np.abs(p - y))
for st in range(1, steps + 1):
    b = np.random.choice(idx_tr, 32)
    loss = F.smooth_l1_loss(m(Xt[b]), Yt[b]); opt.zero_grad(); loss.backward(); opt.step()
    if st % 250 == 0:
        r, mae = ev(); print(f"{variant} step {st} loss {loss.item():.3f} val pearson {r[0]:.3f} {r[1]:.3f} mae {mae:.2f} {time.time()-t0:.0f}s", flush=True)
