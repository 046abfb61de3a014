#!/usr/bin/env python3
"""A folder of stereo pairs to disparity files over a Dask cluster, one Engine per worker.

    # a local cluster of 2 worker processes on this machine (loopback only)
    python folder_on_dask.py --weights DAv2S-4.pth --config DAv2S-4.yaml \\
        --pairs data --out out --local-workers 2
    # an existing cluster: its scheduler's address
    python folder_on_dask.py --weights ... --pairs data --out out --scheduler tcp://host:8786

Pairs are PAIRS/left/NAME.png with PAIRS/right/NAME.png (any image extension, same name on both
sides); each gives OUT/NAME.pfm (--ext .npy or .png for the other formats). The weights, the
config and both folders must be at the same paths on every worker (a shared file system).

Every worker loads the model and builds its Engine once, in a worker plugin, when it joins;
tasks only run pairs on it. An Engine runs one input at a time, so a worker with several threads
takes turns on its Engine (start workers with --nthreads 1: one thread per device is what keeps
it busy). Each output is written through a temporary file and renamed (waft_stereo does so), so
a file in OUT is always whole; a pair whose output exists is skipped unless --overwrite.

GPUs: one worker per device, each given its device through WAFT_DEVICE, e.g. on a machine with
two GPUs:

    WAFT_DEVICE=0 dask worker tcp://host:8786 --nworkers 1 --nthreads 1 &
    WAFT_DEVICE=1 dask worker tcp://host:8786 --nworkers 1 --nthreads 1 &
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import threading
import time
from pathlib import Path
from typing import Dict, List, Optional

from distributed import Client, LocalCluster, WorkerPlugin, as_completed, get_worker

IMAGE_EXTENSIONS = {".png", ".jpg", ".jpeg", ".tif", ".tiff", ".bmp", ".ppm", ".pgm", ".webp"}
PLUGIN = "waft-stereo-engine"


def find_pairs(pairs: Path) -> List[Dict[str, str]]:
    """NAME -> left and right image paths, sorted by name; refuses a name missing on one side."""
    left_dir, right_dir = pairs / "left", pairs / "right"
    for d in (left_dir, right_dir):
        if not d.is_dir():
            raise SystemExit(f"{d}: no such folder (expected PAIRS/left and PAIRS/right)")

    def images(d: Path) -> Dict[str, Path]:
        return {p.stem: p for p in d.iterdir() if p.suffix.lower() in IMAGE_EXTENSIONS}

    left, right = images(left_dir), images(right_dir)
    unmatched = sorted(set(left) ^ set(right))
    if unmatched:
        raise SystemExit(f"{pairs}: no partner image for {', '.join(unmatched)}")
    return [{"name": n, "left": str(left[n]), "right": str(right[n])} for n in sorted(left)]


class EnginePlugin(WorkerPlugin):
    """Loads the model and builds one Engine when a worker starts (and on every worker that joins
    later); sent to the workers by value with this script, holding only its settings."""

    name = PLUGIN

    def __init__(self, weights: str, config: Optional[str], device: Optional[str]):
        self.weights, self.config, self.device = weights, config, device
        self.engine = None
        self.lock = threading.Lock()
        self.engines_built = 0
        self.pairs_done = 0

    def __getstate__(self):  # sent to the workers before setup: only the settings
        return {"weights": self.weights, "config": self.config, "device": self.device}

    def __setstate__(self, state):
        self.__init__(**state)

    def setup(self, worker):
        import waft_stereo as ws

        model = ws.Model(self.weights, config=self.config)
        # device None: WAFT_DEVICE of the worker's environment, else its first GPU, else CPU.
        self.engine = ws.Engine(model, device=self.device)
        self.engines_built += 1

    def teardown(self, worker):
        self.engine = None


def process_pair(pair: Dict[str, str], out_dir: str, ext: str, overwrite: bool) -> Dict:
    """Runs on a worker: one pair through the worker's Engine, the disparity written atomically."""
    import waft_stereo as ws

    worker = get_worker()
    plugin = worker.plugins[PLUGIN]
    out = os.path.join(out_dir, pair["name"] + ext)
    info = {"name": pair["name"], "out": out, "worker": worker.address, "skipped": False}
    if not overwrite and os.path.exists(out):
        info["skipped"] = True
        return info
    left, right = ws.read_image(pair["left"]), ws.read_image(pair["right"])
    with plugin.lock:  # one input at a time per Engine, whatever --nthreads is
        r = plugin.engine.run(left, right)
        plugin.pairs_done += 1
    ws.write_disparity(out, r.disparity)  # temporary file + rename: never a partial output
    info.update(iterations=r.iterations_run, latency_ms=r.latency_ms,
                engines_built=plugin.engines_built, device=plugin.engine.device.name)
    return info


