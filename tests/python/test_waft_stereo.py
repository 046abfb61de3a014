"""The Python package against the official float64 outputs and plain numpy references: parity
through .pth + YAML and .safetensors, input kinds, callbacks, errors, threads, files, depth."""

import inspect
import re
import struct
import threading
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest

import waft_stereo as ws
from conftest import INPUTS, TINY, pair, reference, tolerance


def check_parity(engine, label):
    for name in INPUTS:
        left, right = pair(name)
        r = engine.run(left, right)
        ref = reference(name)
        assert r.disparity.dtype == np.float32 and r.disparity.shape == ref.shape
        err = float(np.abs(r.disparity.astype(np.float64) - ref).max())
        tol = tolerance(name, ref)
        print(f"python {label} {name}: max |disparity - official float64| = {err:.3g} px "
              f"(tolerance {tol:.3g})")
        assert err <= tol
        assert r.iterations_run == 2
        assert r.uncertainty.shape == ref.shape
        assert 0 <= r.uncertainty.min() and r.uncertainty.max() <= 1
        assert {"encoder", "iteration 1", "iteration 2"} <= set(r.stage_ms)
        assert r.latency_ms > 0


def test_devices_and_version():
    all_devices = ws.devices()
    assert all_devices, "no OpenCL device (pocl-opencl-icd)"
    d = all_devices[0]
    assert d.index == 0 and d.name and d.type in ("CPU", "GPU", "other")
    assert d.memory > 0 and d.opencl_c_version.startswith("OpenCL C")
    assert str(d).startswith("0: ")
    assert re.fullmatch(r"\d+\.\d+\.\d+", ws.__version__)


def test_pth_and_yaml_match_official_float64(model, engine):
    assert model.format == "pth" and model.iterations == 2 and model.lora_modules_merged > 0
    assert "iterations" in model.describe() or model.describe()
    check_parity(engine, ".pth+yaml")


def test_safetensors_match_official_float64(model, tmp_path):
    path = tmp_path / "tiny.safetensors"
    model.save_safetensors(path)
    converted = ws.Model(path)  # configuration from the file's metadata
    assert converted.format == "safetensors" and converted.iterations == 2
    assert converted.parameters == model.parameters
    check_parity(ws.Engine(converted), ".safetensors")


def test_half_storage_within_the_official_half_run(model):
    # The bar of tests/test_model.cpp: three times the official forward's largest distance from
    # float64 when it stores every tensor in half (tests/data/official-tiny-s/lowp.json;
    # kHalfMaxFactor in tests/harness.hpp says why three).
    import json

    lowp = json.loads((TINY / "lowp.json").read_text())
    half = ws.Engine(model, precision="f16")
    for name in INPUTS:
        left, right = pair(name)
        err = float(np.abs(half.run(left, right).disparity.astype(np.float64) -
                           reference(name)).max())
        bar = lowp["cases"][name]["f16_half_emulated"]["disp_pred"]["max_abs"]
        print(f"python f16 {name}: max |disparity - official float64| = {err:.3g} px "
              f"(official half run {bar:.3g})")
        assert 0 < err <= 3 * bar
    with pytest.raises(ValueError, match="expected f32 or f16"):
        ws.Engine(model, precision="int8")


def test_uint8_float32_and_strided_inputs_agree(engine):
    left, right = pair("in_64x96")
    want = engine.run(left, right).disparity
    l8, r8 = left.astype(np.uint8), right.astype(np.uint8)
    assert np.array_equal(l8.astype(np.float32), left)  # 8-bit PNG: exact
    assert np.array_equal(engine.run(l8, r8).disparity, want)
    # As OpenCV gives it: BGR, flipped to RGB with a negative stride.
    bgr_l, bgr_r = np.ascontiguousarray(l8[..., ::-1]), np.ascontiguousarray(r8[..., ::-1])
    assert np.array_equal(engine.run(bgr_l[..., ::-1], bgr_r[..., ::-1]).disparity, want)
    assert np.array_equal(engine.run(np.asfortranarray(left), np.asfortranarray(right)).disparity,
                          want)
    # A crop of a larger array (strided rows).
    big_l = np.zeros((80, 120, 3), np.uint8)
    big_r = np.zeros((80, 120, 3), np.uint8)
    big_l[5:69, 7:103], big_r[5:69, 7:103] = l8, r8
    assert np.array_equal(engine.run(big_l[5:69, 7:103], big_r[5:69, 7:103]).disparity, want)


