#!/usr/bin/env bash
# Short fuzz runs for CI: builds the libFuzzer targets (fuzz/, clang, ASan + UBSan) into
# build-fuzz/ and runs each target for FUZZ_SECONDS (default 60) on a temporary copy of its
# committed corpus (fuzz/corpus/<target>, left unchanged). Fails when any target finds a crash,
# a leak, a timeout or an out-of-memory; the reproducer is kept in build-fuzz/findings/.
#   scripts/test_fuzz.sh                 every target, 60 s each
#   FUZZ_SECONDS=600 scripts/test_fuzz.sh image yaml
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT="$PWD"
SECONDS_EACH="${FUZZ_SECONDS:-60}"
TARGETS=("$@")
if [ ${#TARGETS[@]} -eq 0 ]; then TARGETS=(unpickle weights yaml image); fi
CC="${CC:-clang}" CXX="${CXX:-clang++}" cmake -S fuzz -B build-fuzz >/dev/null
cmake --build build-fuzz -j"$(nproc)"
WORK="$(mktemp -d "${TMPDIR:-/tmp}/waft-fuzz.XXXXXX")"
trap 'rm -rf "$WORK"' EXIT
mkdir -p build-fuzz/findings
status=0
for t in "${TARGETS[@]}"; do
  mkdir -p "$WORK/$t"
  cp -r "fuzz/corpus/$t/." "$WORK/$t/"
  echo "== fuzz_$t: ${SECONDS_EACH} s on $(find "$WORK/$t" -type f | wc -l) corpus files"
  # -timeout: a single input slower than 10 s is a hang. Memory: libFuzzer's default limits
  # (2 GiB of RSS, and no single malloc above that), except for the image path: OpenCV allocates
  # the size an image header claims (up to its limit of 2^30 pixels, 8 GiB at 16-bit RGBA)
  # before reading the pixels, and libjpeg fills in a truncated JPEG (up to 3 GiB) before
  # load_rgb can refuse more than 64 Mpixel.
  limits=(-rss_limit_mb=2048)
  if [ "$t" = image ]; then limits=(-rss_limit_mb=6144 -malloc_limit_mb=9000); fi
  if ! (cd "$WORK" && "$ROOT/build-fuzz/fuzz_$t" "$WORK/$t" -max_total_time="$SECONDS_EACH" \
      -timeout=10 "${limits[@]}" -print_final_stats=1 -artifact_prefix="$WORK/$t-" \
      >"$WORK/$t.log" 2>&1); then
    status=1
    echo "fuzz_$t FAILED:"
    grep -E "ERROR|SUMMARY|Test unit written" "$WORK/$t.log" || tail -40 "$WORK/$t.log"
    cp "$WORK/$t"-* build-fuzz/findings/ 2>/dev/null || true
  fi
  grep -E "^stat::number_of_executed_units|^#[0-9]+ *DONE" "$WORK/$t.log" || true
done
exit $status
