#!/usr/bin/env bash
# The README's examples must run as written (issue 27). Every fenced ```sh block of README.md that
# follows a line `<!-- tested: tests/apps/readme_examples.sh ... -->` is run, in order, with bash -e
# in a fresh scratch folder that holds what the README's reader has at that point: the recording
# scripts/demo.sh made (d2e-demo/doom.mcap + .mkv, copied from the apps.demo_script test's output)
# and the repository's models/ folder; build/apps/owl and build/apps/ocap come first on the PATH.
# A failing command fails the test, and so does a README with no marked block.
#
# usage: readme_examples.sh SOURCE_DIR BUILD_DIR DEMO_PREFIX SCRATCH
set -euo pipefail
src=$1 build=$2 demo=$3 scratch=$4
readme=$src/README.md
die() { echo "readme_examples.sh: $*" >&2; exit 1; }
[ -f "$readme" ] || die "$readme is missing"
for f in "$demo.mcap" "$demo.mkv"; do
  [ -f "$f" ] || die "$f is missing (the test apps.demo_script records it: ctest -R '^apps\.demo_script$')"
done
[ -x "$build/apps/owl/owl" ] || die "$build/apps/owl/owl is missing (build the owl target)"

rm -rf "$scratch"
mkdir -p "$scratch/d2e-demo"
cp "$demo.mcap" "$demo.mkv" "$scratch/d2e-demo/"
cp -r "$src/models" "$scratch/models"

# The marked blocks, each as its own script (line numbers kept for the messages).
count=$(python3 - "$readme" "$scratch" <<'PY'
import sys
readme, scratch = sys.argv[1:3]
lines = open(readme, encoding="utf-8").read().split("\n")
marker = "<!-- tested: tests/apps/readme_examples.sh"
blocks, i = [], 0
while i < len(lines):
    if lines[i].startswith(marker):
        j = i + 1
        while j < len(lines) and not lines[j].strip():
            j += 1
        if j >= len(lines) or lines[j].strip() != "```sh":
            sys.exit(f"{readme}:{i + 1}: a tested marker must be followed by a ```sh block")
        k = j + 1
        while k < len(lines) and lines[k].strip() != "```":
            k += 1
        if k >= len(lines):
            sys.exit(f"{readme}:{j + 1}: the ```sh block is not closed")
        blocks.append((j + 2, lines[j + 1:k]))
        i = k
    i += 1
if not blocks:
    sys.exit(f"{readme}: no block marked '{marker} ... -->'")
for n, (first, body) in enumerate(blocks):
    with open(f"{scratch}/block{n}.sh", "w") as f:
        f.write(f"# README.md line {first}\n" + "\n".join(body) + "\n")
print(len(blocks))
PY
)

export PATH="$build/apps/owl:$build/apps/ocap:$PATH"
cd "$scratch"
for n in $(seq 0 $((count - 1))); do
  b=block$n.sh
  echo "== README block $n ($(head -1 "$b" | cut -c3-))"
  bash -euo pipefail -x "$b" || die "a command of README block $n failed ($(head -1 "$b" | cut -c3-); the trace is above)"
done
echo "README examples: $count blocks ran, every command succeeded"