def test_callback_sees_each_iteration_and_stops_early(engine):
    left, right = pair("in_64x96")
    full = engine.run(left, right, keep_iterations=True)
    assert len(full.iterations) == 2 and np.array_equal(full.iterations[1], full.disparity)
    seen = []

    def stop(k, disparity):
        seen.append(k)
        assert np.array_equal(disparity, full.iterations[k])
        return False

    one = engine.run(left, right, on_iteration=stop)
    assert seen == [0]
    assert one.iterations_run == 1
    assert np.array_equal(one.disparity, full.iterations[0])
    # iters= stops at the same place; a callback returning None goes on.
    assert np.array_equal(engine.run(left, right, iters=1).disparity, full.iterations[0])
    seen.clear()
    both = engine.run(left, right, on_iteration=lambda k, d: seen.append(k))
    assert seen == [0, 1] and both.iterations_run == 2
    assert np.array_equal(both.disparity, full.disparity)


def test_callback_exception_stops_the_run_and_is_raised(engine):
    left, right = pair("in_53x75")

    def boom(k, disparity):
        raise KeyError("from the callback")

    with pytest.raises(KeyError, match="from the callback"):
        engine.run(left, right, on_iteration=boom)
    # The engine is usable afterwards, and gives the same answer as before.
    assert engine.run(left, right).iterations_run == 2


def test_warm_start_and_budget(engine):
    left, right = pair("in_64x96")
    full = engine.run(left, right)
    warm = engine.run(left, right, disp_init=full.disparity)
    assert warm.iterations_run == 2 and not np.array_equal(warm.disparity, full.disparity)
    with pytest.raises(ValueError, match="disp_init"):
        engine.run(left, right, disp_init=full.disparity[:10])
    with pytest.raises(ValueError, match="budget_ms must not be negative"):
        engine.run(left, right, budget_ms=-1)


def evil_pickle_checkpoint(path: Path, marker: Path):
    """A PyTorch-style zip whose data.pkl calls os.system (GLOBAL + REDUCE), as torch.load would
    run it; the command would create marker."""
    cmd = f"touch {marker}".encode()
    pkl = (b"\x80\x02" + b"cos\nsystem\n" + b"X" + struct.pack("<I", len(cmd)) + cmd
           + b"\x85" + b"R" + b".")
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("archive/data.pkl", pkl)
        z.writestr("archive/version", "3\n")


