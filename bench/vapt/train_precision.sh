#!/usr/bin/env bash
# owl sim train in fp32 against bf16 (--precision), as a user runs it: the whole command in a fresh process,
# default threads and environment, the default `tiny` backbone and batch, on reach demos (owl sim demos reach),
# ROUNDS interleaved rounds (the order alternates), best wall time reported with each run's L1 summary line.
#   bench/vapt/train_precision.sh [OUT=build/bench-sim-precision] [ROUNDS=2] [STEPS=50]
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
OUT="${1:-$root/build/bench-sim-precision}"
ROUNDS="${2:-2}"
STEPS="${3:-50}"
OWL="$root/build/apps/owl/owl"
[ -x "$OWL" ] || { echo "train_precision.sh: $OWL missing (run scripts/setup.sh)" >&2; exit 1; }
rm -rf "$OUT"
mkdir -p "$OUT"
"$OWL" sim demos reach -n 10 --seed 0 -q -o "$OUT/demos" >/dev/null
echo "commit $(git -C "$root" rev-parse --short HEAD), $(nproc) cores, load $(cut -d' ' -f1-3 /proc/loadavg)," \
  "$(date -u +%FT%TZ); owl sim train reach demos, $STEPS steps"
declare -A best
for r in $(seq 1 "$ROUNDS"); do
  if [ $((r % 2)) -eq 1 ]; then order="fp32 bf16"; else order="bf16 fp32"; fi
  for p in $order; do
    t0=$(date +%s.%N)
    line=$("$OWL" sim train "$OUT/demos" -o "$OUT/run-$p-$r" --steps "$STEPS" --precision "$p" 2>&1 | tail -1)
    t1=$(date +%s.%N)
    w=$(python3 -c "print(f'{$t1 - $t0:.1f}')")
    echo "  round $r $p: $w s; ${line#*: }"
    if [ -z "${best[$p]:-}" ] || python3 -c "import sys; sys.exit(0 if $w < ${best[$p]} else 1)"; then best[$p]=$w; fi
  done
done
python3 -c "print(f'best of $ROUNDS: fp32 ${best[fp32]} s, bf16 ${best[bf16]} s, fp32 / bf16 {${best[fp32]} / ${best[bf16]}:.2f}')"
