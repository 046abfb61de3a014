#!/usr/bin/env bash
# The main job of the README (for now): install, build, list the OpenCL devices and run a small
# graph (a ViT MLP block at the 544x960 token count) with its memory plan and kernel timings.
set -euo pipefail
cd "$(dirname "$0")/.."
if [ "${WAFT_SKIP_SETUP:-0}" != "1" ]; then scripts/setup.sh; fi
scripts/build.sh
./build/waft-stereo devices
./build/waft-stereo demo "$@"
