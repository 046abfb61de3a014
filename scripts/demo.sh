#!/usr/bin/env bash
# The main job of the README: install, build, list the OpenCL devices, estimate a disparity with
# the official-format tiny checkpoint committed in tests/data (no download), and measure the
# latency of the real DAv2S-4 architecture (random weights) per stage and per iteration.
# Arguments are passed to waft-bench (e.g. --size 544x960 --repeat 3).
set -euo pipefail
cd "$(dirname "$0")/.."
if [ "${WAFT_SKIP_SETUP:-0}" != "1" ]; then scripts/setup.sh; fi
scripts/build.sh
./build/waft-stereo devices
mkdir -p out
T=tests/data/official-tiny-s
./build/waft-stereo run --weights "$T/model.pth" --config "$T/config.yaml" \
  --left "$T/in_64x96/left.png" --right "$T/in_64x96/right.png" \
  --out out/tiny-disparity.pfm --vis out/tiny-disparity.png --uncertainty out/tiny-uncertainty.png
./build/waft-bench --arch dav2s-4 --size 272x480 --repeat 1 "$@"
