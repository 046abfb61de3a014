#!/usr/bin/env bash
# Side by side on this machine, in one run: waft-bench --arch ARCH, then the peers on the same
# size and thread count: ONNX Runtime and OpenVINO (float32 forced) on the official model
# exported to ONNX (../shared/reference/ort_bench.py, ov_bench.py), and the official PyTorch
# forward (../shared/reference/official_bench.py, random weights); then one table with every
# ratio. Each peer runs only when what it needs is there, and says why when it is skipped:
#   - official PyTorch: Debian's /usr/bin/python3 with torch, and --official-root (an export of
#     the authors' repository; see ../shared/reference/README.md);
#   - ONNX Runtime / OpenVINO: a Python with onnxruntime and openvino (--peers-python, e.g. a venv
#     made with `pip install onnxruntime openvino numpy`), and the ONNX export
#     ONNX_DIR/<arch>-<HxW>.onnx (made here with /usr/bin/python3 when missing and the official
#     code is there: about 1-2 min, 300 MB).
#
#   bench/compare_official.sh [--size 544x960] [--repeat 3] [--rounds 1] [--arch dav2s-4]
#                             [--threads 2] [--official-root DIR] [--onnx-dir DIR]
#                             [--peers-python PY] [--ov-default] [--build DIR] [--json FILE]
#
# --rounds N runs the whole sequence N times, one program after the other in each round, and
# adds each peer's ratio per round (its median over waft-stereo's of the same round) and the
# median of those ratios, the targets' measure; their spread shows how far the host's load
# moved them from round to round.
# --ov-default also runs OpenVINO with its own precision choice (bf16 on AMX CPUs): listed for
# the record; float32 is the engine's contract and the fair comparison.
# --json FILE writes the summary: every program's times and ratios (per round too), and
# waft-stereo's stages, kernel families and tuning of the last round (waft-bench's JSON keys).
# Environment defaults: OFFICIAL_ROOT, ONNX_DIR, PEERS_PYTHON. Relative paths are taken from the
# repository root (the script runs there).
set -euo pipefail
cd "$(dirname "$0")/.."
size=544x960 repeat=3 rounds=1 arch=dav2s-4 build=build threads=2 ov_default=0 json=
official="${OFFICIAL_ROOT:-}" onnx_dir="${ONNX_DIR:-}" peers_py="${PEERS_PYTHON:-}"
while [ $# -gt 0 ]; do
  case "$1" in
    --size) size="$2"; shift 2 ;;
    --repeat) repeat="$2"; shift 2 ;;
    --rounds) rounds="$2"; shift 2 ;;
    --arch) arch="$2"; shift 2 ;;
    --threads) threads="$2"; shift 2 ;;
    --official-root) official="$2"; shift 2 ;;
    --onnx-dir) onnx_dir="$2"; shift 2 ;;
    --peers-python) peers_py="$2"; shift 2 ;;
    --ov-default) ov_default=1; shift ;;
    --build) build="$2"; shift 2 ;;
    --json) json="$2"; shift 2 ;;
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
[ -n "$onnx_dir" ] || onnx_dir="$build/onnx"
onnx="$onnx_dir/$arch-$size.onnx"

have_torch=0
if [ -n "$official" ] && [ -f "$ref/official_bench.py" ] && /usr/bin/python3 -c 'import torch' 2>/dev/null; then
  have_torch=1
fi
have_peers=0
if [ -z "$peers_py" ] && command -v python3 > /dev/null; then peers_py=python3; fi
if [ -n "$peers_py" ] && [ -f "$ref/ort_bench.py" ] &&
   "$peers_py" -c 'import onnxruntime, openvino, numpy' 2>/dev/null; then
  have_peers=1
fi

case "$rounds" in
  ''|*[!0-9]*) echo "--rounds needs a positive integer, got '$rounds'" >&2; exit 2 ;;
esac
if [ "$rounds" -lt 1 ]; then echo "--rounds needs a positive integer, got '$rounds'" >&2; exit 2; fi

if [ "$have_peers" = 1 ] && [ ! -f "$onnx" ] && [ "$have_torch" = 1 ]; then
  echo "== exporting the official $cfg to ONNX at $size ($onnx; about 1-2 min)"
  mkdir -p "$onnx_dir"
  /usr/bin/python3 "$ref/ort_bench.py" export --official-root "$official" --config "$cfg" \
    --size "$size" --threads "$threads" --onnx "$onnx" > "$out/export.log" 2>&1 ||
    { tail -20 "$out/export.log" >&2; echo "ONNX export failed" >&2; exit 1; }
fi
run_peers=0
if [ "$have_peers" = 1 ] && [ -f "$onnx" ]; then
  run_peers=1
