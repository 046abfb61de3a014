#!/usr/bin/env bash
# The Python package (pyproject.toml, python/): builds the wheel of this checkout with
# scikit-build-core and nanobind (from PyPI, in build-py/venv-build), installs it into a fresh
# venv (build-py/venv) that has no build tools, only numpy, pytest and dask[distributed], and
# runs the pytest suite of tests/python there, which includes the Dask example
# (examples/python/folder_on_dask.py) on a LocalCluster of 2 worker processes on loopback.
# The engine is compiled into build-py/<wheel tag>/ and kept: with one build venv (no pip build
# isolation, whose new temporary environment each time makes scikit-build-core reconfigure
# from scratch) a second run rebuilds only what changed. `pip install .` as the README has it is
# the same build through pip's isolation. Program caches: WAFT_CACHE_DIR and POCL_CACHE_DIR as
# given (scripts/test.sh shares build/cache), else build-py/cache.
# Needs the packages of scripts/setup.sh (scripts/test.sh runs it first) and PyPI.
#   scripts/test_python.sh            PYTHON=python3.12 for another interpreter
set -euo pipefail
cd "$(dirname "$0")/.."
PY="${PYTHON:-python3}"
export WAFT_CACHE_DIR="${WAFT_CACHE_DIR:-$PWD/build-py/cache/waft}"
export POCL_CACHE_DIR="${POCL_CACHE_DIR:-$PWD/build-py/cache/pocl}"
export CMAKE_BUILD_PARALLEL_LEVEL="${CMAKE_BUILD_PARALLEL_LEVEL:-$(nproc)}"
export PIP_DISABLE_PIP_VERSION_CHECK=1 PYTHONDONTWRITEBYTECODE=1
mkdir -p "$WAFT_CACHE_DIR" "$POCL_CACHE_DIR"
# The compiler of build/ when there is one: scikit-build-core otherwise sets CXX to Python's
# ("g++") where CMake chose "c++", and ccache, which keys on the compiler's name, would compile
# the engine's objects again instead of taking those of scripts/build.sh.
if [ -z "${CXX:-}" ] && [ -f build/CMakeCache.txt ]; then
  cxx="$(sed -n 's/^CMAKE_CXX_COMPILER:FILEPATH=//p' build/CMakeCache.txt)"
  if [ -n "$cxx" ]; then export CXX="$cxx"; fi
fi

if [ ! -x build-py/venv-build/bin/python ]; then "$PY" -m venv build-py/venv-build; fi
build-py/venv-build/bin/python -m pip install -q "scikit-build-core>=0.10" "nanobind>=2.0"
rm -rf build-py/wheelhouse
t0=$(date +%s)
build-py/venv-build/bin/python -m pip wheel -q --no-build-isolation --no-deps -w build-py/wheelhouse .
t1=$(date +%s)
echo "wheel built in $((t1 - t0)) s: $(ls build-py/wheelhouse)"

"$PY" -m venv --clear build-py/venv
build-py/venv/bin/python -m pip install -q build-py/wheelhouse/waft_stereo-*.whl \
  "pytest>=7" "dask[distributed]>=2024.1"
# From outside the checkout, so that the installed package is what is imported.
(cd build-py && ./venv/bin/python -c "import waft_stereo as ws; print(ws.__version__, ws.devices())")
build-py/venv/bin/python -m pytest -p no:cacheprovider -q -rs --durations=5 tests/python
