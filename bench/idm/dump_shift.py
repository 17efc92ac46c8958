#!/usr/bin/env python3
"""How far the picture moves between consecutive frames, as the IDM sees them (issue 25, round 4): on an
`idm_fsl_frames FSL DUMP --size PX` dump, the phase-correlation shift of each consecutive pair within a sequence
(grey, mean removed, Hann window; integer pixels), against the pair's mouse delta (the head target).
Prints the frame size, the Pearson of the shift with dx and with dy, the share of pairs with a nonzero x shift and
the median |x shift| in pixels. A bench tool (numpy); d2e does not use it.
  /usr/bin/python3 bench/idm/dump_shift.py DUMP..."""
import sys

import numpy as np

if len(sys.argv) < 2:
    sys.exit(__doc__)
for d in sys.argv[1:]:
    frames, targets, firsts = (np.load(f'{d}/{n}.npy') for n in ('frames', 'targets', 'firsts'))
    S = frames.shape[1]
    grey = frames.astype(np.float32).mean(-1)
    win = np.hanning(S)[:, None] * np.hanning(S)[None, :]
    sx, sy, tx, ty = [], [], [], []
    for i in range(1, len(grey)):
        if firsts[i] or targets[i, 2] <= 0:  # a sequence's first frame, or a frame without a target
            continue
        a, b = ((grey[i - 1] - grey[i - 1].mean()) * win, (grey[i] - grey[i].mean()) * win)
        cross = np.fft.fft2(a) * np.conj(np.fft.fft2(b))
        r = np.fft.ifft2(cross / (np.abs(cross) + 1e-6)).real
        y, x = np.unravel_index(r.argmax(), r.shape)
        sx.append(x - S if x > S // 2 else x)
        sy.append(y - S if y > S // 2 else y)
        tx.append(targets[i, 0])
        ty.append(targets[i, 1])
    sx = np.array(sx)
    print(f'{d}: {S} px, {len(sx)} pairs: Pearson with dx {np.corrcoef(sx, tx)[0, 1]:.3f}, with dy '
          f'{np.corrcoef(sy, ty)[0, 1]:.3f}; nonzero x shift {np.mean(sx != 0):.2f}, median |x shift| '
          f'{np.median(np.abs(sx)):.1f} px')
