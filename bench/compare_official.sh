#!/usr/bin/env bash
# Side by side on this machine, in one run: waft-bench --arch dav2s-4 and the official PyTorch
# forward (../shared/reference/official_bench.py, random weights, same size, 2 threads), then the
# ratio. The official code needs Debian's python3-torch and a local export of the authors'
# repository (see ../shared/reference/README.md); without them only waft-bench runs.
#
#   bench/compare_official.sh [--size 544x960] [--repeat 3] [--arch dav2s-4]
#                             [--official-root DIR] [--build DIR]
set -euo pipefail
cd "$(dirname "$0")/.."
size=544x960 repeat=3 arch=dav2s-4 build=build official="${OFFICIAL_ROOT:-}"
while [ $# -gt 0 ]; do
  case "$1" in
    --size) size="$2"; shift 2 ;;
    --repeat) repeat="$2"; shift 2 ;;
    --arch) arch="$2"; shift 2 ;;
    --official-root) official="$2"; shift 2 ;;
    --build) build="$2"; shift 2 ;;
    *) echo "unknown option $1" >&2; exit 2 ;;
  esac
done
ref=../shared/reference
out="$(mktemp -d)"
trap 'rm -rf "$out"' EXIT
case "$arch" in
  dav2s-4) cfg=configs/SynLarge/DAv2S-4.yaml ;;
  dav2b-4) cfg=configs/SynLarge/DAv2B-4.yaml ;;
  dav2l-5) cfg=configs/SynLarge/DAv2L-5.yaml ;;
  *) echo "unknown --arch $arch" >&2; exit 2 ;;
esac

echo "== waft-bench --arch $arch --size $size (PoCL threads: ${POCL_MAX_PTHREAD_COUNT:-all})"
"$build/waft-bench" --arch "$arch" --size "$size" --repeat "$repeat" --json "$out/waft.json"

if [ -z "$official" ] || [ ! -f "$ref/official_bench.py" ] || ! /usr/bin/python3 -c 'import torch' 2>/dev/null; then
  echo "official run skipped: needs $ref/official_bench.py, /usr/bin/python3 with torch" \
       "(apt-get install python3-torch python3-torchvision python3-opencv python3-yaml)" \
       "and --official-root (an export of the authors' repository)"
  exit 0
fi
echo "== official PyTorch forward ($cfg, $size, 2 threads, OpenBLAS SkylakeX kernels where the CPU has them)"
# The machines' environment pins OpenBLAS to Haswell kernels; the reference run uses its best.
if grep -q avx512f /proc/cpuinfo; then coretype=SkylakeX; else coretype=Haswell; fi
env -u OPENBLAS_L2_SIZE OPENBLAS_CORETYPE=$coretype /usr/bin/python3 "$ref/official_bench.py" \
  --official-root "$official" --config "$cfg" --size "$size" --threads 2 --repeat "$repeat" \
  --json "$out/official.json" > /dev/null
/usr/bin/python3 - "$out/waft.json" "$out/official.json" <<'PY'
import json, sys
w = json.load(open(sys.argv[1])); o = json.load(open(sys.argv[2]))
ws = w["total_ms"]["median"] / 1e3; os_ = o["total_s"]["median"]
print(f"waft-stereo: {ws:.2f} s median, peak device memory {w['peak_device_bytes']/2**20:.0f} MiB "
      f"activations + {w['weight_bytes']/2**20:.0f} MiB weights")
print(f"official:    {os_:.2f} s median (min {o['total_s']['min']:.2f}, max {o['total_s']['max']:.2f}), "
      f"peak RSS {o['peak_rss_mib']:.0f} MiB")
print("official stages (s):", {k: round(v, 2) for k, v in o["stages_s_median"].items()})
print("waft stages (s):", {s["name"]: round(s["ms"] / 1e3, 2) for s in w["stages"]})
print(f"speed-up: {os_ / ws:.2f}x")
PY
