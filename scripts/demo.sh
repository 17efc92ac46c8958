#!/usr/bin/env bash
# The main job, on a machine without a display, in one command:
#   1. start Xvfb and a real game (Freedoom in chocolate-doom), play it with xdotool for a while and
#      record everything with ocap into OWAMcap (OUT.mcap + OUT.mkv); `owl mcap info` and
#      `owl mcap doctor` of the result;
#   2. label the recording's video as if it had no input log: with the shipped Generalist-IDM
#      (models/generalist-idm/, `owl idm label --model … --mouse-deltas mean`) once its model card's
#      "Trained on" line names Freedoom (or with D2E_MODEL), else with the motion baseline
#      (`owl idm baseline motion`, parameters in models/motion-freedoom.json);
#   3. score the labels against the recording's own keyboard and mouse (`owl idm eval`), print a
#      short summary, write a comparison plot, and print the `owl view` command and the URL of the
#      side-by-side page (no server is started).
#
# usage: scripts/demo.sh [OUT=d2e-demo/doom] [SECONDS=10]
# writes: OUT.mcap, OUT.mkv, DIR/labels/NAME.mcap, DIR/eval/NAME.json, DIR/eval/NAME.png
#         (DIR = OUT's folder, NAME = OUT's last part)
# needs: a build (build/apps/ocap/ocap, build/apps/owl/owl) and the packages xvfb, xdotool,
#        chocolate-doom and freedoom (scripts/setup.sh installs them), python3.
# env:   D2E_MODEL=RUN_DIR labels with that model instead of models/generalist-idm.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
OUT=${1:-d2e-demo/doom}
SECS=${2:-10}
case $SECS in ''|*[!0-9.]*) echo "demo.sh: SECONDS must be a number of seconds, got '$SECS'" >&2; exit 2 ;; esac
OCAP=${OCAP:-$root/build/apps/ocap/ocap}
OWL=${OWL:-$root/build/apps/owl/owl}
MODEL=${D2E_MODEL:-$root/models/generalist-idm}
MOTION_PARAMS=$root/models/motion-freedoom.json
DOOM=/usr/games/chocolate-doom
WAD=/usr/share/games/doom/freedoom1.wad

die() { echo "demo.sh: $*" >&2; exit 1; }
[ -x "$OCAP" ] && [ -x "$OWL" ] || die "build first: cmake -S . -B build -G Ninja -DCMAKE_BUILD_TYPE=Release && cmake --build build"
for tool in Xvfb xdotool xdpyinfo python3; do
  command -v "$tool" >/dev/null || die "$tool is missing (sudo scripts/setup.sh installs it; Debian packages xvfb, xdotool, x11-utils, python3)"
done
[ -x "$DOOM" ] || die "$DOOM is missing (sudo scripts/setup.sh installs it; Debian package chocolate-doom)"
[ -f "$WAD" ] || die "$WAD is missing (sudo scripts/setup.sh installs it; Debian package freedoom)"

DISP=
for n in $(seq 80 89); do [ -e /tmp/.X$n-lock ] || { DISP=:$n; break; }; done
[ -n "$DISP" ] || die "no free X display in :80..:89"
WORK=$(mktemp -d)
XPID=; GPID=; DPID=
cleanup() {
  for p in $DPID $GPID $XPID; do kill "$p" 2>/dev/null || true; done
  wait 2>/dev/null || true
  rm -rf "$WORK"
}
trap cleanup EXIT

echo "== Xvfb $DISP (1280x720) + chocolate-doom (Freedoom E1M1)"
Xvfb "$DISP" -screen 0 1280x720x24 -nolisten tcp -noreset 2>/dev/null & XPID=$!
for _ in $(seq 100); do xdpyinfo -display "$DISP" >/dev/null 2>&1 && break; sleep 0.05; done
xdpyinfo -display "$DISP" >/dev/null 2>&1 || die "Xvfb did not start on $DISP"
(cd "$WORK" && DISPLAY=$DISP SDL_AUDIODRIVER=dummy HOME=$WORK exec "$DOOM" \
   -iwad "$WAD" -nosound -nomusic -window -geometry 1280x720 -warp 1 1 -skill 2 >/dev/null 2>&1) & GPID=$!
