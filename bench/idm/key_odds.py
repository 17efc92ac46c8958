#!/usr/bin/env python3
"""Does the IDM know when a key event happens, and when the player acts at all? Reads the trace of
`owl idm label --trace` (the model's p(<KEYBOARD>), p(<MOUSE>), p(<SCREEN>) where each generation step chose its
type) beside the ground truth, and prints how well the model's odds separate the 50 ms gaps (ROC AUC: 0.5 is
chance, 1 is perfect).

- Keys: a gap counts as a key gap when a ground-truth key event's time + tau falls in it or in a neighbouring gap
  (the model sees tau's worth of frames after an event before it emits it); its score is the largest
  p(<KEYBOARD>) of its steps. With an AUC near 0.5 no --key-bias makes the model's keys right: it would emit them
  anywhere.
- Acts: a gap counts as acted when any ground-truth action's time + tau falls in it; its score is p(<KEYBOARD>) +
  p(<MOUSE>) at its first step, which greedy decoding compares with p(<SCREEN>) (acts when above 0.5). The line
  gives the share of acted and of idle gaps above a few thresholds: what a cut other than 0.5 would trade.
- --by-key: the key AUC per key and per press / release (positives: the gaps near that kind of event; negatives:
  the gaps near no key event), to see which keys the screen gives away (a jump) and which it hides.

Usage: key_odds.py [--owl OWL] [--tau-ms 100] [--by-key] GT.mcap TRACE.txt [GT.mcap TRACE.txt ...]
"""
import argparse
import json
import subprocess
import sys


def read_gt(owl, path):
    """(key events as (time, "press_87"), all action times), times in seconds after the first screen"""
    out = subprocess.run([owl, "mcap", "cat", path, "--topics", "screen", "keyboard", "mouse/raw", "--json"],
                         check=True, capture_output=True, text=True).stdout
    t0, keys, acts = None, [], []
    for line in out.splitlines():
        m = json.loads(line)
        if m["topic"] == "screen":
            if t0 is None:
                t0 = m["log_time"]
            continue
        acts.append(m["log_time"])
        if m["topic"] == "keyboard":
            keys.append((m["log_time"], f'{m["data"]["event_type"]}_{m["data"]["vk"]}'))
    if t0 is None:
        sys.exit(f"{path}: no screen messages")
    rel = lambda ts: [(k - t0) / 1e9 for k in ts if k >= t0]
    return [((k - t0) / 1e9, name) for k, name in keys if k >= t0], rel(acts)


def read_trace(path):
    """per gap: (largest p(<KEYBOARD>) of its steps, p(action) at its first step)"""
    nan = float("nan")
    gaps, cur = [], []
    for line in open(path):
        if line.startswith("#") or not line.strip():
            continue
        toks, _, probs = line.partition("  # ")
        p = [float(x) for x in probs.split()] if probs.strip() else [nan, nan, nan]
        cur.append(p)
        if "<SCREEN>" in toks.split():
            gaps.append(cur)
            cur = []
    if not gaps:
        sys.exit(f"{path}: no generation steps (written by owl idm label --trace?)")
    if all(p[0] != p[0] for g in gaps for p in g):
        sys.exit(f"{path}: no type odds (a trace of an older owl, or of --unconstrained decoding)")
    key = [max((p[0] for p in g if p[0] == p[0]), default=0.0) for g in gaps]
    act = [g[0][0] + g[0][1] if g[0][0] == g[0][0] else 0.0 for g in gaps]
    return key, act


def auc(pos, neg):
    if not pos or not neg:
        return None
    # rank statistic: P(score of a key gap > score of another gap), ties count half
    allv = sorted([(v, 1) for v in pos] + [(v, 0) for v in neg])
    rank_sum, i = 0.0, 0
    while i < len(allv):
        j = i
        while j < len(allv) and allv[j][0] == allv[i][0]:
            j += 1
        mid = (i + j + 1) / 2  # the tied values' mean rank, from 1
        rank_sum += mid * sum(y for _, y in allv[i:j])
        i = j
    return (rank_sum - len(pos) * (len(pos) + 1) / 2) / (len(pos) * len(neg))


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--owl", default="owl")
    ap.add_argument("--tau-ms", type=float, default=100)
    ap.add_argument("--by-key", action="store_true", help="also the key AUC per key and press / release")
    ap.add_argument("pairs", nargs="+", help="GT.mcap TRACE.txt, repeated")
    a = ap.parse_args()
    if len(a.pairs) % 2:
        ap.error("expected pairs of GT.mcap TRACE.txt")
    tau = a.tau_ms / 1e3
    mean = lambda v: sum(v) / len(v) if v else float("nan")
    fmt = lambda r: "-" if r is None else f"{r:.3f}"
    kp, kn, ap_, an = [], [], [], []  # key gaps / others, acted gaps / idle ones
    by_key = {}  # "press_87" -> scores of the gaps near such an event (--by-key)
    for gt, tr in zip(a.pairs[::2], a.pairs[1::2]):
        (keys, acts), (key_score, act_score) = read_gt(a.owl, gt), read_trace(tr)
        n = len(key_score)
        near_key, acted = [False] * n, [False] * n
        near_name = [set() for _ in range(n)]
        for k, name in keys:
            g = int((k + tau) / 0.05)
            for d in (-1, 0, 1):
                if 0 <= g + d < n:
                    near_key[g + d] = True
                    near_name[g + d].add(name)
        for i in range(n):
            for name in near_name[i]:
                by_key.setdefault(name, []).append(key_score[i])
        for t in acts:
            g = int((t + tau) / 0.05)
            if 0 <= g < n:
                acted[g] = True
        pos = [s for s, y in zip(key_score, near_key) if y]
        neg = [s for s, y in zip(key_score, near_key) if not y]
        kp += pos
        kn += neg
        ap_ += [s for s, y in zip(act_score, acted) if y]
        an += [s for s, y in zip(act_score, acted) if not y]
        print(f"{tr}: {len(keys)} key events, {len(pos)} of {n} gaps near one; p(<KEYBOARD>) there "
              f"{mean(pos):.4f}, elsewhere {mean(neg):.4f}; key AUC {fmt(auc(pos, neg))}")
    if a.by_key:
        for name in sorted(by_key, key=lambda k: -len(by_key[k])):
            print(f"key {name}: {len(by_key[name])} gaps near one, p(<KEYBOARD>) there {mean(by_key[name]):.4f}; "
                  f"key AUC {fmt(auc(by_key[name], kn))}")
    print(f"all: {len(kp)} key gaps of {len(kp) + len(kn)}; key AUC {fmt(auc(kp, kn))}")
    cuts = ", ".join(f"{c}: {mean([s > c for s in ap_]):.2f} / {mean([s > c for s in an]):.2f}"
                     for c in (0.5, 0.6, 0.7, 0.8))
    print(f"all: {len(ap_)} acted gaps, {len(an)} idle; act AUC {fmt(auc(ap_, an))}; "
          f"p(action) above a cut, acted / idle: {cuts}")


if __name__ == "__main__":
    main()
