#!/usr/bin/env python3
"""idm.experiment_smoke (slow): bench/idm/experiment.py at its smoke scale, end to end on real games under Xvfb
(2 games, 1 short episode each, a few training steps), then the checks that matter: the report has every section and
table with numbers from real `owl idm eval` scores, the SVG plots parse, the split is written, and a second run
reuses every cached step (resumable) and only rewrites the report. Then bench/vapt/experiment.py --smoke on that IDM
experiment (issue 17's comparison at a few steps): its success table and loss plot.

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


if __name__ == "__main__":
    main()
