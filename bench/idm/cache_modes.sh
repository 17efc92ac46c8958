#!/bin/bash
# The cache modes of `owl idm label` compared on a model that acts (issue 11: does `--mode fast` change the labels
# and the metrics against `exact`?). A micro IDM memorizes one recorded clip (owl idm train on that clip alone, many
# steps): it then predicts actions on that clip, which the undertrained corpus models do not. The clip's video is
# labeled in each mode and scored against the clip's own recording by `owl idm eval`. The model is overfit on
# purpose: the comparison is about the inference loop's KV-cache handling (exact = the tokens of recomputing the
# window each step, as the reference does), not about generalization.
#   bench/idm/cache_modes.sh OUT [BUILD_DIR]
# REC (a corpus episode's .mcap; default the default corpus's freedoom-000 under CORPUS=/work/data/corpus-default),
# CLIP_SECONDS of it (20), STEPS (400), WINDOW tokens (512: small, so that the window is full after a few seconds and
# the modes differ), MODES (exact fast chunked).
set -euo pipefail
OUT=${1:?usage: cache_modes.sh OUT [BUILD_DIR]}
BUILD=${2:-build}
OWL=$BUILD/apps/owl/owl
CORPUS=${CORPUS:-/work/data/corpus-default}
REC=${REC:-$CORPUS/freedoom-000/freedoom-000.mcap}
SECONDS_CLIP=${CLIP_SECONDS:-20}
STEPS=${STEPS:-400}
WINDOW=${WINDOW:-512}
MODES=${MODES:-exact fast chunked}
[ -f "$REC" ] || { echo "cache_modes.sh: $REC not found (REC=recording.mcap)" >&2; exit 2; }
mkdir -p "$OUT"
say() { echo "+ $*"; }
echo "machine: $(nproc) cores, load $(cut -d' ' -f1-3 /proc/loadavg); commit $(git -C "$(dirname "$0")" rev-parse --short HEAD); $(date -u +%FT%TZ)"
rm -rf "$OUT/clip.mcap" "$OUT/ev" "$OUT/fsl" "$OUT/run" "$OUT/labels" "$OUT/evals"
say owl mcap trim "$REC" "$OUT/clip.mcap" --video-start 0 --video-end "$SECONDS_CLIP"
"$OWL" mcap trim "$REC" "$OUT/clip.mcap" --video-start 0 --video-end "$SECONDS_CLIP" > /dev/null
say owl data events "$OUT/clip.mcap" -o "$OUT/ev" --intervals all
"$OWL" data events "$OUT/clip.mcap" -o "$OUT/ev" --intervals all | tail -1
say owl data fsl "$OUT/ev" -o "$OUT/fsl" --image-tokens 4 --seq-len 256
"$OWL" data fsl "$OUT/ev" -o "$OUT/fsl" --image-tokens 4 --seq-len 256 | tail -1
cat > "$OUT/micro.json" <<'JSON'
{"preset": "tiny", "model": {"name": "micro", "vision": {"image_size": 32, "patch_size": 8, "hidden": 64, "layers": 1,
 "heads": 2, "mlp": 128}, "lm": {"hidden": 128, "layers": 2, "heads": 4, "kv_heads": 2, "ffn": 256}},
 "train": {"lr": 0.003, "warmup_steps": 10}}
JSON
t0=$(date +%s)
say owl idm train "$OUT/fsl" -o "$OUT/run" --config "$OUT/micro.json" --steps "$STEPS" --micro-batch 4
"$OWL" idm train "$OUT/fsl" -o "$OUT/run" --config "$OUT/micro.json" --steps "$STEPS" --micro-batch 4 --no-progress | tail -1
echo "training: $(( $(date +%s) - t0 )) s"
printf "%-8s %8s %8s %9s %8s %8s %8s %8s %8s\n" mode wall_s rtf actions PX PY SX Kbd Mouse
mkdir -p "$OUT/labels" "$OUT/evals"
for m in $MODES; do
  t=$(date +%s.%N)
  "$OWL" idm label "$OUT/clip.mcap" --model "$OUT/run" -o "$OUT/labels/$m.mcap" --mode "$m" --window "$WINDOW" \
    --overwrite 2> "$OUT/labels/$m.log" > /dev/null
  n=$(grep -o '[0-9]* actions' "$OUT/labels/$m.log" | head -1 | cut -d' ' -f1)
  w=$(python3 -c "import time; print('%.1f' % (time.time() - $t))")
  "$OWL" idm eval "$OUT/clip.mcap" "$OUT/labels/$m.mcap" --json "$OUT/evals/$m.json" > /dev/null
  python3 - "$OUT/evals/$m.json" "$n" "$m" "$w" "$SECONDS_CLIP" <<'PY'
import json, sys
j = json.load(open(sys.argv[1]))
n = int(sys.argv[2] or 0)
def g(*ks):
    v = j
    for k in ks:
        v = v.get(k) if isinstance(v, dict) else None
    return "-" if v is None else ("%.3f" % v if isinstance(v, float) else str(v))
print("%-8s %8s %8.2f %9d %8s %8s %8s %8s %8s" % (sys.argv[3], sys.argv[4], float(sys.argv[5]) / float(sys.argv[4]), n,
      g("mouse_move", "pearson_x"), g("mouse_move", "pearson_y"), g("mouse_move", "scale_ratio_x"),
      g("keyboard", "key_accuracy"), g("mouse_button", "button_accuracy")))
PY
done
echo "labels: $OUT/labels/MODE.mcap, scores: $OUT/evals/MODE.json"
