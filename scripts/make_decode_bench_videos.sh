#!/usr/bin/env bash
# Records real gameplay for the decoding benchmark (bench/media/decode_bench): Freedoom played
# by chocolate-doom under Xvfb, driven by random xdotool key presses, grabbed with ffmpeg's
# x11grab at 640x360, 20 Hz. Each episode is written three times:
#   DIR/raw/ep_NNN.mkv        lossless (x264 -qp 0), the source of the two below
#   DIR/default/ep_NNN.mkv    "default x264": ffmpeg's libx264 defaults (CRF 23, preset medium,
#                             keyint 250, 3 B-frames, scene-cut keyframes)
#   DIR/optimized/ep_NNN.mkv  "optimized x264": owl video transcode $OPTIMIZED_ARGS (CRF 23, preset
#                             medium, keyframe every 7 frames, tune fastdecode, no B-frames, no scene
#                             cuts): the fastest setting of the sweep (docs/performance.md, Video decoding)
# Episodes already present are kept, so an interrupted run can be resumed.
# Episodes are recorded one at a time (recording several at once on a small machine makes the
# grabber repeat frames, and repeated frames are cheap to decode): after each recording the
# share of frames identical to the one before is measured (ffmpeg framemd5 of the lossless
# file); above --max-repeated percent (default 5) the episode is recorded again, once, and
# the script ends with exit 1 if it is still above. Encoding runs -j jobs at a time.
# --sweep also writes DIR/sweep/SETTING/ep_NNN.mkv for each training-encoding setting in SWEEP below
# (keyframe interval, tune fastdecode, CABAC, deblocking, reference frames), for decode_bench --sweep.
#
#   scripts/make_decode_bench_videos.sh                 # 8 episodes x 60 s (a few minutes)
#   scripts/make_decode_bench_videos.sh --paper         # the paper's size: 64 episodes x 5 min
#   scripts/make_decode_bench_videos.sh -n 4 -s 30 -j 2 -o /tmp/videos
#   scripts/make_decode_bench_videos.sh --sweep         # + the encoding sweep (re-encodes the raw episodes)
#   scripts/make_decode_bench_videos.sh --sweep-episodes 3 --sweep-only "k10 k7"   # a smaller sweep
# Needs: Xvfb, xdotool, chocolate-doom, freedoom, ffmpeg, and owl (OWL=path, default build/apps/owl/owl).
# Uses X displays :90 .. :90+j-1.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
episodes=8 seconds=60 jobs=2 out="" sweep=0 sweep_episodes=0 sweep_only="" max_repeated=5
# "optimized x264": the owl video transcode arguments of DIR/optimized (see docs/performance.md, Video decoding).
OPTIMIZED_ARGS="-k 7 --tune fastdecode"
# The sweep: NAME=owl video transcode arguments (CRF 23, preset medium, no B-frames, no scene cuts in all).
SWEEP=(
  "k30=-k 30"
  "k15=-k 15"
  "k10=-k 10"
  "k7=-k 7"
  "k5=-k 5"
  "k3=-k 3"
  "k1=-k 1"
  "k10-nocabac=-k 10 --params cabac=0"
  "k10-nodeblock=-k 10 --params no-deblock=1"
  "k10-ref1=-k 10 --params ref=1"
  "k10-fastdecode=-k 10 --tune fastdecode"
  "k7-fastdecode=-k 7 --tune fastdecode"
  "k5-fastdecode=-k 5 --tune fastdecode"
  "k3-fastdecode=-k 3 --tune fastdecode"
)
while [ $# -gt 0 ]; do
  case "$1" in
    -n) episodes="$2"; shift 2 ;;
    -s) seconds="$2"; shift 2 ;;
    -j) jobs="$2"; shift 2 ;;
    -o) out="$2"; shift 2 ;;
    --max-repeated) max_repeated="$2"; shift 2 ;;
    --paper) episodes=64; seconds=300; paper=1; shift ;;
    --sweep) sweep=1; shift ;;
    --sweep-episodes) sweep=1; sweep_episodes="$2"; shift 2 ;;  # only the first N episodes
    --sweep-only) sweep=1; sweep_only="$2"; shift 2 ;;           # only these settings, e.g. "k10 k7"
    -h|--help) sed -n '2,27p' "$0"; exit 0 ;;
    *) echo "unknown option $1" >&2; exit 2 ;;
  esac
