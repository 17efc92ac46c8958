#!/usr/bin/env python3
"""Does the IDM know when a key event happens? Reads the trace of `owl idm label --trace` (the model's
p(<KEYBOARD>) where each generation step chose its type) beside the ground truth's key events, and prints how well
p(<KEYBOARD>) separates the 50 ms gaps near a key event from the others (ROC AUC: 0.5 is chance, 1 is perfect).

A gap counts as a key gap when a ground-truth key event's time + tau falls in it or in a neighbouring gap (the
model sees tau's worth of frames after an event before it emits it). A gap's score is the largest p(<KEYBOARD>) of
its steps. With an AUC near 0.5 no --key-bias makes the model's keys right: it would emit them anywhere.

Usage: key_odds.py [--owl OWL] [--tau-ms 100] GT.mcap TRACE.txt [GT.mcap TRACE.txt ...]
"""
import argparse
import json
import subprocess
import sys


def read_gt(owl, path):
    out = subprocess.run([owl, "mcap", "cat", path, "--topics", "screen", "keyboard", "--json"], check=True,
                         capture_output=True, text=True).stdout
    t0, keys = None, []
    for line in out.splitlines():
        m = json.loads(line)
        if m["topic"] == "screen" and t0 is None:
            t0 = m["log_time"]
        elif m["topic"] == "keyboard":
            keys.append(m["log_time"])
    if t0 is None:
        sys.exit(f"{path}: no screen messages")
    return [(k - t0) / 1e9 for k in keys if k >= t0]


def read_trace(path):
    gaps, cur = [], []
    for line in open(path):
        if line.startswith("#") or not line.strip():
            continue
        toks, _, probs = line.partition("  # ")
        cur.append(float(probs.split()[0]) if probs.strip() else float("nan"))
        if "<SCREEN>" in toks.split():
            gaps.append(cur)
            cur = []
    if not gaps:
        sys.exit(f"{path}: no generation steps (written by owl idm label --trace?)")
    if all(p != p for g in gaps for p in g):
        sys.exit(f"{path}: no type odds (a trace of an older owl, or of --unconstrained decoding)")
    return [max((p for p in g if p == p), default=0.0) for g in gaps]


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
    ap.add_argument("pairs", nargs="+", help="GT.mcap TRACE.txt, repeated")
    a = ap.parse_args()
    if len(a.pairs) % 2:
        ap.error("expected pairs of GT.mcap TRACE.txt")
    all_pos, all_neg = [], []
    for gt, tr in zip(a.pairs[::2], a.pairs[1::2]):
        keys, score = read_gt(a.owl, gt), read_trace(tr)
        lab = [False] * len(score)
        for k in keys:
            g = int((k + a.tau_ms / 1e3) / 0.05)
            for d in (-1, 0, 1):
                if 0 <= g + d < len(score):
                    lab[g + d] = True
        pos = [s for s, y in zip(score, lab) if y]
        neg = [s for s, y in zip(score, lab) if not y]
        all_pos += pos
        all_neg += neg
        r = auc(pos, neg)
        mean = lambda v: sum(v) / len(v) if v else float("nan")
        print(f"{tr}: {len(keys)} key events, {len(pos)} of {len(score)} gaps near one; p(<KEYBOARD>) there "
              f"{mean(pos):.4f}, elsewhere {mean(neg):.4f}; AUC {'-' if r is None else f'{r:.3f}'}")
    r = auc(all_pos, all_neg)
    print(f"all: {len(all_pos)} key gaps of {len(all_pos) + len(all_neg)}; AUC {'-' if r is None else f'{r:.3f}'}")


if __name__ == "__main__":
    main()
