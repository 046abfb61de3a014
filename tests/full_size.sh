#!/usr/bin/env bash
# Full-size checkpoints in the authors' format, outside the default test run (minutes, GBs):
# for DAv2S-4, DAv2B-4 and DAv2L-5, write seeded random weights as an official .pth (peft LoRA
# keys unmerged) with its YAML, check that `info` resolves the architecture, and that `run`
# completes on a small pair with finite output. Usage: tests/full_size.sh [BUILD_DIR]
set -euo pipefail
cd "$(dirname "$0")/.."
B="${1:-build}"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
T=tests/data/official-tiny-s/in_53x75
for arch in dav2s-4 dav2b-4 dav2l-5; do
  echo "== $arch"
  "$B/waft-make-checkpoint" --arch "$arch" -o "$work/$arch.pth" --yaml "$work/$arch.yaml"
  ls -l "$work/$arch.pth"
  "$B/waft-stereo" info "$work/$arch.pth" --config "$work/$arch.yaml" | tee "$work/info.txt"
  want=$(echo "$arch" | sed 's/dav2\(.\)-\(.\)/DAv2\U\1\E-\2/')
  grep -q "^model: *$want$" "$work/info.txt" || { echo "info did not resolve $want"; exit 1; }
  "$B/waft-stereo" run --weights "$work/$arch.pth" --config "$work/$arch.yaml" \
    --left "$T/left.png" --right "$T/right.png" --out "$work/$arch.npy"
  python3 - "$work/$arch.npy" <<'PY'
import sys, struct
d = open(sys.argv[1], 'rb').read()
hl = struct.unpack('<H', d[8:10])[0]
vals = struct.unpack('<%df' % ((len(d) - 10 - hl) // 4), d[10 + hl:])
bad = [v for v in vals if v != v or v in (float('inf'), float('-inf'))]
print(f"{len(vals)} disparities, {len(bad)} non-finite, range {min(vals):.3f}..{max(vals):.3f}")
sys.exit(1 if bad else 0)
PY
  rm -f "$work/$arch.pth"
done
echo "full-size checks passed"
