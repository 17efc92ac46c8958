#!/usr/bin/env python3
"""Does a trained IDM read the mouse's direction from the screen, or from the deltas before it? (issue 25, round 4)
Teacher-forced on an FSL dataset's first ROWS rows (python/d2e_gidm.py, tested against d2e's forward pass), for
every mouse event: the model's probability of the x delta's sign, with each row's own frames and with its frames
rotated by 7 (each <IMG_CONTEXT> run gets another moment's frame), against a predictor that copies the previous
mouse event's sign. A model that reads the screen loses accuracy when the frames are rotated; one that copies
its history does not.
  RUN       an `owl idm train` run directory
  FSL       the FSL dataset (tokens.npy, vocab.json)
  DUMP      `idm_fsl_frames FSL DUMP --size PX` of the same dataset, at the run's image size
Prints per frame order: the events, corr(dx, p(+) - p(-)), the sign accuracy on |dx| >= 3, and the greedy units
digit's accuracy; then the copy-previous baseline. A bench tool (Debian's python3-torch); d2e does not use it.
  /usr/bin/python3 bench/idm/history_probe.py RUN FSL DUMP [ROWS=16]"""
import json
import os
import sys

import numpy as np
import torch

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), '..', '..', 'python'))
import d2e_gidm  # noqa: E402

if len(sys.argv) < 4:
    sys.exit(__doc__)
torch.set_num_threads(2)
run, fsl, dump = sys.argv[1:4]
rows = int(sys.argv[4]) if len(sys.argv) > 4 else 16
model = d2e_gidm.load(run)
vocab = {t['token']: t['id'] for t in json.load(open(f'{fsl}/vocab.json'))['tokens']}
START, MOUSE = vocab['<EVENT_START>'], vocab['<MOUSE>']
PLUS, MINUS = vocab['<SIGN_PLUS>'], vocab['<SIGN_MINUS>']
DIGIT = [vocab[f'<{d}>'] for d in range(10)]
tokens = np.load(f'{fsl}/tokens.npy')
frames, firsts = np.load(f'{dump}/frames.npy'), np.load(f'{dump}/firsts.npy')
starts = list(np.nonzero(firsts)[0]) + [len(frames)]
rows = min(rows, len(starts) - 1)


def mouse_events(seq):
    """(position of <MOUSE>, dx) of each mouse event with the sign-and-four-digits layout"""
    out = []
    for i in range(len(seq) - 14):
        if seq[i] == START and seq[i + 1] == MOUSE and seq[i + 5] in (PLUS, MINUS):
            digits = [DIGIT.index(t) if t in DIGIT else None for t in seq[i + 6:i + 10]]
            if None in digits:
                continue
            mag = digits[0] * 1000 + digits[1] * 100 + digits[2] * 10 + digits[3]
            out.append((i + 1, mag if seq[i + 5] == PLUS else -mag))
    return out


results = {'own frames': [], 'frames rotated by 7': []}
copy_hits = copy_n = 0
for r in range(rows):
    seq = tokens[r].tolist()
    events = mouse_events(seq)
    for (_, dx), (_, prev) in zip(events[1:], events[:-1]):
        if abs(dx) >= 3:
            copy_n += 1
            copy_hits += (dx > 0) == (prev > 0)
    f = torch.from_numpy(frames[starts[r]:starts[r + 1]])
    for name, ff in (('own frames', f), ('frames rotated by 7', torch.roll(f, 7, 0))):
        with torch.no_grad():
            p = torch.softmax(model.logits(torch.tensor(seq), ff), -1).numpy()
        for m, dx in events:
            sign = p[m + 3]  # the distribution of the x sign (token m + 4), teacher-forced
            units = p[m + 7][DIGIT]  # of the x units digit, given the true sign and upper digits
            results[name].append((dx, sign[PLUS] - sign[MINUS], int(np.argmax(units))))
print(f'{run}: {rows} rows of {fsl}')
for name, v in results.items():
    dx, soft, units = (np.array(c, dtype=float) for c in zip(*v))
    big = np.abs(dx) >= 3
    print(f'  {name:<20} events {len(dx)}, corr(dx, p(+) - p(-)) {np.corrcoef(dx, soft)[0, 1]:.3f}, '
          f'sign accuracy (|dx| >= 3, {int(big.sum())}) {np.mean((soft[big] > 0) == (dx[big] > 0)):.3f}, '
          f'units digit {np.mean(units == np.abs(dx) % 10):.3f}')
print(f'  copy the previous event\'s sign: accuracy {copy_hits / max(1, copy_n):.3f} ({copy_n} events, |dx| >= 3)')
