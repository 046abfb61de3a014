#!/usr/bin/env python3
"""Checks the kernels' SiLU (kernels/common.cl, silu / silu16) in float32 against double.

    silu(x) = x / (1 + 2^t),  t = x * -log2(e) rounded to float32, clamped to [-126, 126],
    2^t by EXP2_POLY_BODY (the steps of tools/check_softmax_exp2.py), the division correctly
    rounded (OpenCL allows 2.5 ulp more there; tests/test_eltwise.cpp allows for it).

Prints the largest error in units in the last place of the result and the largest absolute
error over |x| <= 20 (where the network's SiLU inputs lie: they are normalised), and the
largest relative error beyond, up to the clamp and past it.

    /usr/bin/python3 tools/check_silu_exp2.py      (Debian's python3-numpy; seconds)
"""
import numpy as np

from check_softmax_exp2 import F32, exp2_poly

LOG2E = F32(1.442695041)


def silu(x):
    e = exp2_poly(np.clip((x * -LOG2E).astype(F32), F32(-126.0), F32(126.0)).astype(F32))
    return (x.astype(np.float64) / (F32(1.0) + e).astype(np.float64)).astype(F32)


def main():
    rng = np.random.default_rng(0)
    near = np.concatenate([np.linspace(-20, 20, 4_000_001, dtype=F32),
                           (rng.standard_normal(2_000_000) * 3).astype(F32)])
    far = np.concatenate([np.linspace(-100, -20, 400_001, dtype=F32),
                          np.linspace(20, 100, 400_001, dtype=F32)])
    for what, x in (("|x| <= 20", near), ("20 < |x| <= 100", far)):
        xd = x.astype(np.float64)
        want = xd / (1.0 + np.exp(-xd))
        got = silu(x).astype(np.float64)
        ulp = np.spacing(np.abs(want).astype(F32)).astype(np.float64)
        ok = want != 0
        err = np.abs(got - want)
        i = int((err / ulp).argmax())
        rel = (err[ok] / np.abs(want[ok])).max()
        print(f"{what}: largest error {err[i] / ulp[i]:.2f} ulp at x = {x[i]!r}, largest "
              f"absolute {err.max():.3g}, largest relative {rel:.3g}")
    special = np.array([-np.inf, -1000, -88.5, -87.5, 0.0, 87.5, 88.5, 1000, np.inf], dtype=F32)
    for s, v in zip(special, silu(special)):
        print(f"  silu({s!r}) -> {v!r}")


if __name__ == "__main__":
    main()