def run(args: argparse.Namespace) -> int:
    pairs = find_pairs(Path(args.pairs))
    out_dir = Path(args.out)
    out_dir.mkdir(parents=True, exist_ok=True)
    if args.scheduler:
        cluster = None
        client = Client(args.scheduler, timeout=args.connect_timeout)
    else:
        # Worker processes on loopback only; no dashboard.
        cluster = LocalCluster(n_workers=args.local_workers, threads_per_worker=1, processes=True,
                               host="127.0.0.1", dashboard_address=None)
        client = Client(cluster, timeout=args.connect_timeout)
    try:
        client.wait_for_workers(1, timeout=args.connect_timeout)
        weights = str(Path(args.weights).resolve())
        config = str(Path(args.config).resolve()) if args.config else None
        # Built on every worker now and on any that joins later.
        client.register_plugin(EnginePlugin(weights, config, args.device), name=PLUGIN)
        t0 = time.perf_counter()
        futures = client.map(process_pair, pairs, out_dir=str(out_dir.resolve()), ext=args.ext,
                             overwrite=args.overwrite, pure=False, retries=0)
        done, failed = [], []
        for future in as_completed(futures, timeout=args.timeout):
            try:
                info = future.result()
                done.append(info)
                if not args.quiet:
                    print(f"{info['name']}: {'exists, skipped' if info['skipped'] else info['out']}"
                          f" ({info['worker']})", flush=True)
            except Exception as e:  # the pair's own error: reported, the others go on
                failed.append(str(e))
                print(f"error: {e}", file=sys.stderr, flush=True)
        wall = time.perf_counter() - t0
        workers = {}
        for info in done:
            w = workers.setdefault(info["worker"], {"pairs": 0, "engines_built": 0})
            w["pairs"] += 0 if info["skipped"] else 1
            w["engines_built"] = max(w["engines_built"], info.get("engines_built", 0))
        print(f"{len(done)} pairs on {len(workers)} workers in {wall:.1f} s, {len(failed)} failed",
              flush=True)
        if args.summary:
            Path(args.summary).write_text(json.dumps(
                {"pairs": done, "failed": failed, "workers": workers, "wall_s": wall}, indent=1))
        return 1 if failed else 0
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def main(argv: Optional[List[str]] = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--weights", required=True, help=".pth or .safetensors")
    p.add_argument("--config", help="the official YAML of a .pth")
    p.add_argument("--pairs", required=True, help="folder with left/ and right/")
    p.add_argument("--out", required=True, help="folder of the disparity files")
    p.add_argument("--ext", default=".pfm", choices=[".pfm", ".npy", ".png"])
    where = p.add_mutually_exclusive_group()
    where.add_argument("--scheduler", help="address of a running scheduler (tcp://host:8786)")
    where.add_argument("--local-workers", type=int, default=2,
                       help="worker processes of a local cluster (default 2)")
    p.add_argument("--device", help="device for every worker (default: WAFT_DEVICE of each)")
    p.add_argument("--overwrite", action="store_true", help="redo pairs whose output exists")
    p.add_argument("--timeout", type=float, default=None, help="seconds for the whole folder")
    p.add_argument("--connect-timeout", type=float, default=60)
    p.add_argument("--summary", help="write a JSON summary (pairs, workers) here")
    p.add_argument("--quiet", action="store_true")
    return run(p.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
