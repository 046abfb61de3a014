"""examples/python/folder_on_dask.py on a LocalCluster of 2 worker processes on loopback: every
output equals a single-process run of the same pair, each worker built one Engine, nothing but
the outputs is left in the output folder."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import waft_stereo as ws
from conftest import REPO, TINY

pytest.importorskip("distributed")

EXAMPLE = REPO / "examples" / "python" / "folder_on_dask.py"


def write_ppm(path: Path, rgb: np.ndarray):
    """Binary PPM (P6), which OpenCV reads: no image library needed to make the pairs."""
    h, w, _ = rgb.shape
    path.write_bytes(b"P6\n%d %d\n255\n" % (w, h) + np.ascontiguousarray(rgb, np.uint8).tobytes())


def make_pairs(root: Path):
    """Six small pairs from the two committed ones: as they are, cropped, flipped upside down
    (rows stay epipolar lines) and darkened."""
    (root / "left").mkdir(parents=True)
    (root / "right").mkdir()
    names = []
    for src in ("in_64x96", "in_53x75"):
        l = ws.read_image(TINY / src / "left.png").astype(np.uint8)
        r = ws.read_image(TINY / src / "right.png").astype(np.uint8)
        variants = {
            "": (l, r),
            "_crop": (l[4:44, 8:72], r[4:44, 8:72]),
            "_flip": (l[::-1], r[::-1]),
        }
        if src == "in_64x96":
            variants = {"": variants[""], "_crop": variants["_crop"],
                        "_dark": ((l // 2), (r // 2))}
        for suffix, (a, b) in variants.items():
            name = src + suffix
            write_ppm(root / "left" / f"{name}.ppm", a)
            write_ppm(root / "right" / f"{name}.ppm", b)
            names.append(name)
    return sorted(names)


def test_folder_on_dask_local_cluster_matches_single_process(tmp_path, model):
    pairs, out, summary = tmp_path / "pairs", tmp_path / "out", tmp_path / "summary.json"
    names = make_pairs(pairs)
    cmd = [sys.executable, str(EXAMPLE), "--weights", str(TINY / "model.pth"),
           "--config", str(TINY / "config.yaml"), "--pairs", str(pairs), "--out", str(out),
           "--local-workers", "2", "--timeout", "600", "--summary", str(summary), "--quiet"]
    # Bounded: the script's own timeout for the folder, and this one for start-up and shut-down.
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=900, env=dict(os.environ))
    assert p.returncode == 0, p.stdout + p.stderr
    s = json.loads(summary.read_text())
    assert not s["failed"]
    assert sorted(i["name"] for i in s["pairs"]) == names
    assert sum(w["pairs"] for w in s["workers"].values()) == len(names)
    assert all(a.startswith("tcp://127.0.0.1:") for a in s["workers"])
    # One Engine per worker, loaded when it joined, not per task.
    assert all(w["engines_built"] == 1 for w in s["workers"].values())
    assert len(s["workers"]) <= 2
    # Only the outputs, whole (written through a temporary file and renamed).
    assert sorted(p.name for p in out.iterdir()) == [f"{n}.pfm" for n in names]

    engine = ws.Engine(model)
    for n in names:
        left = ws.read_image(pairs / "left" / f"{n}.ppm")
        right = ws.read_image(pairs / "right" / f"{n}.ppm")
        want = engine.run(left, right).disparity
        got = ws.read_disparity(out / f"{n}.pfm")
        assert got.shape == want.shape, n
        assert np.array_equal(got, want), (n, float(np.abs(got - want).max()))
