#!/usr/bin/env bash
# The GPU check, prepared for the day a GPU machine is lent (about 15 minutes of GPU time in all,
# so this runs end to end in under 10: the steps' time limits add up to 9.5). The GPU machine
# reaches no package registry: this runs from a tree built elsewhere and carried with it (the
# build folder needs waft-stereo, libwaftstereo.so*, waft-tests and waft-bench), and installs
# nothing.
#
#   1. an NVIDIA OpenCL ICD must be registered (/etc/OpenCL/vendors/*nvidia*, or clinfo naming
#      NVIDIA); without one it says so and stops (exit 3), unless --any-device or --oclgrind;
#   2. waft-stereo devices;
#   3. the kernel tests (every kernel family, the tiled variants on a GPU) on the device, in
#      float and in half storage (WAFT_TEST_STORAGE=f16);
#   4. tiny-s parity on the device: the official-format fixture end to end against the official
#      float64 outputs (test_model, float and half storage), each compared tensor's largest error
#      recorded;
#   5. waft-bench --arch dav2s-4 --size 544x960 (tiny-s with --oclgrind) in f32 and in f16
#      (--precision; skipped, and said so in the JSON, with a waft-bench from before it had the
#      option).
# Everything lands in $OUT (default: a new temporary folder): summary.json (device, each step's
# status, seconds and log file, the parity errors, the bench figures), devices.txt, the logs,
# bench_f32.json (and bench_f16.json).
#
#   bench/gpu_check.sh [--build DIR] [--out DIR] [--device SPEC] [--size HxW]
#                      [--any-device] [--oclgrind]
#     --build DIR    the built tree (default: $WAFT_BUILD_DIR, else build/)
#     --device SPEC  the engine's device choice (default: "nvidia" on an NVIDIA machine, else the
#                    engine's default: the first GPU, else the first CPU)
#     --any-device   run on whatever device there is (PoCL here), for testing this script
#     --oclgrind     run every step under the Oclgrind GPU simulator, small shapes
#                    (WAFT_TEST_SMALL=1), and the bench on the committed tiny-s fixture at 32x48
#                    instead of DAv2S-4: for checking this script, not for figures. About an
#                    hour on 2 cores of a Zen 3 (2026-12-17: kernel tests 113 s, in half 168 s,
#                    tiny-s parity 1563 s); DAv2S-4 at 32x48 had not finished one inference
#                    after 25 minutes
#     --size HxW     the bench size (default 544x960; 32x48 with --oclgrind)
set -uo pipefail
ROOT="$(cd "$(dirname "$0")/.." && pwd)"
BUILD="${WAFT_BUILD_DIR:-$ROOT/build}"
OUT="${OUT:-}"
DEVICE="" SIZE="" ANY=0 OCLGRIND=0
while [ $# -gt 0 ]; do
  case "$1" in
    --build) BUILD="$2"; shift 2 ;;
    --out) OUT="$2"; shift 2 ;;
    --device) DEVICE="$2"; shift 2 ;;
    --size) SIZE="$2"; shift 2 ;;
    --any-device) ANY=1; shift ;;
    --oclgrind) OCLGRIND=1; ANY=1; shift ;;
    -h|--help) sed -n '2,/^set -uo/p' "$0" | sed '$d; s/^# \{0,1\}//'; exit 0 ;;
    *) echo "gpu_check: unknown option $1 (see --help)" >&2; exit 2 ;;
  esac
done
BUILD="$(cd "$BUILD" 2>/dev/null && pwd)" || { echo "gpu_check: no build folder" >&2; exit 2; }
for b in waft-stereo waft-tests waft-bench; do
  [ -x "$BUILD/$b" ] || { echo "gpu_check: $BUILD/$b is missing: build the tree first" >&2; exit 2; }
done
if [ -z "$OUT" ]; then OUT="$(mktemp -d /tmp/gpu_check.XXXXXX)"; fi
mkdir -p "$OUT" && OUT="$(cd "$OUT" && pwd)"
# The carried build lives at another path than where it was built: its libraries are found
# through LD_LIBRARY_PATH, the test data through WAFT_TEST_DATA_DIR, and the caches stay in $OUT.
export LD_LIBRARY_PATH="$BUILD${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"
export WAFT_TEST_DATA_DIR="$ROOT/tests/data"
export WAFT_CACHE_DIR="$OUT/cache/waft" POCL_CACHE_DIR="$OUT/cache/pocl"
mkdir -p "$WAFT_CACHE_DIR" "$POCL_CACHE_DIR"

