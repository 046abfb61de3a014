#!/usr/bin/env bash
# The GPU-simulator stage of the test command (issue 12). PoCL runs the work-items of a group in
# an order that can hide a missing barrier, a race on local memory or an index that only goes
# wrong with another work-group size; Oclgrind (Debian package oclgrind 21.10) simulates an
# OpenCL 1.2 GPU with dedicated local memory, so the engine picks its tiled (GPU-style) kernels
# there, and checks every access of every work-item. Four runs of the Release build (build/):
#   1. every kernel family's tests under `oclgrind --data-races --check-api` (the default
#      simulated GPU: 32 KiB of local memory, work-groups up to 1024);
#   2. the same tests on a smaller simulated GPU, `--local-mem-size 16384 --max-wgsize 256`, where
#      the engine must choose its tiles from the reported limits (host/tuning.cpp) and refuse by
#      name what a test forces beyond them;
#   3. the kernel families' tests again with half storage (WAFT_TEST_STORAGE=f16: vload_half and
#      vstore_half at every width and offset) under `--check-api`;
#   4. the whole network once: the official tiny-s fixture's 32x48 pair end to end against the
#      official float64 outputs (test_model: the disparity and every intermediate), on the default
#      simulated GPU under `--check-api`, without the race detector (the forward alone is already
#      the longest of the runs; with races, or again in half storage, it would not fit this
#      stage's budget: half storage end to end runs on PoCL, tests/test_model.cpp).
# WAFT_TEST_SMALL=1 makes the tests keep their small cases (tests/harness.hpp): the simulator runs
# a work-item about four orders of magnitude slower than PoCL. Any Oclgrind report (each run
# writes its messages to a --log file, which must stay empty) or failed assertion fails the stage.
# Measured 2026-12-15 on the 2-core machine: idle, in .ci/run on a fresh clone, 103 s, 77 s and
# 401 s (581 s in all); while other builds ran (load average about 10) 481 s, 401 s and 1613 s.
# No Oclgrind report; tiny-s 32x48 disparity within 4.3e-5 px of the official float64. With the
# half-storage run (3.), in .ci/run on a fresh clone: 117, 79, 80 and 430 s (706 s in all).
# 2026-12-17, 2 cores of a Zen 3, .ci/run on a fresh clone: one after the other 199, 157, 157 and
# 763 s (1276 s); with the network run beside the others 284, 199 and 215 s beside 917 s (917 s).
#
# Oclgrind 21.10 bug, worked around in tests/test_main.cpp: an OpenCL call made after exit() has
# begun (from a static destructor or an atexit handler) writes into freed memory. Its runtime
# keeps the name of the API call in progress on a `thread_local std::stack` (g_apiCallStack,
# src/runtime/runtime.cpp:190 of 21.10), and the main thread's thread_local objects are destroyed
# at the start of exit(), before the atexit handlers and static destructors; every later cl*
# call pushes onto the destroyed deque. glibc then aborts with "corrupted double-linked list"
# (exit 134) at a later free, or not, depending on the heap's layout (the ASan build's
# quarantine hides it). The suite's device used to live in a function-local static, released by
# its destructor after main: hence `oclgrind waft-tests --test-case="gemm: shapes*"` aborting after
# all assertions passed. `scripts/test_oclgrind.sh --repro` builds and runs a 30-line C program
# that shows it without the engine: one context and program released from an atexit handler
# aborts under Oclgrind (valgrind: "Invalid write ... clReleaseProgram ... inside a block free'd
# by std::stack<char const*>::~stack() ... __call_tls_dtors"), the same released before main
# returns does not, and both run cleanly on PoCL.
#
#   scripts/test_oclgrind.sh [BUILD_DIR]      the stage (default build/, built by scripts/build.sh)
#   scripts/test_oclgrind.sh --repro          the minimal reproduction of the exit abort
set -euo pipefail
cd "$(dirname "$0")/.."

if [ "${1:-}" = "--repro" ]; then
  dir="$(mktemp -d)"
  trap 'rm -rf "$dir"' EXIT
  cat > "$dir/repro.c" <<'EOF'
