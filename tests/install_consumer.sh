#!/usr/bin/env bash
# The out-of-tree consumer test (CTest entry test_install): installs the build into a temporary
# prefix, builds examples/ against the installed package twice (find_package(WaftStereo) and
# pkg-config waftstereo), runs the C and C++ programs on the tiny fixture and checks that their
# disparities are byte-identical to what the installed waft-stereo writes for the same pair.
# Usage: install_consumer.sh SOURCE_DIR BUILD_DIR. CFLAGS, CXXFLAGS and LDFLAGS reach both
# builds (CMake reads them at configure time), so a sanitized library gets sanitized consumers.
set -euo pipefail
src=$1
build=$2
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
prefix=$tmp/prefix
cmake --install "$build" --prefix "$prefix" > "$tmp/install.log"
for f in include/waft/stereo.h include/waft/stereo.hpp bin/waft-stereo; do
  [ -e "$prefix/$f" ] || { echo "not installed: $f"; exit 1; }
done
config=$(find "$prefix" -name WaftStereoConfig.cmake | head -1)
pc=$(find "$prefix" -name waftstereo.pc | head -1)
[ -n "$config" ] && [ -n "$pc" ] || { echo "no CMake package or pkg-config file installed"; exit 1; }

# 1. find_package, in a build tree of its own.
cmake -S "$src/examples" -B "$tmp/ex" -DCMAKE_PREFIX_PATH="$prefix" -DCMAKE_BUILD_TYPE=Release \
  > "$tmp/configure.log"
cmake --build "$tmp/ex" -j2 > "$tmp/build.log"

# 2. pkg-config, with plain compiler calls (an rpath so the programs find the library).
export PKG_CONFIG_PATH=$(dirname "$pc")
libdir=$(pkg-config --variable=libdir waftstereo)
# shellcheck disable=SC2086  # the flag variables are lists of words
cc -std=c99 -Wall -Wextra ${CFLAGS:-} -o "$tmp/stereo_c_pc" "$src/examples/stereo_c.c" \
  $(pkg-config --cflags --libs waftstereo) ${LDFLAGS:-} -Wl,-rpath,"$libdir"
# shellcheck disable=SC2086
c++ -std=c++17 -Wall -Wextra ${CXXFLAGS:-} -o "$tmp/stereo_cpp_pc" "$src/examples/stereo_cpp.cpp" \
  $(pkg-config --cflags --libs waftstereo) ${LDFLAGS:-} -Wl,-rpath,"$libdir"

fx=$src/tests/data/official-tiny-s
in=$fx/in_64x96
args=("$fx/model.pth" "$fx/config.yaml" "$in/left.png" "$in/right.png")
"$prefix/bin/waft-stereo" run --weights "$fx/model.pth" --config "$fx/config.yaml" \
  --left "$in/left.png" --right "$in/right.png" --out "$tmp/cli.pfm" --quiet
for p in "$tmp/ex/stereo_c" "$tmp/ex/stereo_cpp" "$tmp/stereo_c_pc" "$tmp/stereo_cpp_pc"; do
  name=$(basename "$p")
  "$p" "${args[@]}" "$tmp/$name.pfm"
  cmp "$tmp/cli.pfm" "$tmp/$name.pfm" || { echo "$name: disparity differs from waft-stereo run"; exit 1; }
  echo "$name: same disparity as waft-stereo run"
done
# A failure comes back as a status with its message, not a crash.
if "$tmp/ex/stereo_c" "$tmp/missing.pth" "" "$in/left.png" "$in/right.png" "$tmp/x.pfm" \
  2> "$tmp/err.log"; then
  echo "stereo_c succeeded on a missing model"; exit 1
fi
grep -q "missing.pth" "$tmp/err.log" || { echo "no file name in: $(cat "$tmp/err.log")"; exit 1; }
[ ! -e "$tmp/x.pfm" ] || { echo "partial output after a failure"; exit 1; }
echo "install consumer test passed"
