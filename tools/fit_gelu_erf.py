#!/usr/bin/env python3
"""Fits the rational erf of the kernels' GELU (kernels/common.cl, GELU_ERF_BODY) and checks it.

    erf(y) ~ y P(s) / Q(s),  s = y^2,  y in [0, 4],  P of degree 6, Q of degree 5, Q(0) = 1

by iteratively reweighted linear least squares (Sanathanan-Koerner: P - erf/y (Q - 1) = erf/y,
reweighted by 1 / |Q| and towards the worst points), on the error of erf times (y^2 + erf / y):
the GELU's absolute error grows with |x| times erf's. Then evaluates the kernel's float32 steps
(the fma Horner steps emulated in float64 and rounded, a correctly rounded division, 0 below
x = -5.6) every 2e-4 on x in [-12, 12] against double and prints the largest errors.

    /usr/bin/python3 tools/fit_gelu_erf.py      (Debian's python3-numpy; about a minute)
"""
import math

import numpy as np

NP, NQ = 6, 5


def fit():
    # (The lstsq problem is ill-conditioned: reordering these expressions moves the
    # coefficients in their 6th digit, to another fit of the same quality. This order gives the
    # kernel's.)
    y = np.concatenate([np.linspace(0, 4, 20001), np.cos(np.linspace(0, np.pi, 4001)) * 2 + 2])
    s = y * y
    f = np.array([math.erf(v) / v if v > 0 else 2 / math.sqrt(math.pi) for v in y])
    w = np.ones_like(s)
    for _ in range(30):
        a = np.hstack([np.vander(s, NP + 1, increasing=True),
                       -(f[:, None] * np.vander(s, NQ + 1, increasing=True)[:, 1:])])
        a = a * (w * y * y / f + w)[:, None]
        b = f * (w * y * y / f + w)
        c, *_ = np.linalg.lstsq(a, b, rcond=None)
        p, q = c[:NP + 1], np.concatenate([[1.0], c[NP + 1:]])
        qv = np.polyval(q[::-1], s)
        w = 1 / np.abs(qv)
        r = np.polyval(p[::-1], s) / qv
        err = np.abs(r - f) * (y * y + f)
        w = w * (1 + 50 * err / err.max())
    rel = np.abs(r / f - 1).max()
    return [np.float32(v) for v in p], [np.float32(v) for v in q], rel


def gelu_f32(x, p, q):
    f32 = np.float32

    def fma(a, b, c):
        return f32(float(a) * float(b) + float(c))

    y = min(max(f32(x * f32(0.7071067811865476)), f32(-4)), f32(4))
    s = f32(y * y)
    pv = fma(s, p[NP], p[NP - 1])
    for k in range(NP - 2, -1, -1):
        pv = fma(pv, s, p[k])
    qv = fma(s, q[NQ], q[NQ - 1])
    for k in range(NQ - 2, -1, -1):
        qv = fma(qv, s, q[k])
    hx = f32(f32(0.5) * x)
    return f32(0) if x < f32(-5.6) else fma(hx, f32(f32(y * pv) / qv), hx)


def main():
    p, q, rel = fit()
    print("P:", ", ".join(repr(float(v)) for v in p))
    print("Q:", ", ".join(repr(float(v)) for v in q))
    print(f"relative error of the rational (double): {rel:.3g}")
    worst_abs = worst_neg = worst_ulp = (0.0, 0.0)
    for x in np.arange(-12, 12, 2e-4).astype(np.float32):
        ref = 0.5 * float(x) * (1 + math.erf(float(x) / math.sqrt(2)))
        d = abs(float(gelu_f32(x, p, q)) - ref)
        worst_abs = max(worst_abs, (d, float(x)))
        if x < 0:
            worst_neg = max(worst_neg, (d, float(x)))
        elif ref != 0:
            worst_ulp = max(worst_ulp, (d / float(np.spacing(np.float32(ref))), float(x)))
    print("float32 GELU: max abs error %.3g at x = %.4f; x < 0: %.3g at x = %.4f; "
          "x > 0: %.2f ulp at x = %.4f" % (*worst_abs, *worst_neg, *worst_ulp))


if __name__ == "__main__":
    main()
