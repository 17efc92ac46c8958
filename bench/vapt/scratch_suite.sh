#!/usr/bin/env bash
# Issue 26 item 2: one from-scratch policy on the whole sim suite (reach, push, pick_place, stack, nav), camera
# and proprio only, trained on the scripted experts' demos and evaluated on 50 seeded episodes per task (the seeds
# docs/results/vapt.md uses). Steps are skipped when their output exists and an interrupted training continues
# from its checkpoint, so a rerun resumes.
#   bench/vapt/scratch_suite.sh OUT
# Environment: BACKBONE (micro64s: docs/results/vapt-image.md's micro64 with the conv stem; or tiny-stem, or any
# preset / model-config file), EPISODES (demos per task, 1000), STEPS (15000, the paper's fine-tuning length),
# LR (1e-3 for micro64s, else 3e-4), CHUNK (1: closed loop), EXECUTE (actions of each chunk executed before the
# next query, owl sim eval --execute: 0 = the whole chunk), WARMUP (200), BATCH (32), THREADS (2), SIZE (demo frames,
# 64), ORACLE ("": camera only; goal: owl sim demos --oracle-goal; state: --oracle-goal --oracle-object, the goal
# and the moved block in proprio, to see whether what fails is the camera). BACKBONE=state16 is a 16 px micro
# vision (the frames barely matter with ORACLE=state) under a 128-wide LM of two layers, lr 1e-3. NOISE (0):
# owl sim demos --noise, the executed actions' noise (the demos record the expert's own actions). EVENT (1):
# owl sim train --event-weight, how much more often the steps at a gripper or expert-phase change are drawn. SEED (0):
# owl sim train --seed (initialisation and sampling; the demos and evaluation episodes stay the same). AUX (0):
# owl sim train --aux-oracle, the weight of a head that predicts the goal's and the object's positions from the image
# tokens (the demos are then made with the oracle, which stays out of the policy's inputs; not with ORACLE). VIEWS (1):
# 2 records each task's second camera too (owl sim demos --second-view: the arm's topdown, nav's overview), which the
# policy then reads beside the first. AUX_INPUT (0): 1 adds owl sim train --aux-input (with AUX: the policy also
# reads the head's estimate of the positions beside proprio).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
[ $# -eq 1 ] || { sed -n 2,20p "$0" | sed 's/^# \{0,1\}//'; exit 2; }
OUT="$1"
BACKBONE="${BACKBONE:-micro64s}"
EPISODES="${EPISODES:-1000}"
STEPS="${STEPS:-15000}"
CHUNK="${CHUNK:-1}"
EXECUTE="${EXECUTE:-0}"
WARMUP="${WARMUP:-200}"
BATCH="${BATCH:-32}"
THREADS="${THREADS:-2}"
SIZE="${SIZE:-64}"
ORACLE="${ORACLE:-}"
NOISE="${NOISE:-0}"
EVENT="${EVENT:-1}"
SEED="${SEED:-0}"
AUX="${AUX:-0}"
VIEWS="${VIEWS:-1}"
case "$VIEWS" in
  1) views=() ;;
  2) views=(--second-view) ;;
  *) echo "scratch_suite.sh: VIEWS=$VIEWS: expected 1 or 2" >&2; exit 2 ;;
esac
case "$ORACLE" in
  "") oracle=() ;;
  goal) oracle=(--oracle-goal) ;;
  state) oracle=(--oracle-goal --oracle-object) ;;
  *) echo "scratch_suite.sh: ORACLE=$ORACLE: expected goal, state or nothing" >&2; exit 2 ;;
esac
aux=()
if [ "$AUX" != 0 ]; then
  [ -z "$ORACLE" ] || { echo "scratch_suite.sh: AUX=$AUX with ORACLE=$ORACLE: the oracle is either an input or a target" >&2; exit 2; }
  oracle=(--oracle-goal --oracle-object)  # in the demos, as the head's target
  aux=(--aux-oracle "$AUX")
fi
AUX_INPUT="${AUX_INPUT:-0}"
if [ "$AUX_INPUT" = 1 ]; then
  [ "$AUX" != 0 ] || { echo "scratch_suite.sh: AUX_INPUT=1 needs AUX (the head whose estimate the policy reads)" >&2; exit 2; }
  aux+=(--aux-input)
elif [ "$AUX_INPUT" != 0 ]; then
  echo "scratch_suite.sh: AUX_INPUT=$AUX_INPUT: expected 0 or 1" >&2; exit 2
fi
OWL="$root/build/apps/owl/owl"
[ -x "$OWL" ] || { echo "scratch_suite.sh: $OWL missing (run scripts/setup.sh)" >&2; exit 1; }
mkdir -p "$OUT"
cd "$OUT"
case "$BACKBONE" in
  micro64s)
    cp "$root/bench/vapt/micro64s.json" micro64s.json  # also bench/vapt/experiment-suite.json's scratch backbone
    spec=micro64s.json
    LR="${LR:-1e-3}"
    ;;
  state16)
    cat >state16.json <<'EOF'
{"preset": "tiny", "name": "state16",
 "vision": {"image_size": 16, "patch_size": 4, "hidden": 32, "layers": 1, "heads": 2, "mlp": 64},
 "lm": {"hidden": 128, "layers": 2, "heads": 4, "kv_heads": 2, "ffn": 256}}
EOF
    spec=state16.json
    LR="${LR:-1e-3}"
    ;;
  tiny-stem)
    echo '{"preset": "tiny", "name": "tiny-stem", "vision": {"conv_stem": 3}}' >tiny-stem.json
    spec=tiny-stem.json
    LR="${LR:-3e-4}"
    ;;
  *)
    spec="$BACKBONE"
    LR="${LR:-3e-4}"
    ;;
esac
echo "commit $(git -C "$root" rev-parse --short HEAD), $(nproc) cores, load $(cut -d' ' -f1-3 /proc/loadavg)," \
  "$(date -u +%FT%TZ); backbone $BACKBONE, $EPISODES demos per task, $STEPS steps, lr $LR, chunk $CHUNK, execute $EXECUTE," \
  "$SIZE px, oracle ${ORACLE:-none}, noise $NOISE, event weight $EVENT, seed $SEED, aux $AUX, aux input $AUX_INPUT, views $VIEWS"
if [ ! -f demos/dataset.json ]; then
  t0=$(date +%s)
  "$OWL" sim demos --all -n "$EPISODES" --seed 0 --size "$SIZE" "${oracle[@]}" "${views[@]}" --noise "$NOISE" -q -o demos
  echo "demos: $(($(date +%s) - t0)) s"
fi
if [ ! -f run/policy.pt ]; then
  t0=$(date +%s)
  resume=()  # an interrupted training (Ctrl-C, SIGTERM, the end of a session) continues from its checkpoint
  [ ! -f run/train_state.json ] || resume=(--resume)
  "$OWL" sim train demos -o run --backbone "$spec" --steps "$STEPS" --batch "$BATCH" --lr "$LR" --chunk "$CHUNK" \
    --schedule cosine --warmup "$WARMUP" --event-weight "$EVENT" --seed "$SEED" --threads "$THREADS" "${aux[@]}" "${resume[@]}" 2>>train.log | tail -1
  echo "train: $(($(date +%s) - t0)) s"
fi
if [ ! -f eval.json ]; then
  t0=$(date +%s)
  "$OWL" sim eval --policy run -k 50 --seed 1000000 --execute "$EXECUTE" -q --json eval.json >eval.txt
  echo "eval: $(($(date +%s) - t0)) s"
fi
cat eval.txt
