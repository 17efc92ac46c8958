#!/bin/bash
# The Generalist-IDM `tiny` trained on the gameplay corpus, resumable, and scored per game on the held-out
# (test) episodes against the no-op and motion baselines. This is how models/generalist-idm/ is made.
#   bench/idm/gidm_corpus.sh OUT [BUILD_DIR]
# Steps, each skipped when its output exists (so a rerun resumes where the last one stopped):
#   1. owl corpus record --all (CORPUS="DIR..." reuses recorded corpora; EPISODES per game, EP_SECONDS each)
#   2. owl data events (the manifest's train/test split), owl data fsl for both splits (SEQ tokens, TAU ms)
#   3. owl idm train --epochs EPOCHS (--resume when OUT/run has a checkpoint; STOP_AFTER=N stops after N
#      steps of this invocation, with a checkpoint, for a time-boxed session), validation on the test split
#      every EVAL_EVERY steps with the acts probe on the first held-out episode
#   4. every held-out episode's first LABEL_SECONDS, video only: owl idm label (fast mode; once per
#      --mouse-deltas mode in DELTAS, "greedy mean" by default: rows model and model-mean), the motion
#      baseline (fitted per game on that game's training episodes) and the no-op baseline, each scored by owl idm eval;
#      the per-game tables go to OUT/eval/{model,motion,noop}.md and a one-line summary per game is printed;
#      the first mode's labels also get --trace, and bench/idm/key_odds.py prints per game how well the model's
#      odds find the gaps near a key event and the gaps where the player acted (AUC; per episode and per key in
#      OUT/eval/key-odds-GAME.txt)
# Environment: EPISODES (6), EP_SECONDS (60), EPOCHS (5), SEQ (1024), MICRO (1), ACCUM (1), TAU (100),
# EVAL_EVERY (1000), LABEL_SECONDS (30), DELTAS ("greedy mean"), GAMES="freedoom minetest ..." (only these games of the corpora),
# CONFIG=FILE (owl idm train --config; default bench/idm/configs/corpus-128.json: `tiny` at 128 px with 16 px
# patches, the same 16 tokens a frame, and action_loss_weight 1; CONFIG=tiny is the 64 px preset itself;
# docs/results/idm-corpus.md round 4),
# INIT=RUN (owl idm train --init: start from that run's weights and training options, a fresh schedule; CONFIG is
# then unused), LR (owl idm train --lr; default: the config's or the --init run's),
# THREADS (owl idm train --threads; default: all cores), EVAL_ONLY=1 (skip training: score OUT/run as it is). A training run that stops short of its steps without
# STOP_AFTER (interrupted) exits 3 instead of being scored.
set -euo pipefail
OUT=${1:?usage: gidm_corpus.sh OUT [BUILD_DIR]}
root=$(cd "$(dirname "$0")/../.." && pwd)
BUILD=${2:-$root/build}
OWL=$BUILD/apps/owl/owl
PY=${PY:-python3}
[ -x "$OWL" ] || { echo "gidm_corpus.sh: $OWL missing (run scripts/setup.sh)" >&2; exit 1; }
EPISODES=${EPISODES:-6}
EP_SECONDS=${EP_SECONDS:-60}
EPOCHS=${EPOCHS:-5}
SEQ=${SEQ:-1024}
MICRO=${MICRO:-1}
ACCUM=${ACCUM:-1}
TAU=${TAU:-100}
EVAL_EVERY=${EVAL_EVERY:-1000}
LABEL_SECONDS=${LABEL_SECONDS:-30}
read -r -a deltas <<< "${DELTAS:-greedy mean}"
who_of() { [ "$1" = greedy ] && echo model || echo "model-$1"; }  # a --mouse-deltas mode's row
models=()
for d in "${deltas[@]}"; do models+=("$(who_of "$d")"); done
mkdir -p "$OUT"
say() { echo "+ $*"; }
echo "commit $(git -C "$root" rev-parse --short HEAD 2>/dev/null || echo '?'), $(nproc) cores," \
  "load $(cut -d' ' -f1-3 /proc/loadavg), $(date -u +%FT%TZ)"
