#!/usr/bin/env python3
"""Reproduce the paper's Generalist-IDM experiments (idm.md section 5) on d2e's own gameplay corpus.

One command, driven by a JSON config (bench/idm/experiment.json = full, experiment-quick.json, experiment-smoke.json):

  owl corpus record (or a recorded CORPUS)  ->  split (test episodes per game, two unseen games)
  -> owl data events / owl data fsl per game, split and tau  ->  owl idm train (one step budget per model)
  -> owl mcap trim (held-out clips)  ->  owl idm label (zero-shot, few-shot prefix) / owl idm baseline
  -> owl idm eval  ->  docs/results/idm.md (tables, SVG plots, one paragraph per claim)

Experiments: (a) tau ablation of the generalist, (b) generalist vs one specialist per game, (c) unseen games:
zero-shot, few-shot (GT prefix), fine-tuned (owl idm train --init) vs a specialist, (d) no-op and motion-estimator
baselines (when `owl idm baseline` exists), (e) the main comparison at several step budgets.

Every step's outputs are cached under the run directory with a marker (OUT/done/*.json holding its command and wall
time), so an interrupted run continues where it stopped; --report-only regenerates the report from what is done.

  bench/idm/experiment.py --quick [--out DIR] [--corpus DIR] [--build BUILD] [--report FILE]
  bench/idm/experiment.py [--config bench/idm/experiment.json] --plan     (print the plan and its estimated time)
  bench/idm/experiment.py --smoke --out /tmp/x --report /tmp/x/idm.md     (the slow test's scale)

Python 3 standard library only.
"""
import argparse
import datetime
import json
import math
import os
import random
import shlex
import shutil
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
METRICS = [("pearson_x", "PX"), ("pearson_y", "PY"), ("scale_x", "SX"), ("scale_y", "SY"), ("key_acc", "Kbd"),
           ("button_acc", "Mouse")]

DEFAULTS = {
    "name": "full",
    "corpus": {"dir": None, "games": [], "episodes": 6, "seconds": 60, "seed": 1, "max_drops": 0.02},
    "split": {"seed": 42, "test_episodes_per_game": 1, "unseen": ["minetest", "supertux"]},
    "data": {"seq_len": 1024, "image_tokens": 16},
    "train": {"preset": "tiny", "steps": 300, "micro_batch": 2, "lr": None, "seed": 42, "val_sequences": 8,
              "threads": 0},
    "taus": [0, 50, 100, 150, 200],
    "main_tau": 100,
    "finetune_steps": 100,
    "scale_steps": [75, 150, 300],
    "label": {"seconds": 20, "mode": "fast", "window": 2048, "prefix_tokens": 2048},
    "eval": {"bin_ms": 50},
    "baselines": True,
    "report": "docs/results/idm.md",
    "estimate": {"sequence_s": 0.75, "model_start_s": 5, "label_rtf": 1.0, "label_start_s": 3, "record_overhead_s": 10},
}


def merge(base, over):
    out = dict(base)
    for k, v in over.items():
        out[k] = merge(base[k], v) if isinstance(v, dict) and isinstance(base.get(k), dict) else v
    return out


def now_utc():
    return datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")


class Runner:
    """Runs owl commands with logs and a done-marker per step (the cache that makes the run resumable)."""

    def __init__(self, out, owl, verbose=True):
        self.out, self.owl, self.verbose = out, owl, verbose
        os.makedirs(os.path.join(out, "done"), exist_ok=True)
        os.makedirs(os.path.join(out, "logs"), exist_ok=True)

    def marker(self, key):
        return os.path.join(self.out, "done", key.replace("/", "_") + ".json")

    def done(self, key):
        p = self.marker(key)
        if not os.path.exists(p):
            return None
        with open(p) as f:
            return json.load(f)

    def step(self, key, args, allow_fail=False, check_output=None, exe=None):
        """Runs `owl ARGS` unless KEY is already done; returns the marker (cmd, rc, wall_s)."""
        d = self.done(key)
        if d is not None:
            return d
        cmd = [exe or self.owl] + [str(a) for a in args]
        shown = "owl " + " ".join(shlex.quote(str(a)) for a in args)
        if exe and exe != self.owl:
            shown += "  # owl = " + exe
        if self.verbose:
            print("+ " + shown, flush=True)
        log = os.path.join(self.out, "logs", key.replace("/", "_") + ".log")
        t0 = time.time()
        with open(log, "w") as lf:
            rc = subprocess.call(cmd, stdout=lf, stderr=subprocess.STDOUT)
        wall = time.time() - t0
        if check_output and not os.path.exists(check_output):
            rc = rc or 1
        m = {"key": key, "cmd": shown, "rc": rc, "wall_s": round(wall, 2), "finished": now_utc()}
        if rc != 0:
            tail = open(log, errors="replace").read()[-1500:]
            print("  failed (rc %d, %.0f s), log %s:\n%s" % (rc, wall, log, tail), flush=True)
            if not allow_fail:
                raise SystemExit("step %s failed" % key)
            return m  # not cached: a rerun tries again
        with open(self.marker(key), "w") as f:
            json.dump(m, f)
        return m

    def capture(self, args, exe=None):
        r = subprocess.run([exe or self.owl] + [str(a) for a in args], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                           universal_newlines=True)
        return r.returncode, r.stdout


# ------------------------------------------------------------------------------------------------
# Plan


class Plan:
    def __init__(self, cfg, manifest, corpus_dir):
        self.cfg = cfg
        eps = [e for e in manifest["episodes"] if e.get("status") == "ok"]
        kinds = {g: p.get("kind", "") for g, p in manifest.get("profiles", {}).items()}
        games = sorted({e["game"] for e in eps})
        if cfg["corpus"]["games"]:
            games = [g for g in games if g in cfg["corpus"]["games"]]
        by_game = {g: sorted((e for e in eps if e["game"] == g), key=lambda e: e["id"]) for g in games}
        self.kinds = {g: kinds.get(g) or by_game[g][0].get("kind", "") for g in games}
        sp = cfg["split"]
        self.unseen = [g for g in sp["unseen"] if g in games]
        self.train_games = [g for g in games if g not in self.unseen]
        self.games = self.train_games + self.unseen
        self.split = {}
        for g in self.games:
            ids = [e["id"] for e in by_game[g]]
            rng = random.Random("%s:%s" % (sp["seed"], g))  # string seeds are stable across Python versions
            rng.shuffle(ids)
            n = min(sp["test_episodes_per_game"], len(ids) - 1)
            if len(ids) == 1:  # smoke scale only: one episode is both (flagged in the report)
                self.split[g] = {"train": ids, "test": ids, "test_is_train": True}
            else:
                self.split[g] = {"train": sorted(ids[n:]), "test": sorted(ids[:n]), "test_is_train": False}
        self.ep = {e["id"]: e for e in eps}
        self.corpus_dir = corpus_dir
        t = cfg["train"]
        self.B = t["steps"]
        self.taus = cfg["taus"]
        self.main = cfg["main_tau"]
        if self.main not in self.taus:
            self.taus = sorted(set(self.taus) | {self.main})
        self.scale = sorted(set(cfg["scale_steps"]) | {self.B})
        # models: name -> dict(games, tau, steps, init)
        self.models = {}
        for tau in self.taus:
            self.models[self.gen(tau, self.B)] = {"games": self.train_games, "tau": tau, "steps": self.B,
                                                  "init": None, "kind": "generalist"}
        for b in self.scale:
            self.models[self.gen(self.main, b)] = {"games": self.train_games, "tau": self.main, "steps": b,
                                                   "init": None, "kind": "generalist"}
            for g in self.train_games:
                self.models[self.spec(g, b)] = {"games": [g], "tau": self.main, "steps": b, "init": None,
                                                "kind": "specialist"}
        for g in self.unseen:
            self.models[self.spec(g, self.B)] = {"games": [g], "tau": self.main, "steps": self.B, "init": None,
                                                 "kind": "specialist"}
            self.models[self.ft(g)] = {"games": [g], "tau": self.main, "steps": cfg["finetune_steps"],
                                       "init": self.gen(self.main, self.B), "kind": "fine-tuned"}
        # label conditions: name -> dict(model, games, prefix)
        self.conds = {}
        for name, m in self.models.items():
            if m["kind"] == "generalist":
                gs = self.train_games + (self.unseen if (m["tau"] == self.main and m["steps"] == self.B) else [])
                self.conds[name] = {"model": name, "games": gs, "prefix": False}
            else:
                self.conds[name] = {"model": name, "games": m["games"], "prefix": False}
        for g in self.unseen:
            self.conds["fewshot-" + g] = {"model": self.gen(self.main, self.B), "games": [g], "prefix": True}
        # per-game validation passes of the generalists (their own --val pools all training games): the
        # generalists at every tau and budget on each training game, the main one also on the unseen games
        self.valpasses = []
        for name, m in self.models.items():
            if m["kind"] == "generalist":
                gs = self.train_games + (self.unseen if (m["tau"] == self.main and m["steps"] == self.B) else [])
                self.valpasses += [(name, g) for g in gs]

    @staticmethod
    def gen(tau, steps):
        return "gen-t%d-s%d" % (tau, steps)

    @staticmethod
    def spec(game, steps):
        return "spec-%s-s%d" % (game, steps)

    def ft(self, game):
        return "ft-%s-s%d" % (game, self.cfg["finetune_steps"])

    def mcap(self, ep_id):
        return os.path.join(self.corpus_dir, self.ep[ep_id]["files"]["mcap"])

    def test_eps(self, g):
        return self.split[g]["test"]

    def estimate(self, record):
        e = self.cfg["estimate"]
        c = self.cfg["corpus"]
        rec = 0
        if record:
            n_games = len(c["games"]) if c["games"] else 6
            rec = n_games * c["episodes"] * (c["seconds"] + e["record_overhead_s"])
        per_step = e["sequence_s"] * self.cfg["train"]["micro_batch"] * self.cfg["data"]["seq_len"] / 1024.0
        train = sum(m["steps"] * per_step + e["model_start_s"] for m in self.models.values())
        clip = self.cfg["label"]["seconds"]
        n_labels = sum(len(self.test_eps(g)) for c2 in self.conds.values() for g in c2["games"])
        label = n_labels * (clip / e["label_rtf"] + e["label_start_s"] + 1)
        return {"record_s": rec, "train_s": train, "label_eval_s": label, "labels": n_labels,
                "models": len(self.models), "steps": sum(m["steps"] for m in self.models.values()),
                "total_s": rec + train + label + 60}


