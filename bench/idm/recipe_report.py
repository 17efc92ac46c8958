#!/usr/bin/env python3
"""The Generalist-IDM recipe's ablations (issue 25 item 5), written from the runs themselves.

Each ablation of the manifest (bench/idm/recipe.json) names bench/idm/gidm_corpus.sh runs that differ in one choice.
For every run this reads OUT/run/config.json (the architecture and training options), OUT/run/metrics.jsonl (the
training steps and times, the validation losses and per-role accuracies), OUT/eval/{model-mean,model,motion}.json
(the held-out labels scored by owl idm eval, pooled per game), OUT/eval/key-odds-GAME.txt (key and act AUC) and
the script's log OUT.log (commit and start time), and writes one report: per ablation, what differs between the
runs (read from their configs, not from the manifest), the validation-loss curves (an SVG) and the held-out
metrics against the motion baseline. Nothing is rerun: the figures are those the runs' own scoring wrote.

  bench/idm/recipe_report.py [--manifest bench/idm/recipe.json] [--runs /work/exp] [--out REPORT]

--runs is the folder holding the run folders (NAME/) and their logs (NAME.log); --out defaults to the manifest's
"report". A run folder that is missing, or lacks config.json, metrics.jsonl or its held-out scoring, is an error
naming the file. Python 3 standard library only.
"""
import argparse
import datetime
import glob
import importlib.util
import json
import os
import re
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
_spec = importlib.util.spec_from_file_location("idm_experiment", os.path.join(ROOT, "bench", "idm", "experiment.py"))
X = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(X)  # svg_lines, machine, git_commit, load_json

LABELS = ("model-mean", "model")  # the labels' rows, the first that exists: mean mouse deltas, else greedy
IGNORED = {"train.action_loss_scale", "train.seed", "model.image_token_id", "model.pad_id", "model.vocab_size",
           "model.lm.max_positions"}  # derived from the data, or the same by construction


class ReportError(Exception):
    pass


def need_json(path):
    j = X.load_json(path)
    if j is None:
        raise ReportError("%s: missing or not JSON" % path)
    return j


def rows_of(path):
    """metrics.jsonl rows by split; a step logged twice (a resumed run repeats the steps after its last
    checkpoint) keeps its last row."""
    by = {}
    try:
        with open(path) as f:
            for n, line in enumerate(f, 1):
                line = line.strip()
                if not line:
                    continue
                try:
                    r = json.loads(line)
                except ValueError:
                    raise ReportError("%s:%d: not a JSON line" % (path, n))
                by.setdefault(r.get("split") or "train", {})[r.get("step")] = r
    except OSError:
        raise ReportError("%s: missing" % path)
    return {k: [v[s] for s in sorted(v, key=lambda s: (s is None, s or 0))] for k, v in by.items()}


def flatten(d, prefix=""):
    out = {}
    for k, v in d.items():
        key = prefix + k
        if isinstance(v, dict):
            out.update(flatten(v, key + "."))
        elif not isinstance(v, list):
            out[key] = v
    return out


def choices(cfg):
    """The recipe choices of a run, flat: architecture, training options, data shape."""
    c = flatten({"model": cfg.get("model", {}), "train": cfg.get("train", {})})
    ds = cfg.get("datasets") or [{}]
    c["data.tau_ms"] = (cfg.get("tau_ns") or 0) / 1e6
    c["data.seq_len"] = ds[0].get("seq_len")
    c["data.train_sequences"] = sum(d.get("sequences", 0) for d in ds)
    c["data.image_size"] = cfg.get("image_size")
    c["data.image_tokens"] = cfg.get("image_tokens")
    c["model.parameters"] = cfg.get("parameters")
    c["train.global_batch"] = cfg.get("global_batch")
    init = cfg.get("init")
    c["train.init"] = ("%s (its step %s)" % (os.path.dirname(init["weights"]), init.get("step"))
                       if isinstance(init, dict) and init.get("weights") else "none")
    return {k: v for k, v in c.items() if k not in IGNORED}


