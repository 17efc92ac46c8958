#!/usr/bin/env bash
# The main job until the recorder lands: d2e rewrites a real OWA recording with
# its own MCAP writer, then inspects, checks and prints the result.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
owl="$root/build/apps/owl/owl"
src="${1:-$root/../shared/testdata/owamcap/0.5.1.mcap}"
out="${2:-${TMPDIR:-/tmp}/d2e-demo.mcap}"
echo "== owl mcap recover $src $out   (rewrites it with d2e's writer)"
"$owl" mcap recover "$src" "$out"
echo "== owl mcap info $out"
"$owl" mcap info "$out"
echo "== owl mcap doctor $out"
"$owl" mcap doctor "$out"
echo "== owl mcap cat --json -n 3 $out"
"$owl" mcap cat --json -n 3 "$out"
