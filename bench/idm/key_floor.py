#!/usr/bin/env python3
"""What the IDM's `key` role could score from the token history alone, to read its validation loss against.

The `key` role is the two data tokens of a keyboard event, `<VK_n>` then `<press>` / `<release>`
(src/idm/tokens.cpp). This prints, over the keyboard events of TEST (an `owl data fsl` folder), the mean negative
log-likelihood in nats of three count models fitted on TRAIN:
- the marginal: each token at its training frequency (a model that uses nothing, neither screen nor history);
- press / release given the key's state earlier in the same sequence (held: pressed and not released since;
  released; unseen), with the marginal for the key itself: what a model that only tracks which keys it has seen
  pressed in its window would reach, without looking at the screen.
A validation key loss at the first figure means the model learned the key frequencies and nothing else.

Usage: key_floor.py TRAIN_FSL TEST_FSL   (numpy needed: Debian's python3-numpy)
"""
import collections
import json
import math
import sys

import numpy as np


def key_events(fsl):
    tokens = np.load(f"{fsl}/tokens.npy")
    vocab = json.load(open(f"{fsl}/vocab.json"))
    name = {t["id"]: t["token"] for t in vocab["tokens"]}
    ids = {v: k for k, v in name.items()}
    start, keyboard = ids["<EVENT_START>"], ids["<KEYBOARD>"]
    out = []  # (key, press|release, the key's state before this event in the sequence)
    for row in tokens:
        state = {}
        for i in range(len(row) - 7):
            if row[i] == start and row[i + 1] == keyboard:
                key, kind = name[int(row[i + 5])], name[int(row[i + 6])]
                out.append((key, kind, state.get(key, "unseen")))
                state[key] = "held" if kind == "<press>" else "released"
    return out


def main():
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    train, test = key_events(sys.argv[1]), key_events(sys.argv[2])
    if not train or not test:
        sys.exit("key_floor.py: no keyboard events in " + (sys.argv[1] if not train else sys.argv[2]))
    n = len(train)
    keys = collections.Counter(k for k, _, _ in train)
    kinds = collections.Counter(e for _, e, _ in train)
    given = collections.Counter((s, e) for _, e, s in train)
    states = collections.Counter(s for _, _, s in train)

    def nll(p):
        return -math.log(max(p, 1e-6))

    key = np.mean([nll(keys[k] / n) for k, _, _ in test])
    kind = np.mean([nll(kinds[e] / n) for _, e, _ in test])
    kind_given = np.mean([nll((given[(s, e)] + 0.5) / (states[s] + 1)) for _, e, s in test])
    seen = collections.Counter(s for _, _, s in test)
    print(f"{sys.argv[2]}: {len(test)} keyboard events (train {n}); key states before them: "
          f"{seen['held']} held, {seen['released']} released, {seen['unseen']} unseen in the sequence")
    print(f"  marginal: key {key:.3f}, press/release {kind:.3f}; key role mean {(key + kind) / 2:.3f} nats")
    print(f"  press/release given the key's state in the sequence {kind_given:.3f}; key role mean "
          f"{(key + kind_given) / 2:.3f} nats")


if __name__ == "__main__":
    main()
