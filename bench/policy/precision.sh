#!/usr/bin/env bash
# Issue 26 item 4: the policy in the evaluation loop in fp32 and in bf16 (owl sim train --precision; owl sim eval
# acts in the run's precision): chunk latency and control steps/s per task from build/bench/policy/policy_bench,
# for two 1-step runs of the same backbone (weights do not change the cost), ROUNDS interleaved rounds each, and
# the 20 Hz the tasks run at.
#   bench/policy/precision.sh [OUT=build/bench-policy-precision] [BACKBONE=tiny] [EPISODES=3] [ROUNDS=2]
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
OUT="${1:-$root/build/bench-policy-precision}"
BACKBONE="${2:-tiny}"
EPISODES="${3:-3}"
ROUNDS="${4:-2}"
OWL="$root/build/apps/owl/owl"
BENCH="$root/build/bench/policy/policy_bench"
for b in "$OWL" "$BENCH"; do [ -x "$b" ] || { echo "precision.sh: $b missing (build first)" >&2; exit 1; }; done
rm -rf "$OUT"
mkdir -p "$OUT"
"$OWL" sim demos --all -n 2 --seed 0 -q -o "$OUT/demos" >/dev/null
for p in fp32 bf16; do
  "$OWL" sim train "$OUT/demos" -o "$OUT/run-$p" --backbone "$BACKBONE" --steps 1 --precision "$p" >/dev/null 2>&1
done
echo "commit $(git -C "$root" rev-parse --short HEAD), $(nproc) cores, load $(cut -d' ' -f1-3 /proc/loadavg)," \
  "$(date -u +%FT%TZ); backbone $BACKBONE; the tasks run at 20 Hz (50 ms a step)"
for r in $(seq 1 "$ROUNDS"); do
  if [ $((r % 2)) -eq 1 ]; then order="fp32 bf16"; else order="bf16 fp32"; fi
  for p in $order; do
    echo "== round $r, $p"
    "$BENCH" --policy "$OUT/run-$p" --episodes "$EPISODES" --rounds 1 | tail -n +2
  done
done