def key_odds(run_dir, root, name, game):
    """(key AUC, act AUC) of a game: from key_odds.py's file OUT/eval/key-odds-GAME.txt, else from the "type odds,
    GAME:" lines gidm_corpus.sh printed into the run's logs (NAME.log, NAME-eval*.log; the newest log wins), else
    (None, None): runs scored before key_odds.py existed."""
    key = act = None

    def scan(lines, prefix):
        nonlocal key, act
        for line in lines:
            if not line.startswith(prefix):
                continue
            m = re.search(r"key AUC ([0-9.]+)", line)
            key = float(m.group(1)) if m else key
            m = re.search(r"act AUC ([0-9.]+)", line)
            act = float(m.group(1)) if m else act

    try:
        with open(os.path.join(run_dir, "eval", "key-odds-%s.txt" % game)) as f:
            scan(f, "all:")
    except OSError:
        logs = [p for p in [os.path.join(root, name + ".log")] +
                sorted(glob.glob(os.path.join(root, name + "-eval*.log"))) if os.path.exists(p)]
        for p in sorted(logs, key=os.path.getmtime):
            with open(p, errors="replace") as f:
                scan(f, "type odds, %s:" % game)
    return key, act


def pooled(j, game):
    p = (((j or {}).get("games") or {}).get(game) or {}).get("pooled")
    if not p:
        return None
    mm, kb, ex = p.get("mouse_move", {}), p.get("keyboard", {}), p.get("extra", {})
    return {"x": mm.get("pearson_x"), "y": mm.get("pearson_y"), "keys": kb.get("key_accuracy"),
            "acted": ex.get("acts_when_player_acted"), "idle": ex.get("acts_when_player_idle"),
            "bins": (p.get("summary") or {}).get("num_bins")}


def episodes(j, game):
    """The held-out episodes a game was scored on, by number (minetest-002.mcap -> 002)."""
    names = (os.path.splitext(os.path.basename(e["name"]))[0] for e in (j or {}).get("episodes", [])
             if e.get("game") == game)
    return sorted(n[len(game) + 1:] if n.startswith(game + "-") else n for n in names)


def load_run(root, name, games):
    d = os.path.join(root, name)
    if not os.path.isdir(d):
        raise ReportError("%s: no such run folder (bench/idm/gidm_corpus.sh %s writes it)" % (d, d))
    cfg = need_json(os.path.join(d, "run", "config.json"))
    rows = rows_of(os.path.join(d, "run", "metrics.jsonl"))
    train, val = rows.get("train", []), rows.get("val", [])
    r = {"name": name, "cfg": cfg, "choices": choices(cfg), "val": val,
         "steps": train[-1]["step"] if train else 0, "epochs": train[-1].get("epoch") if train else 0,
         "step_s": sum(t.get("step_time_s") or 0 for t in train), "last_val": val[-1] if val else {}}
    r["commit"], r["started"] = "?", "?"
    try:
        head = open(os.path.join(root, name + ".log")).readline()
        m = re.match(r"commit (\S+), .*?(\d{4}-\d\d-\d\dT[\d:]+Z)", head)
        if m:
            r["commit"], r["started"] = m.group(1), m.group(2)
    except OSError:
        pass
    ev = os.path.join(d, "eval")
    labels = next((w for w in LABELS if os.path.exists(os.path.join(ev, w + ".json"))), None)
    if labels is None:
        raise ReportError("%s: no held-out scoring (%s.json); rerun gidm_corpus.sh with EVAL_ONLY=1"
                          % (ev, " or ".join(LABELS)))
    r["labels"] = labels
    model, motion = need_json(os.path.join(ev, labels + ".json")), X.load_json(os.path.join(ev, "motion.json"))
    r["games"] = {}
    for g in games:
        m = pooled(model, g)
        if m is None:
            raise ReportError("%s: no pooled result for game %s" % (os.path.join(ev, labels + ".json"), g))
        m["key_auc"], m["act_auc"] = key_odds(d, root, name, g)
        r["games"][g] = {"model": m, "motion": pooled(motion, g), "episodes": episodes(model, g)}
    return r


def f3(v):
    return "–" if v is None else "%.3f" % v


def fsigned(v):
    return "–" if v is None else "%+.3f" % v


def init_run(r):
    """The run folder name a run was started from (train.init's OUT/run/model.safetensors), or None."""
    init = r["cfg"].get("init")
    if not (isinstance(init, dict) and init.get("weights")):
        return None
    return os.path.basename(os.path.dirname(os.path.dirname(init["weights"])))


