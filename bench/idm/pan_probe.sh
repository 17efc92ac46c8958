#!/usr/bin/env bash
# The learnability probe of docs/results/idm-pan-probe.md (issue 25 item 1): a `tiny` IDM trained on synthetic pan
# recordings (owl data synth --kind pan: the picture moves exactly with the mouse), then greedy labels of held-out
# episodes' videos scored against their recordings, without and with a few-shot prefix from another held-out episode.
# Prints the validation loss per role at each evaluation and the `owl idm eval` summary of every labeling.
#   bench/idm/pan_probe.sh [OUT=build/pan-probe] [STEPS=1200] [EPISODES=20]
# The full probe (1200 steps, 20 episodes) takes about 45 min of training on this 2-core VM.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
OUT="${1:-$root/build/pan-probe}"
STEPS="${2:-1200}"
EPISODES="${3:-20}"
OWL="$root/build/apps/owl/owl"
[ -x "$OWL" ] || { echo "pan_probe.sh: $OWL missing (run scripts/setup.sh)" >&2; exit 1; }
mkdir -p "$OUT"
echo "commit $(git -C "$root" rev-parse --short HEAD), $(nproc) cores, load $(cut -d' ' -f1-3 /proc/loadavg), $(date -u +%FT%TZ)"
rm -rf "$OUT/pan" "$OUT/ev" "$OUT/fsl" "$OUT/fsl-test" "$OUT/run" "$OUT/labels"
"$OWL" data synth --kind pan -o "$OUT/pan" --episodes "$EPISODES" --seconds 30 --size 128 --seed 1
"$OWL" data events "$OUT/pan" -o "$OUT/ev" --test-fraction 0.2 --seed 1 2>/dev/null | tail -1
"$OWL" data fsl "$OUT/ev" -o "$OUT/fsl" --seq-len 1024 --image-tokens 16 --split train 2>/dev/null | tail -2 | head -1
"$OWL" data fsl "$OUT/ev" -o "$OUT/fsl-test" --seq-len 1024 --image-tokens 16 --split test 2>/dev/null | tail -2 | head -1
every=$((STEPS / 4 > 0 ? STEPS / 4 : 1))
"$OWL" idm train "$OUT/fsl" --val "$OUT/fsl-test" -o "$OUT/run" --preset tiny --steps "$STEPS" --micro-batch 1 \
  --checkpoint-every "$every" --eval-every "$every" --no-progress
python3 - "$OUT/run/metrics.jsonl" <<'EOF'
import json, sys
print("validation loss per role (nats per target token):")
for line in open(sys.argv[1]):
    j = json.loads(line)
    if j.get("split") == "val":
        roles = ", ".join(f"{k} {v:.3f}" for k, v in j["loss_by_role"].items() if v is not None)
        print(f"  step {j['step']}: loss {j['loss']:.3f}; {roles}")
EOF
mapfile -t test_eps < <(python3 -c "
import json, sys
for l in open('$OUT/ev/episodes.jsonl'):
    j = json.loads(l)
    if j.get('split') == 'test': print(j['path'][:-5])")
[ "${#test_eps[@]}" -ge 2 ] || { echo "pan_probe.sh: fewer than 2 held-out episodes; raise EPISODES" >&2; exit 1; }
a="${test_eps[0]}" b="${test_eps[1]}"
for ep in "$a" "$b"; do
  echo "== $ep: the video alone (10 s)"
  "$OWL" idm label "$OUT/pan/$ep.mkv" --model "$OUT/run" -o "$OUT/labels/$ep.mcap" --max-duration 10 -q
  "$OWL" idm eval "$OUT/pan/$ep.mcap" "$OUT/labels/$ep.mcap"
done
echo "== $a with a 768-token prefix of $b"
"$OWL" idm label "$OUT/pan/$a.mkv" --model "$OUT/run" --prefix "$OUT/pan/$b.mcap" --prefix-tokens 768 \
  -o "$OUT/labels/$a-prefix.mcap" --max-duration 10 -q
"$OWL" idm eval "$OUT/pan/$a.mcap" "$OUT/labels/$a-prefix.mcap"
