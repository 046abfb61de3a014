#!/usr/bin/env bash
# The test command of the README: installs the packages, builds, and runs every test on the
# default OpenCL device (WAFT_DEVICE chooses another). PoCL's kernel cache and the engine's
# program cache live in build/cache so repeated test runs do not recompile. Then the hardening
# checks: the whole suite again under AddressSanitizer + UndefinedBehaviorSanitizer +
# LeakSanitizer (scripts/test_sanitized.sh, build-asan/), and a 60 s run of each libFuzzer target
# on its committed corpus (scripts/test_fuzz.sh, build-fuzz/).
#   scripts/test.sh            everything (about 26 minutes on a 2-core machine with PoCL)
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
if [ "$QUICK" = "1" ]; then exit 0; fi
unset WAFT_CACHE_DIR POCL_CACHE_DIR
scripts/test_sanitized.sh
scripts/test_fuzz.sh
