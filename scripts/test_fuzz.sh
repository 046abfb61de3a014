#!/usr/bin/env bash
# Short fuzz runs for CI: builds the libFuzzer targets (fuzz/, clang, ASan + UBSan) into
# build-fuzz/ and runs each target for FUZZ_SECONDS (default 60) on a temporary copy of its
# committed corpus (fuzz/corpus/<target>, left unchanged), as many at once as there are cores.
# Fails when any target finds a crash, a leak, a timeout or an out-of-memory; the reproducer is
# kept in build-fuzz/findings/.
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
# libFuzzer runs on one thread: the targets run side by side, one per core (FUZZ_JOBS), each
# for the whole FUZZ_SECONDS; each one's lines are printed when its batch ends.
JOBS="${FUZZ_JOBS:-$(nproc)}"
fuzz_one() {  # fuzz_one TARGET: its report on stdout, non-zero on a finding
  local t="$1" limits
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
  local rc=0
  if ! (cd "$WORK" && "$ROOT/build-fuzz/fuzz_$t" "$WORK/$t" -max_total_time="$SECONDS_EACH" \
      -timeout=10 "${limits[@]}" -print_final_stats=1 -artifact_prefix="$WORK/$t-" \
      >"$WORK/$t.log" 2>&1); then
    rc=1
    echo "fuzz_$t FAILED:"
    grep -E "ERROR|SUMMARY|Test unit written" "$WORK/$t.log" || tail -40 "$WORK/$t.log"
    cp "$WORK/$t"-* build-fuzz/findings/ 2>/dev/null || true
  fi
  grep -E "^stat::number_of_executed_units|^#[0-9]+ *DONE" "$WORK/$t.log" || true
  return $rc
}
status=0
batch=()
finish_batch() {
  local t
  for t in "${batch[@]}"; do
    wait "${pid[$t]}" || status=1
    cat "$WORK/$t.report"
  done
  batch=()
}
declare -A pid
for t in "${TARGETS[@]}"; do
  fuzz_one "$t" > "$WORK/$t.report" 2>&1 &
  pid[$t]=$!
  batch+=("$t")
  if [ ${#batch[@]} -ge "$JOBS" ]; then finish_batch; fi
done
finish_batch
exit $status