sleep 3
kill -0 "$GPID" 2>/dev/null || die "chocolate-doom exited at start"
export DISPLAY=$DISP
xdotool mousemove 640 360

# the player: walk, look around with the mouse (small steps every 20 ms, as a hand moves it: what
# the motion baseline can see), shoot, walk back, until stopped
right=$(for _ in $(seq 20); do printf 'mousemove_relative -- 6 0 sleep 0.02 '; done)
left=$(for _ in $(seq 20); do printf 'mousemove_relative -- -6 0 sleep 0.02 '; done)
(
  while true; do
    xdotool keydown Up; sleep 0.6; xdotool keyup Up
    xdotool $right
    xdotool key --delay 80 Control_L Control_L
    xdotool $left
    xdotool click 1; xdotool click 4
    xdotool keydown Down; sleep 0.3; xdotool keyup Down
  done
) & DPID=$!

mkdir -p "$(dirname "$OUT")"
echo "== ocap $OUT --fps 30 --stop-after $SECS"
"$OCAP" "$OUT" --display "$DISP" --fps 30 --stop-after "$SECS" --no-audio -y
kill "$DPID" 2>/dev/null || true; DPID=

echo
echo "== owl mcap info $OUT.mcap"
"$OWL" mcap info "$OUT.mcap"
echo "== owl mcap doctor $OUT.mcap"
"$OWL" mcap doctor "$OUT.mcap"

# Step 2: labels from the video alone (the .mkv; the recording's input log is not read).
DIR=$(dirname "$OUT"); NAME=$(basename "$OUT")
LABELS=$DIR/labels/$NAME.mcap
EVAL=$DIR/eval
mkdir -p "$DIR/labels" "$EVAL"
rm -f "$LABELS"
echo
# The shipped model labels the demo's Freedoom only once it has been trained on Freedoom (its card's "Trained on"
# line says so): a model labeling a game it has never seen is shown only when asked for, with D2E_MODEL.
CARD_LINE=$(grep -m1 '^\*\*Trained on' "$MODEL/README.md" 2>/dev/null | sed 's/\*\*//g' || true)
USE_MODEL=0
if [ -f "$MODEL/config.json" ]; then
  if [ -n "${D2E_MODEL:-}" ] || [ -z "$CARD_LINE" ] || grep -qi freedoom <<< "${CARD_LINE%%.*}"; then USE_MODEL=1; fi