else
  echo "ONNX Runtime / OpenVINO skipped: needs a Python with onnxruntime, openvino and numpy" \
       "(--peers-python or PEERS_PYTHON; found: ${peers_py:-none}) and $onnx" \
       "(exported here when the official code is there: --official-root, /usr/bin/python3 with torch)"
fi
if [ "$have_torch" = 0 ]; then
  echo "official run skipped: needs $ref/official_bench.py, /usr/bin/python3 with torch" \
       "(apt-get install python3-torch python3-torchvision python3-opencv python3-yaml)" \
       "and --official-root (an export of the authors' repository)"
fi

# Every round runs the same kernel choices: what the tuning cache lacks for this size is measured
# before the first (waft-stereo tune, no time budget; nothing when the cache or a committed table
# has it all), not within one round's first-use budget (WAFT_TUNE_BUDGET).
if [ "${WAFT_TUNE:-on}" != off ]; then
  echo "== waft-stereo tune --arch $arch --size $size (what the tuning cache lacks)"
  POCL_MAX_PTHREAD_COUNT="$threads" "$build/waft-stereo" tune --arch "$arch" --size "$size" \
    > /dev/null
fi

# One round: every program once, results in $out/<program>.<round>.json.
run_round() {
  local r="$1" tag=""
  [ "$rounds" -gt 1 ] && tag=" (round $r of $rounds)"
  echo "== waft-bench --arch $arch --size $size ($threads PoCL threads)$tag"
  POCL_MAX_PTHREAD_COUNT="$threads" "$build/waft-bench" --arch "$arch" --size "$size" \
    --repeat "$repeat" --json "$out/waft.$r.json"
  if [ "$run_peers" = 1 ]; then
    echo "== ONNX Runtime, CPU provider, $threads threads ($onnx)$tag"
    "$peers_py" "$ref/ort_bench.py" run --onnx "$onnx" --threads "$threads" --repeat "$repeat" \
      --json "$out/ort.$r.json" > /dev/null
    echo "== OpenVINO CPU, float32 forced, $threads threads$tag"
    "$peers_py" "$ref/ov_bench.py" --onnx "$onnx" --precision f32 --threads "$threads" \
      --repeat "$repeat" --json "$out/ov_f32.$r.json" > /dev/null
    if [ "$ov_default" = 1 ]; then
      echo "== OpenVINO CPU, its default precision (for the record), $threads threads$tag"
      "$peers_py" "$ref/ov_bench.py" --onnx "$onnx" --precision default --threads "$threads" \
        --repeat "$repeat" --json "$out/ov_default.$r.json" > /dev/null
    fi
  fi
  if [ "$have_torch" = 1 ]; then
    echo "== official PyTorch forward ($cfg, $size, $threads threads," \
         "OpenBLAS SkylakeX kernels where the CPU has them)$tag"
    # The machines' environment pins OpenBLAS to Haswell kernels and an L2 size; the reference
    # run uses its best kernels, in this command only.
    if grep -q avx512f /proc/cpuinfo; then coretype=SkylakeX; else coretype=Haswell; fi
    env -u OPENBLAS_L2_SIZE OPENBLAS_CORETYPE=$coretype /usr/bin/python3 "$ref/official_bench.py" \
      --official-root "$official" --config "$cfg" --size "$size" --threads "$threads" \
      --repeat "$repeat" --json "$out/official.$r.json" > /dev/null
  fi
}
for r in $(seq 1 "$rounds"); do run_round "$r"; done

# The summary needs only the standard library: any python3 will do.
sumpy=/usr/bin/python3
[ -x "$sumpy" ] || sumpy="$peers_py"
"$sumpy" - "$out" "$arch" "$size" "$threads" "$repeat" "$json" "$rounds" <<'PY'
import json, os, statistics, sys
out, arch, size, threads, repeat, json_out, rounds = sys.argv[1:8]
rounds = int(rounds)
def precision(j):
    # OpenVINO prints its element type as "<Type: 'bfloat16'>": keep the name.
    p = str(j.get("precision_used", "?"))
    return p.split("'")[1] if p.count("'") >= 2 else p
def load(name, r):
    p = os.path.join(out, "%s.%d.json" % (name, r))
    return json.load(open(p)) if os.path.exists(p) else None
def runs(name):
    js = [load(name, r) for r in range(1, rounds + 1)]
    return js if all(j is not None for j in js) else None
waft = runs("waft")
w = waft[-1]
waft_s = [j["total_ms"]["median"] / 1e3 for j in waft]
ws = statistics.median(waft_s)
# (label, median, min, max, speed-up, per-round speed-ups, max |diff| from PyTorch in px,
#  target, need)
rows = [("waft-stereo (OpenCL)", ws, min(j["total_ms"]["min"] for j in waft) / 1e3,
         max(j["total_ms"]["max"] for j in waft) / 1e3, 1.0, None, None, "", None)]
