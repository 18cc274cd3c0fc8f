"""Tensor-product splines of a LUT and their scalar fast path (``valvelut.lumped.forces`` uses both).

Public API (stable)::

    TensorSpline(xs, ps, z, k=3)   per-cell polynomials of the interpolating spline on a grid
        .ev(x, p) (arrays), .ev1(x, p), .edge1(p) (scalars, nested lists: the per-point loop)
    CellPair(a, b)                 two TensorSplines on one grid (Cd and cf of a table) as one tuple of
        bicubic coefficients per cell, padded with leading zeros:
        .ev(x, p) -> (a, b) and .edge1(p) -> (a, da/dx, b, db/dx) at the first stroke (scalars)

``CellPair`` is the same interpolant as ``TensorSpline.ev1`` / ``.edge1`` evaluated with the same
Horner operations in the same order (a padded leading zero adds exact zeros), so its values are
the same to the last bit for finite arguments; it only spares the loops, the nested lists and
the second cell search (one search for both splines).  Arguments inside the grid (callers clip):
outside it the end cells' polynomials would extrapolate.
"""
from __future__ import annotations

from bisect import bisect_right

import numpy as np


class TensorSpline:
    """Tensor-product interpolating spline on a rectangular grid, stored as per-cell polynomials.

    Same interpolant as ``RectBivariateSpline(s=0)`` (not-a-knot splines of degree
    min(k, n-1) per axis; exact on data of that degree), but evaluated cheaply: ``ev`` for arrays
    and ``ev1`` for scalars (pure Python Horner, ~2 us).  Outside the grid the end polynomials
    would extrapolate: callers clip first.
    """

    def __init__(self, xs, ps, z, k: int = 3):
        xs, ps, z = np.asarray(xs, float), np.asarray(ps, float), np.asarray(z, float)
        cp = self._coeffs(ps, z.T, k)  # (ky+1, np-1, ns)
        ky = cp.shape[0] - 1
        cx = self._coeffs(xs, cp.reshape(-1, xs.size).T, k)  # (kx+1, ns-1, (ky+1)(np-1))
        kx = cx.shape[0] - 1
        self.c = cx.reshape(kx + 1, xs.size - 1, ky + 1, ps.size - 1)  # [a, i, b, j]
        self.kx, self.ky = kx, ky
        self.xs, self.ps = xs, ps
        self.xl, self.pl = xs.tolist(), ps.tolist()
        # nested python lists for the scalar path: cells[i][j][a][b]
        self.cells = [[self.c[:, i, :, j].tolist() for j in range(ps.size - 1)] for i in range(xs.size - 1)]

    @staticmethod
    def _coeffs(nodes, y, k):
        """Piecewise-polynomial coefficients (highest power first) of the interpolant along axis 0."""
        if k == 1 or nodes.size == 2:
            slope = np.diff(y, axis=0) / np.diff(nodes).reshape((-1,) + (1,) * (y.ndim - 1))
            return np.stack([slope, y[:-1]])
        from scipy.interpolate import CubicSpline

        return CubicSpline(nodes, y, axis=0, bc_type="not-a-knot").c  # n=3: the parabola

    def ev(self, x, p):
        x = np.asarray(x, float)
        p = np.asarray(p, float)
        i = np.clip(np.searchsorted(self.xs, x, side="right") - 1, 0, self.xs.size - 2)
        j = np.clip(np.searchsorted(self.ps, p, side="right") - 1, 0, self.ps.size - 2)
        dx = x - self.xs[i]
        dp = p - self.ps[j]
        out = np.zeros(np.broadcast(x, p).shape)
        for a in range(self.kx + 1):
            row = np.zeros_like(out)
            for b in range(self.ky + 1):
                row = row * dp + self.c[a, i, b, j]
            out = out * dx + row
        return out

    def edge1(self, p: float) -> tuple[float, float]:
        """(value, d/dx) at the first grid stroke and p (inside the p range; the first cell's polynomial)."""
        pl = self.pl
        j = bisect_right(pl, p) - 1
        j = 0 if j < 0 else (len(pl) - 2 if j > len(pl) - 2 else j)
        dp = p - pl[j]
        out = []
        for coef in self.cells[0][j][-2:] if self.kx > 0 else [[0.0], self.cells[0][j][-1]]:
            row = 0.0
            for cb in coef:
                row = row * dp + cb
            out.append(row)
        return out[1], out[0]

    def ev1(self, x: float, p: float) -> float:
        xl, pl = self.xl, self.pl
        i = bisect_right(xl, x) - 1
        i = 0 if i < 0 else (len(xl) - 2 if i > len(xl) - 2 else i)
        j = bisect_right(pl, p) - 1
        j = 0 if j < 0 else (len(pl) - 2 if j > len(pl) - 2 else j)
        dx = x - xl[i]
        dp = p - pl[j]
        out = 0.0
        for coef in self.cells[i][j]:
            row = 0.0
            for cb in coef:
                row = row * dp + cb
            out = out * dx + row
        return out


