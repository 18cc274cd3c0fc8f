"""Mesh uncertainty from systematically refined meshes (pure numpy): Roache's grid convergence index
(three-grid study after Celik et al., J. Fluids Eng. 130, 078001, 2008: observed order from the
fixed-point iteration, extrapolated value, GCI of each mesh, convergence type) and the least-squares
fit of four or more meshes (Eca and Hoekstra).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


FS_THREE_GRID = 1.25  # Roache's factor of safety for a three-grid study with observed order
FS_TWO_GRID = 3.0  # ... for two grids or an order that cannot be trusted


def cell_size(cells: float, dim: int = 2) -> float:
    """Representative cell size h ~ N^(-1/dim) (Celik et al. 2008; the wedge is 2-D: one cell thick)."""
    return float(cells) ** (-1.0 / dim)


@dataclass
class GciResult:
    phi: tuple  # (fine, medium, coarse)
    h: tuple  # (fine, medium, coarse) representative cell sizes
    r21: float
    r32: float
    p: float  # observed order (after the bounds below)
    p_observed: float  # raw observed order (nan if not defined)
    convergence: str  # monotone | oscillatory | divergent | converged (no change)
    phi_ext: float  # Richardson-extrapolated value
    e_a21: float  # |phi1 - phi2| / |phi1|
    e_ext21: float  # |phi_ext - phi1| / |phi_ext|
    gci_fine: float  # GCI of the fine mesh (relative)
    gci: tuple  # GCI of each mesh (fine, medium, coarse), relative to that mesh's value
    fs: float

    def as_dict(self) -> dict:
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in self.__dict__.items()}


def observed_order(e21: float, e32: float, r21: float, r32: float, iters: int = 100) -> float:
    """Observed order p from eps21 = phi2 - phi1, eps32 = phi3 - phi2 (Celik et al. 2008, eqs. 3-5):
    p = |ln|eps32/eps21| + q(p)| / ln r21, q(p) = ln((r21^p - s) / (r32^p - s)), s = sign(eps32/eps21)."""
    if e21 == 0.0 or e32 == 0.0:
        return float("nan")
    s = 1.0 if e32 / e21 > 0 else -1.0
    ratio = abs(e32 / e21)
    p = abs(math.log(ratio)) / math.log(r21)
    for _ in range(iters):
        try:
            q = math.log((r21 ** p - s) / (r32 ** p - s))
        except (ValueError, ZeroDivisionError, OverflowError):
            return float("nan")
        p_new = abs(math.log(ratio) + q) / math.log(r21)
        if abs(p_new - p) < 1e-12:
            p = p_new
            break
        p = p_new
    return p


def gci(phi, h, p_formal: float = 2.0, p_min: float = 0.5, fs: float = FS_THREE_GRID) -> GciResult:
    """Three-grid GCI.  ``phi`` and ``h`` are (fine, medium, coarse) values and cell sizes.

    Monotone convergence (R = eps21/eps32 > 0 and a positive order exists: phi_k = phi_ext + C h_k^p
    gives eps32/eps21 = r21^p (r32^p - 1) / (r21^p - 1), which rises from ln r32 / ln r21 at p -> 0,
    so 1/R must exceed that; with a constant ratio this is the usual 0 < R < 1, with r21 = 2 and
    r32 = sqrt(2) a first-order sequence has R = 1.21): observed p, bounded to [p_min, p_formal] (an
    order above the scheme's formal order is not credited: more conservative), Fs = 1.25.
    Oscillatory (R < 0) or divergent (no positive order) or p outside the bounds: the formal order with Fs = 3
    (Roache's two-grid safety) on the largest of |eps21|, |eps32| -- a band, not an extrapolation.
    GCI of mesh k = Fs |phi_k - phi_ext| / |phi_k| with phi_ext from the (bounded) order, i.e.
    GCI_fine = Fs e_a21 / (r21^p - 1) for the fine mesh (Celik's formula) and the same band measured
    from each coarser mesh.
    """
    f1, f2, f3 = (float(v) for v in phi)
    h1, h2, h3 = (float(v) for v in h)
    if not (h1 < h2 < h3):
        raise ValueError(f"cell sizes must be fine < medium < coarse, got {h}")
    r21, r32 = h2 / h1, h3 / h2
    e21, e32 = f2 - f1, f3 - f2
    if e21 == 0.0 and e32 == 0.0:
        return GciResult((f1, f2, f3), (h1, h2, h3), r21, r32, p_formal, float("nan"), "converged", f1,
                         0.0, 0.0, 0.0, (0.0, 0.0, 0.0), fs)
    R = e21 / e32 if e32 != 0 else float("inf")
    p_obs = observed_order(e21, e32, r21, r32)
    if 0 < R and 1.0 / R > math.log(r32) / math.log(r21) and math.isfinite(p_obs):
        conv = "monotone"
        p = min(max(p_obs, p_min), p_formal)
        fs_used = fs if p_min <= p_obs <= p_formal else max(fs, FS_TWO_GRID) if p_obs < p_min else fs
        phi_ext = (r21 ** p * f1 - f2) / (r21 ** p - 1.0)
    else:
        conv = "oscillatory" if R < 0 else "divergent"
        p = p_formal
        fs_used = FS_TWO_GRID
        # band from the largest change, as if it were the fine pair's
        e = max(abs(e21), abs(e32))
        phi_ext = f1 - math.copysign(e, -e21 if e21 else 1.0) / (r21 ** p - 1.0)
    e_a21 = abs(e21 / f1) if f1 else float("inf")
    e_ext21 = abs((phi_ext - f1) / phi_ext) if phi_ext else float("inf")
    if conv == "monotone":
        gci_fine = fs_used * e_a21 / (r21 ** p - 1.0)
    else:
        gci_fine = fs_used * max(abs(e21), abs(e32)) / abs(f1) / (r21 ** p - 1.0)
    per_mesh = []
    for k, fk in enumerate((f1, f2, f3)):
        if k == 0:
            per_mesh.append(gci_fine)
        else:
            per_mesh.append(fs_used * abs(fk - phi_ext) / abs(fk) + (0.0 if conv == "monotone" else gci_fine))
    return GciResult((f1, f2, f3), (h1, h2, h3), r21, r32, p, p_obs, conv, phi_ext, e_a21, e_ext21, gci_fine,
                     tuple(per_mesh), fs_used)


def gci_for_mesh(result: GciResult, h_target: float) -> float:
    """GCI of a mesh of cell size ``h_target`` (e.g. a default mesh between the study's meshes):
    Fs |phi(h) - phi_ext| / |phi_ext| with phi(h) = phi_ext + C h^p fitted through the fine mesh."""
    if result.convergence == "converged":
        return 0.0
    p = result.p
    f1, h1 = result.phi[0], result.h[0]
    c = (f1 - result.phi_ext) / h1 ** p
    phi_h = result.phi_ext + c * h_target ** p
    band = result.fs * abs(phi_h - result.phi_ext) / abs(phi_h)
    if result.convergence != "monotone":
        band = max(band, result.gci_fine)
    return float(band)


def _wls(cols, phi, w):
    """Weighted least squares phi ~ c0 + sum c_k cols_k: (coefficients, fitted values, weighted sum of
    squares)."""
    A = np.column_stack([np.ones_like(phi)] + list(cols))
    sw = np.sqrt(w)
    c, *_ = np.linalg.lstsq(A * sw[:, None], phi * sw, rcond=None)
    fit = A @ c
    return c, fit, float(np.sum(w * (phi - fit) ** 2))


def lsq_uncertainty(phi, h, p_max: float = 8.0) -> dict:
    """Numerical uncertainty of every mesh of a study with four or more meshes, from least-squares fits
    of the error (the procedure of Eca & Hoekstra, J. Comput. Phys. 262, 104-130, 2014), for data that
    scatter: an oscillating jet or a flow state that changes with the mesh make three-grid triplets
    oscillatory or divergent, and a fit through all meshes says how far the data are from any
    convergence curve.

    ``phi``, ``h``: values and representative cell sizes of n >= 4 meshes (any order).  Fits
    phi_i = phi0 + delta(h_i), unweighted and weighted by 1/h (the finer meshes count more), each with
    the smaller standard deviation U_s = sqrt(n sum w (phi - fit)^2 / (n - k)) kept: delta = a h^p
    with the observed order p in (0, ``p_max``]; when 0.5 <= p < 2.1 that fit is used, otherwise the
    best (smallest U_s) of a h, a h^2 and a1 h + a2 h^2 (and the free-order fit when p < 0.5).  With the
    data range D = (max phi - min phi)/(n - 1), Fs = 1.25 if 0.5 <= p < 2.1 and U_s < D, else 3, and
    mesh i's uncertainty (a 95 % band) is U_i = Fs eps_i + U_s + |phi_i - fit_i| if U_s < D, else
    3 U_s / D (eps_i + U_s + |phi_i - fit_i|), eps_i = |fit_i - phi0| the estimated error.

    Returns the chosen fit (kind, order, phi0, U_s, weights), D, Fs and per mesh (in the order given)
    the fitted value, eps and U, absolute and relative to |phi_i|."""
    phi = np.asarray(phi, dtype=float)
    h = np.asarray(h, dtype=float)
    n = len(phi)
    if n < 4 or len(h) != n:
        raise ValueError(f"least-squares uncertainty needs four or more meshes with a cell size each, got {n} values "
                         f"and {len(h)} sizes")
    if not (np.all(np.isfinite(phi)) and np.all(np.isfinite(h)) and np.all(h > 0)):
        raise ValueError("values and cell sizes must be finite, cell sizes > 0")
    if len(set(np.round(h / h.max(), 12))) != n:
        raise ValueError("two meshes of the same cell size")
    hs = h / h.min()  # scaled: the fits are invariant, the arithmetic better conditioned
    weights = {"uniform": np.full(n, 1.0 / n), "1/h": (1.0 / hs) / np.sum(1.0 / hs)}
    data_range = float(phi.max() - phi.min()) / (n - 1)

    def sd(ssq, k):
        return math.sqrt(max(n * ssq / (n - k), 0.0)) if n > k else 0.0

    fits = {}
    for wname, w in weights.items():
        # free order: one-dimensional search over p (linear least squares at each p)
        grid = np.exp(np.linspace(math.log(1e-2), math.log(p_max), 241))
        def ssq(p):
            return _wls([hs ** p], phi, w)[2]

        j = int(np.argmin([ssq(p) for p in grid]))
        lo, hi = grid[max(j - 1, 0)], grid[min(j + 1, len(grid) - 1)]
        for _ in range(60):  # golden-section refinement in the bracket
            a = hi - 0.618 * (hi - lo)
            b = lo + 0.618 * (hi - lo)
            if ssq(a) < ssq(b):
                hi = b
            else:
                lo = a
        p = 0.5 * (lo + hi)
        for kind, order, cols in (("power", p, [hs ** p]), ("h", 1.0, [hs]), ("h2", 2.0, [hs ** 2]),
                                  ("h+h2", float("nan"), [hs, hs ** 2])):
            c, fit, ss = _wls(cols, phi, w)
            fits.setdefault(kind, []).append({"kind": kind, "order": order, "phi0": float(c[0]), "fit": fit,
                                              "sd": sd(ss, len(cols) + 1 + (kind == "power")), "weights": wname})
    best = {kind: min(v, key=lambda f: f["sd"]) for kind, v in fits.items()}
    p_obs = best["power"]["order"]
    if 0.5 <= p_obs < 2.1:
        chosen = best["power"]
    else:
        cands = [best["h"], best["h2"], best["h+h2"]] + ([best["power"]] if p_obs < 0.5 else [])
        chosen = min(cands, key=lambda f: f["sd"])
    u_s = chosen["sd"]
    good = 0.5 <= p_obs < 2.1 and u_s < data_range
    fs = FS_THREE_GRID if good else FS_TWO_GRID
    fit = np.asarray(chosen["fit"], dtype=float)
    eps = np.abs(fit - chosen["phi0"])
    dev = np.abs(phi - fit)
    if data_range == 0.0:
        u = np.zeros(n)
    elif u_s < data_range:
        u = fs * eps + u_s + dev
    else:
        u = 3.0 * u_s / data_range * (eps + u_s + dev)
    rel = [float(ui / abs(fi)) if fi else float("inf") for ui, fi in zip(u, phi)]
    return {"fit": chosen["kind"], "weights": chosen["weights"], "order": float(chosen["order"]),
            "order_observed": float(p_obs), "phi0": float(chosen["phi0"]), "sd": float(u_s),
            "data_range": data_range, "fs": fs, "phi": phi.tolist(), "h": h.tolist(),
            "phi_fit": fit.tolist(), "eps": eps.tolist(), "u": u.tolist(), "u_rel": rel}
