#!/usr/bin/env python3
"""idm.experiment_smoke (slow): bench/idm/experiment.py at its smoke scale, end to end on real games under Xvfb
(2 games, 1 short episode each, a few training steps), then the checks that matter: the report has every section and
table with numbers from real `owl idm eval` scores, the SVG plots parse, the split is written, and a second run
reuses every cached step (resumable) and only rewrites the report. Then bench/vapt/experiment.py --smoke on that IDM
experiment (issue 17's comparison at a few steps): its success table and loss plot; and the same in its --corpus mode
(issue 26: the IDM, its FSL data and the unlabeled videos named directly, the Stage A/B recipe from a config file,
two invocations with --only sharing one run folder).

  experiment_smoke.py SOURCE_DIR BUILD_DIR
"""
import json
import os
import re
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET


def fail(msg):
    print("FAIL: " + msg)
    sys.exit(1)


def main():
    src, build = sys.argv[1], sys.argv[2]
    out = os.path.join(build, "test-output", "idm_experiment_smoke")
    shutil.rmtree(out, ignore_errors=True)
    report = os.path.join(out, "report", "idm.md")
    cmd = [sys.executable, os.path.join(src, "bench", "idm", "experiment.py"), "--smoke", "--out", out, "--build",
           build, "--report", report]
    r = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, universal_newlines=True)
    print(r.stdout[-6000:])
    if r.returncode != 0:
        fail("experiment.py --smoke exited %d" % r.returncode)
    text = open(report).read()
    for h in ("## Split", "## (a) τ ablation", "## (b) Generalist vs specialists", "## (c) Unseen games",
              "## (d) Baselines", "## (e) Scale", "## Mouse traces", "## The paper's claims", "**Claim 1",
              "**Claim 2", "**Claim 3 (supertux", "| commit |", "| machine |"):
        if h not in text:
            fail("report lacks %r" % h)
    # the tau table has one row per tau with real losses; the per-game rows name the training game
    for tau in ("0", "100"):
        if not re.search(r"^\| %s \| .*\| [0-9]+\.[0-9]{3} \|" % tau, text, re.M):
            fail("no tau=%s row with a loss in the tau table" % tau)
    if not re.search(r"^\| freedoom \| ", text, re.M):
        fail("no freedoom row")
    for cond in ("specialist", "G-IDM zero-shot", "G-IDM few-shot", "G-IDM fine-tuned"):
        if "supertux (keyboard) / %s |" % cond not in text:
            fail("unseen table lacks the %s row" % cond)
    # every scored condition has owl idm eval's JSON; the keyboard accuracy is a number (keys were pressed)
    for cond, ep in (("gen-t100-s3", "freedoom-000"), ("gen-t0-s3", "freedoom-000"), ("spec-freedoom-s3",
                     "freedoom-000"), ("gen-t100-s3", "supertux-000"), ("fewshot-supertux", "supertux-000"),
                     ("ft-supertux-s2", "supertux-000"), ("spec-supertux-s3", "supertux-000")):
        p = os.path.join(out, "evals", cond, ep + ".json")
        if not os.path.exists(p):
            fail("missing score " + p)
        j = json.load(open(p))
        if "mouse_move" not in j or "keyboard" not in j:
            fail("bad eval JSON " + p)
    ft = json.load(open(os.path.join(out, "runs", "ft-supertux-s2", "config.json")))
    if "init" not in ft or "gen-t100-s3" not in ft["init"]["weights"]:
        fail("the fine-tuned run does not start from the generalist: %s" % ft.get("init"))
    split = json.load(open(os.path.join(out, "split.json")))
    if split["unseen"] != ["supertux"] or "freedoom" not in split["games"]:
        fail("split.json: %s" % split)
    figs = os.path.join(out, "report", "idm")
    for f in ("tau.svg", "tau-loss.svg", "loss-tau.svg", "loss-specialists.svg", "scale.svg", "trace-freedoom.svg",
              "trace-supertux.svg"):
        p = os.path.join(figs, f)
        if not os.path.exists(p):
            fail("missing plot " + p)
        ET.parse(p)  # well-formed SVG
        if f.startswith("loss") and "<polyline" not in open(p).read():
            fail("loss plot without a curve: " + p)
        if "](idm/%s)" % f not in text:
            fail("report does not show " + f)
    # resumable: a second run reuses every step (no owl command runs except the report's reads)
    r2 = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, universal_newlines=True)
    if r2.returncode != 0:
        fail("second run exited %d:\n%s" % (r2.returncode, r2.stdout[-3000:]))
    reran = [l for l in r2.stdout.splitlines() if l.startswith("+ owl")]
    if reran:
        fail("the second run repeated cached steps: %s" % reran[:3])
    vapt(src, build, out)
    vapt_corpus(src, build, out)
    print("ok")


