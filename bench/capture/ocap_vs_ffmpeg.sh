#!/usr/bin/env bash
# Benchmark: ocap vs `ffmpeg -f x11grab` recording a moving game (Freedoom demo in chocolate-doom)
# on Xvfb, same encoder settings (libx264 superfast, tune zerolatency, crf 23, GOP 30, no B-frames,
# yuv420p, cursor drawn). Prints achieved fps, dropped frames and CPU (user+sys of the recorder,
# plus the X server's CPU; ocap writes NAME.mcap + NAME.mkv) for each size/rate, and the ocap/ffmpeg CPU ratio measured in the same run.
#
# usage: bench/capture/ocap_vs_ffmpeg.sh [OCAP_BINARY] [SECONDS] [CONFIGS...]
#   defaults: build/apps/ocap/ocap, 8 s, 1280x720@30 1280x720@60 1920x1080@30 1920x1080@60
set -euo pipefail
OCAP=${1:-build/apps/ocap/ocap}
SECS=${2:-8}
shift 2 2>/dev/null || true
CONFIGS=("$@")
[ ${#CONFIGS[@]} -eq 0 ] && CONFIGS=(1280x720@30 1280x720@60 1920x1080@30 1920x1080@60)
[ -x "$OCAP" ] || { echo "no ocap binary at $OCAP (build it first)" >&2; exit 1; }
command -v /usr/games/chocolate-doom >/dev/null || { echo "needs chocolate-doom + freedoom" >&2; exit 1; }
WAD=/usr/share/games/doom/freedoom1.wad
TMP=$(mktemp -d)
XPID=; GPID=
cleanup() {
  [ -n "$GPID" ] && kill "$GPID" 2>/dev/null || true
  [ -n "$XPID" ] && kill "$XPID" 2>/dev/null || true
  wait 2>/dev/null || true
  rm -rf "$TMP"
}
trap cleanup EXIT

ticks() { awk '{print $14 + $15}' "/proc/$1/stat"; }  # utime+stime in clock ticks
HZ=$(getconf CLK_TCK)
DISP=
for n in $(seq 80 89); do [ -e /tmp/.X$n-lock ] || { DISP=:$n; break; }; done
[ -n "$DISP" ] || { echo "no free display in :80..:89" >&2; exit 1; }

start_scene() {  # $1 = WxH
  Xvfb "$DISP" -screen 0 "${1}x24" -nolisten tcp -noreset 2>/dev/null & XPID=$!
  for _ in $(seq 100); do xdpyinfo -display "$DISP" >/dev/null 2>&1 && break; sleep 0.05; done
  (cd "$TMP" && DISPLAY=$DISP SDL_AUDIODRIVER=dummy HOME=$TMP exec /usr/games/chocolate-doom -iwad "$WAD" \
     -nosound -nomusic -window -geometry "$1" -playdemo demo1 >/dev/null 2>&1) & GPID=$!
  sleep 3
}
stop_scene() { kill "$GPID" "$XPID" 2>/dev/null || true; wait "$GPID" "$XPID" 2>/dev/null || true; GPID=; XPID=; }

# measure TOOL WxH FPS -> prints "fps drops cpu% xcpu%"
measure() {
  local tool=$1 size=$2 fps=$3 x0 x1 t
  x0=$(ticks "$XPID")
  TIMEFORMAT='%U %S'
  if [ "$tool" = ocap ]; then
    t=$( { time "$OCAP" "$TMP/o" --display "$DISP" --fps "$fps" --encoder libx264 --preset superfast --crf 23 \
             --no-audio -q -y --stop-after "$SECS" 2>"$TMP/ocap.log" ; } 2>&1 )
    # the final line "ocap: 00:00:08 | N frames, D dropped | ..." (the same counts as the .mcap's
    # video_stats metadata)
    frames=$(sed -n 's/.* | \([0-9]*\) frames, \([0-9]*\) dropped | .*/\1/p' "$TMP/ocap.log" | tail -1)
    drops=$(sed -n 's/.* | \([0-9]*\) frames, \([0-9]*\) dropped | .*/\2/p' "$TMP/ocap.log" | tail -1)
  else
    t=$( { time ffmpeg -nostdin -v error -f x11grab -draw_mouse 1 -framerate "$fps" -video_size "$size" -i "$DISP" \
             -t "$SECS" -c:v libx264 -preset superfast -tune zerolatency -crf 23 -g 30 -bf 0 -pix_fmt yuv420p -fps_mode passthrough \
             -y "$TMP/f.mkv" 2>"$TMP/ff.log" ; } 2>&1 )
    frames=$(ffprobe -v error -select_streams v:0 -count_packets -show_entries stream=nb_read_packets -of csv=p=0 "$TMP/f.mkv")
    drops=$(( SECS * fps - frames )); [ "$drops" -lt 0 ] && drops=0
  fi
  x1=$(ticks "$XPID")
  read -r u s <<<"$t"
  awk -v f="$frames" -v d="$drops" -v u="$u" -v s="$s" -v secs="$SECS" -v xt=$((x1 - x0)) -v hz="$HZ" \
    'BEGIN { printf "%.1f %d %.1f %.1f\n", f / secs, d, (u + s) / secs * 100, xt / hz / secs * 100 }'
}

echo "ocap vs ffmpeg x11grab, libx264 superfast/zerolatency crf 23, ${SECS} s each, $(nproc) cores, load $(cut -d' ' -f1-3 /proc/loadavg)"
printf '%-12s | %-34s | %-34s | %s\n' "size@fps" "ocap: fps, drops, CPU, Xvfb CPU" "ffmpeg: fps, drops, CPU, Xvfb CPU" "ocap/ffmpeg CPU (per frame)"
for cfg in "${CONFIGS[@]}"; do
  size=${cfg%@*}; fps=${cfg#*@}
  start_scene "$size"
  read -r of od oc ox <<<"$(measure ocap "$size" "$fps")"
  read -r ff fd fc fx <<<"$(measure ffmpeg "$size" "$fps")"
  stop_scene
  ratio=$(awk -v a="$oc" -v b="$fc" 'BEGIN { printf "%.2f", (b > 0 ? a / b : 0) }')
  per_frame=$(awk -v a="$oc" -v b="$fc" -v fa="$of" -v fb="$ff" 'BEGIN { printf "%.2f", (b > 0 && fa > 0 ? (a / fa) / (b / fb) : 0) }')
  printf '%-12s | %5s fps %4s drops %5s%% %5s%% | %5s fps %4s drops %5s%% %5s%% | %s (%s)\n' \
    "$cfg" "$of" "$od" "$oc" "$ox" "$ff" "$fd" "$fc" "$fx" "$ratio" "$per_frame"
done