done
[ -n "$out" ] || out="$root/build/bench-videos${paper:+-paper}"
[ "$jobs" -ge 1 ] && [ "$jobs" -le 10 ] || { echo "-j must be 1..10 (displays :90..:99)" >&2; exit 2; }
owl="${OWL:-$root/build/apps/owl/owl}"
doom=/usr/games/chocolate-doom
wad=/usr/share/games/doom/freedoom1.wad
for tool in Xvfb xdotool ffmpeg "$doom" "$owl"; do
  command -v "$tool" >/dev/null || { echo "missing: $tool" >&2; exit 1; }
done
[ -f "$wad" ] || { echo "missing: $wad (Debian package freedoom)" >&2; exit 1; }
mkdir -p "$out/raw" "$out/default" "$out/optimized" "$out/log"
work="$(mktemp -d)"
pids=()
cleanup() {
  for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done
  rm -rf "$work"
}
trap cleanup EXIT

# drive DISPLAY SECONDS SEED: random play (walk, turn, strafe, shoot, use) for SECONDS.
drive() {
  local display="$1" dur="$2"
  RANDOM="$3"
  local end=$((SECONDS + dur)) w
  w="$(DISPLAY=$display xdotool search --sync --class chocolate-doom | head -1)"
  DISPLAY=$display xdotool windowfocus "$w" key equal equal equal || true
  while [ "$SECONDS" -lt "$end" ]; do
    local r=$((RANDOM % 12)) t
    t="0.$((RANDOM % 9 + 1))"
    case $r in
      0|1|2|3) DISPLAY=$display xdotool keydown Up sleep "$t" sleep "$t" keyup Up ;;
      4) DISPLAY=$display xdotool keydown Up keydown Left sleep "$t" keyup Left keyup Up ;;
      5) DISPLAY=$display xdotool keydown Up keydown Right sleep "$t" keyup Right keyup Up ;;
      6) DISPLAY=$display xdotool keydown Left sleep "$t" keyup Left ;;
      7) DISPLAY=$display xdotool keydown Right sleep "$t" keyup Right ;;
      8) DISPLAY=$display xdotool keydown Control_L sleep 0.3 keyup Control_L ;;
      9) DISPLAY=$display xdotool key space ;;
      10) DISPLAY=$display xdotool keydown Alt_L keydown Left sleep "$t" keyup Left keyup Alt_L ;;
      11) DISPLAY=$display xdotool keydown Down sleep "$t" keyup Down ;;
    esac
  done
}

# repeated_percent FILE: share of frames identical to the previous frame (lossless input).
repeated_percent() {
  ffmpeg -nostdin -v error -i "$1" -an -f framemd5 - 2>/dev/null |
    awk -F, '!/^#/ { h = $NF; n++; if (n > 1 && h == prev) r++; prev = h } END { printf "%.1f", n ? 100 * r / n : 100 }'
}

# record N: record one episode on display :90 (one at a time).
record() {
  local n="$1" name display
  name="$(printf 'ep_%03d' "$n")"
  display=":90"
  local raw="$out/raw/$name.mkv" log="$out/log/$name.log"
  local slot=0
  if [ ! -s "$raw" ]; then
    local home="$work/home_$slot" xpid dpid
    mkdir -p "$home"
    Xvfb "$display" -screen 0 640x360x24 -nolisten tcp >>"$log" 2>&1 & xpid=$!
    sleep 1
    # A different map for each episode (E1M1..E4M9), skill 2.
    local ep=$(( (n / 9) % 4 + 1 )) map=$(( n % 9 + 1 ))
    HOME="$home" DISPLAY="$display" SDL_AUDIODRIVER=dummy "$doom" -iwad "$wad" -window -geometry 640x360 \
      -nosound -nomusic -skill 2 -warp "$ep" "$map" >>"$log" 2>&1 & dpid=$!
    sleep 2
    drive "$display" $((seconds + 3)) $((n * 7919 + 1)) >>"$log" 2>&1 & local drv=$!
    sleep 1
    ffmpeg -nostdin -v error -y -f x11grab -framerate 20 -video_size 640x360 -draw_mouse 0 -i "$display" \
      -t "$seconds" -r 20 -c:v libx264 -preset ultrafast -qp 0 "$raw.tmp.mkv" >>"$log" 2>&1
    mv "$raw.tmp.mkv" "$raw"
    kill "$drv" "$dpid" 2>/dev/null || true
    wait "$drv" "$dpid" 2>/dev/null || true
    kill "$xpid" 2>/dev/null || true
    wait "$xpid" 2>/dev/null || true
  fi
}