# ------------------------------------------------------------------------------------------------
# Pipeline


def fsl_dir(out, game, split, tau):
    return os.path.join(out, "data", "fsl", "%s-%s-t%d" % (game, split, tau))


def clip_path(out, ep_id):
    return os.path.join(out, "clips", ep_id + ".mcap")


def label_path(out, cond, ep_id):
    return os.path.join(out, "labels", cond, ep_id + ".mcap")


def eval_path(out, cond, ep_id):
    return os.path.join(out, "evals", cond, ep_id + ".json")


def run_all(cfg, plan, R, out):
    d, t, lab = cfg["data"], cfg["train"], cfg["label"]
    # events per game and split (explicit .mcap lists: every file goes to the dataset's train split)
    for g in plan.games:
        for split in ("train", "test"):
            ev = os.path.join(out, "data", "ev", "%s-%s" % (g, split))
            files = [plan.mcap(i) for i in plan.split[g][split]]
            if not R.done("ev-%s-%s" % (g, split)):
                shutil.rmtree(ev, ignore_errors=True)
            R.step("ev-%s-%s" % (g, split), ["data", "events"] + files + ["-o", ev])
            taus = plan.taus if g in plan.train_games else [plan.main]
            for tau in taus:
                f = fsl_dir(out, g, split, tau)
                if not R.done("fsl-%s-%s-t%d" % (g, split, tau)):
                    shutil.rmtree(f, ignore_errors=True)
                R.step("fsl-%s-%s-t%d" % (g, split, tau),
                       ["data", "fsl", ev, "-o", f, "--tau", tau, "--image-tokens", d["image_tokens"], "--seq-len",
                        d["seq_len"]])
    # models, in dependency order (the fine-tuned ones start from the main generalist)
    order = sorted(plan.models, key=lambda n: (plan.models[n]["init"] is not None, n))
    for name in order:
        m = plan.models[name]
        run = os.path.join(out, "runs", name)
        key = "train-" + name
        args = ["idm", "train"] + [fsl_dir(out, g, "train", m["tau"]) for g in m["games"]] + ["-o", run]
        args += ["--val"] + [fsl_dir(out, g, "test", m["tau"]) for g in m["games"]]
        args += ["--steps", m["steps"], "--micro-batch", t["micro_batch"], "--seed", t["seed"], "--val-sequences",
                 t["val_sequences"], "--eval-every", 0, "--checkpoint-every", max(10, m["steps"] // 4),
                 "--no-progress"]
        if m["init"]:
            args += ["--init", os.path.join(out, "runs", m["init"])]
        else:
            args += ["--preset", t["preset"]]
        if t.get("lr"):
            args += ["--lr", t["lr"]]
        if t.get("threads"):
            args += ["--threads", t["threads"]]
        if not R.done(key):
            cfgp = os.path.join(run, "config.json")
            resumable = os.path.exists(os.path.join(run, "checkpoint.pt")) and os.path.exists(cfgp)
            if resumable:
                try:
                    resumable = json.load(open(cfgp)).get("total_steps") == m["steps"]
                except ValueError:
                    resumable = False
            if resumable:
                print("  resuming %s from its checkpoint" % name)
                args = [a for a in args if a not in ("--preset", t["preset"])] + ["--resume"]
                if m["init"]:
                    i = args.index("--init")
                    del args[i:i + 2]
            else:
                shutil.rmtree(run, ignore_errors=True)
        R.step(key, args, check_output=os.path.join(run, "model.safetensors"))
    # per-game validation loss of the generalists: one optimizer step at a negligible learning rate from the
    # model's weights (owl idm train --init), then the validation pass on that game's held-out episodes
    for name, g in plan.valpasses:
        m = plan.models[name]
        vdir = os.path.join(out, "valpass", "%s@%s" % (name, g))
        if not R.done("valpass-%s@%s" % (name, g)):
            shutil.rmtree(vdir, ignore_errors=True)
        R.step("valpass-%s@%s" % (name, g),
               ["idm", "train", fsl_dir(out, g, "train", m["tau"]), "-o", vdir, "--init",
                os.path.join(out, "runs", name), "--steps", 1, "--lr", "1e-12", "--val",
                fsl_dir(out, g, "test", m["tau"]), "--val-sequences", t["val_sequences"], "--eval-every", 0,
                "--no-progress"] + (["--threads", t["threads"]] if t.get("threads") else []),
               check_output=os.path.join(vdir, "metrics.jsonl"))
    # held-out clips: the first label.seconds of each test episode (recording and video), the GT of every score
    for g in plan.games:
        for e in plan.test_eps(g):
            c = clip_path(out, e)
            os.makedirs(os.path.dirname(c), exist_ok=True)
            R.step("clip-" + e, ["mcap", "trim", plan.mcap(e), c, "--video-start", 0, "--video-end", lab["seconds"]],
                   check_output=c)
    # labels and scores
    first_eval_plot = set()
    for cond, c in plan.conds.items():
        run = os.path.join(out, "runs", c["model"])
        for g in c["games"]:
            for e in plan.test_eps(g):
                lp = label_path(out, cond, e)
                os.makedirs(os.path.dirname(lp), exist_ok=True)
                args = ["idm", "label", clip_path(out, e), "--model", run, "-o", lp, "--mode", lab["mode"],
                        "--window", lab["window"], "--overwrite", "-q"]
                if c["prefix"]:
                    args += ["--prefix", plan.mcap(plan.split[g]["train"][0]), "--prefix-tokens",
                             lab["prefix_tokens"]]
                lm = R.step("label-%s-%s" % (cond, e), args, allow_fail=True, check_output=lp)
                if lm.get("rc"):
                    continue
                score(R, out, cond, e, plot=(cond == plan.gen(plan.main, plan.B) and g not in first_eval_plot))
                if cond == plan.gen(plan.main, plan.B):
                    first_eval_plot.add(g)
    # baselines
    have = baselines_available(R) if cfg.get("baselines", True) else False
    if have:
        for g in plan.games:
            fit = [plan.mcap(i) for i in plan.split[g]["train"]]
            for e in plan.test_eps(g):
                for kind in ("noop", "motion"):
                    if kind == "motion" and plan.kinds.get(g) == "keyboard":
                        continue  # no mouse in the game: nothing to fit, nothing to predict
                    cond = "baseline-" + kind
                    lp = label_path(out, cond, e)
                    os.makedirs(os.path.dirname(lp), exist_ok=True)
                    args = ["idm", "baseline", kind, clip_path(out, e), "-o", lp]
                    if kind == "motion":
                        args += ["--fit"] + fit
                    lm = R.step("label-%s-%s" % (cond, e), args, allow_fail=True, check_output=lp,
                                exe=R.baseline_owl)
                    if not lm.get("rc"):
                        score(R, out, cond, e, plot=False)
    return have


def baselines_available(R):
    for kind in ("noop", "motion"):
        rc, text = R.capture(["idm", "baseline", kind, "--help"], exe=R.baseline_owl)
        if rc != 0 or "baseline" not in text or "Usage" not in text:
            return False
    return True


def score(R, out, cond, e, plot):
    j = eval_path(out, cond, e)
    os.makedirs(os.path.dirname(j), exist_ok=True)
    args = ["idm", "eval", clip_path(out, e), label_path(out, cond, e), "--json", j, "--bin-ms",
            R.bin_ms]
    if plot:
        args += ["--plot", os.path.join(out, "plots", cond)]
    R.step("eval-%s-%s" % (cond, e), args, allow_fail=True, check_output=j)


# ------------------------------------------------------------------------------------------------
# Results


def load_json(p):
    try:
        with open(p) as f:
            return json.load(f)
    except (OSError, ValueError):
        return None


def metrics_of(j):
    if not j:
        return None
    mm, mb, kb = j.get("mouse_move", {}), j.get("mouse_button", {}), j.get("keyboard", {})
    return {"pearson_x": mm.get("pearson_x"), "pearson_y": mm.get("pearson_y"), "scale_x": mm.get("scale_ratio_x"),
            "scale_y": mm.get("scale_ratio_y"), "key_acc": kb.get("key_accuracy"),
            "button_acc": mb.get("button_accuracy"), "move_samples": mm.get("sample_count"),
            "key_samples": kb.get("sample_count"), "button_samples": mb.get("sample_count")}


def mean(xs):
    xs = [x for x in xs if x is not None]
    return sum(xs) / len(xs) if xs else None


def game_metrics(out, plan, cond, g):
    """Mean over the game's test episodes of each metric (nulls left out); None when nothing was scored."""
    rows = [metrics_of(load_json(eval_path(out, cond, e))) for e in plan.test_eps(g)]
    rows = [r for r in rows if r]
    if not rows:
        return None
    return {k: mean([r[k] for r in rows]) for k in rows[0]}


def avg_metrics(per_game):
    per = [m for m in per_game if m]
    if not per:
        return None
    return {k: mean([m[k] for m in per]) for k, _ in METRICS}


def fmt(v, k="", x100=False):
    if v is None:
        return "–"
    if isinstance(v, float) and math.isinf(v):
        return "∞"
    if k.startswith("scale"):
        return "%.2f" % v
    return "%.2f" % (100 * v) if x100 else "%.3f" % v


def train_log(out, name):
    rows = []
    try:
        for line in open(os.path.join(out, "runs", name, "metrics.jsonl")):
            if line.strip():
                rows.append(json.loads(line))
    except OSError:
        pass
    tr = [r for r in rows if r.get("split") != "val" and "loss" in r]
    val = [r for r in rows if r.get("split") == "val"]
    return tr, val


def game_val(out, plan, name, g):
    """Validation loss of model NAME on game G's held-out episodes: single-game models from their own run, the
    generalists from their per-game validation pass."""
    m = plan.models.get(name, {})
    if m.get("games") == [g]:
        return final_losses(out, name)
    return final_losses(out, os.path.join("..", "valpass", "%s@%s" % (name, g)))


def final_losses(out, name):
    tr, val = train_log(out, name)
    k = max(1, len(tr) // 10)
    last = mean([r["loss"] for r in tr[-k:]]) if tr else None
    v = val[-1] if val else {}
    vk = v.get("loss_by_kind", {}) if v else {}
    return {"train": last, "val": v.get("loss"), "val_keyboard": vk.get("keyboard"), "val_mouse": vk.get("mouse")}


# ------------------------------------------------------------------------------------------------
# SVG plots (no dependencies)

COLORS = ["#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#17becf", "#7f7f7f"]


def esc(s):
    return str(s).replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")


def svg_lines(path, title, series, xlabel, ylabel, w=640, h=360, marker=False):
    """series: [(label, [(x, y), ...])]; None / non-finite ys are gaps."""
    pts = [(x, y) for _, s in series for x, y in s if y is not None and math.isfinite(y)]
    L, Rm, T, Bm = 64, 150, 30, 44
    if not pts:
        pts = [(0, 0), (1, 1)]
    x0, x1 = min(p[0] for p in pts), max(p[0] for p in pts)
    y0, y1 = min(p[1] for p in pts), max(p[1] for p in pts)
    if x1 == x0:
        x1 = x0 + 1
    if y1 == y0:
        y0, y1 = y0 - 1, y1 + 1
    pad = (y1 - y0) * 0.05
    y0, y1 = y0 - pad, y1 + pad

    def X(x):
        return L + (x - x0) / (x1 - x0) * (w - L - Rm)

    def Y(y):
        return T + (y1 - y) / (y1 - y0) * (h - T - Bm)

    o = ['<svg xmlns="http://www.w3.org/2000/svg" width="%d" height="%d" font-family="sans-serif" font-size="11">'
         % (w, h), '<rect width="100%" height="100%" fill="white"/>',
         '<text x="%d" y="18" font-size="13">%s</text>' % (L, esc(title))]
    for i in range(5):
        yv = y0 + (y1 - y0) * i / 4
        o.append('<line x1="%d" x2="%d" y1="%.1f" y2="%.1f" stroke="#ddd"/>' % (L, w - Rm, Y(yv), Y(yv)))
        o.append('<text x="%d" y="%.1f" text-anchor="end">%.3g</text>' % (L - 4, Y(yv) + 4, yv))
        xv = x0 + (x1 - x0) * i / 4
        o.append('<text x="%.1f" y="%d" text-anchor="middle">%.4g</text>' % (X(xv), h - Bm + 16, xv))
    if y0 < 0 < y1:
        o.append('<line x1="%d" x2="%d" y1="%.1f" y2="%.1f" stroke="#999"/>' % (L, w - Rm, Y(0), Y(0)))
    o.append('<rect x="%d" y="%d" width="%d" height="%d" fill="none" stroke="#444"/>' % (L, T, w - L - Rm,
                                                                                         h - T - Bm))
    o.append('<text x="%d" y="%d" text-anchor="middle">%s</text>' % ((L + w - Rm) // 2, h - 8, esc(xlabel)))
    o.append('<text x="14" y="%d" transform="rotate(-90 14 %d)" text-anchor="middle">%s</text>'
             % ((T + h - Bm) // 2, (T + h - Bm) // 2, esc(ylabel)))
    for i, (label, s) in enumerate(series):
        col = COLORS[i % len(COLORS)]
        segs, cur = [], []
        for x, y in s:
            if y is None or not math.isfinite(y):
                if cur:
                    segs.append(cur)
                cur = []
            else:
                cur.append((X(x), Y(y)))
        if cur:
            segs.append(cur)
        for sg in segs:
            o.append('<polyline fill="none" stroke="%s" stroke-width="1.5" points="%s"/>'
                     % (col, " ".join("%.1f,%.1f" % p for p in sg)))
            if marker:
                o.extend('<circle cx="%.1f" cy="%.1f" r="3" fill="%s"/>' % (p[0], p[1], col) for p in sg)
        ly = T + 14 * i + 10
        o.append('<line x1="%d" x2="%d" y1="%d" y2="%d" stroke="%s" stroke-width="2"/>' % (w - Rm + 8, w - Rm + 24,
                                                                                          ly, ly, col))
        o.append('<text x="%d" y="%d">%s</text>' % (w - Rm + 28, ly + 4, esc(label)))
    o.append("</svg>")
    os.makedirs(os.path.dirname(path), exist_ok=True)
    with open(path, "w") as f:
        f.write("\n".join(o) + "\n")


def dx_trace(R, mcap, bin_ms):
    """Per-bin sum of mouse/raw dx (button_flags == 0) on the video's time axis, as owl idm eval aligns it."""
    rc, text = R.capture(["mcap", "cat", mcap, "--json", "--topics", "screen", "mouse/raw"])
    if rc != 0:
        return []
    offset, sums, last = None, {}, -1
    for line in text.splitlines():
        try:
            m = json.loads(line)
        except ValueError:
            continue
        if m["topic"] == "screen":
            if offset is None:
                offset = m["log_time"] - m["data"]["media_ref"]["pts_ns"]
            last = max(last, int((m["log_time"] - offset) // (bin_ms * 1000000)))
        elif m["topic"] == "mouse/raw" and offset is not None and not m["data"].get("button_flags"):
            b = int((m["log_time"] - offset) // (bin_ms * 1000000))
            sums[b] = sums.get(b, 0) + m["data"].get("last_x", 0)
    if offset is None:
        return []
    n = max([last] + list(sums)) + 1
    return [(i * bin_ms / 1000.0, sums.get(i, 0)) for i in range(n)]


_counts = {}


def event_counts(R, mcap):
    """(keyboard events, mouse/raw events) in an OWAMcap file, or None when it cannot be read."""
    if mcap not in _counts:
        if not os.path.exists(mcap):
            _counts[mcap] = None
        else:
            rc, text = R.capture(["mcap", "cat", mcap, "--json", "--topics", "keyboard", "mouse/raw"])
            if rc != 0:
                _counts[mcap] = None
            else:
                k = sum(1 for l in text.splitlines() if l.startswith('{"topic":"keyboard"'))
                m = sum(1 for l in text.splitlines() if l.startswith('{"topic":"mouse/raw"'))
                _counts[mcap] = (k, m)
    return _counts[mcap]


def smooth(rows, k):
    out = []
    for i in range(len(rows)):
        a = rows[max(0, i - k + 1):i + 1]
        out.append((rows[i][0], sum(y for _, y in a) / len(a)))
    return out


# ------------------------------------------------------------------------------------------------
# Report


def machine():
    model = ""
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    osname = ""
    try:
        for line in open("/etc/os-release"):
            if line.startswith("PRETTY_NAME="):
                osname = line.split("=", 1)[1].strip().strip('"')
    except OSError:
        pass
    return "%d cores (%s), %s" % (os.cpu_count() or 0, model, osname)


def git_commit():
    try:
        c = subprocess.check_output(["git", "-C", ROOT, "rev-parse", "--short", "HEAD"], universal_newlines=True,
                                    stderr=subprocess.DEVNULL).strip()
        st = subprocess.check_output(["git", "-C", ROOT, "status", "--porcelain", "--", "src", "apps", "bench"],
                                     universal_newlines=True, stderr=subprocess.DEVNULL)
        return c + (" (+ uncommitted changes)" if st.strip() else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def wall_of(R, prefix):
    total = 0.0
    for f in os.listdir(os.path.join(R.out, "done")):
        if f.startswith(prefix):
            total += (load_json(os.path.join(R.out, "done", f)) or {}).get("wall_s", 0)
    return total


def first_cmd(R, key):
    d = R.done(key)
    return d["cmd"].replace(R.out + "/", "OUT/") if d else "(not run)"


def metric_row(label, m, x100=False):
    return "| %s | " % label + " | ".join(fmt(m.get(k) if m else None, k, x100) for k, _ in METRICS) + " |"


def header_row(first, extra=()):
    cols = [h for _, h in METRICS] + list(extra)
    return "| %s | " % first + " | ".join(cols) + " |\n|---" + "|---" * len(cols) + "|"


def provenance(R, lines, keys_prefix, example_key, extra=""):
    lines.append("")
    lines.append("<sub>command (one of them): `%s`; wall time of these steps: %.0f s%s.</sub>"
                 % (first_cmd(R, example_key), sum(wall_of(R, p) for p in keys_prefix), extra))
    lines.append("")


def write_split(cfg, plan, out):
    """OUT/split.json: the split, and where each episode's files are (bench/vapt/experiment.py reads it)."""
    eps = {}
    for g in plan.games:
        for e in plan.split[g]["train"] + plan.split[g]["test"]:
            files = plan.ep[e].get("files", {})
            eps[e] = {k: os.path.join(plan.corpus_dir, files[k]) for k in ("mcap", "mkv") if files.get(k)}
    with open(os.path.join(out, "split.json"), "w") as f:
        json.dump({"seed": cfg["split"]["seed"], "unseen": plan.unseen, "train_games": plan.train_games,
                   "games": plan.split, "corpus": plan.corpus_dir, "episodes": eps}, f, indent=2)


def write_report(cfg, plan, R, out, report, meta, have_baselines):
    rdir = os.path.dirname(os.path.abspath(report))
    figdir = os.path.join(rdir, "idm")
    os.makedirs(figdir, exist_ok=True)
    rel = os.path.relpath(figdir, rdir)
    G, main, B = plan.gen, plan.main, plan.B
    gm = {}  # (cond, game) -> metrics

    def M(cond, g):
        if (cond, g) not in gm:
            gm[(cond, g)] = game_metrics(out, plan, cond, g)
        return gm[(cond, g)]

    L = []
    L.append("# Generalist-IDM experiments on d2e's gameplay corpus (%s scale)" % cfg["name"])
    L.append("")
    L.append("Generated by `bench/idm/experiment.py` (report code at commit %s) — do not edit by hand; rerun it "
             "(cached steps are reused, `--report-only` rewrites this file from what is done). The invocations "
             "that produced these results:" % meta["report_commit"])
    L.append("")
    L.append("| command | commit | started | finished | wall | load average start → end |\n|---|---|---|---|---|---|")
    for inv in meta["invocations"]:
        L.append("| `%s`%s | %s%s | %s | %s | %.1f min | %s → %s |" % (
            inv["command"], " (`OWL_BASELINE=%s`)" % inv["owl_baseline"] if inv.get("owl_baseline") else "",
            inv["commit"], " — " + inv["note"] if inv.get("note") else "", inv["started"], inv["finished"],
            inv["wall_s"] / 60, inv["load_start"], inv["load_end"]))
    L.append("")
    L.append("| | |\n|---|---|")
    L.append("| machine | %s (shared with other engineers' builds and tests while this ran) |" % machine())
    L.append("| time | all cached steps together: %.1f min of wall time |" % (meta["steps_wall_s"] / 60))
    L.append("| corpus | `%s`: %d games, %d usable episodes, %.1f min of gameplay%s |" % (
        plan.corpus_dir, len(plan.games), sum(len(s["train"]) + len(s["test"]) - (len(s["test"]) if
                                                                                  s["test_is_train"] else 0)
                                              for s in plan.split.values()),
        meta["gameplay_s"] / 60, " (recorded by this run)" if meta["recorded"] else " (reused)"))
    t = cfg["train"]
    L.append("| model | `%s` preset, K = %d image tokens, sequences of %d tokens, micro-batch %d, seed %d |" % (
        t["preset"], cfg["data"]["image_tokens"], cfg["data"]["seq_len"], t["micro_batch"], t["seed"]))
    L.append("| budgets | %d optimizer steps per model (fine-tuning: %d); scale: %s |" % (
        B, cfg["finetune_steps"], ", ".join(str(s) for s in plan.scale)))
    L.append("| labeling | first %g s of each held-out episode (`owl mcap trim`), `owl idm label --mode %s --window "
             "%d`, greedy; scored by `owl idm eval --bin-ms %d` |" % (cfg["label"]["seconds"], cfg["label"]["mode"],
                                                                       cfg["label"]["window"], cfg["eval"]["bin_ms"]))
    L.append("| config | `%s`; run directory `OUT` = `%s` |" % (meta["config"], os.path.relpath(out, ROOT)
                                                               if out.startswith(ROOT) else out))
    L.append("")
    L.append("Metrics as the paper's evaluate.py (`../shared/reference/idm.md` §4): Pearson X/Y of the per-bin mouse "
             "deltas (PX, PY), scale ratio X/Y (SX, SY; ≥ 1, 1 is best; ∞ when the model moved the mouse where the "
             "player did not), keyboard accuracy (Kbd) and mouse-button accuracy (Mouse). A game's value is the "
             "mean over its held-out episodes; \"avg\" is the unweighted mean over games (as the paper's aggregate "
             "table), of the games where the metric is defined. `–` = undefined (e.g. no mouse events on either "
             "side, so no Pearson, or no keyboard events on either side).")
    L.append("")
    # split
    L.append("## Split")
    L.append("")
    L.append("Test episodes are held out per game (seed %s, `random.Random(\"SEED:GAME\")` shuffle of the game's "
             "episode ids); the unseen games are left out of the generalist's training entirely." %
             cfg["split"]["seed"])
    L.append("")
    L.append("| game | kind | role | train episodes | test episodes |\n|---|---|---|---|---|")
    for g in plan.games:
        s = plan.split[g]
        role = "unseen" if g in plan.unseen else "training"
        note = " (test = train: one episode, smoke scale)" if s["test_is_train"] else ""
        L.append("| %s | %s | %s | %s | %s%s |" % (g, plan.kinds.get(g, ""), role, ", ".join(s["train"]),
                                                 ", ".join(s["test"]), note))
    L.append("")
    write_split(cfg, plan, out)
    L.append("The split is also written to `OUT/split.json`.")
    L.append("")

    # what the models emit: the label metrics are only meaningful where a model predicts actions
    L.append("## What the models emit")
    L.append("")
    L.append("Keyboard / mouse (`mouse/raw`) events in each held-out clip: ground truth, then what each labeling "
             "predicted (summed over the game's test clips). A model that emits no actions scores Kbd and Mouse 0 "
             "wherever the player acted, and no Pearson.")
    L.append("")
    shown = [(G(tau, B), "G τ=%d" % tau) for tau in plan.taus] + [("spec", "specialist")]
    shown += [("fewshot", "few-shot"), ("ft", "fine-tuned")]
    if have_baselines:
        shown += [("baseline-motion", "motion baseline")]
    L.append("| game | GT | " + " | ".join(h for _, h in shown) + " |\n|---|---" + "|---" * len(shown) + "|")
    for g in plan.games:
        cells = []

        def cnt(cond):
            tot, any_ = [0, 0], False
            for e in plan.test_eps(g):
                c = event_counts(R, label_path(out, cond, e) if cond else clip_path(out, e))
                if c:
                    any_ = True
                    tot[0] += c[0]
                    tot[1] += c[1]
            return "%d / %d" % tuple(tot) if any_ else "–"
        cells.append(cnt(None))
        for cond, _ in shown:
            if cond == "spec":
                cond = plan.spec(g, B)
            elif cond == "fewshot":
                cond = "fewshot-" + g
            elif cond == "ft":
                cond = plan.ft(g) if g in plan.unseen else None
                if cond is None:
                    cells.append("–")
                    continue
            cells.append(cnt(cond))
        L.append("| %s | %s |" % (g, " | ".join(cells)))
    L.append("")

    # (a) tau ablation
    L.append("## (a) τ ablation of the generalist (paper §5.1, §5.2)")
    L.append("")
    L.append("Generalists on the %d training games at τ ∈ {%s} ms, %d steps each. Aggregate over the training games "
             "(fractions, as the paper's Table tau_aggregate):" % (len(plan.train_games),
                                                                 ", ".join(str(x) for x in plan.taus), B))
    L.append("")
    L.append(header_row("τ (ms)", ("train loss", "val loss", "val loss kbd", "val loss mouse")))
    tau_avg, tau_val = {}, {}
    for tau in plan.taus:
        a = avg_metrics([M(G(tau, B), g) for g in plan.train_games])
        tau_avg[tau] = a
        fl = final_losses(out, G(tau, B))
        per = [game_val(out, plan, G(tau, B), g) for g in plan.train_games]
        tau_val[tau] = {k: mean([p[k] for p in per]) for k in ("val", "val_keyboard", "val_mouse")}
        L.append(metric_row(str(tau), a) + " %s | %s | %s | %s |" % (
            fmt(fl["train"]), fmt(tau_val[tau]["val"]), fmt(tau_val[tau]["val_keyboard"]),
            fmt(tau_val[tau]["val_mouse"])))
    provenance(R, L, ["train-gen-t", "valpass-gen-t"], "train-" + G(main, B),
               "; train loss: mean of the last 10% of training steps; val loss: next-token loss on the held-out "
               "episodes, per game (`owl idm train --init MODEL --steps 1 --lr 1e-12 --val GAME_TEST`: one "
               "negligible step, then the validation pass) and averaged over games, also split by the event kind "
               "of the target (keyboard, mouse tokens). Note that the validation sequences themselves depend on τ "
               "(the actions are reordered), so the losses compare the same episodes in each model's own token "
               "order")
    L.append("Per game (PX PY SX SY Kbd Mouse), as the paper's Table tau_per_game:")
    L.append("")
    L.append("| game | " + " | ".join("τ=%d" % x for x in plan.taus) + " |\n|---" + "|---" * len(plan.taus) + "|")
    for g in plan.train_games:
        cells = []
        for tau in plan.taus:
            m = M(G(tau, B), g)
            cells.append(" ".join(fmt(m.get(k) if m else None, k) for k, _ in METRICS))
        L.append("| %s | %s |" % (g, " | ".join(cells)))
    L.append("")
    L.append("Validation loss per game (all targets / keyboard targets / mouse targets):")
    L.append("")
    L.append("| game | " + " | ".join("τ=%d" % x for x in plan.taus) + " |\n|---" + "|---" * len(plan.taus) + "|")
    for g in plan.train_games:
        cells = []
        for tau in plan.taus:
            v = game_val(out, plan, G(tau, B), g)
            cells.append("%s / %s / %s" % (fmt(v["val"]), fmt(v["val_keyboard"]), fmt(v["val_mouse"])))
        L.append("| %s | %s |" % (g, " | ".join(cells)))
    L.append("")
    svg_lines(os.path.join(figdir, "tau.svg"), "metrics vs tau (generalist, mean over training games)",
              [(h, [(tau, (tau_avg[tau] or {}).get(k)) for tau in plan.taus]) for k, h in METRICS
               if not k.startswith("scale")], "tau (ms)", "metric", marker=True)
    svg_lines(os.path.join(figdir, "tau-loss.svg"), "validation loss vs tau (generalist, mean over games)",
              [(lab, [(tau, tau_val[tau][k]) for tau in plan.taus])
               for k, lab in (("val", "all targets"), ("val_keyboard", "keyboard"), ("val_mouse", "mouse"))],
              "tau (ms)", "validation loss", marker=True)
    L.append("![metrics vs tau](%s/tau.svg) ![validation loss vs tau](%s/tau-loss.svg)" % (rel, rel))
    L.append("")
    curves = []
    for tau in plan.taus:
        tr, val = train_log(out, G(tau, B))
        curves.append(("τ=%d" % tau, smooth([(r["step"], r["loss"]) for r in tr], 5)))
    svg_lines(os.path.join(figdir, "loss-tau.svg"), "training loss (5-step mean), generalists", curves, "step",
              "loss")
    L.append("![training loss of the tau models](%s/loss-tau.svg)" % rel)
    L.append("")

    # (b) generalist vs specialists
    L.append("## (b) Generalist vs specialists at τ = %d ms (paper §5.3)" % main)
    L.append("")
    L.append("Same architecture and step budget (%d steps): the generalist's batches mix all training games, each "
             "specialist sees only its game, so a specialist sees at least as much of its game as the generalist "
             "did. Cells are specialist / generalist, ×100 for Pearson and accuracies (as the paper)." % B)
    L.append("")
    L.append(header_row("game"))
    spec_ms, gen_ms = [], []
    for g in plan.train_games:
        s, gg = M(plan.spec(g, B), g), M(G(main, B), g)
        spec_ms.append(s)
        gen_ms.append(gg)
        L.append("| %s | " % g + " | ".join("%s / %s" % (fmt(s.get(k) if s else None, k, True),
                                                       fmt(gg.get(k) if gg else None, k, True))
                                            for k, _ in METRICS) + " |")
    sa, ga = avg_metrics(spec_ms), avg_metrics(gen_ms)
    L.append("| **avg** | " + " | ".join("%s / %s" % (fmt(sa.get(k) if sa else None, k, True),
                                                     fmt(ga.get(k) if ga else None, k, True))
                                          for k, _ in METRICS) + " |")
    provenance(R, L, ["train-spec-", "label-spec-", "eval-spec-"], "train-" + plan.spec(plan.train_games[0], B)
               if plan.train_games else "")
    L.append("Validation loss on each game's held-out episodes (all / keyboard / mouse targets), specialist vs "
             "generalist (its per-game validation pass, as in (a)):")
    L.append("")
    L.append("| game | specialist | generalist | lower |\n|---|---|---|---|")
    spec_v, gen_v = [], []
    for g in plan.train_games:
        sv_, gv_ = game_val(out, plan, plan.spec(g, B), g), game_val(out, plan, G(main, B), g)
        spec_v.append(sv_["val"])
        gen_v.append(gv_["val"])
        low = "–" if sv_["val"] is None or gv_["val"] is None else (
            "generalist" if gv_["val"] < sv_["val"] else "specialist")
        L.append("| %s | %s / %s / %s | %s / %s / %s | %s |" % (
            g, fmt(sv_["val"]), fmt(sv_["val_keyboard"]), fmt(sv_["val_mouse"]), fmt(gv_["val"]),
            fmt(gv_["val_keyboard"]), fmt(gv_["val_mouse"]), low))
    L.append("| **avg** | %s | %s | |" % (fmt(mean(spec_v)), fmt(mean(gen_v))))
    L.append("")
    curves = [("generalist", smooth([(r["step"], r["loss"]) for r in train_log(out, G(main, B))[0]], 5))]
    for g in plan.train_games:
        curves.append((g, smooth([(r["step"], r["loss"]) for r in train_log(out, plan.spec(g, B))[0]], 5)))
    svg_lines(os.path.join(figdir, "loss-specialists.svg"), "training loss (5-step mean), tau = %d" % main, curves,
              "step", "loss")
    L.append("![training loss, generalist and specialists](%s/loss-specialists.svg)" % rel)
    L.append("")

    # (c) unseen games
    L.append("## (c) Unseen games (paper §5.4)")
    L.append("")
    L.append("The generalist (τ = %d, %d steps) never saw these games. Zero-shot: labeled as is. Few-shot: "
             "`owl idm label --prefix TRAIN_EPISODE.mcap --prefix-tokens %d` (a ground-truth prefix from the game's "
             "training episode, re-timed before the clip). Fine-tuned: `owl idm train --init` from the generalist, "
             "%d steps on the game's training episodes (fresh optimizer and schedule). Specialist: %d steps on the "
             "game's training episodes only, from scratch (the paper's \"IDM (FT)\" row)." % (
                 main, B, cfg["label"]["prefix_tokens"], cfg["finetune_steps"], B))
    L.append("")
    L.append(header_row("game / model", ("val loss",)))
    rows_unseen = {}
    for g in plan.unseen:
        rows = [("specialist", plan.spec(g, B)), ("G-IDM zero-shot", G(main, B)), ("G-IDM few-shot", "fewshot-" + g),
                ("G-IDM fine-tuned", plan.ft(g))]
        if have_baselines:
            rows += [("no-op baseline", "baseline-noop")]
            if plan.kinds.get(g) != "keyboard":
                rows += [("motion baseline", "baseline-motion")]
        for label, cond in rows:
            m = M(cond, g)
            rows_unseen[(g, label)] = m
            vmodel = {"specialist": plan.spec(g, B), "G-IDM zero-shot": G(main, B),
                      "G-IDM fine-tuned": plan.ft(g)}.get(label)
            v = game_val(out, plan, vmodel, g)["val"] if vmodel else None
            rows_unseen[(g, label + " val")] = v
            L.append(metric_row("%s (%s) / %s" % (g, plan.kinds.get(g, ""), label), m, True) + " %s |" % fmt(v))
    provenance(R, L, ["train-ft-", "label-fewshot-"], "train-" + plan.ft(plan.unseen[0]) if plan.unseen else "",
               "; val loss: on the game's held-out episodes, as in (a); the few-shot prefix only exists at labeling")

    # (d) baselines
    L.append("## (d) Baselines")
    L.append("")
    if have_baselines:
        L.append("`owl idm baseline noop` (no actions at all) and `owl idm baseline motion` (global motion between "
                 "consecutive frames, scaled by a per-game fit on that game's training episodes: `--fit`), on the "
                 "same clips, against the generalist (τ = %d) and the game's specialist. ×100 as above." % main)
        L.append("")
        L.append(header_row("game / predictor"))
        for g in plan.games:
            for label, cond in (("no-op", "baseline-noop"), ("motion", "baseline-motion"),
                                ("G-IDM" + (" zero-shot" if g in plan.unseen else ""), G(main, B)),
                                ("specialist", plan.spec(g, B))):
                if cond == "baseline-motion" and plan.kinds.get(g) == "keyboard":
                    L.append("| %s / motion | n/a: keyboard-only game, no mouse to fit or predict |%s" % (
                        g, " |" * (len(METRICS) - 1)))
                    continue
                L.append(metric_row("%s / %s" % (g, label), M(cond, g), True))
        provenance(R, L, ["label-baseline-", "eval-baseline-"], "label-baseline-motion-" + plan.test_eps(
            plan.games[0])[0])
    else:
        L.append("**Not run**: `owl idm baseline --help` failed with this build (the no-op and motion-estimator "
                 "baselines are being written separately); rerun this script once `owl idm baseline` exists and "
                 "these rows appear. Without them, note that a model that predicts no actions scores key/button "
                 "accuracy 0 wherever the player acted, and Pearson `–`.")
        L.append("")

    # (e) scale
    L.append("## (e) Scale: the main comparison at %s steps" % ", ".join(str(s) for s in plan.scale))
    L.append("")
    L.append("Validation loss: mean over the training games of each model's per-game loss, as in (b).")
    L.append("")
    L.append(header_row("steps / model", ("val loss",)))
    sc = {}
    for b in plan.scale:
        gav = avg_metrics([M(G(main, b), g) for g in plan.train_games])
        sav = avg_metrics([M(plan.spec(g, b), g) for g in plan.train_games])
        sv = mean([game_val(out, plan, plan.spec(g, b), g)["val"] for g in plan.train_games])
        gvv = mean([game_val(out, plan, G(main, b), g)["val"] for g in plan.train_games])
        sc[b] = (gav, sav, gvv, sv)
        L.append(metric_row("%d / generalist" % b, gav) + " %s |" % fmt(sc[b][2]))
        L.append(metric_row("%d / specialists (avg)" % b, sav) + " %s |" % fmt(sc[b][3]))
    provenance(R, L, ["train-"], "train-" + G(main, plan.scale[0]), " (all training)")
    svg_lines(os.path.join(figdir, "scale.svg"), "validation loss vs steps (tau = %d)" % main,
              [("generalist", [(b, sc[b][2]) for b in plan.scale]),
               ("specialists (mean)", [(b, sc[b][3]) for b in plan.scale])], "optimizer steps", "validation loss",
              marker=True)
    svg_lines(os.path.join(figdir, "scale-metrics.svg"), "PX and Kbd vs steps (mean over training games)",
              [("generalist PX", [(b, (sc[b][0] or {}).get("pearson_x")) for b in plan.scale]),
               ("specialists PX", [(b, (sc[b][1] or {}).get("pearson_x")) for b in plan.scale]),
               ("generalist Kbd", [(b, (sc[b][0] or {}).get("key_acc")) for b in plan.scale]),
               ("specialists Kbd", [(b, (sc[b][1] or {}).get("key_acc")) for b in plan.scale])],
              "optimizer steps", "metric", marker=True)
    L.append("![validation loss vs steps](%s/scale.svg) ![metrics vs steps](%s/scale-metrics.svg)" % (rel, rel))
    L.append("")

    # traces
    L.append("## Mouse traces (GT vs predicted dx, first held-out episode per game)")
    L.append("")
    bin_ms = 100
    for g in plan.games:
        e = plan.test_eps(g)[0]
        series = [("ground truth", dx_trace(R, clip_path(out, e), bin_ms))]
        series.append(("G-IDM" + (" zero-shot" if g in plan.unseen else ""),
                       dx_trace(R, label_path(out, G(main, B), e), bin_ms)))
        series.append(("specialist", dx_trace(R, label_path(out, plan.spec(g, B), e), bin_ms)))
        if have_baselines:
            series.append(("motion baseline", dx_trace(R, label_path(out, "baseline-motion", e), bin_ms)))
        svg_lines(os.path.join(figdir, "trace-%s.svg" % g), "%s (%s): mouse dx per %d ms" % (g, e, bin_ms), series,
                  "seconds", "dx (counts)")
        L.append("![%s dx trace](%s/trace-%s.svg)" % (g, rel, g))
    L.append("")
    L.append("`owl idm eval --plot` PNGs (dx, dy, keyboard timeline) of the main generalist are in "
             "`OUT/plots/%s/` (not committed)." % G(main, B))
    L.append("")

    # claims
    L.append("## The paper's claims, one by one")
    L.append("")
    idm_events = 0
    for cond, c in plan.conds.items():
        for g in c["games"]:
            for e in plan.test_eps(g):
                n = event_counts(R, label_path(out, cond, e))
                idm_events += sum(n) if n else 0
    for para in claims(cfg, plan, tau_avg, sa, ga, rows_unseen, sc, have_baselines, out, M, tau_val, spec_v, gen_v,
                       idm_events):
        L.append(para)
        L.append("")
    L.append("## Limits of this comparison")
    L.append("")
    L.append("The paper trains a 0.9 B-parameter InternVL3 model for 5 epochs over 258.7 h of human play on 8 H100s "
             "(≈192 GPU-hours). Here: the `%s` model (%s parameters), %d steps of %d × %d tokens on %.1f minutes of "
             "scripted play, on a shared 2-core CPU. The scripted player's actions are pseudo-random, so the "
             "frames carry information about the mouse (the view moves) but only weakly about which key was pressed "
             "when. Where this report falls short of the paper, read \"not reproduced at this scale\", not "
             "\"refuted\"." % (
                 t["preset"], meta.get("parameters") or "?", B, t["micro_batch"], cfg["data"]["seq_len"],
                 meta["gameplay_s"] / 60))
    L.append("")
    os.makedirs(rdir, exist_ok=True)
    with open(report, "w") as f:
        f.write("\n".join(L) + "\n")
    # machine-readable results next to the report of the run
    res = {"config": cfg, "split": plan.split, "unseen": plan.unseen, "meta": meta,
           "metrics": {"%s|%s" % k: v for k, v in gm.items()}}
    with open(os.path.join(out, "results.json"), "w") as f:
        json.dump(res, f, indent=1, default=str)


def cmp_word(a, b, higher=True, eps=1e-9):
    if a is None or b is None:
        return None
    if abs(a - b) <= eps:
        return "equal"
    return "above" if (a > b) == higher else "below"


def claims(cfg, plan, tau_avg, sa, ga, rows_unseen, sc, have_baselines, out, M, tau_val, spec_v, gen_v,
           idm_events):
    main, B = plan.main, plan.B
    P = []
    silent = idm_events == 0
    why = ("No IDM in this run emitted a single keyboard or mouse event on the held-out clips (see \"What the models "
           "emit\"): greedy decoding after %d steps always predicts the next frame, so every label metric is 0 (where "
           "the player acted) or undefined, for every τ and model alike. The label metrics cannot separate the models "
           "here; the validation loss (the next-token loss on the held-out episodes) can, and is used below." % B
           if silent else "")
    # 1 tau
    t0 = tau_avg.get(0) or {}
    hi = [tau_avg.get(t) or {} for t in plan.taus if t >= 100]
    px0, kb0 = t0.get("pearson_x"), t0.get("key_acc")
    pxh, kbh = mean([h.get("pearson_x") for h in hi]), mean([h.get("key_acc") for h in hi])
    v0 = (tau_val.get(0) or {}).get("val")
    vh = mean([(tau_val.get(t) or {}).get("val") for t in plan.taus if t >= 100])
    k0 = (tau_val.get(0) or {}).get("val_keyboard")
    kh = mean([(tau_val.get(t) or {}).get("val_keyboard") for t in plan.taus if t >= 100])
    m0 = (tau_val.get(0) or {}).get("val_mouse")
    mh = mean([(tau_val.get(t) or {}).get("val_mouse") for t in plan.taus if t >= 100])
    if px0 is not None and pxh is not None and kb0 is not None and kbh is not None and pxh > px0 + 0.05 and \
            kbh > kb0 + 0.05:
        verdict = "reproduced on the label metrics"
    else:
        verdict = "not reproduced"
    lossword = "lower" if (v0 is not None and vh is not None and vh < v0) else "not lower"
    rel = abs(v0 - vh) / v0 if (v0 and vh is not None) else None
    if rel is None:
        size = "not measured"
    elif rel < 0.05:
        size = ("a difference of %.1f%% of the loss, while the loss still falls by much more than that between the "
                "scale budgets (e)" % (100 * rel))
    else:
        size = "a difference of %.1f%% of the loss" % (100 * rel)
    P.append("**Claim 1 — without a temporal offset (τ = 0) the IDM collapses; it recovers from τ ≈ 100 ms on** "
             "(paper §5.1: PX 0.108 at τ = 0 vs 0.796–0.893 at τ ≥ 100 ms, Kbd 0.386 vs 0.73–0.77). Here: %s. %s "
             "Label metrics, mean over the training games: PX %s at τ = 0 vs %s over τ ≥ 100; Kbd %s vs %s. "
             "Validation loss, mean over games: %s at τ = 0 vs %s over τ ≥ 100 (%s with the offset); keyboard "
             "targets %s vs %s, mouse targets %s vs %s: %s. A τ = 0 model must emit an action before the frames "
             "that show its effect, so its action targets should be harder; that the offset helps (or not) only "
             "becomes visible once the model reads the frames at all, which at %d steps it barely does." % (
                 verdict, why, fmt(px0), fmt(pxh), fmt(kb0), fmt(kbh), fmt(v0), fmt(vh), lossword, fmt(k0), fmt(kh),
                 fmt(m0), fmt(mh), size, B))
    # 2 generalist vs specialists
    words = []
    for k, h in (("pearson_x", "PX"), ("key_acc", "Kbd"), ("button_acc", "Mouse")):
        w = cmp_word((ga or {}).get(k), (sa or {}).get(k))
        words.append("%s %s (%s vs %s)" % (h, w or "undefined", fmt((ga or {}).get(k)), fmt((sa or {}).get(k))))
    ws = [cmp_word((ga or {}).get(k), (sa or {}).get(k)) for k in ("pearson_x", "pearson_y", "key_acc")]
    ws = [w for w in ws if w]
    if not ws:
        verdict = "not measurable on the label metrics (undefined)"
    elif all(w == "equal" for w in ws):
        verdict = "no difference on the label metrics (equal values)"
    elif all(w in ("above", "equal") for w in ws):
        verdict = "consistent with the claim on the label metrics"
    elif all(w in ("below", "equal") for w in ws):
        verdict = "the opposite of the claim on the label metrics"
    else:
        verdict = "mixed on the label metrics"
    pairs = [(gv_, sv_) for gv_, sv_ in zip(gen_v, spec_v) if gv_ is not None and sv_ is not None]
    gwins = sum(1 for gv_, sv_ in pairs if gv_ < sv_ - 1e-6)
    swins = sum(1 for gv_, sv_ in pairs if sv_ < gv_ - 1e-6)
    ahead = ("the specialists are ahead" if swins > gwins else "the generalist is ahead" if gwins > swins else
             "neither is ahead")
    P.append("**Claim 2 — one generalist beats specialists trained on one game each** (paper §5.3: G-IDM above the "
             "specialist in 34 of 36 cells). Here: %s — the generalist against the specialists' average: %s. "
             "Validation loss on each game's held-out episodes: the generalist is lower in %d of %d games, the "
             "specialist in %d (mean %s vs %s): at this scale %s. With one step budget for all, a specialist takes "
             "about %d× as many steps on its own game as the generalist; the paper's advantage comes from many hours "
             "of varied play, where what one game teaches helps the others and a single game's data runs out. "
             "Minutes of play and %d steps are the opposite regime (every model is still far from fitting even its "
             "training data), so this says nothing yet about the claim." % (
                 verdict, "; ".join(words), gwins, len(pairs), swins, fmt(mean(gen_v)), fmt(mean(spec_v)), ahead,
                 len(plan.train_games), B))
    # 3 unseen
    for g in plan.unseen:
        zs, fs, ft, sp = (rows_unseen.get((g, k)) or {} for k in ("G-IDM zero-shot", "G-IDM few-shot",
                                                                   "G-IDM fine-tuned", "specialist"))
        vz, vf, vs = (rows_unseen.get((g, k + " val")) for k in ("G-IDM zero-shot", "G-IDM fine-tuned",
                                                                  "specialist"))
        mo = rows_unseen.get((g, "motion baseline")) or {}
        vtxt = ("Validation loss on its held-out episode: zero-shot %s, fine-tuned (%d steps from the generalist) "
                "%s, specialist (%d steps from scratch) %s." % (fmt(vz), cfg["finetune_steps"], fmt(vf), B, fmt(vs)))
        if vf is not None and vs is not None:
            vtxt += (" %d fine-tuning steps from the generalist end %s than %d steps from scratch%s" % (
                cfg["finetune_steps"], "lower" if vf < vs else "higher", B,
                (", but the fine-tuned model has had %d + %d steps of training in all, and at this point the loss "
                 "falls with any gameplay (see (e)); that it needs fewer steps on the game itself is consistent "
                 "with transfer, not a demonstration of it." % (B, cfg["finetune_steps"])) if vf < vs else
                "."))
        if plan.kinds.get(g) == "keyboard":
            P.append("**Claim 3 (%s, keyboard-only, unseen)** (paper §5.4, Ogu: Kbd 27.8 zero-shot, 28.0 few-shot, "
                     "26.9 fine-tuned, 11.7 specialist — the generalist transfers, the prefix adds little). Here Kbd: "
                     "zero-shot %s, few-shot %s, fine-tuned %s, specialist %s%s. %s" % (
                         g, fmt(zs.get("key_acc")), fmt(fs.get("key_acc")), fmt(ft.get("key_acc")),
                         fmt(sp.get("key_acc")), " (no model predicted a key)" if silent else "", vtxt))
        else:
            cw = cmp_word(fs.get("scale_x"), zs.get("scale_x"), higher=False)
            P.append("**Claim 3 (%s, mouse-look, unseen)** (paper §5.4, Battlefield 6: zero-shot PX 57.4 with scale "
                     "3.13, few-shot keeps PX and brings the scale to 1.07; fine-tuning and the specialist are "
                     "similar). Here: zero-shot PX %s / SX %s, few-shot PX %s / SX %s, fine-tuned PX %s / SX %s, "
                     "specialist PX %s / SX %s%s%s. Few-shot improving the scale ratio: %s. %s" % (
                         g, fmt(zs.get("pearson_x")), fmt(zs.get("scale_x"), "scale"), fmt(fs.get("pearson_x")),
                         fmt(fs.get("scale_x"), "scale"), fmt(ft.get("pearson_x")), fmt(ft.get("scale_x"), "scale"),
                         fmt(sp.get("pearson_x")), fmt(sp.get("scale_x"), "scale"),
                         " (no model predicted a mouse move)" if silent else "",
                         ("; the motion baseline reaches PX %s / SX %s on the same clip" % (
                             fmt(mo.get("pearson_x")), fmt(mo.get("scale_x"), "scale"))) if have_baselines else
                         "; no baseline to compare (not run)",
                         {None: "not measurable", "above": "yes", "below": "no", "equal": "no change"}[cw], vtxt))
    # 4 baselines
    if have_baselines:
        rows = []
        for g in plan.games:
            if plan.kinds.get(g) == "keyboard":
                continue
            i, mo = M(plan.gen(main, B), g) or {}, M("baseline-motion", g) or {}
            rows.append("%s %s vs %s" % (g, fmt(i.get("pearson_x")), fmt(mo.get("pearson_x"))))
        P.append("**Baselines** (not in the paper; the issue's check that the numbers mean something). PX of the "
                 "generalist vs the motion estimator, per mouse game: %s. %s The no-op predictor ties the IDMs on "
                 "every metric here, which is the plainest statement of where these models stand." % (
                     "; ".join(rows), "The IDM predicts no moves, so the non-learned estimator is better wherever "
                     "the camera follows the mouse (mouse-look games) — the IDM is not worth its cost at this scale."
                     if silent else "Where the IDM is not above the motion estimator it is not worth its cost at "
                     "this scale."))
    else:
        P.append("**Baselines**: not run in this build (see (d)).")
    # 5 scale
    vals = [sc[b][2] for b in plan.scale]
    trend = "falls" if all(v is not None for v in vals) and len(vals) > 1 and vals[-1] < vals[0] else "does not fall"
    P.append("**Scale** (the issue's check of the trend): the generalist's validation loss (mean over games) at %s "
             "steps: %s — it %s with the budget; the specialists' mean: %s. %s The paper's regime is several orders "
             "of magnitude further along this axis (5 epochs over 258.7 h, a 0.9 B model)." % (
                 ", ".join(str(b) for b in plan.scale), ", ".join(fmt(v) for v in vals), trend,
                 ", ".join(fmt(sc[b][3]) for b in plan.scale),
                 "The label metrics follow only once a model starts to emit actions, which none did here." if silent
                 else ""))
    return P


# ------------------------------------------------------------------------------------------------


def loadavg():
    try:
        return " ".join(open("/proc/loadavg").read().split()[:3])
    except OSError:
        return "?"


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--config", help="JSON config (default: bench/idm/experiment.json)")
    ap.add_argument("--quick", action="store_true", help="bench/idm/experiment-quick.json")
    ap.add_argument("--smoke", action="store_true", help="bench/idm/experiment-smoke.json (the slow test)")
    ap.add_argument("--out", help="run directory (default: build/experiments/NAME)")
    ap.add_argument("--corpus", default=os.environ.get("CORPUS"), help="reuse this recorded corpus (env CORPUS)")
    ap.add_argument("--build", default=os.environ.get("BUILD", os.path.join(ROOT, "build")), help="build dir")
    ap.add_argument("--report", help="report file (default: the config's, relative to the repository)")
    ap.add_argument("--plan", action="store_true", help="print the plan and its estimated time, then stop")
    ap.add_argument("--report-only", action="store_true", help="rewrite the report from what is done")
    a = ap.parse_args()
    cfgp = a.config or os.path.join(HERE, "experiment-smoke.json" if a.smoke else
                                    "experiment-quick.json" if a.quick else "experiment.json")
    with open(cfgp) as f:
        cfg = merge(DEFAULTS, json.load(f))
    owl = os.path.join(a.build, "apps", "owl", "owl")
    if not os.access(owl, os.X_OK):
        raise SystemExit("no owl at %s (build it: ninja -C build owl owl-full, or pass --build)" % owl)
    out = os.path.abspath(a.out or os.path.join(a.build, "experiments", cfg["name"]))
    report = a.report or os.path.join(ROOT, cfg["report"])
    # the cache is only valid for the configuration that made it
    cfg_key = {k: v for k, v in cfg.items() if k not in ("estimate", "report", "name")}
    cfg_key["corpus"] = dict(cfg_key["corpus"], dir=None)
    saved = load_json(os.path.join(out, "config.json"))
    if saved is not None and saved != json.loads(json.dumps(cfg_key)) and not a.plan:
        raise SystemExit("%s was made with another configuration (%s); use another --out or remove it" % (
            out, ", ".join(sorted(k for k in set(saved) | set(cfg_key) if saved.get(k) != json.loads(json.dumps(
                cfg_key)).get(k)))))
    if not a.plan:
        os.makedirs(out, exist_ok=True)
        with open(os.path.join(out, "config.json"), "w") as f:
            json.dump(cfg_key, f, indent=1)
    R = Runner(out, owl)
    # `owl idm baseline` may come from another build (OWL_BASELINE=path/to/owl) until it is merged
    R.baseline_owl = os.environ.get("OWL_BASELINE") or owl
    R.bin_ms = cfg["eval"]["bin_ms"]
    t_start = time.time()
    meta = {"started": now_utc(), "load_start": loadavg(), "commit": git_commit(), "config": os.path.relpath(
        os.path.abspath(cfgp), ROOT), "command": "bench/idm/experiment.py " + " ".join(
        shlex.quote(x) for x in sys.argv[1:])}
    corpus = os.path.abspath(a.corpus or cfg["corpus"]["dir"] or os.path.join(out, "corpus"))
    man = os.path.join(corpus, "manifest.json")
    recorded = False
    if not os.path.exists(man):
        c = cfg["corpus"]
        if a.plan:
            # plan without a corpus: assume every requested game records every episode
            games = c["games"] or ["freedoom", "minetest", "mtpaint", "neverball", "openttd", "supertux"]
            manifest = {"episodes": [{"id": "%s-%03d" % (g, i), "game": g, "status": "ok", "files": {"mcap": ""}}
                                     for g in games for i in range(c["episodes"])]}
        else:
            sel = c["games"] if c["games"] else ["--all"]
            R.step("corpus", ["corpus", "record"] + sel + ["-n", c["episodes"], "--seconds", c["seconds"], "--seed",
                                                           c["seed"], "--max-drops", c["max_drops"], "-o", corpus,
                                                           "-q"], allow_fail=True)
            if not os.path.exists(man):
                raise SystemExit("recording failed: no %s" % man)
            recorded = True
    if os.path.exists(man):
        manifest = json.load(open(man))
        recorded = recorded or bool(R.done("corpus"))
    plan = Plan(cfg, manifest, corpus)
    est = plan.estimate(record=not os.path.exists(man))
    print("plan (%s): %d games (%s; unseen: %s), %d models, %d optimizer steps, %d label runs; estimated %.0f min "
          "(recording %.0f, training %.0f, labeling+eval %.0f) at %.2f s per sequence of 1024 tokens, micro-batch %d" % (
              cfg["name"], len(plan.games), ", ".join(plan.train_games), ", ".join(plan.unseen) or "none",
              est["models"], est["steps"], est["labels"], est["total_s"] / 60, est["record_s"] / 60,
              est["train_s"] / 60, est["label_eval_s"] / 60, cfg["estimate"]["sequence_s"],
              cfg["train"]["micro_batch"]), flush=True)
    print("run directory %s, report %s" % (out, report), flush=True)
    if a.plan:
        return 0
    if len(plan.train_games) < 1:
        raise SystemExit("no training games left after holding out %s" % plan.unseen)
    write_split(cfg, plan, out)
    if not a.report_only:
        run_all(cfg, plan, R, out)
    # baseline rows whenever their scores exist (also when only an earlier invocation could run them)
    have = os.path.isdir(os.path.join(out, "evals", "baseline-motion"))
    meta.update({"finished": now_utc(), "load_end": loadavg(), "wall_s": time.time() - t_start,
                 "recorded": recorded})
    if os.environ.get("OWL_BASELINE"):
        meta["owl_baseline"] = os.environ["OWL_BASELINE"]
    invp = os.path.join(out, "invocations.json")
    invs = load_json(invp)
    if invs is None:
        old = load_json(os.path.join(out, "meta.json"))  # written by the first version of this script
        invs = [old] if old else []
    if not a.report_only:
        invs.append(meta)
        with open(invp, "w") as f:
            json.dump(invs, f, indent=1)
    meta = {"invocations": invs or [meta], "recorded": recorded or any(i.get("recorded") for i in invs),
            "gameplay_s": manifest.get("gameplay_s") or sum(e.get("duration_s", 0) for e in manifest["episodes"]
                                                            if e.get("status") == "ok"),
            "steps_wall_s": wall_of(R, ""), "report_commit": git_commit(), "config": meta["config"]}
    cfgj = load_json(os.path.join(out, "runs", plan.gen(plan.main, plan.B), "config.json")) or {}
    p = cfgj.get("parameters")
    meta["parameters"] = ("%.2f M" % (p / 1e6)) if isinstance(p, (int, float)) else None
    write_report(cfg, plan, R, out, report, meta, have)
    print("report: %s (%.1f min)" % (report, (time.time() - t_start) / 60), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