def vapt(src, build, idm_out):
    """bench/vapt/experiment.py --smoke on this IDM experiment: sim demos, the pseudo-labeled Stage A/B IDM, three
    policies fine-tuned from scratch / the generalist / the pseudo-label IDM, evaluated; the report's table."""
    out = os.path.join(build, "test-output", "vapt_experiment_smoke")
    shutil.rmtree(out, ignore_errors=True)
    report = os.path.join(out, "report", "vapt.md")
    cmd = [sys.executable, os.path.join(src, "bench", "vapt", "experiment.py"), "--smoke", "--idm-experiment",
           idm_out, "--out", out, "--build", build, "--report", report]
    r = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, universal_newlines=True)
    print(r.stdout[-4000:])
    if r.returncode != 0:
        fail("vapt experiment.py --smoke exited %d" % r.returncode)
    text = open(report).read()
    for start in ("scratch-s0", "vapt-s0", "vapt-pl-s0"):
        if not re.search(r"^\| %s \| [0-9]+ \(" % re.escape(start), text, re.M):
            fail("the success table has no row for %s" % start)
        cfg = json.load(open(os.path.join(out, "policy", start, "config.json")))
        want = {"scratch-s0": "scratch", "vapt-s0": "idm", "vapt-pl-s0": "idm"}[start]
        if cfg["init_kind"] != want:
            fail("%s started from %s, not %s" % (start, cfg["init_kind"], want))
    if "gen-t100-s3" not in json.load(open(os.path.join(out, "policy", "vapt-s0", "config.json")))["init"]:
        fail("the vapt policy does not start from the generalist")
    ET.parse(os.path.join(out, "report", "vapt", "finetune_loss.svg"))
    if "## The paper's claim, here" not in text:
        fail("the report lacks the claim paragraph")


