#!/usr/bin/env bash
# The library, tools and tests built with AddressSanitizer + UndefinedBehaviorSanitizer (g++,
# -O1 -g) into build-asan/, then the whole CTest suite run under ASan, UBSan and LeakSanitizer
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
  -DCMAKE_CXX_FLAGS="$SAN" -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="-O1 -g" \
  -DCMAKE_EXE_LINKER_FLAGS="$SAN" -DCMAKE_SHARED_LINKER_FLAGS="$SAN"
cmake --build build-asan -j"$(nproc)"

S="$ROOT/scripts/sanitizers"
export ASAN_OPTIONS="detect_leaks=1:halt_on_error=1:abort_on_error=0:exitcode=86:strict_string_checks=1:check_initialization_order=1:detect_stack_use_after_return=1:suppressions=$S/asan.supp"
export LSAN_OPTIONS="suppressions=$S/lsan.supp:print_suppressions=0:exitcode=87"
export UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1:suppressions=$S/ubsan.supp"
# Separate caches: binaries built by this run's PoCL are reused on the next.
export WAFT_CACHE_DIR="$ROOT/build-asan/cache/waft" POCL_CACHE_DIR="$ROOT/build-asan/cache/pocl"
mkdir -p "$WAFT_CACHE_DIR" "$POCL_CACHE_DIR"
cd build-asan
# test_install builds the examples against the installed (instrumented) library: with the same
# flags, so that they load the sanitizer runtime first.
export CFLAGS="$SAN" CXXFLAGS="$SAN" LDFLAGS="$SAN"
# shellcheck disable=SC2086
ctest --output-on-failure -j2 ${CTEST_ARGS:-}
