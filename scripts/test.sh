#!/usr/bin/env bash
# The test command of the README: installs the packages, builds, and runs every test on the
# default OpenCL device (WAFT_DEVICE chooses another). PoCL's kernel cache and the engine's
# program cache live in build/cache so repeated test runs do not recompile.
set -euo pipefail
cd "$(dirname "$0")/.."
if [ "${WAFT_SKIP_SETUP:-0}" != "1" ]; then scripts/setup.sh; fi
scripts/build.sh
export WAFT_CACHE_DIR="$PWD/build/cache/waft" POCL_CACHE_DIR="$PWD/build/cache/pocl"
mkdir -p "$WAFT_CACHE_DIR" "$POCL_CACHE_DIR"
./build/waft-stereo devices
cd build && ctest --output-on-failure -j2