def vapt_corpus(src, build, idm_out):
    """experiment.py --corpus: a bench/idm/gidm_corpus.sh-shaped folder (run, fsl-train) made of the IDM experiment's
    generalist and its freedoom FSL; supertux's recordings are the unlabeled videos. Two --only invocations."""
    base = os.path.join(build, "test-output", "vapt_experiment_corpus")
    shutil.rmtree(base, ignore_errors=True)
    corpus = os.path.join(base, "gidm")
    os.makedirs(corpus)
    os.symlink(os.path.join(idm_out, "runs", "gen-t100-s3"), os.path.join(corpus, "run"))
    os.symlink(os.path.join(idm_out, "data", "fsl", "freedoom-train-t100"), os.path.join(corpus, "fsl-train"))
    pl = os.path.join(base, "unlabeled")
    man = json.load(open(os.path.join(idm_out, "corpus", "manifest.json")))
    man["episodes"] = [e for e in man["episodes"] if e.get("game") == "supertux"]
    os.makedirs(pl)
    for e in man["episodes"]:
        d = os.path.dirname(e["files"]["mkv"])
        os.symlink(os.path.join(idm_out, "corpus", d), os.path.join(pl, d))
    json.dump(man, open(os.path.join(pl, "manifest.json"), "w"))
    recipe = os.path.join(base, "idm-config.json")
    json.dump({"preset": "tiny", "model": {"name": "tiny-smoke"}, "train": {"history_dropout": 1.0}}, open(recipe, "w"))
    cfg = json.load(open(os.path.join(src, "bench", "vapt", "experiment-smoke.json")))
    cfg["pretrain"].update({"config": recipe, "stage_a_epochs": 1, "grad_accum": 2})
    cfg["finetune"].update({"event_weight": 3, "schedule": "cosine", "warmup": 2, "backbone": "tiny", "aux_oracle": 1,
                            "aux_input": True, "motion": True, "backbone_lr": {"vapt": 1e-5, "vapt-pl": 2e-5}})
    cfg["demos"]["oracle"] = True
    cfg["demos"]["second_view"] = True
    cfg_path = os.path.join(base, "experiment.json")
    json.dump(cfg, open(cfg_path, "w"))
    out = os.path.join(base, "out")
    report = os.path.join(base, "report", "vapt.md")
    cmd = [sys.executable, os.path.join(src, "bench", "vapt", "experiment.py"), "--config", cfg_path, "--corpus",
           corpus, "--pl-corpus", pl, "--out", out, "--build", build, "--report", report]
    bad = subprocess.run(cmd + ["--only", "scratch-s9"], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                         universal_newlines=True)
    if bad.returncode == 0 or "no such run" not in bad.stdout:
        fail("--only with an unknown run: rc %d, %s" % (bad.returncode, bad.stdout[-500:]))
    for only in ("scratch-s0", "vapt-s0,vapt-pl-s0"):
        r = subprocess.run(cmd + ["--only", only], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                           universal_newlines=True)
        print(r.stdout[-3000:])
        if r.returncode != 0:
            fail("experiment.py --corpus --only %s exited %d" % (only, r.returncode))
    text = open(report).read()
    for start in ("scratch-s0", "vapt-s0", "vapt-pl-s0"):
        if not re.search(r"^\| %s \| [0-9]+ \(" % re.escape(start), text, re.M):
            fail("--corpus: the success table has no row for %s" % start)
    if "## The paper's claim, here" not in text:
        fail("--corpus: the report lacks the claim paragraph")
    if not re.search(r"^\| vapt-pl \| Stage A: 1 videos of `%s`" % re.escape(pl), text, re.M):
        fail("--corpus: the report does not name the unlabeled videos' folder")
    demos_cmd = json.load(open(os.path.join(out, "done", "demos.json")))["cmd"]
    if "--oracle-goal --oracle-object" not in demos_cmd or "--second-view" not in demos_cmd:
        fail("--corpus: demos.oracle / demos.second_view did not reach owl sim demos: %s" % demos_cmd)
    vapt_cfg = json.load(open(os.path.join(out, "policy", "vapt-pl-s0", "config.json")))
    if (vapt_cfg["oracle_goal"] or vapt_cfg["aux_oracle"] != 1 or not vapt_cfg.get("aux_input") or not vapt_cfg["motion"]
            or vapt_cfg["model"]["views"] != 2):
        fail("--corpus: the policy's config: oracle_goal %s, aux_oracle %s, aux_input %s, motion %s, views %s"
             % (vapt_cfg["oracle_goal"], vapt_cfg["aux_oracle"], vapt_cfg.get("aux_input"), vapt_cfg["motion"],
                vapt_cfg["model"].get("views")))
    if not vapt_cfg["init"].startswith(os.path.join(out, "idm", "pl-b")):
        fail("--corpus: vapt-pl starts from %s" % vapt_cfg["init"])
    a_cmd = json.load(open(os.path.join(out, "done", "pl-a.json")))["cmd"]
    if recipe not in a_cmd or "--epochs 1" not in a_cmd or "--grad-accum 2" not in a_cmd:
        fail("--corpus: Stage A did not use the recipe: %s" % a_cmd)
    t_cmd = json.load(open(os.path.join(out, "done", "train-scratch-s0.json")))["cmd"]
    for want in ("--backbone tiny", "--event-weight 3", "--schedule cosine", "--warmup 2", "--aux-oracle 1",
                 "--motion"):
        if want not in t_cmd:
            fail("--corpus: scratch's training lacks %s: %s" % (want, t_cmd))
    v_cmd = json.load(open(os.path.join(out, "done", "train-vapt-s0.json")))["cmd"]
    if "--backbone " in v_cmd:
        fail("--corpus: the vapt start was given scratch's backbone instead of its IDM's")
    # finetune.backbone_lr as a map: only the starts it names get --backbone-lr, each its own
    if "--backbone-lr" in t_cmd or "--backbone-lr 1e-05" not in v_cmd or vapt_cfg["backbone_lr"] != 2e-5:
        fail("--corpus: backbone_lr {vapt: 1e-5, vapt-pl: 2e-5} gave scratch %s, vapt %s, vapt-pl's config %s"
             % (t_cmd, v_cmd, vapt_cfg["backbone_lr"]))
    if "backbone lr vapt 1e-05, vapt-pl 2e-05" not in text or "the same for every start but the backbone lr" not in text:
        fail("--corpus: the report does not state the per-start backbone lr")
    # A run another invocation holds (its lock) is left to that one.
    import fcntl
    with open(os.path.join(out, "policy", "vapt-s0.lock"), "w") as held:
        fcntl.flock(held, fcntl.LOCK_EX)
        r = subprocess.run(cmd + ["--only", "vapt-s0"], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                           universal_newlines=True)
    if r.returncode != 0 or "vapt-s0: another invocation is on it; skipped" not in r.stdout:
        fail("a held run was not skipped (rc %d):\n%s" % (r.returncode, r.stdout[-1500:]))
    # Outputs made elsewhere by the same commands (linked in by hand) are adopted, never rerun over.
    out2 = os.path.join(base, "out2")
    os.makedirs(os.path.join(out2, "policy"))
    os.symlink(os.path.join(out, "demos"), os.path.join(out2, "demos"))
    os.symlink(os.path.join(out, "policy", "scratch-s0"), os.path.join(out2, "policy", "scratch-s0"))
    stamp = os.path.getmtime(os.path.join(out, "demos", "dataset.json"))
    cmd2 = [c if c != out else out2 for c in cmd]
    r = subprocess.run(cmd2 + ["--only", "scratch-s0", "--report", os.path.join(base, "report2", "vapt.md")],
                       stdout=subprocess.PIPE, stderr=subprocess.STDOUT, universal_newlines=True)
    if r.returncode != 0 or re.search(r"^\+ owl sim (demos|train) ", r.stdout, re.M):
        fail("linked outputs were not adopted (rc %d):\n%s" % (r.returncode, r.stdout[-2000:]))
    if os.path.getmtime(os.path.join(out, "demos", "dataset.json")) != stamp:
        fail("the linked demos were written over")
    if "reused: `%s`" % os.path.realpath(os.path.join(out, "policy", "scratch-s0", "policy.pt")) not in open(
            os.path.join(base, "report2", "vapt.md")).read():
        fail("the report does not say which run was reused")
    b_cmd = json.load(open(os.path.join(out, "done", "pl-b.json")))["cmd"]
    b_recipe = os.path.join(out, "idm", "stage-b-config.json")
    if b_recipe not in b_cmd or "--init " + os.path.join(out, "idm", "pl-a") not in b_cmd:
        fail("--corpus: Stage B did not start from Stage A with the recipe: %s" % b_cmd)
    if json.load(open(b_recipe)) != {"train": {"history_dropout": 1.0}}:
        fail("--corpus: Stage B's recipe is not the training options alone: %s" % open(b_recipe).read())


if __name__ == "__main__":
    main()