# encode N: the default and optimized encodings of a recorded episode.
encode() {
  local n="$1" name
  name="$(printf 'ep_%03d' "$n")"
  local raw="$out/raw/$name.mkv" log="$out/log/$name.log"
  local def="$out/default/$name.mkv" opt="$out/optimized/$name.mkv"
  if [ ! -s "$def" ]; then
    ffmpeg -nostdin -v error -y -i "$raw" -an -c:v libx264 -pix_fmt yuv420p "$def.tmp.mkv" >>"$log" 2>&1
    mv "$def.tmp.mkv" "$def"
  fi
  if [ ! -s "$opt" ]; then
    # shellcheck disable=SC2086
    "$owl" video transcode -q $OPTIMIZED_ARGS "$raw" "$opt.tmp.mkv" >>"$log" 2>&1
    mv "$opt.tmp.mkv" "$opt"
  fi
  echo "$name done"
}

echo "recording $episodes episodes of ${seconds}s into $out (one at a time; encoding $jobs at a time)"
bad=0
for ((n = 0; n < episodes; n++)); do
  name="$(printf 'ep_%03d' "$n")"
  record "$n"
  rep="$(repeated_percent "$out/raw/$name.mkv")"
  if awk -v r="$rep" -v m="$max_repeated" 'BEGIN { exit !(r > m) }'; then
    echo "$name: $rep% repeated frames (> $max_repeated%): recording again"
    rm -f "$out/raw/$name.mkv" "$out/default/$name.mkv" "$out/optimized/$name.mkv"
    record "$n"
    rep="$(repeated_percent "$out/raw/$name.mkv")"
    if awk -v r="$rep" -v m="$max_repeated" 'BEGIN { exit !(r > m) }'; then
      echo "$name: still $rep% repeated frames" >&2
      bad=1
    fi
  fi
  echo "$name recorded ($rep% repeated frames)"
done
seq 0 $((episodes - 1)) | xargs -P "$jobs" -I{} bash -c "$(declare -f encode); out='$out' owl='$owl' OPTIMIZED_ARGS='$OPTIMIZED_ARGS' encode {}"
du -sh "$out/default" "$out/optimized"

if [ "$sweep" = 1 ]; then
  # One job per (setting, episode), $jobs at a time.
  for entry in "${SWEEP[@]}"; do
    name="${entry%%=*}" args="${entry#*=}"
    if [ -n "$sweep_only" ] && [[ " $sweep_only " != *" $name "* ]]; then continue; fi
    mkdir -p "$out/sweep/$name"
    i=0
    for raw in "$out"/raw/ep_*.mkv; do
      case "$raw" in *.tmp.mkv) continue ;; esac
      i=$((i + 1))
      [ "$sweep_episodes" -gt 0 ] && [ "$i" -gt "$sweep_episodes" ] && break
      dst="$out/sweep/$name/$(basename "$raw")"
      # The setting of DIR/optimized is not encoded twice.
      if [ "$args" = "$OPTIMIZED_ARGS" ] && [ -s "$out/optimized/$(basename "$raw")" ] && [ ! -s "$dst" ]; then
        ln -f "$out/optimized/$(basename "$raw")" "$dst"
      fi
      [ -s "$dst" ] || printf '%s\t%s\t%s\n' "$args" "$raw" "$dst"
    done
  done | OWL="$owl" xargs -r -d '\n' -P "$jobs" -n 1 bash -c '
    IFS=$(printf "\t") read -r args raw dst <<<"$1"
    # shellcheck disable=SC2086
    "$OWL" video transcode -q $args "$raw" "$dst.tmp.mkv" >/dev/null && mv "$dst.tmp.mkv" "$dst" && echo "$dst"' _
  du -sh "$out"/sweep/*
fi
if [ "$bad" = 1 ]; then echo "some episodes have more than $max_repeated% repeated frames (machine too busy?)" >&2; exit 1; fi