read -r -a corpora <<< "${CORPUS:-$OUT/corpus}"
CORPUS=${corpora[0]}
if [ ! -f "$CORPUS/manifest.json" ]; then
  say owl corpus record --all -n "$EPISODES" --seconds "$EP_SECONDS" -j 2 --max-drops 0.02 -o "$CORPUS"
  "$OWL" corpus record --all -n "$EPISODES" --seconds "$EP_SECONDS" -j 2 --max-drops 0.02 -o "$CORPUS" -q || true
fi
if [ -n "${GAMES:-}" ]; then
  # Only these games: a view of each corpus (its manifest's episodes of GAMES, the episode folders hard-linked:
  # owl data events matches the manifest's split to the files it reads by their resolved paths).
  views=()
  for c in "${corpora[@]}"; do
    v="$OUT/games/$(basename "$c")"
    n=1
    while [[ " ${views[*]} " == *" $v "* ]]; do n=$((n + 1)) && v="$OUT/games/$(basename "$c")-$n"; done  # corpus, corpus-2
    rm -rf "$v"
    mkdir -p "$v"
    $PY - "$c" "$v" $GAMES <<'EOF'
import json, os, shutil, sys
src, dst, games = sys.argv[1], sys.argv[2], set(sys.argv[3:])
m = json.load(open(os.path.join(src, "manifest.json")))
m["episodes"] = [e for e in m["episodes"] if e.get("game") in games]
for e in m["episodes"]:
    d = os.path.dirname(e["files"]["mcap"])
    if d and not os.path.exists(os.path.join(dst, d)):
        shutil.copytree(os.path.join(src, d), os.path.join(dst, d), copy_function=os.link)
json.dump(m, open(os.path.join(dst, "manifest.json"), "w"), indent=1)
EOF
    views+=("$v")
  done
  corpora=("${views[@]}")
  echo "games: $GAMES"
fi
if [ ! -f "$OUT/fsl-test/meta.json" ]; then
  rm -rf "$OUT/ev" "$OUT/fsl-train" "$OUT/fsl-test"
  say owl data events "${corpora[@]}" -o "$OUT/ev"
  "$OWL" data events "${corpora[@]}" -o "$OUT/ev" | tail -1
  for split in train test; do
    say owl data fsl "$OUT/ev" --split $split -o "$OUT/fsl-$split" --image-tokens 16 --seq-len "$SEQ" --tau "$TAU"
    "$OWL" data fsl "$OUT/ev" --split $split -o "$OUT/fsl-$split" --image-tokens 16 --seq-len "$SEQ" --tau "$TAU" |
      tail -2 | head -1
  done
