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
#   scripts/test.sh            everything (about 40 minutes on a 2-core machine with PoCL)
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
if [ "${WAFT_SKIP_SETUP:-0}" != "1" ]; then scripts/setup.sh; fi
scripts/build.sh
export WAFT_CACHE_DIR="$PWD/build/cache/waft" POCL_CACHE_DIR="$PWD/build/cache/pocl"
mkdir -p "$WAFT_CACHE_DIR" "$POCL_CACHE_DIR"
./build/waft-stereo devices
(cd build && ctest --output-on-failure -j2)
# The suite above runs the tuned kernel choices (measured on first use into build/cache/waft,
# every candidate covered by the kernel tests); the kernel families and the whole network again
# with the built-in heuristics, as WAFT_TUNE=off gives them.
WAFT_TUNE=off ./build/waft-tests --test-case='gemm*,attention*,conv2d*,winograd*,*model*,*inference*'
# Every kernel family again with half storage (--precision f16: vload_half/vstore_half, float
# arithmetic), against the same plain-loop references (tests/harness.hpp states the allowance);
# the whole network in half is in the suite above (tests/test_model.cpp, test_api, test_cli).
WAFT_TEST_STORAGE=f16 ./build/waft-tests --test-case='gemm*,conv2d*,conv_transpose*,attention*,winograd*,layernorm*,instancenorm*,resize*,warp*,softmax*,convex_upsample*,channels*,image*,layout*,tiling*,eltwise*'
if [ "$QUICK" = "1" ]; then exit 0; fi
scripts/test_python.sh  # the Python package: wheel, fresh venv, pytest with the Dask test
unset WAFT_CACHE_DIR POCL_CACHE_DIR
scripts/test_sanitized.sh
scripts/test_oclgrind.sh
scripts/test_fuzz.sh
