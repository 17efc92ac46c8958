#!/usr/bin/env python3
"""idm.recipe_report: bench/idm/recipe_report.py on two real runs laid out as bench/idm/gidm_corpus.sh lays them
out (OUT/run, OUT/eval/model-mean.json, OUT/eval/motion.json), made here at a toy scale from the synthetic pan
scene: owl data synth / events / fsl, two 4-step owl idm train runs that differ in the learning rate, their labels
of a held-out clip, owl idm eval, the motion baseline. The report must name the difference it read from the
configs, carry each run's last validation loss and each run's pooled held-out Pearson as owl idm eval wrote them,
draw both runs' curves, and fail with the missing file's name when a run lacks its metrics.

  recipe_report_test.py SOURCE_DIR BUILD_DIR
"""
import json
import os
import shutil
import subprocess
import sys

src, build = sys.argv[1], sys.argv[2]
owl = os.path.join(build, "apps", "owl", "owl")
tmp = os.path.join(build, "test-output", "recipe-report")
shutil.rmtree(tmp, ignore_errors=True)
os.makedirs(tmp)


def fail(msg):
    print("FAIL: " + msg)
    sys.exit(1)


def run(*args, ok=True):
    r = subprocess.run([str(a) for a in args], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                       universal_newlines=True)
    if ok and r.returncode != 0:
        fail("%s exited %d:\n%s%s" % (" ".join(map(str, args)), r.returncode, r.stdout[-2000:], r.stderr[-2000:]))
    return r


pan, ev = os.path.join(tmp, "pan"), os.path.join(tmp, "ev")
run(owl, "data", "synth", "--kind", "pan", "-o", pan, "--episodes", 3, "--seconds", 4, "--size", 64, "--seed", 1)
run(owl, "data", "events", pan, "-o", ev, "--test-fraction", 0.34, "--seed", 1)
for split in ("train", "test"):
    run(owl, "data", "fsl", ev, "-o", os.path.join(tmp, "fsl-" + split), "--seq-len", 256, "--image-tokens", 16,
        "--split", split)
test_eps = [json.loads(l)["path"][:-5] for l in open(os.path.join(ev, "episodes.jsonl"))
            if json.loads(l).get("split") == "test"]
if not test_eps:
    fail("no held-out episode")
ep = test_eps[0]
train_ep = [json.loads(l)["path"][:-5] for l in open(os.path.join(ev, "episodes.jsonl"))
            if json.loads(l).get("split") == "train"][0]
runs = os.path.join(tmp, "runs")
gt = os.path.join(runs, "gt", "pan")
os.makedirs(gt)
run(owl, "mcap", "trim", os.path.join(pan, ep + ".mcap"), os.path.join(gt, ep + ".mcap"), "--video-start", 0,
    "--video-end", 1)
mkv = [os.path.join(gt, f) for f in os.listdir(gt) if f.endswith(".mkv")][0]
for name, lr in (("rA", "1e-3"), ("rB", "5e-4")):
    out = os.path.join(runs, name)
    run(owl, "idm", "train", os.path.join(tmp, "fsl-train"), "--val", os.path.join(tmp, "fsl-test"), "-o",
        os.path.join(out, "run"), "--preset", "tiny", "--steps", 4, "--micro-batch", 1, "--lr", lr, "--eval-every", 2,
        "--val-sequences", 2, "--threads", 1, "--no-progress")
    for who in ("model-mean", "motion"):
        os.makedirs(os.path.join(out, "eval", who, "pan"))
    run(owl, "idm", "label", mkv, "--model", os.path.join(out, "run"), "-o",
        os.path.join(out, "eval", "model-mean", "pan", ep + ".mcap"), "-q", "--mouse-deltas", "mean", "--threads", 1)
    run(owl, "idm", "baseline", "motion", mkv, "--fit", os.path.join(pan, train_ep + ".mcap"), "-o",
        os.path.join(out, "eval", "motion", "pan", ep + ".mcap"))
    for who in ("model-mean", "motion"):
        run(owl, "idm", "eval", os.path.join(runs, "gt"), os.path.join(out, "eval", who), "--json",
            os.path.join(out, "eval", who + ".json"))

manifest = {"report": "unused.md", "runs": {"rA": {"cmd": "toy run A"}, "rB": {"cmd": "toy run B"}},
            "ablations": [{"axis": "learning rate", "runs": ["rA", "rB"], "games": ["pan"], "why": "a toy"}],
            "not_measured": "everything else", "reading": "none"}
mpath = os.path.join(tmp, "recipe.json")
json.dump(manifest, open(mpath, "w"))
report = os.path.join(tmp, "out", "idm-recipe.md")
script = os.path.join(src, "bench", "idm", "recipe_report.py")
r = run(sys.executable, script, "--manifest", mpath, "--runs", runs, "--out", report)
text = open(report).read()
if "`train.lr` 0.001 → 0.0005" not in text:
    fail("the report does not name the learning-rate difference read from the configs:\n" + text)
for name in ("rA", "rB"):
    last_val = [json.loads(l) for l in open(os.path.join(runs, name, "run", "metrics.jsonl"))
                if json.loads(l).get("split") == "val"][-1]
    if "| %s | %.3f |" % (name, last_val["loss"]) not in text:
        fail("%s's last validation loss %.3f is not in the report" % (name, last_val["loss"]))
    pooled = json.load(open(os.path.join(runs, name, "eval", "model-mean.json")))["games"]["pan"]["pooled"]
    px = pooled["mouse_move"]["pearson_x"]
    cell = "–" if px is None else "%.3f" % px
    if "| pan | %s (model-mean) | %s |" % (name, cell) not in text:
        fail("%s's pooled held-out Pearson x (%s) is not in the report" % (name, cell))
if "| pan | motion baseline |" not in text:
    fail("no motion baseline row")
svg = open(os.path.join(tmp, "out", "idm-recipe", "ablation-1.svg")).read()
if "rA" not in svg or "rB" not in svg or svg.count("<circle") < 4:
    fail("the ablation's curve does not show both runs' validation points")
if "rB against rA on pan" not in r.stdout:
    fail("the summary line is not printed:\n" + r.stdout)

os.remove(os.path.join(runs, "rB", "run", "metrics.jsonl"))
r = run(sys.executable, script, "--manifest", mpath, "--runs", runs, "--out", report, ok=False)
if r.returncode != 1 or "rB/run/metrics.jsonl: missing" not in r.stderr:
    fail("a run without metrics.jsonl: rc %d, stderr %r" % (r.returncode, r.stderr))
print("ok")