fi
# The held-out episodes (their recordings), by game.
episodes_of() {  # SPLIT: "GAME MCAP" per usable episode of that split in the corpora's manifests
  $PY - "$1" "${corpora[@]}" <<'EOF'
import json, os, sys
for c in sys.argv[2:]:
    for e in json.load(open(os.path.join(c, "manifest.json")))["episodes"]:
        if e.get("status") == "ok" and e.get("split") == sys.argv[1]:
            print(e["game"] + " " + os.path.join(c, e["files"]["mcap"]))
EOF
}
mapfile -t test_eps < <(episodes_of test)
((${#test_eps[@]} >= 1)) || { echo "gidm_corpus.sh: no held-out episode in $CORPUS" >&2; exit 1; }
probe=${test_eps[0]#* }
mapfile -t test_games < <(printf '%s\n' "${test_eps[@]}" | cut -d' ' -f1 | sort -u)
if [ "${EVAL_ONLY:-0}" != 1 ]; then
  common=(--val "$OUT/fsl-test" --val-sequences 64 --eval-every "$EVAL_EVERY" --checkpoint-every 500
    --acts-probe "$probe" --acts-probe-seconds 10 --no-progress)
  [ -n "${STOP_AFTER:-}" ] && common+=(--stop-after "$STOP_AFTER")
  [ -n "${THREADS:-}" ] && common+=(--threads "$THREADS")
  t0=$(date +%s)
  if [ -f "$OUT/run/checkpoint.pt" ]; then
    say owl idm train "$OUT/fsl-train" -o "$OUT/run" --resume "${common[@]}"
    "$OWL" idm train "$OUT/fsl-train" -o "$OUT/run" --resume "${common[@]}" 2>&1 | grep -v "^warning" | tail -2 || true
  else
    CONFIG=${CONFIG:-$root/bench/idm/configs/corpus-128.json}
    if [ -n "${INIT:-}" ]; then model=(--init "$INIT")
    elif [ "$CONFIG" = tiny ]; then model=(--preset tiny)
    else model=(--config "$CONFIG"); fi
    [ -n "${LR:-}" ] && model+=(--lr "$LR")
    say owl idm train "$OUT/fsl-train" -o "$OUT/run" "${model[@]}" --epochs "$EPOCHS" --micro-batch "$MICRO" \
      --grad-accum "$ACCUM" "${common[@]}"
    "$OWL" idm train "$OUT/fsl-train" -o "$OUT/run" "${model[@]}" --epochs "$EPOCHS" --micro-batch "$MICRO" \
      --grad-accum "$ACCUM" "${common[@]}" 2>&1 | tail -2 || true
  fi
  echo "training: $(($(date +%s) - t0)) s this invocation"
  # A run stopped short (Ctrl-C, SIGTERM: owl checkpoints and exits) is resumed by rerunning this script, not
  # scored as if it were done; STOP_AFTER asks for a partial run and scores it.
  if [ -z "${STOP_AFTER:-}" ]; then
    if ! short=$($PY - "$OUT/run" <<'EOF'
import json, os, sys
run = sys.argv[1]
total = json.load(open(os.path.join(run, "config.json"))).get("total_steps", 0)
steps = [json.loads(l).get("step", 0) for l in open(os.path.join(run, "metrics.jsonl")) if l.strip() and '"split"' not in l]
last = steps[-1] if steps else 0
if last < total:
    print(f"training stopped at step {last} of {total}")
    sys.exit(1)
EOF
    ); then
      echo "gidm_corpus.sh: $short; rerun the same command to resume it (EVAL_ONLY=1 scores it as it is)" >&2
      exit 3
    fi
  fi
fi
[ -f "$OUT/run/model.safetensors" ] || { echo "gidm_corpus.sh: no trained weights in $OUT/run" >&2; exit 1; }
$PY - "$OUT/run/metrics.jsonl" <<'EOF'
import json, sys
rows = [json.loads(l) for l in open(sys.argv[1]) if l.strip()]
train = [r for r in rows if "split" not in r]
if train:
    t = sum(r.get("step_time_s", 0) for r in train)
    print(f"trained {train[-1]['step']} steps, epoch {train[-1].get('epoch', 0):.2f}, {t:.0f} s of steps, "
          f"last loss {train[-1]['loss']:.3f}, {sum(r.get('tokens_per_s', 0) for r in train[-50:]) / len(train[-50:]):.0f} tok/s")
f = lambda v: "-" if v is None else f"{v:.3f}"
for r in rows:
    if r.get("split") == "val":
        a = r["accuracy_by_role"]; mp = r.get("motion_pearson") or [None, None]
        print(f"  val step {r['step']}: loss {r['loss']:.3f}, head Pearson {f(mp[0])}/{f(mp[1])}, type {f(a.get('event_type'))}"
              f" key {f(a.get('key'))} delta {f(a.get('delta'))} time {f(a.get('timestamp'))}")
    elif r.get("split") == "acts_probe":
        print(f"    acts probe: acted {f(r.get('acts_when_player_acted'))} / idle {f(r.get('acts_when_player_idle'))},"
              f" Pearson {f(r.get('pearson_x'))} {f(r.get('pearson_y'))}, keys {f(r.get('keyboard_accuracy'))}")
EOF

# Scoring: the held-out episodes' first LABEL_SECONDS, by game (gt/GAME/EP.mcap against pred/GAME/EP.mcap).
rm -rf "$OUT/eval"
mkdir -p "$OUT/eval"
# The motion baseline is fitted per game, on that game's training episodes (motion-params-GAME.json).
for game in "${test_games[@]}"; do
  [ -f "$OUT/motion-params-$game.json" ] && continue
  mapfile -t train_mcaps < <(episodes_of train | awk -v g="$game" '$1 == g' | cut -d' ' -f2-)
  ((${#train_mcaps[@]} >= 1)) || { echo "gidm_corpus.sh: no training episode of $game to fit the motion baseline" >&2; exit 1; }
  "$OWL" idm baseline motion --fit "${train_mcaps[@]}" --max-duration "$LABEL_SECONDS" \
    --save-params "$OUT/motion-params-$game.json" >/dev/null
done
declare -A label_s  # seconds of labeling per --mouse-deltas mode
for entry in "${test_eps[@]}"; do
  game=${entry%% *}
  mcap=${entry#* }
  ep=$(basename "$mcap" .mcap)
  for who in "${models[@]}" motion noop gt; do mkdir -p "$OUT/eval/$who/$game"; done
  "$OWL" mcap trim "$mcap" "$OUT/eval/gt/$game/$ep.mcap" --video-start 0 --video-end "$LABEL_SECONDS" >/dev/null
  mkv=$(ls "$OUT/eval/gt/$game/$ep"*.mkv | head -1)
  for d in "${deltas[@]}"; do
    trace=()
    [ "$d" = "${deltas[0]}" ] && trace=(--trace)
    s0=$(date +%s.%N)
    "$OWL" idm label "$mkv" --model "$OUT/run" -o "$OUT/eval/$(who_of "$d")/$game/$ep.mcap" -q --mouse-deltas "$d" \
      "${trace[@]}"
    s1=$(date +%s.%N)
    label_s[$d]=$($PY -c "print(${label_s[$d]:-0} + $s1 - $s0)")
  done
  "$OWL" idm baseline motion "$mkv" --params "$OUT/motion-params-$game.json" -o "$OUT/eval/motion/$game/$ep.mcap" >/dev/null
  "$OWL" idm baseline noop "$mkv" -o "$OUT/eval/noop/$game/$ep.mcap" >/dev/null
done
for who in "${models[@]}" motion noop; do
  "$OWL" idm eval "$OUT/eval/gt" "$OUT/eval/$who" --markdown "$OUT/eval/$who.md" --json "$OUT/eval/$who.json" \
    >/dev/null
done
speeds=$(for d in "${deltas[@]}"; do echo -n "$d=${label_s[$d]},"; done)
$PY - "$OUT/eval" "$speeds" "$LABEL_SECONDS" "${#test_eps[@]}" "${models[@]}" motion noop <<'EOF'
import json, sys
d, speeds, secs, n = sys.argv[1], sys.argv[2], float(sys.argv[3]), int(sys.argv[4])
rows = sys.argv[5:]
speeds = [kv.split("=") for kv in speeds.split(",") if kv]
res = {w: json.load(open(f"{d}/{w}.json")) for w in rows}
def get(j, *ks):
    for k in ks:
        if not isinstance(j, dict) or j.get(k) is None: return None
        j = j[k]
    return j
f = lambda v: "   -  " if v is None else f"{v:6.3f}"
print(f"held-out episodes: {n}, {secs:.0f} s each; labeling (fast mode) "
      + ", ".join(f"{n * secs / float(t):.2f}x real time with --mouse-deltas {m}" for m, t in speeds))
print("game         who        Pearson_x Pearson_y keyboard  acts/acted acts/idle")
for g in sorted(res[rows[0]].get("games", {})):
    for w in rows:
        s = get(res[w], "games", g, "pooled") or {}  # the game's bins of all its episodes together
        print(f"{g:12s} {w:10s} {f(get(s, 'mouse_move', 'pearson_x'))}    {f(get(s, 'mouse_move', 'pearson_y'))}    "
              f"{f(get(s, 'keyboard', 'key_accuracy'))}    {f(get(s, 'extra', 'acts_when_player_acted'))}     "
              f"{f(get(s, 'extra', 'acts_when_player_idle'))}")
EOF
for game in "${test_games[@]}"; do
  pairs=()
  for entry in "${test_eps[@]}"; do
    [ "${entry%% *}" = "$game" ] || continue
    ep=$(basename "${entry#* }" .mcap)
    pairs+=("$OUT/eval/gt/$game/$ep.mcap" "$OUT/eval/${models[0]}/$game/$ep.trace.txt")
  done
  $PY "$root/bench/idm/key_odds.py" --owl "$OWL" --tau-ms "$TAU" --by-key "${pairs[@]}" >"$OUT/eval/key-odds-$game.txt"
  tail -2 "$OUT/eval/key-odds-$game.txt" | sed "s/^all:/type odds, $game:/"
done
echo "tables: $OUT/eval/{$(IFS=,; echo "${models[*]}"),motion,noop}.md; loss curve: $OUT/run/loss.svg"
