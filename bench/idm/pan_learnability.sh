#!/usr/bin/env bash
# Issue 25 item 1, the learnability target: a `tiny` IDM (the preset's defaults: frame_pair, action_head, key_head)
# trained from scratch on synthetic pan recordings (owl data synth --kind pan: the picture moves exactly
# with the mouse, each held key lights a block), then greedy labels of every held-out episode's video
# (owl idm label, video only) scored against its recording (owl idm eval). Target: Pearson X and Y >= 0.95,
# keyboard accuracy >= 0.9, within 15 minutes of training on this machine.
#   bench/idm/pan_learnability.sh [OUT=build/pan-learnability] [STEPS=4000] [TAU_MS=50] [EPISODES=40]
#                                 [LABEL_SECONDS=20]
# CONFIG=FILE trains with owl idm train --config FILE instead of --preset tiny (a recipe ablation); THREADS=N
# passes --threads N to training and labeling (two runs side by side).
# Prints the data and training commands' summaries, the validation curve (loss, action-head Pearson, per-role
# accuracy, the acts probe), each held-out episode's scores, and one line
#   learnability: steps S, training T s, Pearson x X y Y, keyboard K, acts A / idle I (N episodes)
# With CHECK=1 it exits 1 when a target is missed: Pearson X and Y >= 0.95, keyboard accuracy >= 0.9 and training
# (the whole owl idm train command, validations included) within 15 min; the slow test idm.pan_learnability runs it
# that way. CHECK_KEYS=0 leaves the keyboard out (a model without the key head: docs/results/idm-pan-probe.md,
# round 4).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
OUT="${1:-$root/build/pan-learnability}"
STEPS="${2:-4000}"
TAU_MS="${3:-50}"
EPISODES="${4:-40}"
LABEL_SECONDS="${5:-20}"
OWL="${OWL:-$root/build/apps/owl/owl}"
PY=/usr/bin/python3
[ -x "$OWL" ] || { echo "pan_learnability.sh: $OWL missing (run scripts/setup.sh)" >&2; exit 1; }
echo "commit $(git -C "$root" rev-parse --short HEAD 2>/dev/null || echo '?'), $(nproc) cores," \
  "load $(cut -d' ' -f1-3 /proc/loadavg), $(date -u +%FT%TZ)"
rm -rf "$OUT"
mkdir -p "$OUT/labels"
"$OWL" data synth --kind pan -o "$OUT/pan" --episodes "$EPISODES" --seconds 30 --size 128 --seed 1 | tail -1
"$OWL" data events "$OUT/pan" -o "$OUT/ev" --test-fraction 0.2 --seed 1 2>/dev/null | tail -1
for split in train test; do
  "$OWL" data fsl "$OUT/ev" -o "$OUT/fsl-$split" --seq-len 256 --image-tokens 16 --tau "$TAU_MS" --split "$split" \
    2>/dev/null | tail -2 | head -1
done
mapfile -t test_eps < <($PY -c "
import json
for l in open('$OUT/ev/episodes.jsonl'):
    j = json.loads(l)
    if j.get('split') == 'test': print(j['path'][:-5])")
((${#test_eps[@]} >= 1)) || { echo "pan_learnability.sh: no held-out episode; raise EPISODES" >&2; exit 1; }
every=$((STEPS / 5 > 0 ? STEPS / 5 : 1))
t0=$(date +%s.%N)
model=(--preset tiny)
[ -n "${CONFIG:-}" ] && model=(--config "$CONFIG")
"$OWL" idm train "$OUT/fsl-train" --val "$OUT/fsl-test" -o "$OUT/run" "${model[@]}" --steps "$STEPS" --micro-batch 4 \
  --checkpoint-every "$STEPS" --eval-every "$every" --val-sequences 96 \
  --acts-probe "$OUT/pan/${test_eps[0]}.mcap" --acts-probe-seconds 10 --no-progress ${THREADS:+--threads "$THREADS"}
t1=$(date +%s.%N)
$PY - "$OUT/run/metrics.jsonl" <<'EOF'
import json, sys
print("validation (loss; action head Pearson x/y; greedy accuracy per role) and acts probe:")
for line in open(sys.argv[1]):
    j = json.loads(line)
    if j.get("split") == "val":
        acc = " ".join(f"{k} {v:.2f}" for k, v in j["accuracy_by_role"].items() if v is not None)
        mp = j.get("motion_pearson") or [None, None]
        fmt = lambda x: "-" if x is None else f"{x:.3f}"
        kh = f", key head {fmt(j.get('key_head_accuracy'))}" if "key_head_loss" in j else ""
        print(f"  step {j['step']}: loss {j['loss']:.3f}, image_gain {j.get('image_gain', 0):.3f}, head {fmt(mp[0])}/"
              f"{fmt(mp[1])}{kh}; {acc}")
    elif j.get("split") == "acts_probe":
        f = lambda k: "-" if j.get(k) is None else f"{j[k]:.3f}"
        print(f"    acts probe: acted {f('acts_when_player_acted')} / idle {f('acts_when_player_idle')}, Pearson "
              f"{f('pearson_x')} {f('pearson_y')}, keys {f('keyboard_accuracy')}")
EOF
for ep in "${test_eps[@]}"; do
  "$OWL" idm label "$OUT/pan/$ep.mkv" --model "$OUT/run" -o "$OUT/labels/$ep.mcap" --max-duration "$LABEL_SECONDS" -q \
    ${THREADS:+--threads "$THREADS"}
  "$OWL" idm eval "$OUT/pan/$ep.mcap" "$OUT/labels/$ep.mcap" --json "$OUT/labels/$ep.json" > /dev/null
done
$PY - "$OUT/labels" "$STEPS" "$t0" "$t1" "${CHECK:-0}" "${CHECK_KEYS:-1}" "${test_eps[@]}" <<'EOF'
import json, math, sys
d, steps, t0, t1, check, check_keys = sys.argv[1], int(sys.argv[2]), float(sys.argv[3]), float(sys.argv[4]), sys.argv[5], sys.argv[6]
eps = sys.argv[7:]
rows = []
for ep in eps:
    j = json.load(open(f"{d}/{ep}.json"))
    r = (j["mouse_move"]["pearson_x"], j["mouse_move"]["pearson_y"], j["keyboard"]["key_accuracy"],
         j["extra"]["acts_when_player_acted"], j["extra"]["acts_when_player_idle"])
    rows.append(r)
    f = lambda x: "-" if x is None else f"{x:.3f}"
    print(f"  {ep}: Pearson x {f(r[0])} y {f(r[1])}, keyboard {f(r[2])}, acts {f(r[3])} / idle {f(r[4])}")
def mean(i):
    v = [r[i] for r in rows if r[i] is not None and not math.isnan(r[i])]
    return sum(v) / len(v) if v else float("nan")
px, py, kb, aa, ai = (mean(i) for i in range(5))
print(f"learnability: steps {steps}, training {t1 - t0:.0f} s, Pearson x {px:.3f} y {py:.3f}, keyboard {kb:.3f}, "
      f"acts {aa:.3f} / idle {ai:.3f} ({len(rows)} episodes)")
if check == "1":
    targets = [("Pearson x", px >= 0.95), ("Pearson y", py >= 0.95), ("15 min", t1 - t0 <= 900)]
    if check_keys == "1": targets.append(("keyboard", kb >= 0.9))
    missed = [n for n, ok in targets if not ok]
    if missed:
        print("learnability: target missed: " + ", ".join(missed))
        sys.exit(1)
EOF
