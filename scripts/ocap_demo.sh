#!/usr/bin/env bash
# Demo for a machine without a display: start Xvfb and a real game (Freedoom in chocolate-doom),
# play it with xdotool for a while, record everything with ocap, then summarise the recording.
#
# usage: scripts/ocap_demo.sh [SECONDS=20] [OUT=ocap-demo/doom] [OCAP=build/apps/ocap/ocap]
set -euo pipefail
SECS=${1:-20}
OUT=${2:-ocap-demo/doom}
OCAP=${3:-build/apps/ocap/ocap}
[ -x "$OCAP" ] || { echo "build ocap first (cmake --build build --target ocap)" >&2; exit 1; }
DISP=
for n in $(seq 70 79); do [ -e /tmp/.X$n-lock ] || { DISP=:$n; break; }; done
[ -n "$DISP" ] || { echo "no free X display in :70..:79" >&2; exit 1; }
WORK=$(mktemp -d)
XPID=; GPID=; DPID=
cleanup() {
  for p in $DPID $GPID $XPID; do kill "$p" 2>/dev/null || true; done
  wait 2>/dev/null || true
  rm -rf "$WORK"
}
trap cleanup EXIT

Xvfb "$DISP" -screen 0 1280x720x24 -nolisten tcp -noreset 2>/dev/null & XPID=$!
for _ in $(seq 100); do xdpyinfo -display "$DISP" >/dev/null 2>&1 && break; sleep 0.05; done
(cd "$WORK" && DISPLAY=$DISP SDL_AUDIODRIVER=dummy HOME=$WORK exec /usr/games/chocolate-doom \
   -iwad /usr/share/games/doom/freedoom1.wad -nosound -nomusic -window -geometry 1280x720 -warp 1 1 -skill 2 \
   >/dev/null 2>&1) & GPID=$!
sleep 3
export DISPLAY=$DISP
xdotool mousemove 640 360

# the player: walk, turn, shoot, look around with the mouse, until stopped
(
  while true; do
    xdotool keydown Up; sleep 0.8; xdotool keyup Up
    xdotool keydown Left; sleep 0.3; xdotool keyup Left
    xdotool key --delay 80 Control_L Control_L
    xdotool mousemove_relative -- 40 0; sleep 0.2; xdotool mousemove_relative -- -40 0
    xdotool click 1; xdotool click 4
    xdotool keydown Right; sleep 0.25; xdotool keyup Right
  done
) & DPID=$!

mkdir -p "$(dirname "$OUT")"
"$OCAP" "$OUT" --display "$DISP" --fps 30 --stop-after "$SECS" --no-audio -y
kill "$DPID" 2>/dev/null || true; DPID=

echo
echo "== $OUT.mkv"
ffprobe -v error -show_entries stream=index,codec_name,width,height:format=duration,size -of compact=p=0 "$OUT.mkv"
echo "== $OUT.events.jsonl (interim stand-in for $OUT.mcap): messages per topic"
grep -o '"topic":"[^"]*"' "$OUT.events.jsonl" | sort | uniq -c
grep -o '"metadata":"video_stats".*' "$OUT.events.jsonl" | head -1
if [ -x build/apps/owl/owl ] && [ -f "$OUT.mcap" ]; then build/apps/owl/owl mcap info "$OUT.mcap"; fi
