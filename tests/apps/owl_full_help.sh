#!/usr/bin/env bash
# owl and owl-full (apps/owl/CMakeLists.txt): owl lists the same commands with the same help as owl-full, hands
# the libtorch/MuJoCo commands to owl-full, does not load libtorch itself, and says so when owl-full is missing;
# neither program loads libavformat/libavcodec, libhdf5 or libpulse before a command needs them.
#   owl_full_help.sh BUILD_DIR/apps/owl
set -euo pipefail
dir="$1"
owl="$dir/owl"
full="$dir/owl-full"
fail() { echo "FAIL: $*" >&2; exit 1; }

for group in "" corpus data idm mcap messages sim video; do
  # shellcheck disable=SC2086
  diff <("$owl" $group --help) <("$full" $group --help) >/dev/null || fail "owl $group --help differs from owl-full's"
done
for cmd in "idm train" "idm label" "sim list" "sim render"; do
  # shellcheck disable=SC2086
  diff <("$owl" $cmd --help) <("$full" $cmd --help) >/dev/null || fail "owl $cmd --help differs from owl-full's"
done
diff <("$owl" sim list --json) <("$full" sim list --json) >/dev/null || fail "owl sim list output differs"
if ldd "$owl" | grep -E 'libtorch|libc10|libmujoco|libOSMesa'; then
  fail "owl links libtorch or MuJoCo (they belong to owl-full only)"
fi
# libavformat/libavcodec, libhdf5 and libpulse are loaded on first use (util/shared_library.hpp), not at start-up.
for prog in "$owl" "$full"; do
  if readelf -d "$prog" | grep NEEDED | grep -E 'libavformat|libavcodec|libhdf5|libpulse'; then
    fail "$prog loads FFmpeg's libavformat/libavcodec, libhdf5 or libpulse at start-up"
  fi
done

tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
cp "$owl" "$tmp/owl"
set +e
msg="$("$tmp/owl" sim list 2>&1)"
rc=$?
set -e
[ "$rc" -eq 1 ] || fail "owl sim list without owl-full: exit $rc, expected 1"
grep -q "needs owl-full" <<<"$msg" || fail "no clear message without owl-full: $msg"
"$tmp/owl" mcap --help >/dev/null || fail "owl mcap --help needs owl-full"
echo "owl and owl-full agree"