def val_curve(r, loaded):
    """(epoch, validation loss) points; the epoch of a validation row is its step's share of the run's steps, plus
    the epochs of the run it started from (--init) where that run is in the report too."""
    steps, epochs = r["steps"] or 1, r["epochs"] or 0
    base = init_run(r)
    offset = (loaded[base]["epochs"] or 0) if base in loaded else 0
    return [(offset + v["step"] / steps * epochs, v.get("loss")) for v in r["val"] if v.get("step") is not None]


def differences(runs):
    keys = sorted(set().union(*(r["choices"] for r in runs)))
    out = []
    for k in keys:
        vals = [r["choices"].get(k) for r in runs]
        if any(v != vals[0] for v in vals[1:]):
            out.append((k, vals))
    return out


def write(manifest, root, out_path):
    runs_cfg = manifest.get("runs") or {}
    ablations = manifest.get("ablations") or []
    if not ablations:
        raise ReportError("the manifest lists no ablations")
    loaded = {}
    for a in ablations:
        for n in a["runs"]:
            if n not in runs_cfg:
                raise ReportError("ablation %r names run %s, which the manifest's runs do not list" % (a["axis"], n))
            games = sorted(set(loaded.get(n, {}).get("games", {})) | set(a["games"]))
            loaded[n] = load_run(root, n, games)
    fig_dir = os.path.splitext(out_path)[0]
    fig_rel = os.path.basename(fig_dir)
    now = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")
    L = ["# Generalist-IDM recipe: ablations at this machine's scale", "",
         "Generated by `bench/idm/recipe_report.py` from `bench/idm/recipe.json` — do not edit by hand; rerun it "
         "(it reruns nothing: it reads the runs' own configs, logs and scoring).", "",
         "Written %s at commit %s on %s, from the run folders under `%s`." % (now, X.git_commit(), X.machine(),
                                                                             root), "",
         manifest.get("note", ""), "",
         "How to read it: every run was trained by `bench/idm/gidm_corpus.sh` and scored by its last step, on the "
         "first 30 s of each held-out episode, labeled from video alone (`owl idm label`, fast mode), pooled over "
         "the game's episodes by `owl idm eval` (50 ms bins). The label rows use mean mouse deltas (`model-mean`) "
         "where the run was scored with them. Validation losses compare only runs with the same validation data "
         "(the same τ, sequence length and games); the held-out labels compare across all of them. Key AUC and act "
         "AUC are `bench/idm/key_odds.py`'s: how well the model's own odds find the gaps near a key event and the "
         "gaps where the player acted (0.5 is chance).", "",
         "## Runs", "",
         "| run | model (parameters) | train sequences × tokens | τ | steps (epochs) | sum of step times | started "
         "(commit) | command |", "|---|---|---|---|---|---|---|---|"]
    for n, r in loaded.items():
        c = r["choices"]
        L.append("| %s | %s (%.2f M) | %s × %s | %g ms | %d (%g) | %.0f s | %s (`%s`) | `%s` |" % (
            n, c.get("model.name"), (c.get("model.parameters") or 0) / 1e6, c.get("data.train_sequences"),
            c.get("data.seq_len"), c.get("data.tau_ms"), r["steps"], r["epochs"] or 0, r["step_s"], r["started"],
            r["commit"], runs_cfg[n].get("cmd", "")))
    L += ["", "Step times are summed from each run's metrics.jsonl; several runs shared the two cores with other "
          "jobs, so they compare only roughly (the rounds in idm-corpus.md say which).", ""]
    summary = []
    for i, a in enumerate(ablations, 1):
        rs = [loaded[n] for n in a["runs"]]
        L += ["## %d. %s" % (i, a["axis"]), "", a.get("why", ""), ""]
        diff = differences(rs)
        if diff:
            text = "; ".join("`%s` %s" % (k, " → ".join("absent" if v is None else str(v) for v in vals))
                             for k, vals in diff)
            if any(v is None for _, vals in diff for v in vals):
                text += " (absent: the run's config predates the option; it trained as the option's default does)"
            L.append("What differs (from the runs' config.json): %s." % text)
            if any(k.startswith("data.") for k, _ in diff):
                L += ["", "The runs' data differ, so their validation losses are on different sequences: compare "
                      "the held-out labels."]
        else:
            L.append("The runs' configs are the same (the difference is in how they were scored or trained on).")
        L.append("")
        svg = os.path.join(fig_dir, "ablation-%d.svg" % i)
        X.svg_lines(svg, a["axis"], [(r["name"], val_curve(r, loaded)) for r in rs], "epoch", "validation loss",
                    marker=True)
        L += ["![validation loss](%s/ablation-%d.svg)" % (fig_rel, i), "",
              "| run | val loss | val accuracy: type / key / delta / time | image gain |", "|---|---|---|---|"]
        for r in rs:
            v = r["last_val"]
            acc = v.get("accuracy_by_role") or {}
            L.append("| %s | %s | %s / %s / %s / %s | %s |" % (
                r["name"], f3(v.get("loss")), f3(acc.get("event_type")), f3(acc.get("key")), f3(acc.get("delta")),
                f3(acc.get("timestamp")), f3(v.get("image_gain"))))
        L += ["", "| game | labels | Pearson x | Pearson y | keyboard | acts / acted | acts / idle | key AUC | act AUC "
              "| held-out episodes |", "|---|---|---|---|---|---|---|---|---|---|"]
        for g in a["games"]:
            for r in rs:
                m = r["games"][g]["model"]
                L.append("| %s | %s (%s) | %s | %s | %s | %s | %s | %s | %s | %s |" % (
                    g, r["name"], r["labels"], f3(m["x"]), f3(m["y"]), f3(m["keys"]), f3(m["acted"]),
                    f3(m["idle"]), f3(m["key_auc"]), f3(m["act_auc"]), ", ".join(r["games"][g]["episodes"])))
            mo = rs[0]["games"][g]["motion"]
            if mo:
                L.append("| %s | motion baseline | %s | %s | %s | %s | %s | – | – | the same |" % (
                    g, f3(mo["x"]), f3(mo["y"]), f3(mo["keys"]), f3(mo["acted"]), f3(mo["idle"])))
            if len({tuple(r["games"][g]["episodes"]) for r in rs}) > 1:
                L.append("")
                L.append("**The runs were scored on different %s episodes**: compare with care." % g)
        L.append("")
        base = rs[0]
        for r in rs[1:]:
            for g in a["games"]:
                b, m = base["games"][g]["model"], r["games"][g]["model"]
                d = {k: (None if m[k] is None or b[k] is None else m[k] - b[k]) for k in ("x", "y", "acted", "idle")}
                line = "%s against %s on %s: Pearson x %s, y %s, acts where the player acted %s, where idle %s" % (
                    r["name"], base["name"], g, fsigned(d["x"]), fsigned(d["y"]), fsigned(d["acted"]),
                    fsigned(d["idle"]))
                L.append("- " + line + ".")
                summary.append("**%d. %s**: %s" % (i, a["axis"], line))
        L.append("")
    L += ["## Not measured at corpus scale", "", manifest.get("not_measured", ""), "",
          "## Summary", "", "The held-out changes above, each against the ablation's first run (higher is better "
          "for all but acts where the player was idle). Each arm is one training run (seed 42): run-to-run spread "
          "was not measured, so differences of a few hundredths may not hold.", ""]
    L += ["- " + s + "." for s in summary]
    if manifest.get("reading"):
        L += ["", "## Reading (the manifest's, written from the figures above)", "", manifest["reading"]]
    os.makedirs(os.path.dirname(os.path.abspath(out_path)), exist_ok=True)
    with open(out_path, "w") as f:
        f.write("\n".join(L) + "\n")
    return summary


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0], epilog=__doc__.split("\n", 2)[2],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--manifest", default=os.path.join(ROOT, "bench", "idm", "recipe.json"))
    ap.add_argument("--runs", default="/work/exp", help="the folder holding the run folders and their logs")
    ap.add_argument("--out", help="the report (default: the manifest's \"report\", relative to the repository)")
    a = ap.parse_args()
    try:
        manifest = need_json(a.manifest)
        out = a.out or os.path.join(ROOT, manifest.get("report", "docs/results/idm-recipe.md"))
        summary = write(manifest, a.runs, out)
    except (ReportError, KeyError, TypeError) as e:
        print("recipe_report.py: %s" % (e if isinstance(e, ReportError) else "manifest: bad entry (%r)" % e),
              file=sys.stderr)
        return 1
    for s in summary:
        print(s)
    print("report: %s" % out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