#define CL_TARGET_OPENCL_VERSION 120
#include <CL/cl.h>
#include <stdio.h>
#include <stdlib.h>
static cl_context ctx;
static cl_program prog;
static void release(void) {
  clReleaseProgram(prog);
  clReleaseContext(ctx);
}
int main(int argc, char** argv) {
  const int at_exit = argc > 1 && atoi(argv[1]);
  cl_platform_id p;
  cl_device_id d;
  clGetPlatformIDs(1, &p, NULL);
  clGetDeviceIDs(p, CL_DEVICE_TYPE_ALL, 1, &d, NULL);
  ctx = clCreateContext(NULL, 1, &d, NULL, NULL, NULL);
  const char* src = "__kernel void k(__global float* x) { x[get_global_id(0)] += 1.0f; }";
  prog = clCreateProgramWithSource(ctx, 1, &src, NULL, NULL);
  if (clBuildProgram(prog, 1, &d, "", NULL, NULL) != CL_SUCCESS) return 1;
  if (at_exit)
    atexit(release); /* as a static destructor would */
  else
    release();
  printf("main returns\n");
  return 0;
}
EOF
  cc -O1 -o "$dir/repro" "$dir/repro.c" -lOpenCL
  set +e
  for mode in 0 1; do
    what=$([ $mode = 1 ] && echo "released from an atexit handler" || echo "released before main returns")
    "$dir/repro" $mode > /dev/null 2>&1
    echo "default device (PoCL here), $what: exit $?"
    oclgrind "$dir/repro" $mode > /dev/null 2>&1
    echo "oclgrind, $what: exit $?"
  done
  exit 0
fi

BUILD="$(cd "${1:-build}" && pwd)"
command -v oclgrind > /dev/null || { echo "test_oclgrind: oclgrind is not installed (scripts/setup.sh)" >&2; exit 1; }
export WAFT_CACHE_DIR="$BUILD/cache/waft-oclgrind" POCL_CACHE_DIR="$BUILD/cache/pocl"
mkdir -p "$WAFT_CACHE_DIR" "$POCL_CACHE_DIR"
export WAFT_TEST_SMALL=1
unset WAFT_DEVICE WAFT_GEMM WAFT_CONV WAFT_ATTENTION
# Every kernel family's test file (tests/test_<family>.cpp) and the device-limit checks.
KERNELS="gemm*,conv2d*,conv_transpose*,upconv*,attention*,layernorm*,instancenorm*,resize*,warp*,softmax*,convex_upsample*,channels*,image*,layout*,tiling*,eltwise*,device limits*"
LOGS="$BUILD/oclgrind"
mkdir -p "$LOGS"
failed=0
run() {  # run NAME OCLGRIND_OPTIONS... -- TEST_CASES
  local name="$1" opts=() cases
  shift
  while [ "$1" != "--" ]; do opts+=("$1"); shift; done
  cases="$2"
  local log="$LOGS/$name.log" out="$LOGS/$name.out" t0=$SECONDS rc=0
  : > "$log"
  oclgrind "${opts[@]}" --log "$log" "$BUILD/waft-tests" --test-case="$cases" > "$out" 2>&1 || rc=$?
  local summary
  summary="$(grep -a '^\[doctest\] \(test cases\|assertions\)' "$out" | tr -s ' ' | tr '\n' ' ')"
  echo "test_oclgrind: $name ($((SECONDS - t0)) s): exit $rc; $summary"
  if [ $rc != 0 ]; then
    failed=1
    grep -a -B2 -A6 'ERROR\|FAILED' "$out" | sed -n 1,60p  # sed reads to the end: no SIGPIPE
  fi
  if [ -s "$log" ]; then
    failed=1
    echo "test_oclgrind: $name: Oclgrind reported (full log $log):"
    head -60 "$log"
  fi
}
start=$SECONDS
# sed, not head: head exits after two lines and oclgrind, still writing, dies of SIGPIPE, which
# pipefail makes this stage's exit status (141; seen once in .ci/run).
oclgrind --version | sed -n 1,2p
# A simulated run keeps about one core busy (Oclgrind's worker thread; the engine's host thread
# waits), so the network run (4.) goes in the background beside the three kernel runs, which
# take about as long together: the stage takes the longer of the two, not their sum. Its lines
# are printed when both are done.
(
  run model_tiny_s_32x48 --check-api -- "model: official tiny-s (committed)*"
  exit $failed
) > "$LOGS/model_tiny_s_32x48.summary" 2>&1 &
model_pid=$!
run kernels_races --data-races --check-api -- "$KERNELS"
run kernels_small_gpu --check-api --local-mem-size 16384 --max-wgsize 256 -- "$KERNELS"
# Half storage (vload_half/vstore_half at every width and offset, 2-byte accesses) under the
# bounds and API checks; the race detector's verdicts do not depend on the element type (the
# same indices, barriers and work-group shapes), so it is not run twice.
WAFT_TEST_STORAGE=f16 run kernels_f16 --check-api -- "$KERNELS"
model_rc=0
wait $model_pid || model_rc=$?
cat "$LOGS/model_tiny_s_32x48.summary"
if [ $model_rc != 0 ]; then failed=1; fi
echo "test_oclgrind: $((SECONDS - start)) s in all; logs in $LOGS"
exit $failed
