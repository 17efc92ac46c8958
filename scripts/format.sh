#!/usr/bin/env bash
# d2e C++ formatting with the repository's .clang-format (clang-format 14).
#   scripts/format.sh           format every tracked C++ file under src apps tests bench fuzz in place
#   scripts/format.sh --check   change nothing; list the files that are not formatted, exit 1 if any
# CLANG_FORMAT=... picks another binary (default: clang-format-14, else clang-format).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"

check=0
case "${1:-}" in
  "") ;;
  --check) check=1 ;;
  -h|--help) sed -n '2,5p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
  *) echo "format.sh: unknown argument '$1' (use --check or nothing)" >&2; exit 2 ;;
esac

cf="${CLANG_FORMAT:-}"
if [ -z "$cf" ]; then
  cf="$(command -v clang-format-14 || command -v clang-format || true)"
fi
if [ -z "$cf" ]; then
  echo "format.sh: clang-format not found (apt-get install clang-format)" >&2
  exit 2
fi

mapfile -t files < <(git ls-files -- src apps tests bench fuzz | grep -E '\.(cpp|hpp|h|cc)$')
if [ "$check" -eq 0 ]; then
  printf '%s\0' "${files[@]}" | xargs -0 -n 50 "$cf" -i --style=file
  exit 0
fi

# clang-format over all files (50 per run); it reports "FILE:LINE:COL: error: code should be
# clang-formatted" for each file that differs (one per file with --ferror-limit=1).
report="$(printf '%s\0' "${files[@]}" |
  xargs -0 -n 50 "$cf" --style=file --dry-run --Werror --ferror-limit=1 2>&1 >/dev/null || true)"
bad="$(printf '%s\n' "$report" | sed -n 's/^\([^:]*\):[0-9]*:[0-9]*: error: code should be clang-formatted.*/\1/p' | sort -u)"
if printf '%s\n' "$report" | grep -q ': error:' && [ -z "$bad" ]; then
  printf '%s\n' "$report" >&2  # clang-format itself failed (bad .clang-format, unreadable file)
  exit 2
fi
if [ -n "$bad" ]; then
  printf '%s\n' "$bad"
  echo "format.sh: the files above are not formatted; run scripts/format.sh" >&2
  exit 1
fi
