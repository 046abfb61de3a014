#!/usr/bin/env bash
# The library, tools and tests built with AddressSanitizer + UndefinedBehaviorSanitizer (g++,
# -O1 -g1) into build-asan/, then the whole CTest suite run under ASan, UBSan and LeakSanitizer
# on the default OpenCL device. Any report fails the run (UBSan does not recover; ASan and LSan
# exit non-zero). Suppressions, each with its reason, are in scripts/sanitizers/; they cover only
# code inside the OpenCL ICD loader and the driver (PoCL and the LLVM it embeds).
#   scripts/test_sanitized.sh            configure, build, run every test
#   CTEST_ARGS="-R test_weights" scripts/test_sanitized.sh    a subset
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT="$PWD"
SAN="-fsanitize=address,undefined -fno-sanitize-recover=undefined -fno-omit-frame-pointer"
cmake -S . -B build-asan -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DCMAKE_CXX_FLAGS="$SAN" -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="-O1 -g1" \
  -DCMAKE_EXE_LINKER_FLAGS="$SAN" -DCMAKE_SHARED_LINKER_FLAGS="$SAN"
cmake --build build-asan -j"$(nproc)"

S="$ROOT/scripts/sanitizers"
export ASAN_OPTIONS="detect_leaks=1:halt_on_error=1:abort_on_error=0:exitcode=86:strict_string_checks=1:check_initialization_order=1:detect_stack_use_after_return=1:suppressions=$S/asan.supp"
export LSAN_OPTIONS="suppressions=$S/lsan.supp:print_suppressions=0:exitcode=87"
export UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1:suppressions=$S/ubsan.supp"
# The engine's own program cache and tuning table start empty here (build-asan/cache/waft): the
# program cache and the tuner are host code, and run under the sanitizers like the rest. PoCL's
# cache of compiled kernels (POCL_CACHE_DIR) may be shared: scripts/test.sh passes the normal
# suite's, which already holds every kernel this suite builds (the same sources and options), so
# that PoCL does not compile them again inside the instrumented process. PoCL's compiler is not
# this project's code, and its cache is the driver's business: the same calls reach it either way.
# Measured on 2 cores of a Zen 3 (2026-12-17): the suite took 943 s with an empty PoCL cache and
# 89 s with the normal suite's. Without POCL_CACHE_DIR: build-asan/cache/pocl.
export WAFT_CACHE_DIR="$ROOT/build-asan/cache/waft"
export POCL_CACHE_DIR="${POCL_CACHE_DIR:-$ROOT/build-asan/cache/pocl}"
mkdir -p "$WAFT_CACHE_DIR" "$POCL_CACHE_DIR"
cd build-asan
# test_install builds the examples against the installed (instrumented) library: with the same
# flags, so that they load the sanitizer runtime first.
export CFLAGS="$SAN" CXXFLAGS="$SAN" LDFLAGS="$SAN"
# LeakSanitizer's stop-the-world tracer sometimes crashes at a process's exit on a loaded machine,
# after the test's own checks passed ("Tracer caught signal 11", then "LeakSanitizer has
# encountered a fatal error": google/sanitizers#1353; seen once here, 2026-12-17, in a
# waft-stereo run of test_cli with an Oclgrind run beside the suite). That is no finding: when
# the log shows it, the failed tests run once more, and they must pass then. Any failure
# without it, or again in the rerun, fails the run.
status=0
# shellcheck disable=SC2086
ctest --output-on-failure -j2 ${CTEST_ARGS:-} || status=$?
if [ $status != 0 ] && grep -q "Tracer caught signal" Testing/Temporary/LastTest.log 2> /dev/null; then
  echo "test_sanitized: LeakSanitizer's tracer crashed at an exit (above); running the failed" \
       "tests once more:"
  sed 's/^[0-9]*://' Testing/Temporary/LastTestsFailed.log | tr '\n' ' '
  echo
  status=0
  ctest --output-on-failure --rerun-failed || status=$?
fi
exit $status
