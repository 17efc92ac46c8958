#!/bin/bash
# owl idm label in fp32 against bf16 (--precision), as a user runs it: the whole command in a fresh process,
# default threads and environment, ROUNDS interleaved rounds (the order alternates), best wall time reported.
# Inputs: a trained run and a folder of recordings with their videos (e.g. OUT/eval/gt of gidm_corpus.sh or
# the pan scene's test episodes); each recording's video alone is labeled (fast mode) and scored by owl idm eval
# against the recording, and the bf16 labels are also scored against the fp32 ones.
#   bench/idm/label_precision.sh RUN GT_DIR [OUT=build/bench-label-precision] [ROUNDS=2]
set -euo pipefail
RUN=${1:?usage: label_precision.sh RUN GT_DIR [OUT] [ROUNDS]}
GT=${2:?usage: label_precision.sh RUN GT_DIR [OUT] [ROUNDS]}
root=$(cd "$(dirname "$0")/../.." && pwd)
OUT=${3:-$root/build/bench-label-precision}
ROUNDS=${4:-2}
OWL=$root/build/apps/owl/owl
PY=${PY:-python3}
[ -x "$OWL" ] || { echo "label_precision.sh: $OWL missing (run scripts/setup.sh)" >&2; exit 1; }
mapfile -t recs < <(cd "$GT" && find . -name '*.mcap' | sort)
((${#recs[@]} >= 1)) || { echo "label_precision.sh: no .mcap under $GT" >&2; exit 1; }
echo "commit $(git -C "$root" rev-parse --short HEAD), $(nproc) cores, load $(cut -d' ' -f1-3 /proc/loadavg)," \
  "$(date -u +%FT%TZ); $RUN on ${#recs[@]} recordings of $GT"
rm -rf "$OUT"
for r in $(seq 1 "$ROUNDS"); do
  if [ $((r % 2)) -eq 1 ]; then order="fp32 bf16"; else order="bf16 fp32"; fi
  for p in $order; do
    t0=$(date +%s.%N)
    for rec in "${recs[@]}"; do
      mkdir -p "$OUT/$p-$r/$(dirname "$rec")"
      mkv=$(ls "$GT/${rec%.mcap}"*.mkv | head -1)
      "$OWL" idm label "$mkv" --model "$RUN" --precision "$p" -o "$OUT/$p-$r/${rec#./}" -q 2>/dev/null
    done
    t1=$(date +%s.%N)
    echo "$t0 $t1" > "$OUT/$p-$r.wall"
  done
done
for p in fp32 bf16; do "$OWL" idm eval "$GT" "$OUT/$p-1" --json "$OUT/$p.json" >/dev/null; done
"$OWL" idm eval "$OUT/fp32-1" "$OUT/bf16-1" --json "$OUT/bf16-vs-fp32.json" >/dev/null
$PY - "$OUT" "$ROUNDS" "$GT" "${recs[@]}" <<'EOF'
import json, sys
out, rounds, gt, recs = sys.argv[1], int(sys.argv[2]), sys.argv[3], sys.argv[4:]
best = {}
for p in ("fp32", "bf16"):
    best[p] = min(float(b) - float(a) for a, b in (open(f"{out}/{p}-{r}.wall").read().split() for r in range(1, rounds + 1)))
def get(j, *ks):
    for k in ks:
        if not isinstance(j, dict) or j.get(k) is None: return None
        j = j[k]
    return j
f = lambda v: "-" if v is None else f"{v:.3f}"
print(f"wall (best of {rounds}): fp32 {best['fp32']:.1f} s, bf16 {best['bf16']:.1f} s, fp32 / bf16 {best['fp32'] / best['bf16']:.2f}")
for name in ("fp32", "bf16", "bf16-vs-fp32"):
    j = get(json.load(open(f"{out}/{name}.json")), "all", "pooled")  # every recording's bins together
    label = {"fp32": "fp32 vs recording", "bf16": "bf16 vs recording", "bf16-vs-fp32": "bf16 vs fp32 labels"}[name]
    print(f"{label:20s} Pearson x {f(get(j, 'mouse_move', 'pearson_x'))} y {f(get(j, 'mouse_move', 'pearson_y'))}, "
          f"keyboard {f(get(j, 'keyboard', 'key_accuracy'))}, acts {f(get(j, 'extra', 'acts_when_player_acted'))} / "
          f"idle {f(get(j, 'extra', 'acts_when_player_idle'))}")
EOF