fi
if [ "$USE_MODEL" = 1 ]; then
  MODEL_SHOWN=$MODEL
  case $MODEL in "$PWD"/*) MODEL_SHOWN=${MODEL#"$PWD"/} ;; esac
  WHO="the Generalist-IDM in $MODEL_SHOWN"
  [ -n "$CARD_LINE" ] && echo "== $CARD_LINE"
  # One thread: as fast as two on a quiet 2-core machine (1.23x against 1.30x real time on this clip), and ~6x faster
  # than two beside another busy process (a test suite beside it; docs/idm-inference.md, "Threads on a busy machine").
  echo "== owl idm label $OUT.mkv --model $MODEL --mouse-deltas mean --threads 1 -o $LABELS"
  "$OWL" idm label "$OUT.mkv" --model "$MODEL" --mouse-deltas mean --threads 1 -o "$LABELS" -q
else
  [ -f "$MOTION_PARAMS" ] || die "$MOTION_PARAMS is missing (it is part of the repository)"
  WHO="the motion baseline"
  if [ -f "$MODEL/config.json" ]; then
    echo "== the shipped model has not been trained on Freedoom (its card: ${CARD_LINE%%.*}):"
    echo "   labels from the motion baseline instead (D2E_MODEL=$MODEL $0 labels with it, zero-shot)"
  else
    echo "== no shipped model yet ($MODEL has no config.json): labels from the motion baseline instead"
  fi
  echo "== owl idm baseline motion $OUT.mkv --params models/motion-freedoom.json -o $LABELS"
  "$OWL" idm baseline motion "$OUT.mkv" --params "$MOTION_PARAMS" -o "$LABELS" -q
fi

# Step 3: score, summarise, plot, and say how to look at it.
echo "== owl idm eval $OUT.mcap $LABELS --json $EVAL/$NAME.json --plot $EVAL"
"$OWL" idm eval "$OUT.mcap" "$LABELS" --json "$EVAL/$NAME.json" --plot "$EVAL" >/dev/null 2>"$WORK/eval.err" ||
  { cat "$WORK/eval.err" >&2; die "owl idm eval failed"; }
PLOT=$EVAL/$NAME.png
[ -f "$PLOT" ] || die "owl idm eval wrote no plot $PLOT"
for f in "$OUT.mcap:gt" "$LABELS:pred"; do  # (a file without one of the topics makes owl warn: not shown)
  "$OWL" mcap cat "${f%:*}" --json --topics keyboard --topics mouse/raw >"$WORK/${f##*:}.jsonl" 2>"$WORK/cat.err" ||
    { cat "$WORK/cat.err" >&2; die "owl mcap cat ${f%:*} failed"; }
done
python3 - "$EVAL/$NAME.json" "$WORK/gt.jsonl" "$WORK/pred.jsonl" "$WHO" <<'PY'
import json, sys
metrics, gt, pred, who = sys.argv[1:5]
m = json.load(open(metrics))

def actions(path):
    keys = moves = buttons = 0
    for line in open(path):
        msg = json.loads(line)
        d = msg["data"]
        if msg["topic"] == "keyboard":
            keys += d.get("event_type") == "press"
        else:
            moves += bool(d.get("last_x") or d.get("last_y"))
            buttons += bool(d.get("button_flags"))
    return f"{keys} key presses, {moves} mouse moves, {buttons} mouse button/wheel events"

def num(v):
    return "n/a" if v is None else f"{v:.2f}"

move, kb = m["mouse_move"], m["keyboard"]
print()
print(f"== summary: {who} against the player's own keyboard and mouse "
      f"({m['summary']['duration_sec']:.1f} s, {m['summary']['num_bins']} bins of {m['config']['bin_size_ms']:g} ms)")
print(f"   the player made:    {actions(gt)}")
print(f"   labels predicted:   {actions(pred)}")
print(f"   mouse Pearson X {num(move['pearson_x'])}, Y {num(move['pearson_y'])} "
      f"(1 = same motion, 0 = unrelated; n/a: no motion on one side), over {move['sample_count']} bins")
print(f"   key accuracy {num(kb['key_accuracy'])} over {kb['sample_count']} bins with keys held "
      f"(n/a: no keys on either side)")
PY
if [ "$USE_MODEL" = 1 ] && [ -f "$MOTION_PARAMS" ]; then
  # The no-learning reference on the same clip, so the model's figure can be read against something.
  "$OWL" idm baseline motion "$OUT.mkv" --params "$MOTION_PARAMS" -o "$WORK/motion.mcap" -q >/dev/null 2>&1 &&
    "$OWL" idm eval "$OUT.mcap" "$WORK/motion.mcap" --json "$WORK/motion.json" >/dev/null 2>&1 &&
    python3 - "$WORK/motion.json" <<'PY' || echo "   (the motion baseline could not be scored on this clip)"
import json, sys
m = json.load(open(sys.argv[1]))["mouse_move"]
num = lambda v: "n/a" if v is None else f"{v:.2f}"
print(f"   for reference, the motion baseline (owl idm baseline motion) on the same clip: mouse Pearson X "
      f"{num(m['pearson_x'])}, Y {num(m['pearson_y'])}")
PY
fi
VIEW_ROOT=$DIR
OWL_SHOWN=$OWL
case $OWL in "$PWD"/*) OWL_SHOWN=${OWL#"$PWD"/} ;; esac
echo "   plot: $PLOT (dx, dy and the keys over time; ground truth blue, labels orange)"
echo "   scores: $EVAL/$NAME.json"
echo
echo "== side by side in the browser (the video with both sets of keys and mouse moves):"
echo "   $OWL_SHOWN view $VIEW_ROOT"
echo "   then open http://127.0.0.1:8765/#/cmp?gt=$NAME.mcap&pred=labels/$NAME.mcap"
