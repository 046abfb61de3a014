#!/usr/bin/env python3
"""Float32 error of Winograd F(m x m, 3x3) against the float64 direct convolution.

For choosing a transform size (kernels/winograd.cl has F(2x2), F(4x4) and F(6x6)): the matrices are
built here from the interpolation points (A^T and G from the points, B^T solved from the 1-D
identity sum_i A^T[j,i] G[i,k] B^T[i,l] = [l == j + k]), G's divisions on the host side as the
engine does (U = G w G^T in float64, then rounded), the rest in float32. The inputs are
standard normal, the weights scaled to keep outputs near 1 (cin = 48, the network's most
frequent 3x3 convolution). Prints the largest and root-mean-square absolute error of each size
and of a float32 direct convolution. Needs numpy; takes a few seconds.

  python3 tools/check_winograd_error.py [--cin 48] [--tiles 400]
"""
import argparse
from fractions import Fraction

import numpy as np

POINTS = {2: [0, 1, -1], 4: [0, 1, -1, 2, -2], 6: [0, 1, -1, 2, -2, 0.5, -0.5]}


def matrices(m, r=3):
    n = m + r - 1
    pts = [Fraction(p) for p in POINTS[m]]
    at = np.array([[float(p**j) for p in pts] + [1.0 if j == m - 1 else 0.0] for j in range(m)])
    g = []
    for i, p in enumerate(pts):
        f = Fraction(1)
        for k, q in enumerate(pts):
            if k != i:
                f *= p - q
        g.append([float(p**k / f) for k in range(r)])
    g.append([1.0 if k == r - 1 else 0.0 for k in range(r)])
    g = np.array(g)
    rows, rhs = [], []
    for j in range(m):
        for k in range(r):
            for col in range(n):
                row = np.zeros((n, n))
                row[:, col] = at[j, :] * g[:, k]
                rows.append(row.ravel())
                rhs.append(1.0 if col == j + k else 0.0)
    bt, *_ = np.linalg.lstsq(np.array(rows), np.array(rhs), rcond=None)
    bt = bt.reshape(n, n)
    bt[np.abs(bt) < 1e-12] = 0.0
    return at, g, bt


def direct(d, w, m, dtype):
    y = np.zeros((d.shape[0], w.shape[0], m, m), dtype)
    for ky in range(3):
        for kx in range(3):
            y += np.einsum("tcyx,oc->toyx", d[:, :, ky:ky + m, kx:kx + m].astype(dtype),
                           w[:, :, ky, kx].astype(dtype))
    return y


def winograd(d, w, m, dtype):
    at, g, bt = matrices(m)
    u = np.einsum("ij,ocjk,lk->ocil", g, w, g).astype(dtype)  # host: float64, then rounded
    b, a = bt.astype(dtype), at.astype(dtype)
    v = np.einsum("ij,tcjk,lk->tcil", b, d.astype(dtype), b).astype(dtype)
    mm = np.einsum("ocil,tcil->toil", u, v).astype(dtype)
    return np.einsum("ij,tojk,lk->toil", a, mm, a).astype(dtype)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cin", type=int, default=48)
    ap.add_argument("--cout", type=int, default=8)
    ap.add_argument("--tiles", type=int, default=400)
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    for m in (2, 4, 6):
        d = rng.standard_normal((args.tiles, args.cin, m + 2, m + 2))
        w = rng.standard_normal((args.cout, args.cin, 3, 3)) / np.sqrt(args.cin * 9)
        ref = direct(d, w, m, np.float64)
        exact = winograd(d, w, m, np.float64)
        if np.abs(exact - ref).max() > 1e-9:
            raise SystemExit(f"F({m},3): the transforms are not exact in float64")
        for name, y in (("direct", direct(d, w, m, np.float32)),
                        (f"F({m}x{m},3x3)", winograd(d, w, m, np.float32))):
            e = np.abs(y.astype(np.float64) - ref)
            print(f"{name:>14} on {m}x{m} tiles: max {e.max():.3g}, rms {np.sqrt((e ** 2).mean()):.3g}"
                  f" (outputs rms {np.sqrt((ref ** 2).mean()):.3g})")


if __name__ == "__main__":
    main()