def test_bad_inputs_raise_with_the_library_message_and_leave_nothing(model, engine, tmp_path):
    left, right = pair("in_64x96")
    with pytest.raises(ValueError, match="differ in size"):
        engine.run(left, right[:, :80])
    with pytest.raises(ValueError, match="dtype uint8 or float32, got float64"):
        engine.run(left.astype(np.float64), right.astype(np.float64))
    with pytest.raises(ValueError, match=r"H x W x 3 RGB array, got shape \(64, 96\)"):
        engine.run(left[..., 0], right[..., 0])
    with pytest.raises(ValueError, match="H x W x 3"):
        engine.run(left[..., :2], right[..., :2])
    with pytest.raises(ValueError, match="iters must be from 1"):
        engine.run(left, right, iters=3)
    with pytest.raises(TypeError, match="callable"):
        engine.run(left, right, on_iteration=42)

    missing = tmp_path / "no" / "such" / "model.pth"
    with pytest.raises(FileNotFoundError, match=re.escape(str(missing))):
        ws.Model(missing)
    with pytest.raises(FileNotFoundError, match="no-config.yaml"):
        ws.Model(TINY / "model.pth", config=tmp_path / "no-config.yaml")
    with pytest.raises(FileNotFoundError, match="no such file"):
        ws.read_image(tmp_path / "left.png")
    with pytest.raises(FileNotFoundError):
        ws.read_calibration(tmp_path / "K.txt")
    with pytest.raises(ValueError, match="iterations must be from 0 to 64"):
        ws.Model(TINY / "model.pth", config=TINY / "config.yaml", iters=-1)
    with pytest.raises(ValueError, match="multiples of 16"):
        ws.Engine(model, tile=(40, 64))
    with pytest.raises(ValueError, match="increase"):
        ws.Engine(model, hierarchical=[1, 0.5])
    with pytest.raises(ws.Error, match="no-such-device-name") as e:
        ws.Engine(model, device="no-such-device-name")
    assert isinstance(e.value, RuntimeError) and e.value.cl_code == 0

    junk = tmp_path / "junk.pth"
    junk.write_bytes(b"not a zip")
    with pytest.raises(ws.Error, match=re.escape(str(junk))):
        ws.Model(junk)

    evil, marker = tmp_path / "evil.pth", tmp_path / "pwned"
    evil_pickle_checkpoint(evil, marker)
    with pytest.raises(ws.Error, match="refusing global 'os.system'"):
        ws.Model(evil)
    assert not marker.exists()

    d = np.zeros((4, 5), np.float32)
    with pytest.raises(ValueError, match="unknown output format|unsupported extension"):
        ws.write_disparity(tmp_path / "disp.txt", d)
    with pytest.raises(ValueError, match="float32"):
        ws.write_disparity(tmp_path / "disp.pfm", d.astype(np.float64))
    with pytest.raises(ValueError, match="H x W"):
        ws.write_disparity(tmp_path / "disp.npy", d[0])
    with pytest.raises(OSError, match="cannot write|write failed"):
        ws.write_disparity(tmp_path / "no-dir" / "disp.pfm", d)
    with pytest.raises(TypeError):
        ws.Model(42)
    # Nothing was written by any failure: only what the test itself made is there.
    assert sorted(p.name for p in tmp_path.iterdir()) == ["evil.pth", "junk.pth"]


def test_an_engine_in_use_refuses_a_second_caller(engine):
    left, right = pair("in_64x96")
    want = engine.run(left, right).disparity
    inside, proceed, out = threading.Event(), threading.Event(), {}

    def hold(k, disparity):
        inside.set()
        assert proceed.wait(60)

    def first():
        out["result"] = engine.run(left, right, on_iteration=hold)

    t = threading.Thread(target=first)
    t.start()
    try:
        assert inside.wait(60)
        with pytest.raises(RuntimeError, match="already running"):
            engine.run(left, right)
        with pytest.raises(RuntimeError, match="already running"):
            engine.prepare(64, 96)
    finally:
        proceed.set()
        t.join(120)
    assert np.array_equal(out["result"].disparity, want)

    def reenter(k, disparity):
        engine.run(left, right)

    with pytest.raises(RuntimeError, match="already running"):
        engine.run(left, right, on_iteration=reenter)


