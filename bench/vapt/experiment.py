#!/usr/bin/env python3
"""VAPT transfer (issue 17, ../shared/reference/idm.md section 6): embodied policies in d2e's MuJoCo tasks fine-tuned
from three starts with the same budget and seeds, scored on the same seeded episodes.

  scratch   the policy's IDM-shaped backbone (vision encoder + LM) randomly initialised
  vapt      the backbone = a Generalist-IDM trained on the desktop corpus with the event objective (VAPT without
            pseudo-labels); by default issue 16's generalist (bench/idm/experiment.py's gen-t<main>-s<steps>)
  vapt-pl   Stage A: an IDM trained on gameplay *video* pseudo-labeled by that IDM (owl idm label; the videos' input
            logs are not used), then Stage B: trained on the corpus from those weights (VAPT with pseudo-labels)

  owl sim demos (expert) -> per start: owl sim train --init START -> owl sim eval -> docs/results/vapt.md

Every step's outputs are cached under the run directory (OUT/done/*.json markers), so an interrupted run continues
where it stopped; --report-only rewrites the report from what is done.

  bench/vapt/experiment.py [--config bench/vapt/experiment.json] [--idm-experiment DIR] [--plan] [--out DIR]
  bench/vapt/experiment.py --config bench/vapt/experiment-suite.json --corpus GIDM_OUT --pl-corpus CORPUS
  bench/vapt/experiment.py --smoke --idm-experiment DIR --out /tmp/v --report /tmp/v/vapt.md

Where the pretrained IDM comes from, one of:
  --idm-experiment DIR  the run directory of bench/idm/experiment.py (default build/experiments/full): its generalist
                        is the `vapt` backbone, its training games' FSL datasets are Stage B's data, and its unseen
                        games' recorded videos are the unlabeled gameplay of Stage A.
  --corpus DIR          the output folder of bench/idm/gidm_corpus.sh: DIR/run is the `vapt` backbone (trained with
                        the config's pretrain.config, which Stage A and B also use) and DIR/fsl-train is Stage B's
                        data; --pl-corpus names an `owl corpus record` folder (games the IDM never saw) whose
                        videos are Stage A's unlabeled gameplay.
--only NAME[,NAME] fine-tunes and evaluates only those policy runs (e.g. scratch-s2), so that two invocations on the
same OUT can share the cores; the shared steps (demos, pseudo-labels, Stage A/B) run under a lock, once, and a run
another invocation holds is skipped (its lock file OUT/policy/NAME.lock).
Python 3 standard library only.
"""
import argparse
import fcntl
import glob
import importlib.util
import json
import math
import os
import re
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
_spec = importlib.util.spec_from_file_location("idm_experiment", os.path.join(ROOT, "bench", "idm", "experiment.py"))
X = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(X)

DEFAULTS = {
    "name": "full",
    # demos: owl sim demos; "oracle": true adds --oracle-goal --oracle-object (finetune.aux_oracle's targets),
    # "second_view": true --second-view (each task's second camera, which the policies then read too)
    "demos": {"episodes": 50, "size": 64, "seed": 0},
    "starts": ["scratch", "vapt", "vapt-pl"],
    # corpus / pl_corpus / config: the --corpus mode (see the docstring); stage_*_epochs replace stage_*_steps when
    # set; threads: owl idm train --threads (0: its default)
    "pretrain": {"model": None, "pl_seconds": 30, "pl_mode": "fast", "stage_a_steps": 100, "stage_b_steps": 100,
                 "stage_a_epochs": None, "stage_b_epochs": None, "micro_batch": 2, "grad_accum": 1, "seed": 42,
                 "corpus": None, "pl_corpus": None, "config": None, "threads": 0},
    # backbone: scratch's architecture (owl sim train --backbone; a path relative to the repository, or a preset);
    # the vapt starts take their IDM's, so the two must be the same network. schedule / warmup / event_weight:
    # owl sim train's options (None: its defaults); aux_oracle needs demos.oracle; aux_input: --aux-input (with
    # aux_oracle: the policy reads the head's estimate too). motion: --motion. backbone_lr:
    # --backbone-lr, a number for every start or {"START": rate} for some (e.g. only the pretrained ones).
    "finetune": {"steps": 1000, "batch": 32, "lr": 3e-4, "chunk": 8, "seeds": [0], "threads": 0, "backbone": None,
                 "schedule": None, "warmup": None, "event_weight": None, "aux_oracle": None, "aux_input": False,
                 "motion": False, "backbone_lr": None},
    "eval": {"episodes": 50, "seed": 1000000},
    "report": "docs/results/vapt.md",
    # measured on the 2-core VM (2026-12-16), the full run: owl sim train 1000 steps at batch 32 from gen-t100-s100 (0.72 s a
    # step), owl sim eval -k 50 (0.37-0.47 s an episode), owl idm label (600 s of video in 220 s)
    "estimate": {"demo_episode_s": 0.1, "policy_step_s": 0.72, "eval_episode_s": 0.45, "idm_sequence_s": 1.78,
                 "label_rtf": 2.7},
}


