#!/usr/bin/env bash
# Installs the Debian 12 packages the engine, its tests and benchmarks need (run as root, or
# with sudo available). Safe to run again: apt-get skips what is installed. clang and its
# runtime (libFuzzer, sanitizers) are for the fuzz targets (fuzz/, scripts/test_fuzz.sh);
# oclgrind, the OpenCL GPU simulator, for scripts/test_oclgrind.sh.
# OpenCV: only the four modules the engine links (core, imgproc, imgcodecs, videoio; found by
# cmake/FindOpenCV.cmake), not libopencv-dev, which pulls every module (contrib, dnn, viz, and
# with them Qt, VTK, tesseract, protobuf). python3-venv and python3-dev are for the Python
# package (scripts/test_python.sh: a venv, pip install .) when python3 is Debian's.
set -euo pipefail
SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update
$SUDO apt-get install -y --no-install-recommends \
  build-essential cmake pkg-config ccache \
  ocl-icd-opencl-dev opencl-c-headers opencl-clhpp-headers pocl-opencl-icd clinfo \
  libeigen3-dev doctest-dev libopenblas-dev libzip-dev nlohmann-json3-dev libyaml-cpp-dev libssl-dev \
  libopencv-core-dev libopencv-imgproc-dev libopencv-imgcodecs-dev libopencv-videoio-dev \
  python3-venv python3-dev \
  clang libclang-rt-14-dev \
  oclgrind
