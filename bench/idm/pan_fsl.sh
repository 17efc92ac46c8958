#!/usr/bin/env bash
# The small pan dataset the IDM speed benches share (bench/idm/precision.sh, bench/idm/allocator.sh): six 30 s
# synthetic pan recordings (seed 7) packed into 1024-token sequences of 16 image tokens, in OUT/fsl. Kept when
# OUT/fsl/meta.json exists.
#   bench/idm/pan_fsl.sh OWL OUT
set -euo pipefail
OWL="$1" OUT="$2"
mkdir -p "$OUT"
if [ ! -f "$OUT/fsl/meta.json" ]; then
  rm -rf "$OUT/pan" "$OUT/ev" "$OUT/fsl"
  "$OWL" data synth --kind pan -o "$OUT/pan" --episodes 6 --seconds 30 --size 128 --seed 7 >/dev/null
  "$OWL" data events "$OUT/pan" -o "$OUT/ev" >/dev/null 2>&1
  "$OWL" data fsl "$OUT/ev" -o "$OUT/fsl" --seq-len 1024 --image-tokens 16 >/dev/null 2>&1
fi