def policy_runs(cfg):
    """Policy run name ("START-sSEED") -> (start, seed), starts then seeds in the config's order."""
    return {"%s-s%d" % (st, sd): (st, sd) for st in cfg["starts"] for sd in cfg["finetune"]["seeds"]}


class Plan:
    def __init__(self, cfg, idm_exp):
        self.cfg = cfg
        self.idm_exp = idm_exp
        self.corpus = cfg["pretrain"].get("corpus")
        self.runs = policy_runs(cfg)
        if self.corpus:
            self.corpus_plan(cfg)
            return
        ex_cfg = X.load_json(os.path.join(idm_exp, "config.json")) if idm_exp else None
        self.ex_cfg = ex_cfg
        pre = cfg["pretrain"]
        self.model = pre["model"]
        if not self.model and ex_cfg:
            self.model = "gen-t%d-s%d" % (ex_cfg["main_tau"], ex_cfg["train"]["steps"])
        self.idm_run = os.path.join(idm_exp, "runs", self.model) if idm_exp and self.model else None
        split = X.load_json(os.path.join(idm_exp, "split.json")) if idm_exp else None
        self.split = split
        tau = ex_cfg["main_tau"] if ex_cfg else 100
        self.tau = tau
        self.fsl_args = (ex_cfg["data"]["image_tokens"], ex_cfg["data"]["seq_len"]) if ex_cfg else None
        self.fsl = []
        self.pl_videos = []
        if split:
            for g in split.get("train_games", []):
                self.fsl.append(os.path.join(idm_exp, "data", "fsl", "%s-train-t%d" % (g, tau)))
            eps = split.get("episodes", {})
            for g in split.get("unseen", []):
                for e in split["games"][g]["train"] + split["games"][g]["test"]:
                    if eps.get(e, {}).get("mkv") and eps[e]["mkv"] not in self.pl_videos:
                        self.pl_videos.append(eps[e]["mkv"])

    def corpus_plan(self, cfg):
        """--corpus: the IDM of bench/idm/gidm_corpus.sh's OUT/run, Stage B on OUT/fsl-train, Stage A on the videos
        of --pl-corpus."""
        pre = cfg["pretrain"]
        c = os.path.abspath(self.corpus)
        self.ex_cfg = None
        self.model = pre["model"] or os.path.join(c, "run")
        self.idm_run = self.model if os.path.isabs(self.model) else os.path.join(c, self.model)
        self.fsl = [os.path.join(c, "fsl-train")]
        meta = X.load_json(os.path.join(self.fsl[0], "meta.json"))
        if not meta:
            raise SystemExit("--corpus %s: no fsl-train/meta.json (run bench/idm/gidm_corpus.sh first)" % c)
        self.tau = int(round(meta["config"]["tau_ns"] / 1e6))
        self.fsl_args = (meta["config"]["image"]["length"], meta["seq_len"])
        self.pl_videos = []
        if pre.get("pl_corpus"):
            pc = os.path.abspath(pre["pl_corpus"])
            man = X.load_json(os.path.join(pc, "manifest.json"))
            if not man:
                raise SystemExit("--pl-corpus %s: no manifest.json (an owl corpus record folder)" % pc)
            for e in man["episodes"]:
                if e.get("status") == "ok" and e.get("files", {}).get("mkv"):
                    self.pl_videos.append(os.path.join(pc, e["files"]["mkv"]))

    def estimate(self):
        e, c = self.cfg["estimate"], self.cfg
        n_tasks = 5
        demos = n_tasks * c["demos"]["episodes"] * e["demo_episode_s"]
        ft = len(self.runs) * c["finetune"]["steps"] * e["policy_step_s"] * c["finetune"]["batch"] / 32.0
        ev = len(self.runs) * n_tasks * c["eval"]["episodes"] * e["eval_episode_s"]
        pre = 0
        if "vapt-pl" in c["starts"]:
            p = c["pretrain"]
            pre = len(self.pl_videos) * p["pl_seconds"] / e["label_rtf"]
            seqs = 0
            for stage in ("a", "b"):
                if p.get("stage_%s_epochs" % stage):  # about as many sequences as the IDM's own data per epoch
                    meta = X.load_json(os.path.join(self.fsl[0], "meta.json")) if self.fsl else None
                    seqs += p["stage_%s_epochs" % stage] * (meta or {}).get("num_sequences", 0)
                else:
                    seqs += p["stage_%s_steps" % stage] * p["micro_batch"] * p.get("grad_accum", 1)
            pre += seqs * e["idm_sequence_s"]
        return {"demos_s": demos, "finetune_s": ft, "eval_s": ev, "pretrain_s": pre,
                "total_s": demos + ft + ev + pre + 30}


