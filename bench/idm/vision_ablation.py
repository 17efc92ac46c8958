#!/usr/bin/env python3
"""Which part of the IDM's vision input keeps it from learning a game's motion? (issue 25, 2026-12-24)
A ViT of the `tiny` IDM vision's shapes (8-px patches, 128 wide, 2 blocks, mean-pooled, a linear (dx, dy) head times 8,
smooth-L1 on raw units, AdamW 0.9 / 0.95 with weight decay 0.1, clipping at 1.0, batches of 2 runs of 26 consecutive
pairs, as `owl idm train --micro-batch 2` sees them) trained on the IDM's own frames and head targets
(bench/idm/idm_fsl_frames TRAIN_DUMP and HELD_OUT_DUMP), with the input built one way or another:
  (none)    [frame / 255, frame - previous]          imagenet  both ImageNet-normalised (what d2e's frame_pair does)
  imgframe  ImageNet frame, raw difference          diff4     raw frame, difference / ImageNet std
  center    [frame / 255 - 0.5, difference]         diffonly  the frame channels zeroed
  imgdm     ImageNet frame minus its per-image mean rawdm     frame / 255 minus its per-image mean
  gainK     the difference times K                  proj      the IDM's pixel-shuffle projector before the head
  init02    N(0, 0.02) weights as d2e initialises   seedN     the seed
Prints the held-out Pearson x every 250 steps. A bench tool (Debian's python3-torch); d2e does not use it.
  /usr/bin/python3 bench/idm/vision_ablation.py TRAIN_DUMP HELD_OUT_DUMP STEPS [OPTION...]"""
import sys, numpy as np, torch, torch.nn as nn, torch.nn.functional as F
torch.set_num_threads(2)
if len(sys.argv) < 4: sys.exit(__doc__)
train_dump, held_dump = sys.argv[1], sys.argv[2]
opts = set(sys.argv[4:]); steps = int(sys.argv[3]); seed = 0
for o in opts:
    if o.startswith('seed'): seed = int(o[4:])
torch.manual_seed(seed)
def load(d):
    Fr, T, Gs = (np.load(f'{d}/{f}') for f in ('frames.npy', 'targets.npy', 'firsts.npy'))
    keep = [i for i in range(1, len(Fr)) if not Gs[i] and T[i, 2] > 0]
    return torch.from_numpy(Fr[[i-1 for i in keep]]), torch.from_numpy(Fr[keep]), torch.from_numpy(T[keep, :2])
Pa, Qa, Ya = load(train_dump); Pb, Qb, Yb = load(held_dump)
MEAN = torch.tensor([0.485, 0.456, 0.406]).view(1, 3, 1, 1); STD = torch.tensor([0.229, 0.224, 0.225]).view(1, 3, 1, 1)
def prep(p, q):
    n = (lambda u: (u.float().permute(0, 3, 1, 2) / 255 - MEAN) / STD) if 'imagenet' in opts else (lambda u: u.float().permute(0, 3, 1, 2) / 255)
    if 'imgframe' in opts:
        r = lambda u: u.float().permute(0, 3, 1, 2) / 255
        return torch.cat([(r(q) - MEAN) / STD, r(q) - r(p)], 1)
    if 'diff4' in opts:
        r = lambda u: u.float().permute(0, 3, 1, 2) / 255
        return torch.cat([r(q), (r(q) - r(p)) / STD], 1)
    r = lambda u: u.float().permute(0, 3, 1, 2) / 255
    if 'imgdm' in opts:
        x = (r(q) - MEAN) / STD; x = x - x.mean((2, 3), keepdim=True); return torch.cat([x, (r(q) - r(p)) / STD], 1)
    if 'rawdm' in opts:
        x = r(q); x = x - x.mean((2, 3), keepdim=True); return torch.cat([x, r(q) - r(p)], 1)
    if 'center' in opts: return torch.cat([r(q) - 0.5, r(q) - r(p)], 1)
    if 'diffonly' in opts: return torch.cat([torch.zeros_like(r(q)), r(q) - r(p)], 1)
    g = 1.0
    for o in opts:
        if o.startswith('gain'): g = float(o[4:])
    x = n(q); return torch.cat([x, g * (x - n(p))], 1)
class Block(nn.Module):
    def __init__(s, d):
        super().__init__(); s.n1 = nn.LayerNorm(d); s.att = nn.MultiheadAttention(d, 4, batch_first=True)
        s.n2 = nn.LayerNorm(d); s.mlp = nn.Sequential(nn.Linear(d, 4 * d), nn.GELU(), nn.Linear(4 * d, d))
    def forward(s, x):
        h = s.n1(x); x = x + s.att(h, h, h, need_weights=False)[0]; return x + s.mlp(s.n2(x))
class Vit(nn.Module):
    def __init__(s, d=128):
        super().__init__(); s.patch = nn.Conv2d(6, d, 8, 8); s.pos = nn.Parameter(torch.randn(1, 64, d) * 0.02)
        s.blocks = nn.Sequential(Block(d), Block(d)); s.norm = nn.LayerNorm(d)
        if 'proj' in opts: s.pn = nn.LayerNorm(4 * d); s.fc1 = nn.Linear(4 * d, 256); s.fc2 = nn.Linear(256, 256); s.out = nn.Linear(256, 2)
        else: s.out = nn.Linear(d, 2)
    def forward(s, x):
        x = s.patch(x).flatten(2).transpose(1, 2) + s.pos; x = s.blocks(x)
        if 'proj' in opts:
            N, T, d = x.shape; y = x.view(N, 4, 2, 4, 2, d).permute(0, 1, 3, 2, 4, 5).reshape(N, 16, 4 * d)
            return s.out(s.fc2(F.gelu(s.fc1(s.pn(y)))).mean(1))
        return s.out(s.norm(x).mean(1))
net = Vit()
if 'init02' in opts:
    with torch.no_grad():
        for k, t in net.named_parameters():
            if ('norm' in k or k.startswith(('n1', 'n2', 'pn')) or '.n1.' in k or '.n2.' in k) and t.dim() == 1 and 'bias' not in k: t.fill_(1)
            elif 'bias' in k: t.zero_()
            else: t.normal_(0, 0.02)
opt = torch.optim.AdamW(net.parameters(), 1e-3, betas=(0.9, 0.95), weight_decay=0.1)
for s in range(1, steps + 1):
    st = torch.randint(len(Qa) - 26, (2,)); b = torch.cat([torch.arange(int(x), int(x) + 26) for x in st])
    loss = F.smooth_l1_loss(net(prep(Pa[b], Qa[b])) * 8, Ya[b]); opt.zero_grad(); loss.backward()
    torch.nn.utils.clip_grad_norm_(net.parameters(), 1.0); opt.step()
    if s % 250 == 0:
        with torch.no_grad(): p = torch.cat([net(prep(Pb[i:i+128], Qb[i:i+128])) for i in range(0, len(Qb), 128)])
        print(sorted(opts), s, 'pearson x %.3f' % np.corrcoef(p[:, 0], Yb[:, 0])[0, 1], flush=True)