# 1. The NVIDIA ICD.
nvidia=0
if ls /etc/OpenCL/vendors/*nvidia* > /dev/null 2>&1; then nvidia=1
elif command -v clinfo > /dev/null && clinfo -l 2>/dev/null | grep -qi nvidia; then nvidia=1
fi
if [ "$nvidia" = 0 ] && [ "$ANY" = 0 ]; then
  echo "gpu_check: no NVIDIA OpenCL ICD is registered (nothing matches /etc/OpenCL/vendors/*nvidia*" \
       "and clinfo names no NVIDIA platform). This machine has no NVIDIA GPU usable through" \
       "OpenCL; stopping. (--any-device runs the same checks on whatever device there is.)" >&2
  exit 3
fi
if [ -z "$DEVICE" ] && [ "$nvidia" = 1 ] && [ "$OCLGRIND" = 0 ]; then DEVICE=nvidia; fi
if [ -n "$DEVICE" ]; then export WAFT_DEVICE="$DEVICE"; fi
WRAP=()
if [ "$OCLGRIND" = 1 ]; then
  command -v oclgrind > /dev/null || { echo "gpu_check: --oclgrind needs oclgrind" >&2; exit 2; }
  # Oclgrind reports (out-of-bounds accesses, API errors) go to a log that must stay empty.
  # 1 GiB of simulated global memory (its default is 128 MiB) for DAv2S-4's 100 MB of weights.
  WRAP=(oclgrind --check-api --global-mem-size 1073741824 --log "$OUT/oclgrind.log")
  : > "$OUT/oclgrind.log"
  export WAFT_TEST_SMALL=1
  SIZE="${SIZE:-32x48}"
  REPEAT=(--warmup 0 --repeat 1)
  BENCH_MODEL=(--weights "$ROOT/tests/data/official-tiny-s/model.pth"
               --config "$ROOT/tests/data/official-tiny-s/config.yaml")
else
  REPEAT=(--warmup 1 --repeat 3)
  BENCH_MODEL=(--arch dav2s-4)
fi
SIZE="${SIZE:-544x960}"
# The limits below add up to 9.5 minutes on a GPU. Elsewhere they are stretched: x5 on a CPU
# device (PoCL compiles each kernel variant in about a second, the bench runs at CPU speed),
# x60 under Oclgrind, where they only stop a run that hangs: the tiny-s parity step took 1563 s
# alone on 2 cores of a Zen 3 and went past 2700 s (x30) with benchmarks beside it.
SLOW=1
if [ "$OCLGRIND" = 1 ]; then SLOW=60; elif [ "$nvidia" = 0 ]; then SLOW=5; fi
echo "gpu_check: build $BUILD, results in $OUT, device '${WAFT_DEVICE:-default}'" \
     "${WRAP:+(under Oclgrind)}, NVIDIA ICD: $nvidia"

STEPS=()  # name status seconds log, one line each
step() {  # step NAME LIMIT_S LOG COMMAND...: runs COMMAND with a time limit, records the result
  local name="$1" limit="$2" log="$3"
  shift 3
  echo "== $name: $*"
  local t0 rc
  t0=$(date +%s.%N)
  limit=$((limit * SLOW))
  timeout "$limit" "$@" > "$OUT/$log" 2>&1
  rc=$?
  local secs
  secs=$(awk -v a="$t0" -v b="$(date +%s.%N)" 'BEGIN { printf "%.1f", b - a }')
  local status=pass
  if [ $rc = 124 ]; then status="timeout after ${limit}s"; elif [ $rc != 0 ]; then status="fail (exit $rc)"; fi
  if [ "$OCLGRIND" = 1 ] && [ -s "$OUT/oclgrind.log" ]; then
    status="fail (Oclgrind report, oclgrind.log)"
  fi
  tail -n 4 "$OUT/$log"
  echo "-- $name: $status, $secs s"
  STEPS+=("$name	$status	$secs	$log")
}

KERNEL_TESTS="gemm*,conv2d*,conv_transpose*,upconv*,attention*,layernorm*,instancenorm*,resize*,warp*,softmax*,convex_upsample*,channels*,image*,layout*,tiling*,eltwise*,device limits*"
step devices 30 devices.txt "${WRAP[@]}" "$BUILD/waft-stereo" devices
step kernel_tests 200 kernel_tests.txt "${WRAP[@]}" "$BUILD/waft-tests" --test-case="$KERNEL_TESTS"
step kernel_tests_f16 70 kernel_tests_f16.txt env WAFT_TEST_STORAGE=f16 "${WRAP[@]}" \
  "$BUILD/waft-tests" --test-case="$KERNEL_TESTS"
# Each compared tensor's largest error against the official float64 reference (tests/harness.cpp).
: > "$OUT/parity_errors.tsv"
export WAFT_ERROR_REPORT="$OUT/parity_errors.tsv"
step tiny_s_parity 90 tiny_s_parity.txt "${WRAP[@]}" "$BUILD/waft-tests" \
  --test-case="model: official tiny-s*"
unset WAFT_ERROR_REPORT
step bench_f32 90 bench_f32.txt "${WRAP[@]}" "$BUILD/waft-bench" "${BENCH_MODEL[@]}" --size "$SIZE" \
  "${REPEAT[@]}" --json "$OUT/bench_f32.json"
if "$BUILD/waft-bench" --help 2>&1 | grep -q -- '--precision'; then
  step bench_f16 90 bench_f16.txt "${WRAP[@]}" "$BUILD/waft-bench" "${BENCH_MODEL[@]}" --size "$SIZE" \
    "${REPEAT[@]}" --precision f16 --json "$OUT/bench_f16.json"
else
  echo "== bench_f16: skipped (this waft-bench has no --precision option yet)"
  STEPS+=("bench_f16	skipped: waft-bench has no --precision	0	")
fi

printf '%s\n' "${STEPS[@]}" > "$OUT/steps.tsv"
# summary.json, written with nothing beyond coreutils and awk (the GPU machine may lack Python).
{
  esc() { sed 's/\\/\\\\/g; s/"/\\"/g; s/\t/ /g' | awk 'BEGIN { ORS = "" } NR > 1 { print "\\n" } { print }'; }
  dev="$(sed -n '1,/^ *kernel styles/p' "$OUT/devices.txt" 2>/dev/null | sed -n 1,40p | esc)"
  echo "{"
  echo "  \"build\": \"$(echo "$BUILD" | esc)\","
  echo "  \"device_spec\": \"${WAFT_DEVICE:-}\","
  echo "  \"nvidia_icd\": $([ "$nvidia" = 1 ] && echo true || echo false),"
  echo "  \"oclgrind\": $([ "$OCLGRIND" = 1 ] && echo true || echo false),"
  echo "  \"bench_size\": \"$SIZE\","
  echo "  \"devices\": \"$dev\","
  echo "  \"steps\": ["
  n=${#STEPS[@]} i=0
  for s in "${STEPS[@]}"; do
    i=$((i + 1))
    IFS=$'\t' read -r name status secs log <<< "$s"
    printf '    {"name": "%s", "status": "%s", "seconds": %s, "log": "%s"}%s\n' \
      "$name" "$status" "$secs" "$log" "$([ "$i" -lt "$n" ] && echo ,)"
  done
  echo "  ],"
  echo "  \"parity_max_abs\": {"
  awk -F'\t' 'NF >= 2 { gsub(/"/, "", $1); l[NR] = sprintf("    \"%s\": %s", $1, $2) }
      END { for (i = 1; i <= NR; ++i) printf "%s%s\n", l[i], (i < NR ? "," : "") }' \
      "$OUT/parity_errors.tsv"
  echo "  },"
  for p in f32 f16; do
    if [ -s "$OUT/bench_$p.json" ]; then echo "  \"bench_$p\": $(cat "$OUT/bench_$p.json"),"; fi
  done
  ok=true
  for s in "${STEPS[@]}"; do case "$(echo "$s" | cut -f2)" in pass|skipped*) ;; *) ok=false ;; esac; done
  echo "  \"ok\": $ok"
  echo "}"
} > "$OUT/summary.json"
echo "gpu_check: summary in $OUT/summary.json"
grep -q '"ok": true' "$OUT/summary.json"
