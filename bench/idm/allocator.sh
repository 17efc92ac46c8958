#!/usr/bin/env bash
# Training step time with the allocator `owl idm train` uses (util/allocator.hpp: freed blocks stay in the heap)
# against glibc's defaults (each large block its own mmap, page-faulted in again every step), by micro-batch:
# idm_train_bench (the `tiny` step: forward, loss, backward, AdamW) in fresh processes, ROUNDS interleaved rounds,
# best step of each process, best over rounds. Prints seconds per step, tokens/s and the ratio per micro-batch.
# Then the same comparison as a user meets it: the whole `owl idm train` command (fresh process, default threads)
# on synthetic pan recordings (six 30 s episodes of varied motion and keys, 1024-token sequences), at micro-batch 1
# and 2, with the kept heap and with glibc's defaults (MALLOC_ARENA_MAX set to glibc's own default, 8 per core, which
# makes owl keep glibc's behaviour; MALLOC_TOP_PAD_ and the thresholds would not do: setting them turns off glibc's
# dynamic mmap threshold), ROUNDS interleaved rounds, the best median step time (steps 6..) of each.
#   bench/idm/allocator.sh [ROUNDS=3] [STEPS=4] [THREADS=2] [PARTS="bench train"] [TRAIN_STEPS=20]
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
B="$root/build/bench/idm/idm_train_bench"
[ -x "$B" ] || { echo "allocator.sh: $B missing (run scripts/setup.sh)" >&2; exit 1; }
ROUNDS="${1:-3}" STEPS="${2:-4}" THREADS="${3:-2}" PARTS="${4:-bench train}" TRAIN_STEPS="${5:-20}"
OWL="$root/build/apps/owl/owl"
echo "commit $(git -C "$root" rev-parse --short HEAD), $(nproc) cores, load $(cut -d' ' -f1-3 /proc/loadavg), $(date -u +%FT%TZ)"
declare -A best
if [[ " $PARTS " == *" bench "* ]]; then
configs=("1 1024" "2 1024" "4 256")
for r in $(seq "$ROUNDS"); do
  for c in "${configs[@]}"; do
    set -- $c
    for m in batch glibc; do
      flag=""; [ "$m" = glibc ] && flag="--glibc-malloc"
      s=$("$B" --preset tiny --batch "$1" --seq "$2" --steps "$STEPS" --threads "$THREADS" $flag |
        python3 -c 'import json,sys; print(json.loads(sys.stdin.read())["step_s_best"])')
      k="$1x$2 $m"
      if [ -z "${best[$k]:-}" ] || python3 -c "import sys; sys.exit(0 if $s < ${best[$k]} else 1)"; then best[$k]=$s; fi
    done
  done
done
printf "%-10s %12s %12s %12s %12s %8s\n" "batch" "batch s/step" "glibc s/step" "batch tok/s" "glibc tok/s" "ratio"
for c in "${configs[@]}"; do
  set -- $c
  a=${best["$1x$2 batch"]} g=${best["$1x$2 glibc"]}
  python3 -c "b,l,a,g=$1,$2,$a,$g; print(f'{b}x{l:<8} {a:12.3f} {g:12.3f} {b*l/a:12.0f} {b*l/g:12.0f} {g/a:8.2f}')"
done
fi

if [[ " $PARTS " == *" train "* ]]; then
  OUT="$root/build/bench-allocator"
  "$root/bench/idm/pan_fsl.sh" "$OWL" "$OUT"
  for r in $(seq "$ROUNDS"); do
    for mb in 1 2; do
      for m in kept glibc; do
        rm -rf "$OUT/run-$mb-$m-$r"
        if [ "$m" = glibc ]; then env MALLOC_ARENA_MAX=$((8 * $(nproc))) "$OWL" idm train "$OUT/fsl" -o "$OUT/run-$mb-$m-$r" \
            --preset tiny --steps "$TRAIN_STEPS" --micro-batch "$mb" --no-progress
        else "$OWL" idm train "$OUT/fsl" -o "$OUT/run-$mb-$m-$r" --preset tiny --steps "$TRAIN_STEPS" \
            --micro-batch "$mb" --no-progress; fi
      done
    done
  done
  python3 - "$OUT" "$ROUNDS" <<'PY'
import json, statistics, sys
out, rounds = sys.argv[1], int(sys.argv[2])
def med(mb, m, r):
    rows = [json.loads(l) for l in open(f"{out}/run-{mb}-{m}-{r}/metrics.jsonl")]
    return statistics.median(x["step_time_s"] for x in rows if "split" not in x and x["step"] > 5)
print("owl idm train, whole command: best median s/step over rounds")
print(f"{'micro-batch':<12} {'kept heap':>10} {'glibc':>10} {'kept tok/s':>11} {'glibc tok/s':>12} {'ratio':>6}")
for mb in (1, 2):
    k = min(med(mb, "kept", r) for r in range(1, rounds + 1))
    g = min(med(mb, "glibc", r) for r in range(1, rounds + 1))
    print(f"{mb} x 1024     {k:10.3f} {g:10.3f} {mb*1024/k:11.0f} {mb*1024/g:12.0f} {g/k:6.2f}")
PY
fi