def test_two_threads_on_two_engines_give_the_sequential_results(model):
    engines = [ws.Engine(model), ws.Engine(model)]
    inputs = {name: pair(name) for name in INPUTS}
    sequential = {name: engines[0].run(*inputs[name]).disparity for name in INPUTS}
    got, errors = {}, []

    def worker(i):
        try:
            for rep in range(3):
                for name in INPUTS:
                    got[(i, rep, name)] = engines[i].run(*inputs[name]).disparity
        except BaseException as e:  # reported by the main thread
            errors.append(e)

    threads = [threading.Thread(target=worker, args=(i,)) for i in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(300)
    assert not errors, errors
    assert len(got) == 2 * 3 * len(INPUTS)
    for (i, rep, name), d in got.items():
        assert np.array_equal(d, sequential[name]), (i, rep, name)


def test_the_gil_is_released_while_the_engine_runs(engine):
    # Python code on another thread makes progress in the middle of a run: with the GIL held
    # through the native call no tick could land there.
    left, right = pair("in_64x96")
    engine.run(left, right)  # graphs built
    window, done = {}, threading.Event()

    def run():
        window["t0"] = time.perf_counter()
        engine.run(left, right)
        window["t1"] = time.perf_counter()
        done.set()

    ticks = []
    t = threading.Thread(target=run)
    t.start()
    while not done.is_set():
        ticks.append(time.perf_counter())
    t.join()
    t0, t1 = window["t0"], window["t1"]
    lo, hi = t0 + 0.25 * (t1 - t0), t0 + 0.75 * (t1 - t0)
    assert any(lo < x < hi for x in ticks)


def test_disparity_files_round_trip(tmp_path):
    rng = np.random.default_rng(3)
    d = (rng.random((7, 9)) * 50).astype(np.float32)
    for ext in (".pfm", ".npy"):
        ws.write_disparity(tmp_path / f"d{ext}", d)
        assert np.array_equal(ws.read_disparity(tmp_path / f"d{ext}"), d)
    assert np.array_equal(np.load(tmp_path / "d.npy"), d)  # numpy's own reader
    ws.write_disparity(tmp_path / "d.png", d)  # KITTI: 16-bit, value x 256
    assert np.abs(ws.read_disparity(tmp_path / "d.png") - d).max() <= 0.5 / 256 + 1e-6
    lo, hi = ws.write_colormap(tmp_path / "vis.png", d)
    assert lo == pytest.approx(d.min()) and hi == pytest.approx(d.max())
    vis = ws.read_image(tmp_path / "vis.png")
    assert vis.shape == (7, 9, 3)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d.npy", "d.pfm", "d.png", "vis.png"]


def test_depth_and_point_cloud_against_numpy(tmp_path):
    (tmp_path / "K.txt").write_text("100 0 4 0 110 3 0 0 1\n0.5\n")
    calib = ws.read_calibration(tmp_path / "K.txt")
    assert calib.fx == 100 and calib.fy == 110 and calib.cx == 4 and calib.baseline == 0.5
    rng = np.random.default_rng(5)
    disp = (rng.random((6, 8)) * 12 - 2).astype(np.float32)
    depth = ws.disparity_to_depth(disp, calib)
    x = np.arange(8)[None, :]
    valid = (disp > 0) & (x - disp >= 0)
    want = np.where(valid, 100 * 0.5 / np.where(valid, disp, 1), 0).astype(np.float32)
    np.testing.assert_allclose(depth, want, rtol=1e-6)
    rgb = rng.integers(0, 256, (6, 8, 3), dtype=np.uint8)
    n = ws.write_point_cloud(tmp_path / "cloud.ply", depth, rgb, calib, z_far=10)
    assert n == int(((depth > 0) & (depth <= 10)).sum())
    assert (tmp_path / "cloud.ply").read_bytes().startswith(b"ply\n")
    with pytest.raises(ValueError, match="does not match"):
        ws.write_point_cloud(tmp_path / "bad.ply", depth, rgb[:5], calib)
    assert not (tmp_path / "bad.ply").exists()


def test_docstrings_and_stubs():
    doc = inspect.getdoc(ws.Engine.run)
    for arg in inspect.signature(ws.Engine.run).parameters:
        if arg != "self":
            assert f"{arg}:" in doc, arg
    for cls in (ws.Model, ws.Engine):
        assert inspect.getdoc(cls)
    stub = (Path(ws.__file__).parent / "_waft_stereo.pyi").read_text()
    names = set(re.findall(r"^(?:def|class) (\w+)", stub, re.M))
    assert names and all(hasattr(ws._native, n) for n in names), names
    assert (Path(ws.__file__).parent / "py.typed").exists()
    assert set(ws.__all__) <= set(dir(ws))