def _padded(coef) -> list:
    """A cell's (kx+1) x (ky+1) coefficients (highest power first) as 16 of a bicubic, leading zeros padded."""
    rows = [[0.0] * (4 - len(r)) + [float(c) for c in r] for r in coef]
    rows = [[0.0] * 4 for _ in range(4 - len(rows))] + rows
    return [c for r in rows for c in r]


class CellPair:
    """Two splines on one grid as one flat coefficient tuple per cell (module doc)."""

    def __init__(self, a: TensorSpline, b: TensorSpline):
        if a.xl != b.xl or a.pl != b.pl:
            raise ValueError("CellPair: the two splines must share their grid")
        self.xl, self.pl = a.xl, a.pl
        self.imax, self.jmax = len(a.xl) - 2, len(a.pl) - 2  # last cell index per axis
        nj = self.nj = len(a.pl) - 1
        self.cells = [tuple(_padded(a.cells[i][j]) + _padded(b.cells[i][j]))
                      for i in range(len(a.xl) - 1) for j in range(nj)]
        # the first stroke's two highest-index rows per p cell (value and d/dx at dx = 0)
        self.edges = [c[8:16] + c[24:32] for c in self.cells[:nj]]

    def ev(self, x: float, p: float) -> tuple[float, float]:
        """(a, b) at (x, p) inside the grid: Horner in p per row, then in x (``TensorSpline.ev1``'s order)."""
        xl, pl = self.xl, self.pl
        i = bisect_right(xl, x) - 1
        i = 0 if i < 0 else (self.imax if i > self.imax else i)
        j = bisect_right(pl, p) - 1
        j = 0 if j < 0 else (self.jmax if j > self.jmax else j)
        dx = x - xl[i]
        dp = p - pl[j]
        (c00, c01, c02, c03, c10, c11, c12, c13, c20, c21, c22, c23, c30, c31, c32, c33,
         f00, f01, f02, f03, f10, f11, f12, f13, f20, f21, f22, f23, f30, f31, f32, f33) = self.cells[i * self.nj + j]
        r0 = ((c00 * dp + c01) * dp + c02) * dp + c03
        r1 = ((c10 * dp + c11) * dp + c12) * dp + c13
        r2 = ((c20 * dp + c21) * dp + c22) * dp + c23
        r3 = ((c30 * dp + c31) * dp + c32) * dp + c33
        s0 = ((f00 * dp + f01) * dp + f02) * dp + f03
        s1 = ((f10 * dp + f11) * dp + f12) * dp + f13
        s2 = ((f20 * dp + f21) * dp + f22) * dp + f23
        s3 = ((f30 * dp + f31) * dp + f32) * dp + f33
        return ((r0 * dx + r1) * dx + r2) * dx + r3, ((s0 * dx + s1) * dx + s2) * dx + s3

    def edge1(self, p: float) -> tuple[float, float, float, float]:
        """(a, da/dx, b, db/dx) at the first grid stroke and p inside the p range (the first cells)."""
        pl = self.pl
        j = bisect_right(pl, p) - 1
        j = 0 if j < 0 else (self.jmax if j > self.jmax else j)
        dp = p - pl[j]
        c20, c21, c22, c23, c30, c31, c32, c33, f20, f21, f22, f23, f30, f31, f32, f33 = self.edges[j]
        return (((c30 * dp + c31) * dp + c32) * dp + c33, ((c20 * dp + c21) * dp + c22) * dp + c23,
                ((f30 * dp + f31) * dp + f32) * dp + f33, ((f20 * dp + f21) * dp + f22) * dp + f23)