peers = [("ort", lambda j: "ONNX Runtime %s CPU" % j["onnxruntime"], "1.5x", 1.5),
         ("ov_f32", lambda j: "OpenVINO %s CPU, float32" % j["openvino"].split("-")[0], "1.0x (goal 1.5x)", 1.0),
         ("ov_default", lambda j: "OpenVINO %s default (%s)" % (j["openvino"].split("-")[0], precision(j)), "for the record", None),
         ("official", lambda j: "official PyTorch", "4x", 4.0)]
summary = {"arch": arch, "size": size, "threads": int(threads), "runs": int(repeat),
           "rounds": rounds, "waft_s": ws, "waft_s_rounds": waft_s,
           "waft_last_round": {k: w.get(k) for k in ("device", "total_ms", "stages", "kernels",
                                                     "gflops", "pct_peak", "peak_gflops",
                                                     "peak_gbps", "tuning")},
           "peers": {}}
for key, label, target, need in peers:
    js = runs(key)
    if js is None:
        continue
    t = [j["total_s"] for j in js]
    med = statistics.median(x["median"] for x in t)
    # Each round's ratio compares two neighbouring runs; their median is the figure to quote.
    per_round = [x["median"] / y for x, y in zip(t, waft_s)]
    speedup = statistics.median(per_round)
    j = js[-1]
    rows.append((label(j), med, min(x["min"] for x in t), max(x["max"] for x in t), speedup,
                 per_round if rounds > 1 else None, j.get("max_abs_vs_torch"), target, need))
    summary["peers"][key] = {"label": label(j), "median_s": med,
                             "min_s": min(x["min"] for x in t), "max_s": max(x["max"] for x in t),
                             "median_s_rounds": [x["median"] for x in t],
                             "speedup": speedup, "speedup_rounds": per_round, "target": need,
                             "max_abs_vs_torch": j.get("max_abs_vs_torch"),
                             "peak_rss_mib": j.get("peak_rss_mib")}
if rounds > 1:
    print(f"\n== {arch} {size}, {threads} threads, {rounds} rounds of a median of {repeat}"
          " (one run, one machine)")
else:
    print(f"\n== {arch} {size}, {threads} threads, median of {repeat} (one run, one machine)")
print(f"{'program':44s} {'median s':>9s} {'min':>7s} {'max':>7s}  {'waft speed-up':>13s}  {'target':>16s}  {'|d| px':>8s}")
for label, med, lo, hi, ratio, per_round, diff, target, need in rows:
    mark = "" if need is None else ("  met" if ratio >= need else "  NOT met")
    d = "" if diff is None else f"{diff:.1e}"
    print(f"{label:44s} {med:9.2f} {lo:7.2f} {hi:7.2f}  {ratio:12.2f}x  {target:>16s}  {d:>8s}{mark}")
    if per_round:
        print(f"{'':44s} per round: " + ", ".join(f"{x:.2f}x" for x in per_round))
if rounds > 1:
    print("(median s: the median of the rounds' medians; waft speed-up: the median over the rounds"
          " of the program's median / waft-stereo's in the same round)")
    print("waft-stereo per round (s): " + ", ".join(f"{x:.2f}" for x in waft_s))
else:
    print("(waft speed-up = the program's median / waft-stereo's;"
          " |d| = max |disparity - PyTorch's|)")
print(f"waft-stereo device: {w['device']} ({w.get('platform', '')}, driver {w.get('driver', '')})")
print(f"waft-stereo: peak device memory {w['peak_device_bytes']/2**20:.0f} MiB activations + "
      f"{w['weight_bytes']/2**20:.0f} MiB weights; "
      + (f"{w['gflops']:.0f} GFLOP/s = {w['pct_peak']:.0f} % of the {w['peak_gflops']:.0f} GFLOP/s peak"
         if "peak_gflops" in w else ""))
o = load("official", rounds)
if o:
    print("official stages (s):", {k: round(v, 2) for k, v in o["stages_s_median"].items()},
          f"peak RSS {o['peak_rss_mib']:.0f} MiB")
    print("waft stages (s):", {s["name"]: round(s["ms"] / 1e3, 2) for s in w["stages"]})
for key in ("ort", "ov_f32"):
    j = load(key, rounds)
    if j:
        print(f"{key}: session/compile {j.get('session_s', j.get('compile_s', 0)):.1f} s, peak RSS {j['peak_rss_mib']:.0f} MiB")
if json_out:
    json.dump(summary, open(json_out, "w"), indent=1)
    print("wrote", json_out)
PY
