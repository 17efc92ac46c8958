#!/usr/bin/env bash
# d2e tests: the formatting check (scripts/format.sh --check), the default ctest suite (everything not labelled slow), then the
# libFuzzer targets (MCAP reader, OWA messages, .npy, safetensors) for a bounded time. Exits non-zero on any failure.
#   scripts/test.sh            default suite + fuzzing (FUZZ_SECONDS=60: 2 x 60 s in all, split by weight)
#   FUZZ_SECONDS=0 scripts/test.sh   skip fuzzing
#   scripts/test.sh -L slow    pass extra arguments to ctest (e.g. the slow tests)
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
jobs="${JOBS:-$(nproc)}"
# Formatting first: cheap, and a failure names the files (scripts/format.sh fixes them).
if [ "$#" -eq 0 ]; then
  scripts/format.sh --check
fi
if [ "$#" -gt 0 ]; then
  ctest --test-dir build --output-on-failure -j "$jobs" "$@"
else
  ctest --test-dir build --output-on-failure -j "$jobs" -LE slow
fi
fuzz_seconds="${FUZZ_SECONDS:-60}"
if [ "$fuzz_seconds" -gt 0 ] && [ "$#" -eq 0 ]; then
  scripts/fuzz.sh "$fuzz_seconds"
fi
