#!/usr/bin/env bash
# d2e setup: installs every Debian and npm package the project needs (only the
# missing ones), then configures and builds a Release build in build/ and the
# fuzz targets in build-fuzz/. Safe to run again: it then only rebuilds.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
jobs="${JOBS:-$(nproc)}"

log() { printf '[setup] %s\n' "$*"; }

# 1. Debian packages
mapfile -t pkgs < <(grep -v '^\s*#' scripts/packages.txt | grep -v '^\s*$')
missing=()
for p in "${pkgs[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if ((${#missing[@]})); then
  log "installing ${#missing[@]} Debian packages: ${missing[*]}"
  sudo_cmd=""
  [ "$(id -u)" -eq 0 ] || sudo_cmd="sudo"
  $sudo_cmd apt-get update -q
  DEBIAN_FRONTEND=noninteractive $sudo_cmd apt-get install -y -q --no-install-recommends "${missing[@]}"
else
  log "Debian packages: all ${#pkgs[@]} present"
fi

# 2. npm packages for the interoperability tests (@mcap/core, the TypeScript reference)
if [ ! -f tests/interop/package.json ]; then
  log "npm packages: none needed"
elif [ ! -d tests/interop/node_modules/@mcap/core ] || [ tests/interop/package.json -nt tests/interop/node_modules ]; then
  log "installing npm packages in tests/interop"
  (cd tests/interop && npm install --no-audit --no-fund --loglevel=error && touch node_modules)
else
  log "npm packages: present"
fi

# 3. Release build
log "building build/ (Release)"
cmake -S . -B build -G Ninja -DCMAKE_BUILD_TYPE=Release
cmake --build build -j "$jobs"

# 4. Fuzz targets (clang, libFuzzer, ASan+UBSan)
log "building build-fuzz/ (clang, libFuzzer, ASan+UBSan)"
CC=clang CXX=clang++ cmake -S . -B build-fuzz -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DD2E_BUILD_FUZZ=ON -DD2E_BUILD_TESTS=OFF -DD2E_BUILD_BENCH=OFF -DD2E_BUILD_APPS=OFF
cmake --build build-fuzz -j "$jobs"
log "done: run scripts/test.sh"
