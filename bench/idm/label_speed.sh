#!/bin/bash
# Labeling speed of owl idm label, end to end (a fresh process per run, fast mode, the model's default window),
# as real-time factors (seconds of video per second of wall time), best of ROUNDS interleaved rounds.
#   bench/idm/label_speed.sh MODEL VIDEO... [-- BUILD_DIR]
# Variants per round, each over all VIDEOs:
#   default          owl idm label (for a blind model: its ten <pad> deltas in one call)
#   sequential       the same with --sequential-deltas (one call per delta token)
#   base             OLD_OWL=PATH: another build's owl (e.g. of an earlier commit) with the default flags
# Environment: ROUNDS (2), SECONDS_EACH (30: --max-duration), DELTAS (greedy: --mouse-deltas), THREADS (2).
# The labels of default and sequential are compared (they must be the same) and so are those of base when given.
set -euo pipefail
root=$(cd "$(dirname "$0")/../.." && pwd)
args=() BUILD=$root/build
while [ $# -gt 0 ]; do
  if [ "$1" = -- ]; then BUILD=${2:?BUILD_DIR after --}; shift 2; else args+=("$1"); shift; fi
done
[ ${#args[@]} -ge 2 ] || { sed -n 2,11p "$0" >&2; exit 2; }
MODEL=${args[0]}
videos=("${args[@]:1}")
OWL=$BUILD/apps/owl/owl
[ -x "$OWL" ] || { echo "label_speed.sh: $OWL missing (run scripts/setup.sh)" >&2; exit 1; }
ROUNDS=${ROUNDS:-2} SECONDS_EACH=${SECONDS_EACH:-30} DELTAS=${DELTAS:-greedy} THREADS=${THREADS:-2}
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
variants=(default sequential)
[ -n "${OLD_OWL:-}" ] && variants+=(base)
echo "commit $(git -C "$root" rev-parse --short HEAD 2>/dev/null || echo '?'), $(nproc) cores, load" \
  "$(cut -d' ' -f1-3 /proc/loadavg), $(date -u +%FT%TZ); model $MODEL; ${#videos[@]} videos x ${SECONDS_EACH} s," \
  "--mouse-deltas $DELTAS, --threads $THREADS, best of $ROUNDS rounds"
declare -A best
for r in $(seq "$ROUNDS"); do
  for v in "${variants[@]}"; do
    bin=$OWL flags=()
    [ "$v" = sequential ] && flags=(--sequential-deltas)
    [ "$v" = base ] && bin=$OLD_OWL
    t0=$(date +%s.%N)
    i=0
    for vid in "${videos[@]}"; do
      "$bin" idm label "$vid" --model "$MODEL" -o "$out/$v/$i.mcap" -q --overwrite --threads "$THREADS" \
        --max-duration "$SECONDS_EACH" --mouse-deltas "$DELTAS" "${flags[@]}" >/dev/null
      i=$((i + 1))
    done
    t=$(python3 -c "import time; print(time.time() - $t0)")
    echo "round $r $v: $t s"
    if [ -z "${best[$v]:-}" ] || python3 -c "import sys; sys.exit(not ($t < ${best[$v]}))"; then best[$v]=$t; fi
  done
done
media=$(python3 -c "print(${#videos[@]} * $SECONDS_EACH)")
for v in "${variants[@]}"; do
  python3 -c "print(f'$v: best {${best[$v]}:.1f} s for $media s of video, {$media / ${best[$v]}:.2f}x real time')"
done
python3 -c "print(f'sequential / default wall: {${best[sequential]} / ${best[default]}:.2f}')"
[ -n "${OLD_OWL:-}" ] && python3 -c "print(f'base / default wall: {${best[base]} / ${best[default]}:.2f}')"
for v in "${variants[@]:1}"; do
  for j in $(seq 0 $((${#videos[@]} - 1))); do
    if ! cmp -s <("$OWL" mcap cat "$out/default/$j.mcap" --topics mouse/raw keyboard --no-pretty) \
      <("$OWL" mcap cat "$out/$v/$j.mcap" --topics mouse/raw keyboard --no-pretty); then
      echo "labels differ: default and $v, ${videos[$j]}"
    fi
  done
done
echo "labels compared: ${variants[*]}"
