#!/bin/bash
# IDM training benchmark: d2e (libtorch C++) vs the same architecture and batch in Python PyTorch.
#   bench/idm/run.sh [BUILD_DIR] [ROUNDS]
# SPECS="preset batch seq;..." (default "tiny 2 1024;small 1 1024"), THREADS (default nproc), STEPS (3),
# PRECISIONS (default "fp32 bf16": bf16 is the forward pass under bfloat16 autocast on both sides, what
# `owl idm train --precision bf16` does and the one line `torch.autocast("cpu", dtype=torch.bfloat16)` in PyTorch).
# D2E_OMP (default PASSIVE: the OMP_WAIT_POLICY that `owl` gives owl-full, apps/owl/main.cpp) and TORCH_OMP
# (default: unset, PyTorch's own default, i.e. libgomp spinning) set OMP_WAIT_POLICY for each side.
# For each spec: ROUNDS interleaved rounds of (d2e, pytorch), each a process running 1 warm-up
# + STEPS timed training steps; reports the best step time of each, the ratio d2e/pytorch, tokens/s,
# and d2e's MFU against the matmul peak of that precision (fp32 or bf16, 1024x1024) measured by the d2e
# processes of the same rows. Then peak
# memory for tiny at sequence length 2048, and the data-wait share of `owl idm train` with one
# frame-loader worker on FSL data built from testdata/owamcap. Prints the machine load first.
set -euo pipefail
BUILD=${1:-build}
ROUNDS=${2:-3}
THREADS=${THREADS:-$(nproc)}
STEPS=${STEPS:-3}
PY=/usr/bin/python3
HERE=$(cd "$(dirname "$0")" && pwd)
BENCH=$BUILD/bench/idm/idm_train_bench
OWL=$BUILD/apps/owl/owl
echo "machine: $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs); load before: $(cut -d' ' -f1-3 /proc/loadavg)"
D2E_OMP=${D2E_OMP-PASSIVE}
TORCH_OMP=${TORCH_OMP-}
echo "commit: $(git -C "$HERE" rev-parse --short HEAD); threads $THREADS; $ROUNDS rounds x $STEPS steps; OMP_WAIT_POLICY d2e ${D2E_OMP:-default}, pytorch ${TORCH_OMP:-default}"
jget() { $PY -c "import json,sys; print(json.loads(sys.argv[1])[sys.argv[2]])" "$1" "$2"; }
printf "%-6s %5s %5s %4s | %10s %10s %7s | %9s %9s | %8s %6s\n" preset batch seq prec d2e_s torch_s ratio d2e_tok/s torch_tok/s peak_GF MFU
IFS=';' read -ra SPEC_LIST <<< "${SPECS:-tiny 2 1024;small 1 1024}"
read -ra PREC_LIST <<< "${PRECISIONS:-fp32 bf16}"
for spec in "${SPEC_LIST[@]}"; do
  [ -n "${spec// /}" ] || continue  # SPECS=" ": no timing rows (memory and data wait only)
  set -- $spec
  for prec in "${PREC_LIST[@]}"; do
    best_d=1e9; best_p=1e9; line_d=""; peak=0
    peak_key=matmul_gflops
    [ "$prec" = bf16 ] && peak_key=matmul_gflops_bf16
    for r in $(seq "$ROUNDS"); do
      d=$(env ${D2E_OMP:+OMP_WAIT_POLICY=$D2E_OMP} "$BENCH" --preset "$1" --batch "$2" --seq "$3" --steps "$STEPS" \
        --threads "$THREADS" --precision "$prec" --peak)
      p=$(env ${TORCH_OMP:+OMP_WAIT_POLICY=$TORCH_OMP} $PY "$HERE/pytorch_step.py" --preset "$1" --batch "$2" --seq "$3" \
        --steps "$STEPS" --threads "$THREADS" --precision "$prec")
      sd=$(jget "$d" step_s_best); sp=$(jget "$p" step_s_best)
      if $PY -c "import sys; sys.exit(0 if float(sys.argv[1]) < float(sys.argv[2]) else 1)" "$sd" "$best_d"; then best_d=$sd; line_d=$d; fi
      if $PY -c "import sys; sys.exit(0 if float(sys.argv[1]) < float(sys.argv[2]) else 1)" "$sp" "$best_p"; then best_p=$sp; fi
      pk=$(jget "$d" "$peak_key")
      peak=$($PY -c "print(max(float('$peak'), float('$pk')))")
    done
    $PY - "$line_d" "$best_d" "$best_p" "$peak" "$1" "$2" "$3" "$prec" <<'EOF'
import json, sys
d = json.loads(sys.argv[1]); bd, bp, peak = map(float, sys.argv[2:5])
tok = int(sys.argv[6]) * int(sys.argv[7])
mfu = d["train_gflop_per_step"] / bd / peak
print(f"{sys.argv[5]:<6} {sys.argv[6]:>5} {sys.argv[7]:>5} {sys.argv[8]:>4} | {bd:10.3f} {bp:10.3f} {bd / bp:7.3f} | "
      f"{tok / bd:9.0f} {tok / bp:9.0f} | {peak:8.1f} {mfu:6.1%}")
EOF
  done
done
echo "peak memory, tiny, batch 1, seq 2048 (VmHWM / ru_maxrss of the process):"
m=$("$BENCH" --preset tiny --batch 1 --seq 2048 --steps 1 --threads "$THREADS" --memory)
mp=$($PY "$HERE/pytorch_step.py" --preset tiny --batch 1 --seq 2048 --steps 1 --threads "$THREADS" --memory)
mg=$("$BENCH" --preset tiny --batch 1 --seq 2048 --steps 1 --threads "$THREADS" --memory --glibc-malloc)
echo "  d2e $(jget "$m" peak_rss_mb) MB (with glibc's malloc defaults: $(jget "$mg" peak_rss_mb) MB)," \
  "pytorch $(jget "$mp" peak_rss_mb) MB"
# data wait with one worker: real FSL data (K = 16 for tiny)
T=$(mktemp -d)
"$OWL" data events "${D2E_SHARED_DIR:-$HERE/../../../shared}/testdata/owamcap" -o "$T/ev" --intervals all --mouse-from-absolute >/dev/null 2>&1
"$OWL" data fsl "$T/ev" -o "$T/fsl" --image-tokens 16 --seq-len 1024 >/dev/null 2>&1
"$OWL" idm train "$T/fsl" -o "$T/run" --preset tiny --steps 8 --micro-batch 1 --workers 1 --threads "$THREADS" --no-progress >/dev/null 2>&1
$PY - "$T/run/metrics.jsonl" <<'EOF'
import json, sys
m = [json.loads(l) for l in open(sys.argv[1]) if '"split"' not in l][2:]  # skip 2 warm-up steps
w = sum(x["data_wait_s"] for x in m); s = sum(x["step_time_s"] for x in m)
print(f"data wait, owl idm train tiny, 1 worker, real frames (testdata/owamcap): {w / s:.2%} of step time ({len(m)} steps, {s / len(m):.2f} s/step)")
EOF
rm -rf "$T"
echo "load after: $(cut -d' ' -f1-3 /proc/loadavg)"