def backbone_lr(ft, start):
    """finetune.backbone_lr for this start: a number for every start, or a {start: rate} map; None: --lr's."""
    b = ft.get("backbone_lr")
    return b.get(start) if isinstance(b, dict) else b


def start_init(out, plan, start):
    if start == "scratch":
        return "scratch"
    if start == "vapt":
        return plan.idm_run
    return os.path.join(out, "idm", "pl-b")


def run_all(cfg, plan, R, out, only=None):
    d, ft, pre = cfg["demos"], cfg["finetune"], cfg["pretrain"]
    os.makedirs(out, exist_ok=True)
    lock = open(os.path.join(out, "shared.lock"), "w")
    fcntl.flock(lock, fcntl.LOCK_EX)  # another invocation on OUT (--only) may be running the shared steps
    selected = [st for n, (st, _) in plan.runs.items() if not only or n in only]
    shared_steps(cfg, plan, R, out, [st for st in cfg["starts"] if st in selected])
    fcntl.flock(lock, fcntl.LOCK_UN)
    demos = os.path.join(out, "demos")
    os.makedirs(os.path.join(out, "eval"), exist_ok=True)
    os.makedirs(os.path.join(out, "policy"), exist_ok=True)
    for name, (start, seed) in plan.runs.items():
        if only and name not in only:
            continue
        run_lock = open(os.path.join(out, "policy", name + ".lock"), "w")
        try:  # another invocation on OUT may be training or evaluating this run: leave it to that one
            fcntl.flock(run_lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            print("%s: another invocation is on it; skipped" % name, flush=True)
            run_lock.close()
            continue
        run = os.path.join(out, "policy", name)
        args = ["sim", "train", demos, "-o", run, "--init", start_init(out, plan, start), "--steps", ft["steps"],
                "--batch", ft["batch"], "--lr", ft["lr"], "--chunk", ft["chunk"], "--seed", seed]
        if start == "scratch" and ft.get("backbone"):
            b = ft["backbone"]
            args += ["--backbone", b if b in ("tiny", "small") or os.path.isabs(b) else os.path.join(ROOT, b)]
        for key, opt in (("schedule", "--schedule"), ("warmup", "--warmup"), ("event_weight", "--event-weight"),
                         ("aux_oracle", "--aux-oracle")):
            if ft.get(key) is not None:
                args += [opt, ft[key]]
        if ft.get("aux_input"):
            args += ["--aux-input"]
        if ft.get("motion"):
            args += ["--motion"]
        blr = backbone_lr(ft, start)
        if blr is not None:
            args += ["--backbone-lr", blr]
        if ft.get("threads"):
            args += ["--threads", ft["threads"]]
        if os.path.exists(os.path.join(run, "train_state.json")) and not os.path.exists(
                os.path.join(run, "policy.pt")):
            args += ["--resume"]  # an interrupted run continues from its last checkpoint
        adopt(R, "train-" + name, args, os.path.join(run, "policy.pt"))
        R.step("train-" + name, args, check_output=os.path.join(run, "policy.pt"))
        ev_args = ["sim", "eval", "--policy", run, "-k", cfg["eval"]["episodes"], "--seed", cfg["eval"]["seed"], "-q",
                   "--json", os.path.join(out, "eval", name + ".json")]
        adopt(R, "eval-" + name, ev_args, os.path.join(out, "eval", name + ".json"))
        R.step("eval-" + name, ev_args, check_output=os.path.join(out, "eval", name + ".json"))
        # Rollout videos for viewing (the policy camera): the first episode of each task, the same seeds as above.
        R.step("videos-" + name, ["sim", "eval", "--policy", run, "-k", 1, "--seed", cfg["eval"]["seed"], "-q",
                                  "--videos", os.path.join(out, "videos", name), "--video-episodes", 1])
        run_lock.close()


def adopt(R, key, args, output):
    """A step whose output is already there without its marker (a run made by the same command elsewhere, e.g. by
    bench/vapt/scratch_suite.sh, linked into OUT by hand) is marked done as reused instead of being rerun over it."""
    if R.done(key) is None and os.path.exists(output):
        with open(R.marker(key), "w") as f:
            json.dump({"key": key, "cmd": "owl " + " ".join(str(a) for a in args), "rc": 0, "wall_s": 0,
                       "reused": os.path.realpath(output), "finished": X.now_utc()}, f)


def shared_steps(cfg, plan, R, out, starts):
    """The demos, and the pretraining the runs of these starts need."""
    d, pre = cfg["demos"], cfg["pretrain"]
    demos = os.path.join(out, "demos")
    args = ["sim", "demos", "--all", "-n", d["episodes"], "--seed", d["seed"], "--size", d["size"], "-q", "-o", demos]
    if d.get("oracle"):  # the goal and the object in the demos' proprio (for finetune.aux_oracle)
        args += ["--oracle-goal", "--oracle-object"]
    if d.get("second_view"):  # each task's second camera too (the arm's topdown, nav's overview), read beside the first
        args += ["--second-view"]
    adopt(R, "demos", args, os.path.join(demos, "dataset.json"))
    R.step("demos", args, check_output=os.path.join(demos, "dataset.json"))
    needs_idm = any(s != "scratch" for s in starts)
    if needs_idm and not (plan.idm_run and os.path.exists(os.path.join(plan.idm_run, "config.json"))):
        raise SystemExit("the vapt starts need a trained IDM: run bench/idm/experiment.py (or, with --corpus, "
                         "bench/idm/gidm_corpus.sh) first (looked for %s/config.json)" % plan.idm_run)
    if needs_idm and not os.path.exists(os.path.join(plan.idm_run, "model.safetensors")):
        raise SystemExit("%s has no model.safetensors: its training has not finished (rerun the script that trains "
                         "it to resume it)" % plan.idm_run)
    if "vapt-pl" in starts:
        if not plan.pl_videos or not plan.fsl:
            raise SystemExit("vapt-pl needs unlabeled gameplay videos and the IDM's FSL training data: %s" % (
                "give --pl-corpus (an owl corpus record folder)" if plan.corpus else
                "the IDM experiment's unseen games and training games (%s/split.json)" % plan.idm_exp))
        labels = os.path.join(out, "pl", "labels")
        R.step("pl-label", ["idm", "label"] + plan.pl_videos + ["--model", plan.idm_run, "-o", labels, "--mode",
                                                                 pre["pl_mode"], "--max-duration", pre["pl_seconds"],
                                                                 "-q"])
        ev = os.path.join(out, "pl", "events")
        # The pseudo-labels are what the IDM predicted: keep every interval (an IDM that predicts little input
        # would otherwise have all of it cut as inactive), screen at 20 Hz as the corpus.
        R.step("pl-events", ["data", "events", labels, "-o", ev, "--intervals", "all"])
        fsl = os.path.join(out, "pl", "fsl")
        R.step("pl-fsl", ["data", "fsl", ev, "-o", fsl, "--tau", plan.tau, "--image-tokens", plan.fsl_args[0],
                          "--seq-len", plan.fsl_args[1]])
        common = ["--micro-batch", pre["micro_batch"], "--seed", pre["seed"], "--eval-every", 0, "--no-progress"]
        if pre.get("grad_accum", 1) > 1:
            common += ["--grad-accum", pre["grad_accum"]]
        if pre.get("threads"):
            common += ["--threads", pre["threads"]]

        def length(stage):  # --epochs N or --steps N
            e = pre.get("stage_%s_epochs" % stage)
            return ["--epochs", e] if e else ["--steps", pre["stage_%s_steps" % stage]]

        if pre.get("config"):  # the vapt IDM's recipe: Stage A takes all of it, Stage B its training options
            c = pre["config"] if os.path.isabs(pre["config"]) else os.path.join(ROOT, pre["config"])
            recipe = X.load_json(c)
            if recipe is None:
                raise SystemExit("pretrain.config %s: not a readable JSON file" % c)
            b_recipe = os.path.join(out, "idm", "stage-b-config.json")  # --init brings the architecture
            os.makedirs(os.path.dirname(b_recipe), exist_ok=True)
            with open(b_recipe, "w") as f:
                json.dump({k: v for k, v in recipe.items() if k not in ("preset", "model")}, f, indent=1)
            arch_a, recipe_b = ["--config", c], ["--config", b_recipe]
        else:
            arch_a, recipe_b = ["--preset", plan.ex_cfg["train"]["preset"]], []
        R.step("pl-a", ["idm", "train", fsl, "-o", os.path.join(out, "idm", "pl-a")] + arch_a + length("a") + common)
        R.step("pl-b", ["idm", "train"] + plan.fsl + ["-o", os.path.join(out, "idm", "pl-b"), "--init",
                                                      os.path.join(out, "idm", "pl-a")] + recipe_b + length("b") +
               common)


def pl_counts(out):
    """'N events (K keyboard, M mouse/raw, S screen)' from the pseudo-label event dataset's log, or None."""
    p = os.path.join(out, "logs", "pl-events.log")
    if not os.path.exists(p):
        return None
    m = re.search(r"([0-9]+ events \([0-9]+ keyboard, [0-9]+ mouse/raw, [0-9]+ screen\))", open(p, errors="replace").read())
    return m.group(1) if m else None


def wilson(k, n, z=1.96):
    if n == 0:
        return (0.0, 0.0)
    p = k / n
    den = 1 + z * z / n
    c = (p + z * z / (2 * n)) / den
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return (max(0.0, c - h), min(1.0, c + h))


def curve_block(cfg):
    """Steps per point of the loss curves: 25, or more for long runs (about 300 points a curve)."""
    return max(25, cfg["finetune"]["steps"] // 300 // 25 * 25)


def loss_curve(run, k=25):
    p = os.path.join(run, "loss.csv")
    if not os.path.exists(p):
        return []
    rows = []
    for line in open(p).read().splitlines()[1:]:
        try:
            s, l = line.split(",")
            rows.append((int(s), float(l)))
        except ValueError:  # a line being written
            break
    out = []
    for i in range(0, len(rows), k):
        blk = rows[i:i + k]
        out.append((blk[-1][0], sum(r[1] for r in blk) / len(blk)))
    return out


def midpoint_loss(cfg, series, seed=None):
    """Halfway between scratch's first and last 25-step mean loss for a seed (default the first; None without a
    scratch curve)."""
    base = dict(series).get("scratch-s%d" % (cfg["finetune"]["seeds"][0] if seed is None else seed))
    return (base[0][1] + base[-1][1]) / 2 if base else None


def steps_below(curve, level):
    """The first step whose 25-step mean loss is below level, or 'never'."""
    if level is None:
        return "–"
    for step, loss in curve:
        if loss < level:
            return str(step)
    return "never"


def write_report(cfg, plan, R, out, report, meta):
    L = []
    L.append("# VAPT transfer to d2e's MuJoCo tasks (%s scale)" % cfg["name"])
    L.append("")
    L.append("Generated by `bench/vapt/experiment.py` — do not edit by hand; rerun it (cached steps are reused, "
             "`--report-only` rewrites this file from what is done).")
    L.append("")
    L.append("The checks behind the policies (issue 26): [vapt-oracle.md](vapt-oracle.md) (with the task's state in "
             "proprio one policy solves the suite) and [vapt-image.md](vapt-image.md) (what the camera path needed).")
    if cfg.get("note"):
        L.append("")
        L.append(cfg["note"])
    L.append("")
    L.append("| command | commit | started | finished | wall | load average start → end |")
    L.append("|---|---|---|---|---|---|")
    for m in sorted(meta.get("invocations", []), key=lambda m: m["started"]):
        L.append("| `%s` | %s | %s | %s | %.1f min | %s → %s |" % (m["cmd"], m["commit"], m["started"], m["finished"],
                                                                  m["wall_s"] / 60, m["load_start"], m["load_end"]))
    for n in meta.get("notes", []):  # what the table cannot say (invocations that stopped; entries written by hand)
        L.append("")
        L.append(n)
    L.append("")
    ft, ev = cfg["finetune"], cfg["eval"]
    L.append("| | |")
    L.append("|---|---|")
    L.append("| machine | %s |" % X.machine())
    L.append("| demos | `owl sim demos --all -n %d --seed %d --size %d%s` (scripted experts, successful episodes) |"
             % (cfg["demos"]["episodes"], cfg["demos"]["seed"], cfg["demos"]["size"],
                (" --oracle-goal --oracle-object" if cfg["demos"].get("oracle") else "") +
                (" --second-view" if cfg["demos"].get("second_view") else "")))
    extra = "".join(", %s %s" % (k.replace("_", " "), ft[k]) for k in ("schedule", "warmup", "event_weight",
                                                                         "aux_oracle") if ft.get(k) is not None)
    if ft.get("aux_input"):
        extra += ", `--aux-input`"
    if ft.get("motion"):
        extra += ", `--motion`"
    if ft.get("backbone_lr") is not None:
        extra += ", backbone lr %s" % ", ".join("%s %g" % (st, backbone_lr(ft, st)) for st in cfg["starts"]
                                               if backbone_lr(ft, st) is not None)
    if ft.get("backbone"):
        extra += "; scratch's backbone `%s` (the vapt starts take their IDM's: the same network)" % ft["backbone"]
    same = "the same for every start" + (" but the backbone lr" if isinstance(ft.get("backbone_lr"), dict) else "")
    L.append("| fine-tuning | `owl sim train` %d steps, batch %d, lr %g, chunk %d%s, seeds %s; %s |"
             % (ft["steps"], ft["batch"], ft["lr"], ft["chunk"], extra, ft["seeds"], same))
    L.append("| evaluation | `owl sim eval -k %d --seed %d`: %d seeded episodes per task, the same for every start |"
             % (ev["episodes"], ev["seed"], ev["episodes"]))
    p = cfg["pretrain"]
    if plan.corpus:
        L.append("| vapt backbone | `%s` (`bench/idm/gidm_corpus.sh %s` with `CONFIG=%s`; trained on `%s`) |"
                 % (plan.idm_run, plan.corpus, p.get("config"), plan.fsl[0]))
    else:
        L.append("| vapt backbone | `%s` (IDM experiment `%s`) |" % (plan.idm_run, plan.idm_exp))
    if "vapt-pl" in cfg["starts"]:
        la = ("%d epochs" % p["stage_a_epochs"]) if p.get("stage_a_epochs") else ("%d steps" % p["stage_a_steps"])
        lb = ("%d epochs" % p["stage_b_epochs"]) if p.get("stage_b_epochs") else ("%d steps" % p["stage_b_steps"])
        src = ("of `%s` (games the vapt IDM never saw)" % p["pl_corpus"] if plan.corpus
               else "of the IDM experiment's unseen games")
        L.append("| vapt-pl | Stage A: %d videos %s (first %g s each), labeled by the vapt IDM (`owl idm label "
                 "--mode %s`), `owl idm train` %s from scratch%s; Stage B: %s on the vapt IDM's FSL training data "
                 "from Stage A (`--init`) |"
                 % (len(plan.pl_videos), src, p["pl_seconds"], p["pl_mode"], la,
                    " with the vapt IDM's recipe" if p.get("config") else "", lb))
        counts = pl_counts(out)
        if counts:
            L.append("| pseudo-labels | what the IDM predicted on those videos (`owl data events`): %s%s |" % (
                counts, " — **no input events: Stage A saw only screens**"
                if re.search(r"\(0 keyboard, 0 mouse/raw", counts) else ""))
    L.append("")
    # success table
    tasks, rows = [], {}
    for name in plan.runs:
        j = X.load_json(os.path.join(out, "eval", name + ".json"))
        if not j:
            continue
        rows[name] = {t["task"]: t for t in j["tasks"]}
        for t in j["tasks"]:
            if t["task"] not in tasks:
                tasks.append(t["task"])
    L.append("## Success rate (%), 95 % Wilson interval")
    L.append("")
    if not rows:
        L.append("No evaluation has finished yet.")
    else:
        L.append("| start | " + " | ".join(tasks) + " | overall |")
        L.append("|---|" + "---|" * (len(tasks) + 1))
        for name in plan.runs:
            if name not in rows:
                L.append("| %s | " % name + " | ".join("–" for _ in tasks) + " | – |")
                continue
            cells, K, N = [], 0, 0
            for t in tasks:
                r = rows[name].get(t)
                if not r:
                    cells.append("–")
                    continue
                k, n = r["successes"], r["episodes"]
                K, N = K + k, N + n
                lo, hi = wilson(k, n)
                cells.append("%.0f (%.0f–%.0f)" % (100.0 * k / n, 100 * lo, 100 * hi))
            lo, hi = wilson(K, N)
            L.append("| %s | %s | %.1f (%.0f–%.0f) |" % (name, " | ".join(cells), 100.0 * K / max(N, 1), 100 * lo,
                                                       100 * hi))
    seeds = complete_seeds(cfg, rows) if rows else []
    if len(seeds) > 1:
        L.append("")
        L.append("Per start, over seeds %s (every start evaluated on the same episodes):" % seeds)
        L.append("")
        L.append("| start | " + " | ".join(tasks) + " | overall |")
        L.append("|---|" + "---|" * (len(tasks) + 1))
        for st in cfg["starts"]:
            cells = []
            for t in tasks:
                k, n = start_totals(cfg, rows, seeds, t)[st]
                lo, hi = wilson(k, n)
                cells.append("%.0f (%.0f–%.0f)" % (100.0 * k / max(n, 1), 100 * lo, 100 * hi))
            k, n = start_totals(cfg, rows, seeds)[st]
            lo, hi = wilson(k, n)
            L.append("| %s | %s | %.1f (%.0f–%.0f) |" % (st, " | ".join(cells), 100.0 * k / max(n, 1), 100 * lo,
                                                       100 * hi))
        L.append("")
    # loss curves
    blk = curve_block(cfg)
    series = [(name, loss_curve(os.path.join(out, "policy", name), blk)) for name in plan.runs
              if os.path.exists(os.path.join(out, "policy", name, "policy.pt"))]  # finished runs only
    series = [(n, s) for n, s in series if s]
    if series:
        rel = os.path.splitext(os.path.basename(report))[0]
        svg = os.path.join(os.path.dirname(report), rel, "finetune_loss.svg")
        X.svg_lines(svg, "fine-tuning L1 loss (mean per %d steps)" % blk, series, "step", "L1")
        L.append("## Fine-tuning loss")
        L.append("")
        L.append("![fine-tuning loss](%s/finetune_loss.svg)" % rel)
        L.append("")
        mid = midpoint_loss(cfg, series)
        L.append("| start | first %d steps (mean) | last %d steps (mean) | first step below %s |"
                 % (blk, blk, "%.4f (halfway down scratch's curve)" % mid if mid is not None else "the midpoint"))
        L.append("|---|---|---|---|")
        for n, s in series:
            L.append("| %s | %.4f | %.4f | %s |" % (n, s[0][1], s[-1][1], steps_below(s, mid)))
        L.append("")
    # steps and their wall time
    L.append("## Steps")
    L.append("")
    L.append("| step | wall | command |")
    L.append("|---|---|---|")
    for f in sorted(glob.glob(os.path.join(out, "done", "*.json"))):
        m = X.load_json(f)
        wall = ("reused: `%s`" % m["reused"]) if m.get("reused") else "%.0f s" % m["wall_s"]
        L.append("| %s | %s | `%s` |" % (m["key"], wall, m["cmd"].replace(out, "OUT")))
    L.append("")
    vids = sorted(glob.glob(os.path.join(out, "videos", "*", "*.mp4")))
    if vids:
        L.append("Rollout videos (the policy camera, first episode of each task per start): %d files under `%s`."
                 % (len(vids), os.path.join(out, "videos")))
        L.append("")
    L.append("## The paper's claim, here")
    L.append("")
    L.append(claim(cfg, plan, rows, series))
    os.makedirs(os.path.dirname(os.path.abspath(report)), exist_ok=True)
    with open(report, "w") as f:
        f.write("\n".join(L) + "\n")


def complete_seeds(cfg, rows):
    """The fine-tuning seeds evaluated for every start: the comparison uses only those."""
    return [sd for sd in cfg["finetune"]["seeds"] if all("%s-s%d" % (st, sd) in rows for st in cfg["starts"])]


def start_totals(cfg, rows, seeds, task=None):
    """start -> (successes, episodes) over the given seeds (and one task, or all)."""
    out = {}
    for st in cfg["starts"]:
        K = N = 0
        for sd in seeds:
            for t in rows["%s-s%d" % (st, sd)].values():
                if task is None or t["task"] == task:
                    K, N = K + t["successes"], N + t["episodes"]
        out[st] = (K, N)
    return out


def claim(cfg, plan, rows, series):
    seeds = complete_seeds(cfg, rows)
    if "scratch" not in cfg["starts"] or len(cfg["starts"]) < 2 or not seeds:
        return "Not enough finished runs to compare yet."
    tot = start_totals(cfg, rows, seeds)
    kb, nb = tot["scratch"]
    blo, bhi = wilson(kb, nb)
    parts = []
    for st in cfg["starts"]:
        if st == "scratch":
            continue
        k, n = tot[st]
        lo, hi = wilson(k, n)
        verdict = ("above scratch with non-overlapping intervals" if lo > bhi else
                   "below scratch with non-overlapping intervals" if hi < blo else
                   "not distinguishable from scratch (the 95 % intervals overlap)")
        parts.append("%s: %d/%d successes (%.1f %%) against scratch's %d/%d (%.1f %%), %s."
                     % (st, k, n, 100.0 * k / max(n, 1), kb, nb, 100.0 * kb / max(nb, 1), verdict))
    tasks = [t["task"] for t in next(iter(rows.values())).values()]
    never = [t for t in tasks if all(start_totals(cfg, rows, seeds, t)[st][0] == 0 for st in cfg["starts"])]
    if never:
        ft = cfg["finetune"]
        parts.append("No start succeeded in any episode of %s: at this fine-tuning budget (%d steps of batch %d) none "
                     "of the policies masters %s, so the comparison rests on the other task(s)."
                     % (", ".join(never), ft["steps"], ft["batch"], "them" if len(never) > 1 else "it"))
    losses = dict(series)
    for sd in seeds:
        base = losses.get("scratch-s%d" % sd)
        if not base:
            continue
        mid = midpoint_loss(cfg, series, sd)
        for st in cfg["starts"]:
            c = losses.get("%s-s%d" % (st, sd))
            if st == "scratch" or not c:
                continue
            parts.append("Seed %d, %s: fine-tuning loss %.3f → %.3f (scratch %.3f → %.3f); below %.3f, halfway down "
                         "scratch's curve, from step %s (scratch %s)."
                         % (sd, st, c[0][1], c[-1][1], base[0][1], base[-1][1], mid, steps_below(c, mid),
                            steps_below(base, mid)))
    return ("The paper reports that VAPT starts beat training from scratch on LIBERO and CANVAS (96.6 % and 83.3 %) "
            "and skip the baseline's early plateau. Here, at this machine's scale, over fine-tuning seed(s) " +
            ", ".join(str(x) for x in seeds) + ": " + " ".join(parts) +
            " The backbone is a small IDM pretrained with this machine's CPU budget on minutes to an hour of "
            "scripted gameplay, not InternVL3-1B on 335 h; read the comparison with that in mind.")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--config", default=os.path.join(HERE, "experiment.json"))
    ap.add_argument("--smoke", action="store_true", help="bench/vapt/experiment-smoke.json (a few minutes)")
    ap.add_argument("--idm-experiment", default=None, help="bench/idm/experiment.py's run directory "
                    "(default build/experiments/full)")
    ap.add_argument("--corpus", default=None, help="bench/idm/gidm_corpus.sh's output folder: its run is the vapt "
                    "backbone and its fsl-train Stage B's data (instead of --idm-experiment)")
    ap.add_argument("--pl-corpus", default=None, help="with --corpus: an owl corpus record folder whose videos "
                    "are Stage A's unlabeled gameplay")
    ap.add_argument("--only", default=None, help="NAME[,NAME]: fine-tune and evaluate only these policy runs "
                    "(e.g. scratch-s2); the report covers every run that is done")
    ap.add_argument("--out", default=None, help="run directory (default build/experiments/vapt-NAME)")
    ap.add_argument("--build", default=os.path.join(ROOT, "build"))
    ap.add_argument("--report", default=None)
    ap.add_argument("--plan", action="store_true", help="print the plan and its estimated time, run nothing")
    ap.add_argument("--report-only", action="store_true")
    a = ap.parse_args()
    cfg_path = os.path.join(HERE, "experiment-smoke.json") if a.smoke else a.config
    cfg = X.merge(DEFAULTS, X.load_json(cfg_path) or {})
    if a.corpus:
        cfg["pretrain"]["corpus"] = a.corpus
    if a.pl_corpus:
        cfg["pretrain"]["pl_corpus"] = a.pl_corpus
    only = set(a.only.split(",")) if a.only else None
    out = os.path.abspath(a.out or os.path.join(a.build, "experiments", "vapt-" + cfg["name"]))
    report = os.path.abspath(a.report or os.path.join(ROOT, cfg["report"]))
    idm_exp = os.path.abspath(a.idm_experiment or os.path.join(a.build, "experiments", "full"))
    plan0 = Plan(cfg, None) if cfg["pretrain"].get("corpus") else None
    names = list(policy_runs(cfg))
    if only and not only <= set(names):
        raise SystemExit("--only %s: no such run (the runs: %s)" % (",".join(sorted(only - set(names))),
                                                                    ", ".join(names)))
    if plan0:
        idm_exp = None
    elif not os.path.exists(os.path.join(idm_exp, "split.json")):
        print("note: %s has no split.json (run bench/idm/experiment.py first); only the scratch start can run"
              % idm_exp)
        if any(s != "scratch" for s in cfg["starts"]) and not a.plan:
            raise SystemExit("the vapt starts need the IDM experiment's outputs")
    plan = plan0 or Plan(cfg, idm_exp if os.path.exists(os.path.join(idm_exp, "split.json")) else None)
    est = plan.estimate()
    print("plan (%s): %d policy runs (%s x seeds %s), %d x %d fine-tuning steps, %d eval episodes; vapt backbone %s; "
          "estimated %.0f min (demos %.0f, pretraining %.0f, fine-tuning %.0f, eval %.0f)"
          % (cfg["name"], len(plan.runs), ", ".join(cfg["starts"]), cfg["finetune"]["seeds"], len(plan.runs),
             cfg["finetune"]["steps"], len(plan.runs) * 5 * cfg["eval"]["episodes"], plan.idm_run,
             est["total_s"] / 60, est["demos_s"] / 60, est["pretrain_s"] / 60, est["finetune_s"] / 60,
             est["eval_s"] / 60))
    print("run directory %s, report %s" % (out, report), flush=True)
    if a.plan:
        return
    owl = os.path.join(a.build, "apps", "owl", "owl")
    R = X.Runner(out, owl)
    meta_path = os.path.join(out, "meta.json")
    t0, started, load0, commit = time.time(), X.now_utc(), X.loadavg(), X.git_commit()  # the code that runs
    if not a.report_only:
        run_all(cfg, plan, R, out, only)
        with open(os.path.join(out, "shared.lock"), "w") as lock:  # other invocations append to meta.json too
            fcntl.flock(lock, fcntl.LOCK_EX)
            meta = X.load_json(meta_path) or {"invocations": []}
            meta["invocations"].append({"cmd": "bench/vapt/experiment.py " + " ".join(sys.argv[1:]),
                                        "commit": commit, "started": started, "finished": X.now_utc(),
                                        "wall_s": time.time() - t0, "load_start": load0, "load_end": X.loadavg()})
            with open(meta_path + ".tmp", "w") as f:
                json.dump(meta, f, indent=1)
            os.replace(meta_path + ".tmp", meta_path)
    meta = X.load_json(meta_path) or {"invocations": []}
    write_report(cfg, plan, R, out, report, meta)
    print("report: %s" % report)


if __name__ == "__main__":
    main()
