"""WAFT-Stereo stereo matching on any OpenCL device (NVIDIA, AMD, Intel and Arm GPUs, CPUs
through PoCL), without PyTorch: a thin layer over the C++ engine (``waft/stereo.hpp``).

    import cv2, waft_stereo as ws
    model = ws.Model("DAv2S-4.pth", config="DAv2S-4.yaml")
    engine = ws.Engine(model)
    left = cv2.imread("left.png")[..., ::-1]      # BGR -> RGB
    right = cv2.imread("right.png")[..., ::-1]
    result = engine.run(left, right)
    result.disparity                              # float32 H x W, pixels

A Model is read once on the host and may be shared by several engines; an Engine holds one
device's resources and the graphs of the last input size, and runs one input at a time (use one
Engine per thread: the GIL is released while it runs, so engines in several threads run at once).

Errors: ``ValueError`` for wrong shapes, dtypes or options, ``FileNotFoundError`` for missing
files, ``OSError`` for outputs that cannot be written, :class:`Error` (a ``RuntimeError``) for
malformed or refused files and device failures; the message is the library's.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import Callable, Dict, List, Optional, Sequence, Tuple, Union

import numpy as np

from . import _waft_stereo as _native
from ._waft_stereo import Error

__version__: str = _native.version()

__all__ = [
    "Calibration",
    "Device",
    "Engine",
    "Error",
    "Model",
    "Plan",
    "Result",
    "devices",
    "disparity_to_depth",
    "read_calibration",
    "read_disparity",
    "read_image",
    "write_colormap",
    "write_disparity",
    "write_point_cloud",
]

PathLike = Union[str, "os.PathLike[str]"]


def _path(p: PathLike, what: str = "path") -> str:
    if not isinstance(p, (str, os.PathLike)):
        raise TypeError(f"{what} must be a str or os.PathLike, not {type(p).__name__}")
    return os.fspath(p)


def _array(a: object) -> np.ndarray:
    # Any strides (an OpenCV image flipped BGR -> RGB with [..., ::-1] has a negative one) become
    # one C-contiguous copy here; contiguous arrays are passed as they are.
    return np.ascontiguousarray(np.asarray(a))


# ---- devices ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class Device:
    """An OpenCL device as ``waft-stereo devices`` lists it. ``index`` (or a substring of
    ``"platform / name"``) is what ``Engine(device=...)`` accepts."""

    index: int
    name: str
    type: str  #: "CPU", "GPU" or "other"
    memory: int  #: global memory in bytes
    opencl_c_version: str
    platform: str
    platform_version: str
    vendor: str
    version: str
    driver_version: str
    compute_units: int
    max_alloc_bytes: int
    local_mem_bytes: int
    local_mem_dedicated: bool
    max_work_group_size: int
    fp16: bool
    subgroups: bool
    kernel_styles: str  #: the kernel variants the engine picks for it
    #: PoCL's CPU device only: whether its worker threads are pinned, one to each CPU, and why
    #: ("" otherwise)
    worker_threads: str

    @classmethod
    def _from(cls, d: dict) -> "Device":
        d = dict(d)
        d["memory"] = d.pop("global_mem_bytes")
        return cls(**d)

    def __str__(self) -> str:
        gib = 1073741824.0
        return "\n".join(
            [
                f"{self.index}: {self.name}",
                f"   platform       {self.platform} ({self.platform_version})",
                f"   type           {self.type}",
                f"   version        {self.version}, driver {self.driver_version}",
                f"   OpenCL C       {self.opencl_c_version}",
                f"   compute units  {self.compute_units}",
                f"   global memory  {self.memory / gib:.2f} GiB "
                f"(max buffer {self.max_alloc_bytes / gib:.2f} GiB)",
                f"   local memory   {self.local_mem_bytes / 1024:.0f} KiB "
                f"({'dedicated' if self.local_mem_dedicated else 'global memory'})",
                f"   work-group     {self.max_work_group_size}",
                f"   fp16           {'yes (cl_khr_fp16)' if self.fp16 else 'no'}",
                f"   subgroups      {'yes' if self.subgroups else 'no'}",
                f"   kernel styles  {self.kernel_styles}",
            ]
            + ([f"   worker threads {self.worker_threads}"] if self.worker_threads else [])
        )


def devices() -> List[Device]:
    """Every OpenCL device of every platform (empty when no OpenCL driver is installed)."""
    return [Device._from(d) for d in _native.devices()]


# ---- models ----------------------------------------------------------------------------------


class Model:
    """A checkpoint read on the host: an official ``.pth`` (PyTorch zip with peft LoRA keys,
    read by a restricted unpickler that never runs code) or a converted ``.safetensors``; LoRA
    merged, configuration resolved.

    Args:
        path: the checkpoint.
        config: the official YAML (``configs/SynLarge/*.yaml``); None: a converted file's
            metadata, else the official defaults (with a notice in :attr:`notices`).
        iters: regression iterations (default: ``len(TASK)`` of the config), 0 to 64.
        max_disp: ``MAX_DISP`` override (> 0).
        lora_alpha: LoRA alpha override.

    Raises:
        FileNotFoundError: ``path`` or ``config`` does not exist.
        ValueError: an override is out of range.
        Error: the file is malformed or refused (a pickle naming anything but tensors and
            storages, wrong shapes, NaN weights, ...).
    """

    def __init__(
        self,
        path: PathLike,
        config: Optional[PathLike] = None,
        iters: Optional[int] = None,
        max_disp: Optional[float] = None,
        lora_alpha: Optional[float] = None,
    ) -> None:
        self._native = _native.Model.load(
            _path(path),
            None if config is None else _path(config, "config"),
            iters,
            max_disp,
            lora_alpha,
        )
        self.path = os.fspath(path)

    @property
    def name(self) -> str:
        """"DAv2S-4" when the shapes match an official model, else ""."""
        return self._native.name

    @property
    def iterations(self) -> int:
        return self._native.iterations

    @property
    def max_disp(self) -> float:
        return self._native.max_disp

    @property
    def parameters(self) -> int:
        return self._native.parameters

    @property
    def format(self) -> str:
        """"pth" or "safetensors"."""
        return self._native.format

    @property
    def tensors(self) -> int:
        """Tensors after the LoRA merge."""
        return self._native.tensors

    @property
    def lora_modules_merged(self) -> int:
        return self._native.lora_modules_merged

    @property
    def lora_rank(self) -> int:
        return self._native.lora_rank

    @property
    def lora_alpha(self) -> float:
        return self._native.lora_alpha

    @property
    def notices(self) -> List[str]:
        """Defaults that were used."""
        return self._native.notices

    @property
    def warnings(self) -> List[str]:
        """Config and shapes that disagree."""
        return self._native.warnings

    def describe(self) -> str:
        """The multi-line summary of ``waft-stereo info``."""
        return self._native.describe()

    def save_safetensors(self, path: PathLike, half: bool = False) -> None:
        """Writes the merged weights (float32, or float16 with ``half``) and the resolved
        configuration as ``.safetensors``, through a temporary file (no partial output)."""
        self._native.save_safetensors(_path(path), bool(half))

    def __repr__(self) -> str:
        return (
            f"waft_stereo.Model({self.path!r}, name={self.name!r}, format={self.format!r}, "
            f"iterations={self.iterations}, parameters={self.parameters})"
        )


# ---- engines ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class Plan:
    """What :meth:`Engine.prepare` built for an input size."""

    tiled: bool
    tile_height: int
    tile_width: int
    tiles_per_level: List[int]  #: one entry per scale
    kernels: int  #: launches of one (untiled) inference
    peak_device_bytes: int  #: activations as planned (buffers shared)
    sum_device_bytes: int  #: activations without reuse
    build_ms: float


@dataclass(frozen=True)
class Result:
    """The output of :meth:`Engine.run`."""

    disparity: np.ndarray  #: float32 H x W, pixels
    uncertainty: Optional[np.ndarray]  #: float32 H x W in 0..1 (None after 0 iterations)
    iterations: List[np.ndarray]  #: each iteration's disparity (keep_iterations=True, untiled)
    iterations_run: int  #: fewer than configured under a budget or a stop
    stage_ms: Dict[str, float]  #: device ms per stage ("encoder", ..., "iteration 1", "output")
    latency_ms: float  #: wall time of the run
    notices: List[str] = field(default_factory=list)  #: e.g. automatic tiling

    @property
    def height(self) -> int:
        return int(self.disparity.shape[0])

    @property
    def width(self) -> int:
        return int(self.disparity.shape[1])


class Engine:
    """One OpenCL device's resources for a :class:`Model`, and the graphs of the last input
    size (built on the first run of a size, or by :meth:`prepare`).

    Args:
        model: the :class:`Model`.
        device: index in :func:`devices` or a case-insensitive substring of
            ``"platform / name"``; None: ``$WAFT_DEVICE``, else the first GPU, else the first
            CPU device.
        tile: ``(height, width)`` of overlapping tiles blended with Gaussian weights (multiples
            of 16, larger than 16), as the official ``inference(size=)``; None: whole input.
        scale: run at this fraction of the size (0 < scale <= 1), outputs resized back.
        hierarchical: coarse-to-fine factors in (0, 1], increasing (``[0.5, 1]``), each level
            starting from the previous one, as the official ``heirarchical_inference``.
        max_mem_mib: device memory to plan for (None: 90 % of the device's); inputs that do
            not fit are tiled automatically, with a notice in :attr:`Result.notices`.
        profile: time each stage on the device (:attr:`Result.stage_ms`).
        precision: storage of weights and activations on the device, ``"f32"`` or ``"f16"``
            (IEEE half, arithmetic in float: half the device memory, a small loss of accuracy;
            every OpenCL device).

    Raises:
        ValueError: an option is out of range. Error: no such device, or the device failed.
    """

    def __init__(
        self,
        model: Model,
        device: Optional[Union[int, str]] = None,
        tile: Optional[Tuple[int, int]] = None,
        scale: Optional[float] = None,
        hierarchical: Optional[Sequence[float]] = None,
        max_mem_mib: Optional[float] = None,
        profile: bool = True,
        precision: str = "f32",
    ) -> None:
        if not isinstance(model, Model):
            raise TypeError(f"model must be a waft_stereo.Model, not {type(model).__name__}")
        th = tw = 0
        if tile is not None:
            if len(tile) != 2:
                raise ValueError(f"tile must be (height, width), got {tile!r}")
            th, tw = int(tile[0]), int(tile[1])
        if scale is not None and hierarchical is not None:
            raise ValueError("give scale or hierarchical, not both")
        if scale is not None:
            scale = float(scale)
            if not 0 < scale <= 1:
                raise ValueError(f"scale must be in (0, 1], got {scale}")
            scales = [scale]
        elif hierarchical is not None:
            scales = [float(f) for f in hierarchical]
            if not scales:
                raise ValueError("hierarchical needs factors, e.g. [0.5, 1]")
        else:
            scales = []
        self._native = _native.Engine.create(
            model._native,
            "" if device is None else str(device),
            th,
            tw,
            scales,
            0.0 if max_mem_mib is None else float(max_mem_mib),
            bool(profile),
            str(precision),
        )
        self.model = model
        self.device = Device._from(self._native.device)

    def prepare(self, height: int, width: int, warm_start: bool = False) -> Plan:
        """Builds (once) the graphs for an input of this size, so that the first run is not
        slowed by it; ``warm_start`` also builds the graph that starts from ``disp_init``."""
        return Plan(**self._native.prepare(int(height), int(width), bool(warm_start)))

    def run(
        self,
        left: np.ndarray,
        right: np.ndarray,
        iters: Optional[int] = None,
        disp_init: Optional[np.ndarray] = None,
        budget_ms: Optional[float] = None,
        on_iteration: Optional[Callable[[int, np.ndarray], Optional[bool]]] = None,
        keep_iterations: bool = False,
    ) -> Result:
        """Estimates the disparity of a rectified stereo pair.

        Args:
            left: H x W x 3 RGB image, ``uint8`` (as OpenCV reads it, after a BGR -> RGB flip
                such as ``img[..., ::-1]``) or ``float32`` with values 0..255; any strides.
            right: the right image, the same size and kind of array.
            iters: stop after this many regression iterations (1 to ``model.iterations``;
                None: all of them). Load the Model with ``iters=`` to run more.
            disp_init: float32 H x W disparity to start from instead of the classification
                step (video: the previous frame's result); untiled, unscaled engines only.
            budget_ms: stop iterating when the next iteration would exceed this wall time
                (untiled, unscaled engines only); None: no budget.
            on_iteration: called as ``on_iteration(k, disparity)`` after iteration ``k``
                (0-based) with that iteration's float32 H x W disparity, on the calling thread;
                return False to stop there (None or True goes on). An exception it raises stops
                the run and is raised by ``run``.
            keep_iterations: fill :attr:`Result.iterations` with every iteration's disparity.

        Returns:
            :class:`Result` with ``disparity``, ``uncertainty``, ``iterations``,
            ``iterations_run``, ``stage_ms`` and ``latency_ms``.

        Raises:
            ValueError: not H x W x 3, not uint8/float32, the images differ in size, an option
                out of range. RuntimeError: this Engine is already running (another thread).
            Error: the device failed (out of memory: a smaller input, ``tile`` or
                ``max_mem_mib``).

        The GIL is released while the engine runs.
        """
        stop_after = 0
        if iters is not None:
            iters = int(iters)
            if not 1 <= iters <= self.model.iterations:
                raise ValueError(
                    f"iters must be from 1 to the model's {self.model.iterations} "
                    f"(load the Model with iters= to run more), got {iters}"
                )
            stop_after = iters
        init = None if disp_init is None else _array(disp_init)
        r = self._native.run(
            _array(left),
            _array(right),
            init,
            0.0 if budget_ms is None else float(budget_ms),
            on_iteration,
            stop_after,
            bool(keep_iterations),
        )
        return Result(**r)

    def __repr__(self) -> str:
        return f"waft_stereo.Engine(model={self.model.path!r}, device={self.device.name!r})"


# ---- images, disparity files, depth, point clouds --------------------------------------------


def read_image(path: PathLike) -> np.ndarray:
    """Reads an image (PNG, JPEG, TIFF, BMP, PNM, WebP) as the engine does: float32 H x W x 3 RGB,
    values 0..255; gray, RGBA and 16-bit images are converted."""
    rgb, _notices = _native.read_image(_path(path))
    return rgb


def read_disparity(path: PathLike) -> np.ndarray:
    """Reads ``.pfm``, ``.npy`` or a 16-bit KITTI ``.png`` (value / 256) as float32 H x W."""
    return _native.read_disparity(_path(path))


def write_disparity(path: PathLike, disparity: np.ndarray) -> None:
    """Writes float32 H x W by extension: ``.pfm`` (Middlebury), ``.npy``, or ``.png`` (16-bit,
    value x 256, KITTI); through a temporary file, so a failure leaves no partial output."""
    _native.write_disparity(_path(path), _array(disparity))


def write_colormap(
    path: PathLike, values: np.ndarray, lo: float = 0.0, hi: float = 0.0
) -> Tuple[float, float]:
    """Writes the turbo colour map of float32 H x W values from ``lo`` to ``hi`` (lo >= hi:
    their own range) as an image (``.png``, ``.jpg``, ...); returns the range used."""
    return _native.write_colormap(_path(path), _array(values), float(lo), float(hi))


@dataclass(frozen=True)
class Calibration:
    """The official ``K.txt``: 3 x 3 intrinsics and the baseline in metres."""

    K: np.ndarray
    baseline: float

    @property
    def fx(self) -> float:
        return float(self.K[0, 0])

    @property
    def fy(self) -> float:
        return float(self.K[1, 1])

    @property
    def cx(self) -> float:
        return float(self.K[0, 2])

    @property
    def cy(self) -> float:
        return float(self.K[1, 2])

    def _flat(self) -> List[float]:
        k = np.asarray(self.K, dtype=np.float64)
        if k.shape != (3, 3):
            raise ValueError(f"K must be 3 x 3, got shape {k.shape}")
        return [float(v) for v in k.reshape(9)]


def read_calibration(path: PathLike) -> Calibration:
    """Reads the official ``K.txt`` (a line with the 3 x 3 intrinsics, row-major, a line with the
    baseline in metres)."""
    k, baseline = _native.read_calibration(_path(path))
    return Calibration(np.array(k, dtype=np.float64).reshape(3, 3), float(baseline))


def disparity_to_depth(disparity: np.ndarray, calib: Calibration) -> np.ndarray:
    """Depth in metres, ``fx * baseline / disparity``, float32 H x W; 0 where the match falls
    outside the right image (x - d < 0) or the disparity is not positive."""
    return _native.disparity_to_depth(_array(disparity), calib._flat(), float(calib.baseline))


def write_point_cloud(
    path: PathLike,
    depth: np.ndarray,
    rgb: np.ndarray,
    calib: Calibration,
    z_far: float = 10.0,
) -> int:
    """Writes a binary PLY of the pixels whose depth is in (0, z_far], back-projected with K and
    coloured from ``rgb`` (H x W x 3, uint8 or float32); returns the number of points."""
    return _native.write_point_cloud(
        _path(path),
        _array(depth),
        _array(rgb),
        calib._flat(),
        float(calib.baseline),
        float(z_far),
    )
