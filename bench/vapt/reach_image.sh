#!/usr/bin/env bash
# Issue 26 item 1: does the from-scratch policy read the reach marker's position from the camera? Camera-only
# reach (no oracle goal), closed loop (--chunk 1), trained from scratch on the expert's demos and evaluated on
# 50 seeded episodes (the seeds docs/results/vapt.md uses). Each VARIANT changes one thing (docs/results/
# vapt-image.md has the table); a variant whose evaluation exists is skipped and an interrupted training continues
# from its checkpoint, so a rerun resumes. The train time of a resumed variant is its last invocation's.
#   bench/vapt/reach_image.sh OUT [VARIANT ...]        (default: all, in the order below)
# Variants on the scene before its stem was made visible (OUT/scenes-thin: a 0.6 cm stem at 35 % opacity):
# base (micro64, patchify, constant lr 1e-3, 1500 steps), patch4, stem (conv stem), stem-shift (+ --shift 4),
# base-6k (base for 6000 steps), base-cos (cosine schedule with 200 warm-up steps, 6000 steps), stem-cos,
# stem-cos-5k (5000 demos, not 1000).
# On the scenes of the tree (sim/scenes, the opaque 1.2 cm stem): visible (stem-cos's recipe), shadow (the same
# with the key light casting shadows, OUT/scenes-shadow), two-view (visible with the second camera, topdown, as a
# second image: owl sim demos --second-view), visible-128 (128 px demos, micro128s: a 4-layer conv
# stem to 16 px patches, the same 16 image tokens), tiny-stem (the tiny preset with the conv stem, 5000
# demos, lr 3e-4, 6000 steps).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
[ $# -ge 1 ] || { sed -n 2,16p "$0" | sed 's/^# \{0,1\}//'; exit 2; }
OUT="$1"
shift
VARIANTS=("$@")
[ ${#VARIANTS[@]} -gt 0 ] ||
  VARIANTS=(base patch4 stem stem-shift base-6k base-cos stem-cos stem-cos-5k visible shadow two-view visible-128 tiny-stem)
OWL="$root/build/apps/owl/owl"
[ -x "$OWL" ] || { echo "reach_image.sh: $OWL missing (run scripts/setup.sh)" >&2; exit 1; }
mkdir -p "$OUT"
cd "$OUT"
# micro64: a 64 px ViT of one 64-wide layer and a 2-layer 64-wide LM (about 1/20 of tiny's compute)
cat >micro64.json <<'EOF'
{"preset": "tiny", "name": "micro64",
 "vision": {"image_size": 64, "patch_size": 8, "hidden": 64, "layers": 1, "heads": 2, "mlp": 128},
 "lm": {"hidden": 64, "layers": 2, "heads": 2, "kv_heads": 1, "ffn": 128}}
EOF
sed 's/"patch_size": 8/"patch_size": 4/; s/"micro64"/"micro64-p4"/' micro64.json >micro64p4.json
sed 's/"mlp": 128}/"mlp": 128, "conv_stem": 3}/; s/"micro64"/"micro64-stem"/' micro64.json >micro64s.json
echo '{"preset": "tiny", "name": "tiny-stem", "vision": {"conv_stem": 3}}' >tiny-stem.json
# micro128s: 128 px frames, 16 px patches after a 4-layer conv stem: the same 16 tokens as micro64
sed 's/"image_size": 64, "patch_size": 8/"image_size": 128, "patch_size": 16/; s/"mlp": 128}/"mlp": 128, "conv_stem": 4}/; s/"micro64"/"micro128-stem"/' \
  micro64.json >micro128s.json
rm -rf scenes-thin scenes-shadow
cp -r "$root/sim/scenes" scenes-thin
cp -r "$root/sim/scenes" scenes-shadow
sed -i 's|size="0.006 0.5" pos="0 0 -0.5" rgba="0.8 0.1 0.1 1"|size="0.003 0.5" pos="0 0 -0.5" rgba="0.95 0.1 0.1 0.35"|' \
  scenes-thin/reach.xml
sed -i 's|<quality offsamples="0"/>|<quality offsamples="0" shadowsize="1024"/>|; /name="key"/s|castshadow="false"|castshadow="true"|' \
  scenes-shadow/arm.xml
grep -q 'rgba="0.95 0.1 0.1 0.35"' scenes-thin/reach.xml && grep -q 'castshadow="true"' scenes-shadow/arm.xml ||
  { echo "reach_image.sh: the scene edits did not apply (sim/scenes changed?)" >&2; exit 1; }
demos() {  # SCENES N [SIZE] [VIEWS] -> the folder
  local size=${3:-64} views=${4:-1} flags=()
  local dir="reach$2-$(basename "$1")"
  [ "$size" = 64 ] || dir="$dir-$size"
  [ "$views" = 1 ] || { dir="$dir-2v"; flags=(--second-view); }
  [ -f "$dir/dataset.json" ] ||
    D2E_SIM_SCENES="$PWD/$1" "$OWL" sim demos reach -n "$2" --seed 0 --size "$size" "${flags[@]}" -q -o "$dir" \
      >/dev/null
  echo "$dir"
}
echo "commit $(git -C "$root" rev-parse --short HEAD), $(nproc) cores, load $(cut -d' ' -f1-3 /proc/loadavg)," \
  "$(date -u +%FT%TZ)"
run() {  # NAME SCENES N[xSIZE][v2] FLAGS...: N demos (SIZE px, default 64; v2: with the second camera) rendered
  # from SCENES, evaluated in them
  local name=$1 scenes=$2 demos spec=${3%v2} size=64 views=1 given=$3
  [ "$spec" = "$3" ] || views=2
  [[ $spec != *x* ]] || size=${spec#*x}
  shift 3
  if [ ! -f "$name.eval.json" ]; then
    demos=$(demos "$scenes" "${spec%x*}" "$size" "$views")
    local t0 t1
    t0=$(date +%s.%N)
    local resume=()  # an interrupted run (Ctrl-C, SIGTERM, the end of a session) continues from its checkpoint
    [ ! -f "$name/train_state.json" ] || resume=(--resume)
    D2E_SIM_SCENES="$PWD/$scenes" "$OWL" sim train "$demos" -o "$name" --seed 0 --threads 2 --chunk 1 "$@" \
      "${resume[@]}" >>"$name.log" 2>&1
    t1=$(date +%s.%N)
    python3 -c "print(f'{$t1 - $t0:.0f}')" >"$name.seconds"
    D2E_SIM_SCENES="$PWD/$scenes" "$OWL" sim eval --policy "$name" -t reach -k 50 --seed 1000000 -q \
      --json "$name.eval.json" >"$name.eval.txt"
  fi
  python3 - "$name" "$scenes $given" "$*" <<'EOF'
import json, sys
name, demos, flags = sys.argv[1:4]
cfg, ev = json.load(open(f"{name}/config.json")), json.load(open(f"{name}.eval.json"))
t = ev["tasks"][0]
print(f"{name:12s} {demos:20s} {flags}: train {open(name + '.seconds').read().strip()} s, "
      f"L1 {cfg['first_loss']:.3f} -> {cfg['final_loss']:.3f}, reach {t['successes']}/{t['episodes']} "
      f"({100 * t['rate']:.0f} %; 95 % interval {100 * t['ci95'][0]:.1f}-{100 * t['ci95'][1]:.1f}), "
      f"steps {t['mean_steps']:.1f} (successes)")
EOF
}
rm -rf scenes-tree
cp -r "$root/sim/scenes" scenes-tree
micro=(--backbone micro64.json --lr 1e-3)
constant=(--schedule constant)  # owl sim train's default became cosine after these runs
cosine=(--steps 6000 --schedule cosine --warmup 200)
for v in "${VARIANTS[@]}"; do
  case "$v" in
    base) run base scenes-thin 1000 "${micro[@]}" "${constant[@]}" --steps 1500 ;;
    patch4) run patch4 scenes-thin 1000 --backbone micro64p4.json --lr 1e-3 "${constant[@]}" --steps 1500 ;;
    stem) run stem scenes-thin 1000 --backbone micro64s.json --lr 1e-3 "${constant[@]}" --steps 1500 ;;
    stem-shift)
      run stem-shift scenes-thin 1000 --backbone micro64s.json --lr 1e-3 "${constant[@]}" --steps 1500 --shift 4
      ;;
    base-6k) run base-6k scenes-thin 1000 "${micro[@]}" "${constant[@]}" --steps 6000 ;;
    base-cos) run base-cos scenes-thin 1000 "${micro[@]}" "${cosine[@]}" ;;
    stem-cos) run stem-cos scenes-thin 1000 --backbone micro64s.json --lr 1e-3 "${cosine[@]}" ;;
    stem-cos-5k) run stem-cos-5k scenes-thin 5000 --backbone micro64s.json --lr 1e-3 "${cosine[@]}" ;;
    visible) run visible scenes-tree 1000 --backbone micro64s.json --lr 1e-3 "${cosine[@]}" ;;
    shadow) run shadow scenes-shadow 1000 --backbone micro64s.json --lr 1e-3 "${cosine[@]}" ;;
    two-view) run two-view scenes-tree 1000v2 --backbone micro64s.json --lr 1e-3 "${cosine[@]}" ;;
    visible-128) run visible-128 scenes-tree 1000x128 --backbone micro128s.json --lr 1e-3 "${cosine[@]}" ;;
    tiny-stem) run tiny-stem scenes-tree 5000 --backbone tiny-stem.json --lr 3e-4 "${cosine[@]}" ;;
    *)
      echo "reach_image.sh: unknown variant '$v'" >&2
      exit 2
      ;;
  esac
done
