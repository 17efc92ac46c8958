#!/usr/bin/env python3
"""d2e's own vision, projector and action head (python/d2e_gidm.py, tested against d2e's forward pass) trained on
their own in PyTorch on an idm_fsl_frames dump, with vision_ablation.py's loop (AdamW 0.9 / 0.95, weight decay 0.1
on matrices, clipping at 1.0, batches of 2 runs of 26 consecutive frame pairs, constant lr 1e-3): does the
architecture, with d2e's initialisation and the head loss, learn a game's motion? (issue 25, 2026-12-24)
  RUN_DIR       an `owl idm train` run (its weights are the start: `--steps 1 --lr 1e-12` gives d2e's initialisation)
  mse           the squared error of (prediction - target) / 64 instead of smooth-L1 in raw units (d2e's loss
                before 2026-12-24)
  imagenet      ImageNet-normalised pixels instead of the run's vision.pixel_norm
Prints the held-out Pearson x / y of the head and its weights' std every 250 steps. A bench tool (Debian's
python3-torch); d2e does not use it.
  /usr/bin/python3 bench/idm/head_probe.py RUN_DIR TRAIN_DUMP HELD_OUT_DUMP STEPS [mse] [imagenet]"""
import os, sys
import numpy as np
import torch
import torch.nn.functional as F
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), '..', '..', 'python'))
import d2e_gidm  # noqa: E402

if len(sys.argv) < 5:
    sys.exit(__doc__)
torch.set_num_threads(2)
run, train_dump, held_dump, steps = sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4])
opts = set(sys.argv[5:])
m = d2e_gidm.load(run)
if 'imagenet' in opts:
    m.v['pixel_norm'] = 'imagenet'
names = [k for k in m.w if k.startswith(('vision.', 'projector.', 'action_head.'))]
for k in names:
    m.w[k] = m.w[k].clone().requires_grad_(True)


def load_dump(d):
    fr, t, firsts = (np.load(f'{d}/{f}') for f in ('frames.npy', 'targets.npy', 'firsts.npy'))
    keep = [i for i in range(1, len(fr)) if not firsts[i] and t[i, 2] > 0]
    return torch.from_numpy(fr[[i - 1 for i in keep]]), torch.from_numpy(fr[keep]), torch.from_numpy(t[keep, :2])


Pa, Qa, Ya = load_dump(train_dump)
Pb, Qb, Yb = load_dump(held_dump)


def head(p, q):
    feats = m.encode_frames(q, p).mean(1)
    return F.linear(feats, m.w['action_head.weight'], m.w['action_head.bias']) * 8


matrix = lambda k: m.w[k].dim() >= 2 and 'embed' not in k  # noqa: E731
decay, rest = [m.w[k] for k in names if matrix(k)], [m.w[k] for k in names if not matrix(k)]
opt = torch.optim.AdamW([{'params': decay, 'weight_decay': 0.1}, {'params': rest, 'weight_decay': 0.0}], 1e-3,
                        betas=(0.9, 0.95))
torch.manual_seed(0)
for s in range(1, steps + 1):
    st = torch.randint(len(Qa) - 26, (2,))
    b = torch.cat([torch.arange(int(x), int(x) + 26) for x in st])
    pred = head(Pa[b], Qa[b])
    loss = F.mse_loss(pred / 64, Ya[b] / 64) if 'mse' in opts else F.smooth_l1_loss(pred, Ya[b])
    opt.zero_grad()
    loss.backward()
    torch.nn.utils.clip_grad_norm_(decay + rest, 1.0)
    opt.step()
    if s % 250 == 0:
        with torch.no_grad():
            p = torch.cat([head(Pb[i:i + 128], Qb[i:i + 128]) for i in range(0, len(Qb), 128)])
        px, py = (np.corrcoef(p[:, i], Yb[:, i])[0, 1] for i in (0, 1))
        print(sorted(opts), s, f'pearson x {px:.3f} y {py:.3f}',
              f"head weight std {m.w['action_head.weight'].std().item():.4f}", flush=True)
