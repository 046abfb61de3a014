#!/usr/bin/env bash
# The test command of the README: installs the packages, builds, and runs every test on the
# default OpenCL device (WAFT_DEVICE chooses another). PoCL's kernel cache and the engine's
# program cache live in build/cache so repeated test runs do not recompile. Then the hardening
# checks: the whole suite again under AddressSanitizer + UndefinedBehaviorSanitizer +
# LeakSanitizer (scripts/test_sanitized.sh, build-asan/), the kernel tests and the tiny-s
# network under the Oclgrind GPU simulator (scripts/test_oclgrind.sh), and a 60 s run of each
# libFuzzer target on its committed corpus (scripts/test_fuzz.sh, build-fuzz/). After the normal
# suite (and in the full run only), the Python package: scripts/test_python.sh (build-py/).
# Kernel choices are tuned on first use (host/tuning_db.hpp); the heuristic path is run too.
#   scripts/test.sh            everything (41 minutes on a 2-core Zen 3 with PoCL, README)
#   scripts/test.sh --quick    the normal build and suite only
set -euo pipefail
cd "$(dirname "$0")/.."
QUICK=0
for a in "$@"; do
  case "$a" in
    --quick) QUICK=1 ;;
    *) echo "usage: scripts/test.sh [--quick]" >&2; exit 2 ;;
  esac
done
# Each step's time is printed as it ends and all of them again at the end (also after a failure),
# so a slow step is found from the log alone.
STAGE_TIMES=() T_ALL=$SECONDS
stage() {  # stage NAME COMMAND...
  local name="$1" t0=$SECONDS
  shift
  echo "== test.sh: $name"
  "$@"
  STAGE_TIMES+=("$(printf '%6d s  %s' $((SECONDS - t0)) "$name")")
  echo "== test.sh: $name: $((SECONDS - t0)) s"
}
print_times() {
  local rc=$?
  echo "== test.sh: step times (exit $rc, $((SECONDS - T_ALL)) s in all)"
  if [ ${#STAGE_TIMES[@]} -gt 0 ]; then printf '%s\n' "${STAGE_TIMES[@]}"; fi
}
trap print_times EXIT
if [ "${WAFT_SKIP_SETUP:-0}" != "1" ]; then stage setup scripts/setup.sh; fi
stage build scripts/build.sh
export WAFT_CACHE_DIR="$PWD/build/cache/waft" POCL_CACHE_DIR="$PWD/build/cache/pocl"
mkdir -p "$WAFT_CACHE_DIR" "$POCL_CACHE_DIR"
./build/waft-stereo devices
stage "suite (ctest)" bash -c 'cd build && ctest --output-on-failure -j2'
# The suite above runs the tuned kernel choices (a committed table's, or measured on first use
# into build/cache/waft within WAFT_TUNE_BUDGET, the rest the heuristics until a later run
# measures them; every candidate covered by the kernel tests); the kernel families and the
# whole network again with the built-in heuristics, as WAFT_TUNE=off gives them.
stage "heuristic choices (WAFT_TUNE=off)" env WAFT_TUNE=off ./build/waft-tests \
  --test-case='gemm*,attention*,conv2d*,winograd*,*model*,*inference*'
# Runs ./build/waft-tests once per test-case filter, all at once, each one's output printed
# whole when it ends; fails when any does. For passes whose time is PoCL compiling kernels,
# which it does on one thread: two processes keep both cores busy.
tests_side_by_side() {  # tests_side_by_side FILTER...
  local dir pids=() rc=0 i
  dir="$(mktemp -d)"
  for i in $(seq $#); do
    ./build/waft-tests --test-case="${!i}" > "$dir/$i.log" 2>&1 &
    pids+=($!)
  done
  for i in $(seq $#); do
    wait "${pids[$((i - 1))]}" || rc=1
    echo "-- waft-tests --test-case='${!i}':"
    cat "$dir/$i.log"
  done
  rm -rf "$dir"
  return $rc
}
# Every kernel family again with half storage (--precision f16: vload_half/vstore_half, float
# arithmetic), against the same plain-loop references (tests/harness.hpp states the allowance);
# the whole network in half is in the suite above (tests/test_model.cpp, test_api, test_cli).
# The GEMM's tests (about half of the compile time) beside all the others.
export WAFT_TEST_STORAGE=f16
stage "kernels in half storage" tests_side_by_side 'gemm*' \
  'conv2d*,conv_transpose*,upconv*,attention*,winograd*,layernorm*,instancenorm*,resize*,warp*,softmax*,convex_upsample*,channels*,image*,layout*,tiling*,eltwise*'
unset WAFT_TEST_STORAGE
if [ "$QUICK" = "1" ]; then exit 0; fi
stage "python package" scripts/test_python.sh  # wheel, fresh venv, pytest with the Dask test
unset WAFT_CACHE_DIR POCL_CACHE_DIR
# PoCL's compiled kernels from the suite above: the sanitizer suite builds the same ones.
stage sanitizers env POCL_CACHE_DIR="$PWD/build/cache/pocl" scripts/test_sanitized.sh
stage "gpu simulator (oclgrind)" scripts/test_oclgrind.sh
stage fuzzers scripts/test_fuzz.sh
