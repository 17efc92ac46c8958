#!/usr/bin/env bash
# The main job, on a machine without a display: start Xvfb and a real game (Freedoom in
# chocolate-doom), play it with xdotool for a while, record everything with ocap into OWAMcap
# (NAME.mcap + NAME.mkv), then print `owl mcap info` and `owl mcap doctor` of the result.
#
# usage: scripts/demo.sh [OUT=d2e-demo/doom] [SECONDS=10]
# needs: a build (build/apps/ocap/ocap, build/apps/owl/owl) and the packages xvfb, xdotool,
#        chocolate-doom and freedoom (scripts/setup.sh installs them).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
OUT=${1:-d2e-demo/doom}
SECS=${2:-10}
OCAP=${OCAP:-$root/build/apps/ocap/ocap}
OWL=${OWL:-$root/build/apps/owl/owl}
DOOM=/usr/games/chocolate-doom
WAD=/usr/share/games/doom/freedoom1.wad

die() { echo "demo.sh: $*" >&2; exit 1; }
[ -x "$OCAP" ] && [ -x "$OWL" ] || die "build first: cmake -S . -B build -G Ninja -DCMAKE_BUILD_TYPE=Release && cmake --build build"
for tool in Xvfb xdotool xdpyinfo; do
  command -v "$tool" >/dev/null || die "$tool is missing (sudo scripts/setup.sh installs it; Debian packages xvfb, xdotool, x11-utils)"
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
echo "== ocap $OUT --fps 30 --stop-after $SECS"
"$OCAP" "$OUT" --display "$DISP" --fps 30 --stop-after "$SECS" --no-audio -y
kill "$DPID" 2>/dev/null || true; DPID=

echo
echo "== owl mcap info $OUT.mcap"
"$OWL" mcap info "$OUT.mcap"
echo "== owl mcap doctor $OUT.mcap"
"$OWL" mcap doctor "$OUT.mcap"
