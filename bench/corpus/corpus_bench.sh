#!/usr/bin/env bash
# Corpus recording throughput and CPU by component, per game, on this machine.
#
#   bench/corpus/corpus_bench.sh [BUILD_DIR] [SECONDS]      (default: build, 15 s per episode)
#
# 1. Every game alone (-j 1), one episode of SECONDS: gameplay seconds per wall second (readiness
#    and shutdown included), CPU seconds per gameplay second of the game, Xvfb, the recorder's
#    threads (grabber + encoder + input listener + writer) and the player thread, dropped frames and
#    repeated-frame fraction.
# 2. Every game at once with -j 1 and then -j 2 (JOBS="1 3" for others): gameplay-min per wall-min,
#    as a ratio against -j 1 measured in this same run.
# The machine's load (uptime) is printed before and after: on a shared machine it dominates.
set -euo pipefail
BUILD=${1:-build}
SECONDS_PER=${2:-15}
OWL="$BUILD/apps/owl/owl"
TMP=$(mktemp -d /tmp/d2e_corpus_bench.XXXXXX)
trap 'rm -rf "$TMP"' EXIT
LENIENT="--max-drops 1 --max-repeated 1 --retries 0 -q"

echo "# corpus_bench: $(nproc) cores, $(uname -r), commit $(git rev-parse --short HEAD 2>/dev/null || echo '?')"
echo "# load before: $(uptime)"
GAMES=$("$OWL" corpus profiles | awk '$NF=="[installed]"{print $1}')

printf "%-10s %6s %6s %7s | %-36s | %5s %6s\n" game play_s wall_s gp/wall "CPU s per gameplay s: game xvfb rec player" drops repeat
for g in $GAMES; do
  "$OWL" corpus record "$g" --seconds "$SECONDS_PER" -o "$TMP/$g" $LENIENT > "$TMP/$g.log" 2>&1 || true
  [ -f "$TMP/$g/manifest.json" ] || { echo "$g: no manifest:"; tail -5 "$TMP/$g.log"; continue; }
  python3 - "$TMP/$g/manifest.json" <<'PY'
import json, sys
m = json.load(open(sys.argv[1]))
e = m["episodes"][0]
d = max(e.get("duration_s", 0), 1e-9)
c = e.get("cpu_s", {})
print("%-10s %6.1f %6.1f %7.2f | game %5.2f xvfb %4.2f rec %4.2f player %5.3f | %5d %5.1f%% %s" % (
    e["game"], e.get("duration_s", 0), e["wall_s"], e.get("duration_s", 0) / e["wall_s"],
    c.get("game", 0) / d, c.get("xvfb", 0) / d, c.get("recorder", 0) / d, c.get("player", 0) / d,
    e.get("drops", 0), 100 * e.get("repeated_fraction", 0), "" if e["status"] == "ok" else e["status"]))
PY
done

echo
echo "# every game, one episode each, ${SECONDS_PER} s: parallel episodes"
printf "%-4s %8s %8s %12s %8s %6s\n" j play_min wall_min gp/wall_min ratio drops
BASE=""
for j in ${JOBS:-1 2}; do
  "$OWL" corpus record --all --seconds "$SECONDS_PER" -j "$j" -o "$TMP/all$j" $LENIENT > /dev/null 2>&1 || true
  R=$(python3 - "$TMP/all$j/manifest.json" <<'PY'
import json, sys
m = json.load(open(sys.argv[1]))
play = sum(e.get("duration_s", 0) for e in m["episodes"])
drops = sum(e.get("drops", 0) for e in m["episodes"])
print(play / 60, m["wall_s"] / 60, drops)
PY
)
  read -r PLAY WALL DROPS <<< "$R"
  RATE=$(python3 -c "print($PLAY / $WALL)")
  [ -z "$BASE" ] && BASE=$RATE
  printf "%-4s %8.2f %8.2f %12.2f %8.2f %6d\n" "$j" "$PLAY" "$WALL" "$RATE" "$(python3 -c "print($RATE / $BASE)")" "$DROPS"
done
echo "# load after: $(uptime)"
