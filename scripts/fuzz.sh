#!/usr/bin/env bash
# Runs every libFuzzer target in build-fuzz/ for SECONDS each (default 60), from a
# seed corpus of valid MCAP files written by d2e's writer (see below). Any crash, leak or sanitizer
# report fails the script; the crashing input is kept in build-fuzz/artifacts/.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
seconds="${1:-60}"
shared="${D2E_SHARED_DIR:-$root/../shared}"
shopt -s nullglob
targets=(build-fuzz/fuzz/fuzz_*)
if ((${#targets[@]} == 0)); then
  echo "fuzz: no targets in build-fuzz/fuzz (run scripts/setup.sh)" >&2
  exit 1
fi
for t in "${targets[@]}"; do
  [ -x "$t" ] || continue
  name="$(basename "$t")"
  corpus="build-fuzz/corpus/$name"
  seeds="build-fuzz/seeds/$name"
  mkdir -p "$corpus" "$seeds" build-fuzz/artifacts
  case "$name" in
    fuzz_mcap*)
      # The conformance .mcap files in ../shared are Git LFS pointers, so the seeds
      # are written with d2e's writer (normal build in build/): every conformance
      # variant, and small multi-chunk files with each compression.
      if [ -x build/tests/mcap/mcap_fuzz_seeds ]; then
        build/tests/mcap/mcap_fuzz_seeds "$seeds" > /dev/null
      else
        echo "fuzz: warning: build/tests/mcap/mcap_fuzz_seeds missing (build build/ first): fewer seeds" >&2
      fi
      if [ -x build/tests/interop/mcap_interop_tool ]; then
        for c in zstd lz4 none; do
          build/tests/interop/mcap_interop_tool write "$seeds/interop-$c.mcap" --compression "$c" --small
        done
        build/tests/interop/mcap_interop_tool write "$seeds/interop-unchunked.mcap" --compression none --unchunked --small
      fi
      cp -f "$shared"/testdata/owamcap/*.mcap "$seeds"/ 2>/dev/null || true
      cp -f fuzz/regressions/* "$seeds"/ 2>/dev/null || true
      rm -f "$seeds/README.md" ;;
  esac
  echo "fuzz: $name for ${seconds}s"
  rc=0
  "$t" -max_total_time="$seconds" -max_len=65536 -rss_limit_mb=2048 -timeout=10 \
       -artifact_prefix=build-fuzz/artifacts/ -print_final_stats=1 "$corpus" "$seeds" \
       > "build-fuzz/$name.log" 2>&1 || rc=$?
  tail -n 25 "build-fuzz/$name.log"
  if [ "$rc" -ne 0 ]; then
    echo "fuzz: $name FAILED (exit $rc); inputs in build-fuzz/artifacts/" >&2
    exit 1
  fi
done
echo "fuzz: all targets clean"
