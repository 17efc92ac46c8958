#!/bin/bash
# The IDM's non-learned baselines on a recorded corpus (issue 16, item 5; docs/idm.md "Baselines"):
# for each mouse-look game of the manifest, `owl idm baseline motion --fit` on its train episodes,
# then noop and motion predictions of its test episodes scored with `owl idm eval`. A game with no
# test episode holds out its last train episode (said in the output). Prints one row per test episode
# and predictor with `owl idm eval`'s mouse metrics, and the fitted parameters per game.
#   bench/idm/baselines.sh CORPUS OUT [BUILD_DIR]
# KINDS (default: mouse_look) selects the manifest's episode kinds; HOLDOUT=first holds out the first
# train episode instead of the last (the other direction of a two-episode game); MOTION_OPTS are passed to
# `owl idm baseline motion` (e.g. "--crop 0.8").
set -euo pipefail
CORPUS=${1:?usage: baselines.sh CORPUS OUT [BUILD_DIR]}
OUT=${2:?usage: baselines.sh CORPUS OUT [BUILD_DIR]}
BUILD=${3:-build}
OWL=$BUILD/apps/owl/owl
KINDS=${KINDS:-mouse_look}
read -r -a MOTION <<<"${MOTION_OPTS:-}"
mkdir -p "$OUT"
echo "machine: $(nproc) cores, load $(cut -d' ' -f1-3 /proc/loadavg); commit $(git -C "$(dirname "$0")" rev-parse --short HEAD); $(date -u +%FT%TZ)"
t0=$(date +%s)
# game train... | test... per line, from the manifest
python3 - "$CORPUS/manifest.json" "$KINDS" "${HOLDOUT:-last}" >"$OUT/plan.txt" <<'EOF'
import json, sys
m = json.load(open(sys.argv[1])); kinds = sys.argv[2].split(); first = sys.argv[3] == "first"
games = {}
for e in m["episodes"]:
    if e.get("status", "ok") != "ok" or e.get("kind") not in kinds: continue
    games.setdefault(e["game"], {"train": [], "test": []})[e["split"]].append(e["files"]["mcap"])
for g, s in sorted(games.items()):
    note = ""
    if not s["test"] and len(s["train"]) >= 2:
        s["test"] = [s["train"].pop(0 if first else -1)]; note = "held-out-train"
    if s["train"] and s["test"]:
        print(g, note or "-", ",".join(s["train"]), ",".join(s["test"]))
EOF
printf '%-10s %-7s %-22s %9s %9s %9s %9s %7s\n' game pred episode pearson_x pearson_y scale_x scale_y samples
while read -r game note train test; do
  [ "$note" = "-" ] || echo "# $game: no test episode in the manifest; its ${HOLDOUT:-last} train episode is held out"
  IFS=, read -r -a tr <<<"$train"
  IFS=, read -r -a te <<<"$test"
  fit=()
  for f in "${tr[@]}"; do fit+=(--fit "$CORPUS/$f"); done
  gt=()
  for f in "${te[@]}"; do gt+=("$CORPUS/$f"); done
  "$OWL" idm baseline motion "${gt[@]}" -o "$OUT/$game/motion" "${fit[@]}" --save-params "$OUT/$game/params.json" \
    "${MOTION[@]}" -q 2>&1 | grep '^fit on' | sed "s/^/# $game: /"
  "$OWL" idm baseline noop "${gt[@]}" -o "$OUT/$game/noop" -q >/dev/null 2>&1
  for g in "${gt[@]}"; do
    name=$(basename "$g")
    for pred in noop motion; do
      "$OWL" idm eval "$g" "$OUT/$game/$pred/$name" --json >"$OUT/$game/$pred/${name%.mcap}.eval.json"
      python3 - "$OUT/$game/$pred/${name%.mcap}.eval.json" "$game" "$pred" "${name%.mcap}" <<'EOF'
import json, sys
m = json.load(open(sys.argv[1]))["mouse_move"]
f = lambda v: "null" if v is None else f"{v:.3f}"
print(f"{sys.argv[2]:<10} {sys.argv[3]:<7} {sys.argv[4]:<22} {f(m['pearson_x']):>9} {f(m['pearson_y']):>9} "
      f"{f(m['scale_ratio_x']):>9} {f(m['scale_ratio_y']):>9} {m['sample_count']:>7}")
EOF
    done
  done
done <"$OUT/plan.txt"
echo "wall: $(($(date +%s) - t0)) s"
