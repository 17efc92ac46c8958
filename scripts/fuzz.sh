#!/usr/bin/env bash
# Runs every libFuzzer target in build-fuzz/ within a budget of 2 x SECONDS in all (default 60: 120 s,
# what the two MCAP/OWA targets had at SECONDS each before the .npy and safetensors targets came), split
# by weight: fuzz_mcap_reader 8, fuzz_owa_messages 6, fuzz_npy_reader 3, fuzz_safetensors_reader 3, any
# other target 3 (60: 48 + 36 + 18 + 18 s); every target gets at least 1 s. Seeds: valid MCAP files
# written by d2e's writer, small .npy and safetensors files (see below). Any crash, leak or sanitizer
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
weight_of() {
  case "$1" in
    fuzz_mcap_reader) echo 8 ;;
    fuzz_owa_messages) echo 6 ;;
    *) echo 3 ;;
  esac
}
total=$((2 * seconds))
weights=0
for t in "${targets[@]}"; do
  [ -x "$t" ] && weights=$((weights + $(weight_of "$(basename "$t")")))
done
# A .npy file: major version, header dict, data bytes (printf escapes).
npy_seed() {
  local dict="$3" n
  n=${#dict}
  {
    printf '\x93NUMPY'
    printf "\\x$(printf %02x "$2")\\x00"
    if [ "$2" = 1 ]; then
      printf "\\x$(printf %02x $((n & 255)))\\x$(printf %02x $((n >> 8)))"
    else
      printf "\\x$(printf %02x $((n & 255)))\\x$(printf %02x $((n >> 8 & 255)))\\x00\\x00"
    fi
    printf '%s' "$dict"
    printf "$4"
  } > "$1"
}
# A safetensors file: header JSON, data bytes (printf escapes).
safetensors_seed() {
  local n=${#2}
  {
    printf "\\x$(printf %02x $((n & 255)))\\x$(printf %02x $((n >> 8)))\\x00\\x00\\x00\\x00\\x00\\x00"
    printf '%s' "$2"
    printf "$3"
  } > "$1"
}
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
    fuzz_npy*)
      npy_seed "$seeds/f4-2x3.npy" 1 "{'descr': '<f4', 'fortran_order': False, 'shape': (2, 3), }          "$'\n' \
        '\x00\x00\x80\x3f\x00\x00\x00\x40\x00\x00\x40\x40\x00\x00\x80\x40\x00\x00\xa0\x40\x00\x00\xc0\x40'
      npy_seed "$seeds/u1-4.npy" 2 "{'descr': '|u1', 'fortran_order': False, 'shape': (4,), }"$'\n' '\x01\x02\x03\x04'
      npy_seed "$seeds/i8-scalar.npy" 3 "{'descr': '<i8', 'fortran_order': False, 'shape': (), }"$'\n' \
        '\x07\x00\x00\x00\x00\x00\x00\x00'
      npy_seed "$seeds/u1-2x0x3.npy" 1 "{'shape': (2L, 0L, 3L), 'fortran_order': False, 'descr': '|u1'}" '' ;;
    fuzz_safetensors*)
      safetensors_seed "$seeds/f32-2x2.safetensors" \
        '{"__metadata__":{"format":"pt"},"a":{"dtype":"F32","shape":[2,2],"data_offsets":[0,16]}}' \
        '\x00\x00\x80\x3f\x00\x00\x00\x40\x00\x00\x40\x40\x00\x00\x80\x40'
      safetensors_seed "$seeds/two.safetensors" \
        '{"b":{"dtype":"I64","shape":[1],"data_offsets":[0,8]},"c":{"dtype":"U8","shape":[3],"data_offsets":[8,11]}}' \
        '\x01\x00\x00\x00\x00\x00\x00\x00\x01\x02\x03'
      # once accepted: an element count x dtype size that wraps to 0 bytes (fixed with overflow checks)
      safetensors_seed "$seeds/wrap-f64.safetensors" \
        '{"a":{"dtype":"F64","shape":[2305843009213693952],"data_offsets":[0,0]}}' ''
      # once undefined behaviour: a dimension literal past 2^64, which the JSON parser keeps as a double
      safetensors_seed "$seeds/huge-dim.safetensors" \
        '{"a":{"dtype":"F64","shape":[115292150460684604606846976],"data_offsets":[0,0]}}' '' ;;
  esac
  secs=$((total * $(weight_of "$name") / weights))
  ((secs >= 1)) || secs=1
  echo "fuzz: $name for ${secs}s"
  rc=0
  "$t" -max_total_time="$secs" -max_len=65536 -rss_limit_mb=2048 -timeout=10 \
       -artifact_prefix=build-fuzz/artifacts/ -print_final_stats=1 "$corpus" "$seeds" \
       > "build-fuzz/$name.log" 2>&1 || rc=$?
  tail -n 25 "build-fuzz/$name.log"
  if [ "$rc" -ne 0 ]; then
    echo "fuzz: $name FAILED (exit $rc); inputs in build-fuzz/artifacts/" >&2
    exit 1
  fi
done
echo "fuzz: all targets clean"
