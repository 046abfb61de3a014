"""Fixtures of the Python suite: the committed official-format tiny-s checkpoint and its float64
outputs from the official code (tests/data/official-tiny-s, see its MANIFEST.md)."""

import json
import os
from pathlib import Path

import numpy as np
import pytest

import waft_stereo as ws

REPO = Path(__file__).resolve().parents[2]
TINY = REPO / "tests" / "data" / "official-tiny-s"
INPUTS = ["in_64x96", "in_53x75"]


def tolerance(input_name: str, ref: np.ndarray) -> float:
    """The C++ suite's bound (tests/test_api.cpp, test_model.cpp): 5 times the official float32
    run's own distance from float64 (checks.json) plus 1e-4 of the reference's magnitude."""
    checks = json.loads((TINY / "checks.json").read_text())
    f32 = checks["cases"][input_name]["f32_vs_f64_max_abs"]["disp_pred"]
    return 5 * f32 + 1e-4 * float(np.abs(ref).max())


def reference(input_name: str) -> np.ndarray:
    """The official float64 disparity, (1, H, W) in the file."""
    return np.load(TINY / input_name / "disp_pred_f64.npy")[0]


def pair(input_name: str, dtype=np.float32):
    left = ws.read_image(TINY / input_name / "left.png")
    right = ws.read_image(TINY / input_name / "right.png")
    return left.astype(dtype), right.astype(dtype)


@pytest.fixture(scope="session")
def model() -> ws.Model:
    return ws.Model(TINY / "model.pth", config=TINY / "config.yaml")


@pytest.fixture(scope="session")
def engine(model) -> ws.Engine:
    return ws.Engine(model, device=os.environ.get("WAFT_DEVICE"))


def pytest_collection_modifyitems(config, items):
    """The Dask test last: its worker processes then find the program binaries (and kernel
    choices) that the in-process tests left in WAFT_CACHE_DIR / POCL_CACHE_DIR, and start in
    seconds instead of each compiling everything at once on a small machine."""
    items.sort(key=lambda item: "test_dask" in item.nodeid)
