#!/usr/bin/env bash
# Training step time with the allocator `owl idm train` uses (util/allocator.hpp: freed blocks stay in the heap)
# against glibc's defaults (each large block its own mmap, page-faulted in again every step), by micro-batch:
# idm_train_bench (the `tiny` step: forward, loss, backward, AdamW) in fresh processes, ROUNDS interleaved rounds,
# best step of each process, best over rounds. Prints seconds per step, tokens/s and the ratio per micro-batch.
#   bench/idm/allocator.sh [ROUNDS=3] [STEPS=4] [THREADS=2]
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
B="$root/build/bench/idm/idm_train_bench"
[ -x "$B" ] || { echo "allocator.sh: $B missing (run scripts/setup.sh)" >&2; exit 1; }
ROUNDS="${1:-3}" STEPS="${2:-4}" THREADS="${3:-2}"
echo "commit $(git -C "$root" rev-parse --short HEAD), $(nproc) cores, load $(cut -d' ' -f1-3 /proc/loadavg), $(date -u +%FT%TZ)"
declare -A best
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
