#!/usr/bin/env python3
"""Checks the base-2 exponential of the CPU attention's softmax (kernels/common.cl,
EXP2_POLY_BODY, as kernels/attention.cl clamps it) in float32 against double.

    2^x,  x = score - running maximum <= 0 (-inf for masked keys), clamped at -126;
    x = n + f, n = round(x) by adding and subtracting 1.5 * 2^23, |f| <= 1/2;
    2^f by the degree-6 polynomial of Cephes' exp2f (S. Moshier), as fma Horner steps;
    2^n added to the exponent bits (checked here to give the product p * 2^n's bits).

The fma steps are emulated in float64 and rounded to float32 (one rounding each, as fma). Prints
the largest error in units in the last place over [-126, 0] (a uniform grid and random points
near 0, where the softmax's probabilities that matter lie) and the special values.

    /usr/bin/python3 tools/check_softmax_exp2.py      (Debian's python3-numpy; seconds)
"""
import numpy as np

F32 = np.float32
# The kernel's coefficients, highest degree first (2^f = 1 + f (c0 f^5 + ... + c5)).
COEFFS = [1.535336188319500e-4, 1.339887440266574e-3, 9.618437357674640e-3,
          5.550332471162809e-2, 2.402264791363012e-1, 6.931472028550421e-1]
ROUND = F32(12582912.0)  # 1.5 * 2^23


def fma(a, b, c):
    return (a.astype(np.float64) * b.astype(np.float64) + np.float64(c)).astype(F32)


def exp2_parts(xc):
    """EXP2_POLY_BODY after its clamp, up to 2^n: t (n in its low bits) and p = 2^f."""
    t = (xc + ROUND).astype(F32)
    f = (xc - (t - ROUND).astype(F32)).astype(F32)
    p = np.full_like(f, F32(COEFFS[0]))
    for c in COEFFS[1:]:
        p = fma(p, f, F32(c))
    return t, fma(p, f, F32(1.0))


def exp2_poly(xc):
    """2^xc in float32 steps: 2^n added to p's exponent bits, as the kernel does (an integer
    add, not a multiply)."""
    t, p = exp2_parts(xc)
    return (p.view(np.int32) + (t.view(np.int32) << 23)).view(F32)


def exp2_poly_by_product(xc):
    """The same with p * 2^n multiplied, as the kernel did before: for the bit check below."""
    t, p = exp2_parts(xc)
    two_n = ((t.view(np.int32) + 127) << 23).view(F32)
    return (p * two_n).astype(F32)


def softmax_exp2(x):
    # fmax, as the kernel's select: a NaN score gives -126.
    return exp2_poly(np.fmax(x, F32(-126.0)))


def main():
    rng = np.random.default_rng(0)
    x = np.concatenate([np.linspace(-126, 0, 4_000_001, dtype=F32),
                        (-20 * rng.random(4_000_000)).astype(F32)])
    got = softmax_exp2(x).astype(np.float64)
    want = np.exp2(x.astype(np.float64))
    ulp = np.spacing(want.astype(F32)).astype(np.float64)
    err = np.abs(got - want) / ulp
    i = int(err.argmax())
    print(f"largest error {err[i]:.3f} ulp at x = {x[i]!r}; largest relative error "
          f"{(np.abs(got - want) / want).max():.3g}")
    # The exponent-bits add gives the product's bits wherever the product is normal: every x
    # the clamps allow ([-126, 126]: the attention's and SiLU's).
    # Every float32 in [-126, -125] and [125, 126] (the exponent field's ends), and a grid.
    lo = np.arange(np.float32(-125).view(np.int32), np.float32(-126).view(np.int32) + 1,
                   dtype=np.int32).view(F32)
    hi = np.arange(np.float32(125).view(np.int32), np.float32(126).view(np.int32) + 1,
                   dtype=np.int32).view(F32)
    xs = np.concatenate([x, lo, hi, np.linspace(-126, 126, 4_000_001, dtype=F32)])
    same = exp2_poly(xs).view(np.int32) == exp2_poly_by_product(xs).view(np.int32)
    print(f"exponent add against the product: {int((~same).sum())} of {xs.size} values differ")
    special = np.array([np.nan, -np.inf, -200, -127, -126, -0.5, 0.0], dtype=F32)
    for s, v in zip(special, softmax_exp2(special)):
        print(f"  2^{s!r} -> {v!r}")


if __name__ == "__main__":
    main()
