#!/usr/bin/env bash
# owl idm train in fp32 against bf16 (--precision), as a user runs it: the whole command in a fresh process, default
# threads and environment, on synthetic pan recordings (owl data synth --kind pan: six 30 s episodes of varied
# motion and keys), ROUNDS interleaved rounds (the order of the two alternates), best of the rounds reported.
# Prints per precision the best wall time, the best median step time (steps 6..STEPS), the ratio fp32 / bf16, and
# how far apart the two loss curves are (largest relative difference over all steps of the first round).
#   bench/idm/precision.sh [OUT=build/bench-precision] [ROUNDS=2] [STEPS=30]
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
OUT="${1:-$root/build/bench-precision}"
ROUNDS="${2:-2}"
STEPS="${3:-30}"
OWL="$root/build/apps/owl/owl"
[ -x "$OWL" ] || { echo "precision.sh: $OWL missing (run scripts/setup.sh)" >&2; exit 1; }
"$root/bench/idm/pan_fsl.sh" "$OWL" "$OUT"
echo "commit $(git -C "$root" rev-parse --short HEAD), $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs), load $(cut -d' ' -f1-3 /proc/loadavg)"
for r in $(seq 1 "$ROUNDS"); do
  if [ $((r % 2)) -eq 1 ]; then order="fp32 bf16"; else order="bf16 fp32"; fi
  for p in $order; do
    run="$OUT/run-$p-$r"
    rm -rf "$run"
    t0=$(date +%s.%N)
    "$OWL" idm train "$OUT/fsl" -o "$run" --preset tiny --steps "$STEPS" --micro-batch 1 --precision "$p" --no-progress
    t1=$(date +%s.%N)
    echo "$t0 $t1" > "$run/wall.txt"
  done
done
python3 - "$OUT" "$ROUNDS" <<'EOF'
import json, statistics, sys
out, rounds = sys.argv[1], int(sys.argv[2])
def load(p, r):
    rows = [json.loads(l) for l in open(f"{out}/run-{p}-{r}/metrics.jsonl")]
    rows = [x for x in rows if "split" not in x]
    t0, t1 = map(float, open(f"{out}/run-{p}-{r}/wall.txt").read().split())
    return rows, t1 - t0
best = {}
for p in ("fp32", "bf16"):
    walls, steps = [], []
    for r in range(1, rounds + 1):
        rows, wall = load(p, r)
        walls.append(wall)
        steps.append(statistics.median(x["step_time_s"] for x in rows[5:]))
    best[p] = (min(walls), min(steps))
    print(f"{p}: wall {min(walls):.1f} s (rounds: {', '.join(f'{w:.1f}' for w in walls)}), "
          f"median step {min(steps):.3f} s (rounds: {', '.join(f'{s:.3f}' for s in steps)})")
print(f"fp32 / bf16: wall {best['fp32'][0] / best['bf16'][0]:.2f}x, step {best['fp32'][1] / best['bf16'][1]:.2f}x")
a, _ = load("fp32", 1)
b, _ = load("bf16", 1)
diff = max(abs(x["loss"] - y["loss"]) / x["loss"] for x, y in zip(a, b))
print(f"loss curves (round 1, {len(a)} steps): largest relative difference {100 * diff:.2f} %, "
      f"last step fp32 {a[-1]['loss']:.4f} bf16 {b[-1]['loss']:.4f}")
EOF
