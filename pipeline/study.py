"""CFD fidelity studies: mesh convergence (Richardson extrapolation, Roache's GCI), honest averaging of
oscillating steady cases, laminar versus kOmegaSST, the Reynolds-number collapse, the interpolation
error between strokes and the cavitation flag.  See docs/cfd_fidelity.md for the results.

Pure-numpy parts (unit-tested on analytic sequences, no OpenFOAM):

- :func:`gci` -- three-grid study after Roache / Celik et al. (J. Fluids Eng. 130, 078001, 2008):
  observed order p from the fixed-point iteration, extrapolated value, approximate and extrapolated
  relative errors, GCI of each mesh (Fs = 1.25), convergence type (monotone / oscillatory / divergent).
- :func:`integrated_autocorrelation_time`, :func:`mean_sem`, :func:`mser_start` -- the standard error
  of the mean of an autocorrelated iteration history (Sokal's automatic window) and the start of its
  stationary part (MSER-5 truncation).  An oscillating steady case is then reported as the mean of its
  stationary part with the standard error of that mean, and it can be stopped as soon as that error
  is small (:func:`judge_mean`), instead of after a fixed iteration budget.
- :func:`cavitation` -- minimum absolute pressure against the oil's vapour pressure.
- :func:`interpolation_error` -- leave-one-out error of the stroke interpolation of a table.

OpenFOAM parts (:func:`run_point`, :func:`mesh_study`, :func:`model_study`, ...) drive
:mod:`valvelut.pipeline.mesh`, :mod:`valvelut.pipeline.solve` and :mod:`valvelut.pipeline.post` and write small JSON results.
"""
from __future__ import annotations

import json
import math
import os
import re
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from valvelut.lutfile import GCI_DIVISOR as U_GCI, IMBALANCE_DIVISOR as U_IMBALANCE
from valvelut.lutfile import MODEL_DIVISOR as U_MODEL, PATH_DIVISOR as U_PATH
from valvelut import paths
from valvelut.errors import ValveLutError
from valvelut.valve import Valve
from valvelut import lutfile

FS_THREE_GRID = 1.25  # Roache's factor of safety for a three-grid study with observed order
FS_TWO_GRID = 3.0  # ... for two grids or an order that cannot be trusted


# ------------------------------------------------------------------------------------ GCI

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


def multi_mesh_uncertainty(studies: list[dict], refinement: float, sources: list[str] | None = None) -> list[dict]:
    """:func:`lsq_uncertainty` of Cd and force at every (stroke, dp) that mesh studies of one valve and mesh
    family (checked against each other, as :func:`merge_mesh_studies` does) hold on four or more meshes
    together, evaluated on the mesh of ``refinement`` (which must be one of them).  A mesh run twice (two
    studies) counts once, with the run of the first study given."""
    if not studies:
        raise ValveLutError("multi-mesh uncertainty: no mesh study given")
    sources = sources or [f"study #{k}" for k in range(len(studies))]
    check_same_family(studies, sources)
    runs: dict[tuple, dict[float, dict]] = {}
    for data, src in zip(studies, sources):
        try:
            for r in data["points"]:
                key = (round(float(r["stroke"]), 12), round(float(r["pressure_drop"]), 6))
                for f, run in zip(r["refinements"], r.get("runs", [])):
                    if run.get("cd") is None or run.get("status") == "failed":
                        continue
                    float(run["cd"]), float(run["force_axial"]), int(run["cells"])
                    runs.setdefault(key, {}).setdefault(round(float(f), 9), run)
        except ValveLutError:
            raise
        except _MALFORMED as exc:
            raise ValveLutError(f"{src}: malformed mesh study ({type(exc).__name__}: {exc})") from None
    out = []
    for (x, dp), by_ref in sorted(runs.items()):
        if len(by_ref) < 4:
            continue
        refs = sorted(by_ref, reverse=True)
        hit = [k for k, f in enumerate(refs) if abs(f - refinement) < 1e-6]
        if not hit:
            continue
        rec = {"stroke": x, "pressure_drop": dp, "refinements": refs,
               "cells": [by_ref[f]["cells"] for f in refs], "mesh": refs[hit[0]]}
        h = [cell_size(by_ref[f]["cells"]) for f in refs]
        for q, name in (("cd", "cd"), ("force_axial", "force")):
            try:
                res = lsq_uncertainty([float(by_ref[f][q]) for f in refs], h)
            except ValueError as exc:
                raise ValveLutError(f"{', '.join(sources)}: x={x * 1e3:g} mm dp={dp / 1e5:g} bar, {name}: {exc}") from None
            res["u_rel_mesh"] = res["u_rel"][hit[0]]
            rec[name] = res
        out.append(rec)
    if not out:
        raise ValveLutError(f"multi-mesh uncertainty: no point of {', '.join(sources)} has four or more meshes "
                            f"including refinement {refinement:g}")
    return out


def lsq_table(records: list[dict]) -> str:
    """Markdown table of :func:`multi_mesh_uncertainty`."""
    rows = ["| stroke mm | dp bar | refinements | Cd per mesh | fit, p | U Cd % (this mesh) | F N per mesh | fit, p | "
            "U F % (this mesh) |", "|" + "---|" * 9]
    for r in records:
        def cols(q, fmt):
            d = r[q]
            order = f"{d['order_observed']:.2f}"
            return (" / ".join(fmt.format(v) for v in d["phi"]), f"{d['fit']} (Fs {d['fs']:g}), p_obs {order}",
                    f"{100 * d['u_rel_mesh']:.2f}")
        c, f = cols("cd", "{:.4f}"), cols("force", "{:.1f}")
        rows.append(f"| {r['stroke'] * 1e3:.2f} | {r['pressure_drop'] / 1e5:.0f} | "
                    f"{' / '.join(f'{v:.3g}' for v in r['refinements'])} (table: {r['mesh']:.3g}) | "
                    f"{c[0]} | {c[1]} | {c[2]} | {f[0]} | {f[1]} | {f[2]} |")
    return "\n".join(rows)


# ------------------------------------------------------------------------------------ averaging

def integrated_autocorrelation_time(x, c: float = 5.0) -> float:
    """Integrated autocorrelation time tau = 1 + 2 sum_k rho_k with Sokal's automatic window (the
    smallest M with M >= c tau(M)).  tau = 1 for white noise; the effective sample count is n / tau."""
    x = np.asarray(x, dtype=float)
    n = x.size
    if n < 4:
        return 1.0
    y = x - x.mean()
    var = float(np.dot(y, y)) / n
    if var <= (1e-10 * abs(float(x.mean()))) ** 2:  # constant to round-off (e.g. dp with fixed-value BCs)
        return 1.0
    m = 1 << (2 * n - 1).bit_length()
    f = np.fft.rfft(y, m)
    acf = np.fft.irfft(f * np.conj(f), m)[:n] / (var * n)
    tau = 1.0
    for M in range(1, n):
        tau += 2.0 * acf[M]
        if M >= c * tau:
            break
    return float(max(tau, 1.0))


def mean_sem(x) -> tuple[float, float, float]:
    """(mean, standard error of the mean, tau) of a correlated series: sem = std sqrt(tau / n)."""
    x = np.asarray(x, dtype=float)
    n = x.size
    if n == 0:
        return float("nan"), float("inf"), float("nan")
    if n < 4:
        return float(x.mean()), float("inf"), float("nan")
    tau = integrated_autocorrelation_time(x)
    sem = float(x.std(ddof=1)) * math.sqrt(tau / n)
    return float(x.mean()), sem, tau


def mser_start(x, batch: int = 5, max_fraction: float = 0.5) -> int:
    """Start of the stationary part of ``x`` by MSER-5 (White 1997): the truncation d (a multiple of
    ``batch``, at most ``max_fraction`` of the series) minimising var(x[d:]) / (n - d)."""
    x = np.asarray(x, dtype=float)
    nb = x.size // batch
    if nb < 4:
        return 0
    b = x[: nb * batch].reshape(nb, batch).mean(axis=1)
    best, best_d = float("inf"), 0
    for d in range(0, int(nb * max_fraction) + 1):
        tail = b[d:]
        m = tail.size
        if m < 2:
            break
        v = float(np.sum((tail - tail.mean()) ** 2)) / m ** 2
        if v < best:
            best, best_d = v, d
    return best_d * batch


def stationary_stats(x, skip: int = 0) -> dict:
    """Mean, relative SEM, tau, start of the stationary part (MSER-5 after ``skip``), and n used."""
    x = np.asarray(x, dtype=float)[skip:]
    d = mser_start(x)
    m, sem, tau = mean_sem(x[d:])
    return {"mean": m, "sem": sem, "rel_sem": abs(sem / m) if m else float("inf"), "tau": tau,
            "start": skip + d, "n": int(x.size - d)}


def series_stats(s: dict, skip: int = 0) -> dict:
    """Stationary statistics of flow, dp, force and Cd (~ Q / sqrt(dp)) of a monitor series dict."""
    dp = s["p_in"] - s["p_out"]
    with np.errstate(divide="ignore", invalid="ignore"):
        cd = s["flow_in"] / np.sqrt(np.abs(dp))
    out = {"flow": stationary_stats(s["flow_in"], skip), "dp": stationary_stats(dp, skip),
           "force": stationary_stats(s["force_z"], skip), "cd": stationary_stats(cd, skip)}
    return out


@dataclass
class MeanLimits:
    """Stop rule on the running mean: past ``min_iterations`` (and the ramp), when the relative
    standard error of the mean of flow, dp and force over the stationary part (MSER-5) is below
    ``sem_tolerance`` with at least ``min_samples`` effective samples (n / tau)."""
    min_iterations: int = 200
    sem_tolerance: float = 1e-3
    skip: int = 50  # the pressure ramp
    min_samples: float = 10.0
    min_window: int = 100
    drift_factor: float = 1.0  # halves of the stationary part must agree within this * sem_tolerance


def judge_mean(s: dict, lim: MeanLimits) -> tuple[str, dict]:
    """('stop' | 'continue', stats) for the running mean rule (see :class:`MeanLimits`)."""
    if not s or len(s.get("iteration", [])) < max(lim.min_iterations, lim.skip + lim.min_window):
        return "continue", {}
    if s["iteration"][-1] < lim.min_iterations:
        return "continue", {}
    st = series_stats(s, lim.skip)
    ok = True
    for k in ("flow", "dp", "force"):
        v = st[k]
        if not (v["rel_sem"] < lim.sem_tolerance and v["n"] >= lim.min_window
                and v["n"] / max(v["tau"], 1.0) >= lim.min_samples):
            ok = False
    return ("stop" if ok else "continue"), st


# ------------------------------------------------------------------------------------ cavitation

def p_min_absolute(cfg: dict, p_min_gauge: float) -> float:
    """Minimum absolute pressure [Pa]: the point dict's gauge minimum (the p field carries
    outlet.pressure, so it is gauge w.r.t. ambient) plus ``fluid.atmospheric_pressure``."""
    return float(p_min_gauge) + cfg["fluid"]["atmospheric_pressure"]


def cavitation(cfg: dict, p_min_gauge: float) -> tuple[float, bool]:
    """(p_min_abs [Pa], flag): the flag is set where the minimum absolute pressure in the domain is
    below the oil's vapour pressure ``fluid.vapour_pressure`` (the steady single-phase solution is then
    not physical there: the table point is kept but flagged)."""
    pa = p_min_absolute(cfg, p_min_gauge)
    return pa, bool(pa < cfg["fluid"]["vapour_pressure"])


# ------------------------------------------------------------------------------------ interpolation

def interpolation_error(x, y, kind: str = "linear") -> np.ndarray:
    """Leave-one-out interpolation error along axis 0 of a table y[x, ...]: at each inner x_i the
    difference between y_i and the interpolation of its neighbours (linear, or a cubic through four
    neighbours where available), relative to |y_i|.  Boundary rows are NaN.

    For linear interpolation the error of the full table at mid-intervals is about a quarter of the
    leave-one-out error (it scales with the square of the spacing, which leaving one out doubles)."""
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    if y.ndim == 1:
        y = y[:, None]
    err = np.full(y.shape, np.nan)
    for i in range(1, len(x) - 1):
        if kind == "cubic" and 2 <= i <= len(x) - 3:
            idx = [i - 2, i - 1, i + 1, i + 2]
            for j in range(y.shape[1]):
                c = np.polyfit(x[idx], y[idx, j], 3)
                err[i, j] = np.polyval(c, x[i]) - y[i, j]
        else:
            w = (x[i] - x[i - 1]) / (x[i + 1] - x[i - 1])
            err[i] = (1 - w) * y[i - 1] + w * y[i + 1] - y[i]
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.squeeze(np.abs(err) / np.abs(y))


def suggest_strokes(x, y, tol: float, kind: str = "linear") -> list[float]:
    """Midpoints to add where the estimated (full-table) interpolation error exceeds ``tol``:
    the leave-one-out error at x_i / 4 is charged to both intervals next to x_i."""
    x = np.asarray(x, dtype=float)
    e = np.atleast_2d(interpolation_error(x, y, kind).T).T
    e = e.reshape(len(x), -1)
    e = np.array([np.max(r[np.isfinite(r)]) if np.any(np.isfinite(r)) else 0.0 for r in e]) / 4.0
    add = set()
    for i in range(1, len(x) - 1):
        if e[i] > tol:
            add.add(0.5 * (x[i - 1] + x[i]))
            add.add(0.5 * (x[i] + x[i + 1]))
    return sorted(add)


def drift(x, skip: int = 0) -> dict:
    """Means of the two halves of the stationary part of ``x`` and their relative difference (a slow
    drift that the standard error alone would not see: laminar cases wander for ~1000 iterations)."""
    x = np.asarray(x, dtype=float)[skip:]
    d = mser_start(x)
    y = x[d:]
    h = y.size // 2
    if h < 4:
        return {"rel_drift": float("inf"), "z": float("inf")}
    m1, s1, _ = mean_sem(y[:h])
    m2, s2, _ = mean_sem(y[h:])
    m = 0.5 * (m1 + m2)
    rel = abs(m1 - m2) / abs(m) if m else float("inf")
    z = abs(m1 - m2) / math.hypot(s1, s2) if (s1 or s2) else (0.0 if m1 == m2 else float("inf"))
    return {"rel_drift": rel, "z": z}


def judge_mean_drift(s: dict, lim: "MeanLimits") -> tuple[str, dict]:
    """:func:`judge_mean` plus the drift test: the two halves of the stationary part of flow, dp and
    force must agree within ``lim.drift_factor`` * sem_tolerance (relative)."""
    action, st = judge_mean(s, lim)
    if action != "stop":
        return action, st
    dp = s["p_in"] - s["p_out"]
    for k, v in (("flow", s["flow_in"]), ("dp", dp), ("force", s["force_z"])):
        dr = drift(v, lim.skip)
        st[k]["rel_drift"] = dr["rel_drift"]
        if not dr["rel_drift"] < lim.drift_factor * lim.sem_tolerance:
            return "continue", st
    return "stop", st


# ------------------------------------------------------------------------------------ running cases

def mean_limits(cfg: dict, case: dict | None = None) -> MeanLimits:
    """The mean rule's limits for a case (``case.json``): a case started from another solution
    (``initial_fields`` kind other than rest) has no pressure ramp to skip and is judged from
    ``solver.min_iterations_started`` with ``solver.sem_tolerance_started`` (when > 0); a cold start
    skips the ramp and waits ``solver.min_iterations``, judged with ``solver.sem_tolerance``."""
    s = cfg["solver"]
    st = cfg.get("study", {})
    started = bool(case) and (case.get("initial_fields") or {}).get("kind", "rest") != "rest"
    tol = float(s.get("sem_tolerance", st.get("sem_tolerance", 1e-3)))
    if started and float(s.get("sem_tolerance_started") or 0.0) > 0.0:
        tol = float(s["sem_tolerance_started"])
    return MeanLimits(min_iterations=int(s.get("min_iterations_started", s["min_iterations"]) if started
                                         else s["min_iterations"]),
                      sem_tolerance=tol,
                      skip=1 if started else max(int(s["ramp_iterations"]), 1),
                      min_window=int(st.get("min_window", 100)))


KEEP_SOLUTIONS = 30  # solutions kept while a case runs (purgeWrite): the monitor may lag the solver by a poll


def _window_record(w: dict, st: dict, tau_unit: float = 1.0) -> dict:
    """solve.json entries of an averaged window ``w`` with its :func:`series_stats` ``st``: max-min
    spreads, relative standard errors and autocorrelation times (in ``tau_unit`` per sample)."""
    from valvelut.pipeline import solve

    sp = solve.window_spreads(w, len(w["iteration"]))
    out = {f"spread_{k}": sp[k] for k in ("flow", "dp", "force", "cd")}
    for k in ("flow", "dp", "force", "cd"):
        out[f"sem_{k}"] = st[k]["rel_sem"]
        out[f"tau_{k}"] = st[k]["tau"] * tau_unit
    return out


def run_case(cfg: dict, case_dir: str | Path, lim: MeanLimits | None = None) -> dict:
    """Run simpleFoam on a case made by :func:`valvelut.pipeline.solve.setup` and stop it on the running-mean
    rule (:func:`judge_mean_drift`); divergence checks are valvelut.pipeline.solve's.  Writes ``solve.json`` in
    valvelut.pipeline.solve's format (so :func:`valvelut.pipeline.post.point` reads it): ``means`` over the stationary
    part, ``spread_*`` its max-min, plus ``sem_*`` (relative standard errors), ``tau_*`` and
    ``start`` (first iteration averaged).  Status: ``converged`` when the mean rule stopped it (or the
    spread fell below solver.tolerance), ``averaged`` at the iteration limit with the mean's relative
    standard error below solver.max_spread / 10, else ``failed``."""
    from valvelut.pipeline import foam, solve

    case_dir = Path(case_dir)
    case = json.loads((case_dir / "case.json").read_text())
    solve._clean_results(case_dir)
    nproc = int(cfg["solver"]["processes"])
    # The rule is judged every CHECK iterations; the solver writes at the same iterations (keeping
    # the last KEEP), so the case ends on the solution of the checkpoint the rule stopped at, not on
    # whatever iteration the solver had reached when it saw the stop: the next case chained to this
    # one starts from the same fields in every run (a resumed sweep reproduces the table).
    check = 10
    if nproc == 1:
        solve.write_control_dict(cfg, case_dir, write_every=check, keep=KEEP_SOLUTIONS, write_format="binary")
    else:
        solve.write_control_dict(cfg, case_dir)
    old = time.time() - 3600
    os.utime(case_dir / "system" / "controlDict", (old, old))
    lim_div = solve.Limits.from_cfg(cfg, case)
    lim = lim or mean_limits(cfg, case)
    reader = solve.CaseReader(case_dir)
    if nproc > 1:
        solve._decompose(case_dir, nproc)
    t0 = time.time()
    proc, log = foam.popen("simpleFoam", case_dir, parallel=nproc)
    status, reason, stats = "running", "", {}
    # The rule is judged at fixed checkpoints (every CHECK iterations) on the series truncated there,
    # and the statistics use the series up to the stopping checkpoint: the result does not depend
    # on when the monitor happened to poll (a rerun of a killed sweep reproduces the table).
    next_check = check
    stop_iter = None

    def decide(s):
        nonlocal status, reason, stats, stop_iter, next_check
        v = solve.judge(s, lim_div)
        if v.action == "fail":
            status, reason = "failed", v.reason
            return v
        last_it = s["iteration"][-1]
        while stop_iter is None and next_check <= last_it:
            keep = s["iteration"] <= next_check
            sc = {k: val[keep] for k, val in s.items()}
            action, st = judge_mean_drift(sc, lim)
            if next_check % 50 == 0:  # progress in the case's log (the workflow's solve log)
                scale = float(case.get("wedge_scale", 1.0))
                sem = st.get("flow", {}).get("rel_sem", float("nan")) if st else float("nan")
                print(f"[{case_dir.name}] iteration {next_check}: Q {sc['flow_in'][-1] * scale * 6e4:.3f} l/min, "
                      f"F {sc['force_z'][-1] * scale:.2f} N, sem(Q) {sem:.2g}", flush=True)
            if action == "stop" or solve.judge(sc, lim_div).action == "stop":
                stop_iter = next_check
                status, stats = "converged", st
                return "stop"
            next_check += check
        return None

    timeout = float(cfg["solver"].get("timeout", 0.0) or 0.0)
    end = solve.monitor(proc, case_dir, reader, decide, timeout)
    killed = end.killed
    wall = time.time() - t0
    solution = solve.keep_solution(case_dir, stop_iter) if nproc == 1 else None
    if solution is not None:
        solve.to_ascii(case_dir, solution)
    reader.update()
    s = reader.series()
    if stop_iter is not None and s:
        keep = s["iteration"] <= stop_iter
        s = {k: val[keep] for k, val in s.items()}
    rc = proc.returncode
    if status != "failed" and rc != 0 and not killed:
        status, reason = "failed", f"simpleFoam crashed (exit {rc}): {foam._last_error(log)}"
    n_it = int(s["iteration"][-1]) if s and len(s["iteration"]) else 0
    out = {"status": status, "reason": reason,
           "iterations": stop_iter if stop_iter is not None else max(n_it, solve._last_log_time(log)),
           "iterations_run": max(n_it, solve._last_log_time(log)),
           "wall_time": wall, "returncode": rc, "stopped_by_monitor": end.stop_requested,
           "turbulence": case["turbulence"], "pressure_drop": case["pressure_drop"], "stroke": case["stroke"],
           "stop_rule": "mean", "sem_tolerance": lim.sem_tolerance,
           "solution_time": float(solution.name) if solution is not None else None}
    if s and len(s["iteration"]) > lim.skip + 8 and status != "failed":
        st = series_stats(s, lim.skip)
        start = max(st[k]["start"] for k in ("flow", "dp", "force"))
        i0 = int(np.searchsorted(s["iteration"], start + 1))
        w = {k: v[i0:] for k, v in s.items()}
        means = solve.window_means(w, len(w["iteration"]))
        worst_sem = max(st[k]["rel_sem"] for k in ("flow", "dp", "force"))
        if status == "running":
            limit = f"wall-clock limit solver.timeout={timeout:g} s" if end.timed_out else "iteration limit"
            if worst_sem < 0.1 * float(cfg["solver"]["max_spread"]):
                status, reason = "averaged", f"{limit}; mean of {len(w['iteration'])} iterations, " \
                                             f"relative standard error {worst_sem:.2g}"
            else:
                status, reason = "failed", f"{limit}; not settled: relative standard error {worst_sem:.2g}"
        imb = (means["flow_in"] - means["flow_out"]) / means["flow_in"] if means.get("flow_in") else float("inf")
        if status != "failed" and not abs(imb) < solve.FINAL_IMBALANCE:
            status, reason = "failed", f"flow imbalance {imb:.3g} of the means >= {solve.FINAL_IMBALANCE:g}"
        out.update({"means": means, "window": len(w["iteration"]), "start": int(start), **_window_record(w, st)})
    else:
        if status == "running":
            status, reason = "failed", "too few iterations written"
        out.update({"means": {}, "window": 0})
    out["status"], out["reason"] = status, reason
    out["converged"] = status != "failed"
    out.update({**solve.final_residuals(reader), "latest_time": solve._latest_time(case_dir)})
    if nproc > 1 and status != "failed":
        foam.run("reconstructPar", case_dir, ["-latestTime"], check=False)
        out["latest_time"] = solve._latest_time(case_dir)
    (case_dir / "solve.json").write_text(json.dumps(out, indent=1, default=float))
    return out


def map_fields(source_case: str | Path, case_dir: str | Path) -> None:
    """Initial fields from a finished neighbouring case (another stroke: same block topology and
    patches) with ``mapFields -consistent`` from its latest time into ``case_dir``'s 0/."""
    from valvelut.pipeline import foam

    src = Path(source_case)
    times = [p for p in src.iterdir() if p.is_dir() and _is_num(p.name) and float(p.name) > 0]
    if not times:
        raise ValveLutError(f"{src}: no solution to map from")
    foam.run("mapFields", case_dir, [str(src.resolve()), "-consistent", "-sourceTime", "latestTime"])


def _is_num(s: str) -> bool:
    try:
        float(s)
        return True
    except ValueError:
        return False


def point_extra(cfg: dict, pt: dict, solve_info: dict) -> dict:
    """Fields the study adds to a point dict: p_min_abs, cavitation, sem_cd, sem_force."""
    pa, cav = cavitation(cfg, pt["p_min"]) if math.isfinite(pt.get("p_min", float("nan"))) else (float("nan"), False)
    return {"p_min_abs": pa, "cavitation": cav, "sem_cd": solve_info.get("sem_cd", float("nan")),
            "sem_force": solve_info.get("sem_force", float("nan")), "start": solve_info.get("start"),
            "stop_rule": solve_info.get("stop_rule", "window")}


def run_point(cfg: dict, stroke: float, dp: float, root: str | Path, mesh_dir: str | Path | None = None,
              init_from: str | Path | None = None, init_dp: float | None = None, rule: str = "mean",
              reuse: bool = True) -> dict:
    """Mesh (unless ``mesh_dir`` has one), set up, run and post-process one point under ``root``;
    returns the point dict plus :func:`point_extra` and the mesh's cells; cached in root/result.json
    when ``reuse`` and the config hash is unchanged.

    ``init_from``: a finished case to start from (no pressure ramp then): with ``init_dp`` (its
    pressure drop) on the same mesh, its fields scaled to ``dp`` (:func:`init_from_solution`);
    without, ``mapFields -consistent`` (a neighbouring stroke)."""
    from valvelut.pipeline import mesh, post, solve
    from valvelut import config as vconfig

    root = Path(root)
    key = {"cfd": vconfig.cfd_hash(cfg), "stroke": stroke, "dp": dp, "rule": rule,
           "init": str(init_from) if init_from else None}
    cache = root / "result.json"
    spec = json.loads(json.dumps(vconfig.cfd_spec(cfg), default=str))
    if reuse and cache.is_file():
        old = json.loads(cache.read_text())
        if old.get("key") == key or _same_spec(old, key, spec):
            return old["point"]
    mesh_dir = Path(mesh_dir) if mesh_dir else root / "mesh"
    t0 = time.time()
    mesh_spec = {"stroke": stroke, "geometry": spec.get("geometry"), "mesh": spec.get("mesh")}
    if not _mesh_is_current(mesh_dir, mesh_spec):
        mesh.build(cfg, stroke, mesh_dir)
        _write_json(mesh_dir / MESH_SPEC, mesh_spec)
    t_mesh = time.time() - t0
    case_dir = root / "case"
    if init_from and not init_dp:  # another stroke: interpolate its fields onto this mesh
        cfg = _with(cfg, {"solver.ramp_iterations": 0})
        solve.setup(cfg, mesh_dir, dp, case_dir)
        map_fields(init_from, case_dir)
    else:  # same mesh, another dp: its solution scaled (solve.initialise_from)
        solve.setup(cfg, mesh_dir, dp, case_dir, init_from=init_from)
    info = run_case(cfg, case_dir) if rule == "mean" else solve.run(cfg, case_dir)
    pt = post.point(cfg, case_dir)
    pt.update(point_extra(cfg, pt, info))
    pt["mesh_time"] = t_mesh
    pt["total_time"] = time.time() - t0
    pt["cpu_time"] = cpu_time(case_dir) * int(cfg["solver"]["processes"])
    root.mkdir(parents=True, exist_ok=True)
    cache.write_text(json.dumps({"key": key, "spec": spec, "point": pt}, indent=1, default=float))
    return pt


MESH_SPEC = "mesh_spec.json"  # what a study's cached mesh was built for


def _mesh_is_current(mesh_dir: Path, mesh_spec: dict) -> bool:
    """True when ``mesh_dir`` holds a mesh built for ``mesh_spec`` (geometry, mesh settings, stroke);
    a mesh of another valve or refinement left under the same folder name is removed (a study's
    folders are named by stroke and pressure drop only)."""
    mesh_dir = Path(mesh_dir)
    if not (mesh_dir / "mesh.json").is_file():
        return False
    try:
        if json.loads((mesh_dir / MESH_SPEC).read_text()) == json.loads(json.dumps(mesh_spec, default=float)):
            return True
    except (OSError, ValueError):
        pass
    shutil.rmtree(mesh_dir)
    return False


def _same_spec(old: dict, key: dict, spec: dict) -> bool:
    """A cached point is still valid when every CFD parameter it was computed with is unchanged; keys
    added to the schema since (other engineers' new options, at their defaults) do not void it."""
    if "spec" not in old:
        return False
    k_old = {k: v for k, v in old.get("key", {}).items() if k != "cfd"}
    if k_old != {k: v for k, v in key.items() if k != "cfd"}:
        return False
    for sec, vals in old["spec"].items():
        for name, v in vals.items():
            if spec.get(sec, {}).get(name) != v:
                return False
    return True


def _with(cfg: dict, overrides: dict) -> dict:
    from valvelut import config as vconfig

    return vconfig.apply_overrides(cfg, overrides)


# ------------------------------------------------------------------------------------ studies

RESULTS = paths.study_results_dir()
REPORT_DIR = paths.study_report_dir()
KEEP = ("stroke", "pressure_drop", "cd", "force_axial", "flow_force", "flow_rate", "jet_angle", "p_min", "p_min_abs",
        "cavitation", "status", "iterations", "wall_time", "total_time", "cpu_time", "cells", "sem_cd", "sem_force", "spread_cd",
        "spread_force", "turbulence", "re_gap", "start")


def state_check(cfg: dict, stroke: float, dp: float, case_root: str | Path, mesh_from: str | Path, out: str | Path,
                init_from: str | Path | None = None, init_dp: float | None = None) -> dict:
    """One point solved again on a copy of a study's mesh (``mesh_from``) from another start -- from rest, or
    from ``init_from`` (a finished case of pressure drop ``init_dp`` on that mesh) -- to tell a second flow
    state from a mesh effect (reports/cfd_fidelity/scripts/state_check_*.py); its summary goes to ``out``."""
    case_root = Path(case_root)
    mesh = case_root.parent / f"{case_root.name}_mesh"
    if not mesh.exists():
        shutil.copytree(mesh_from, mesh)
    pt = run_point(cfg, stroke, dp, case_root, mesh_dir=mesh, init_from=init_from, init_dp=init_dp)
    keep = {k: pt.get(k) for k in ("stroke", "pressure_drop", "status", "iterations", "cd", "force_axial", "sem_cd",
                                   "sem_force", "cpu_time", "cells")}
    _write_json(out, keep)
    return keep


def _slim(pt: dict) -> dict:
    return {k: pt.get(k) for k in KEEP}


def _tag(x: float, dp: float) -> str:
    return f"x{x * 1e6:04.0f}um_dp{dp / 1e5:04.1f}bar"


def model_study(cfg: dict, points: list[tuple[float, float]], out: str | Path | None = None,
                models=("laminar", "kOmegaSST"), root: str | Path | None = None, log=print) -> list[dict]:
    """Laminar versus kOmegaSST at (stroke, dp) points on the default mesh; returns records with both
    models' Cd, force, iterations, times and the relative differences (SST - laminar) / laminar."""
    root = Path(root) if root else RESULTS / "models"
    recs = []
    for x, dp in points:
        rec = {"stroke": x, "pressure_drop": dp}
        for m in models:
            c = _with(cfg, {"solver.turbulence": m})
            pt = run_point(c, x, dp, root / f"{m}" / _tag(x, dp), mesh_dir=root / "mesh" / f"x{x * 1e6:04.0f}um")
            rec[m] = _slim(pt)
            log(f"model {m:9s} {_tag(x, dp)}: {pt['status']} it={pt['iterations']} t={pt['wall_time']:.0f}s "
                f"cd={pt['cd']:.4f} F={pt['force_axial']:.2f} Re={pt['re_gap']:.0f} sem_cd={pt['sem_cd']:.2g}")
        if all(m in rec for m in ("laminar", "kOmegaSST")):
            a, b = rec["laminar"], rec["kOmegaSST"]
            rec["d_cd"] = (b["cd"] - a["cd"]) / a["cd"]
            rec["d_force"] = (b["force_axial"] - a["force_axial"]) / a["force_axial"]
            rec["d_flow_force"] = (b["flow_force"] - a["flow_force"]) / abs(a["flow_force"])
        recs.append(rec)
        if out:
            _write_json(out, {"points": recs})
    return recs


def _write_json(path, data) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(data, indent=1, default=_json_default))
    tmp.replace(path)


def _json_default(o):
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.bool_,)):
        return bool(o)
    return str(o)


# ------------------------------------------------------------------------------------ initial fields

def init_from_solution(source_case: str | Path, case_dir: str | Path, dp_source: float, dp_new: float,
                       p_out_kinematic: float = 0.0) -> list[str]:
    """:func:`valvelut.pipeline.solve.initialise_from` (kept under this name for the study scripts)."""
    from valvelut.pipeline import solve

    return solve.initialise_from(source_case, case_dir, dp_source, dp_new, p_out_kinematic)


def replay(s: dict, lim: MeanLimits, every: int = 10) -> dict:
    """Where the mean rule would have stopped a recorded series (tuning without OpenFOAM): the
    iteration, and the means of flow, dp and force it would have reported, versus the full series."""
    n = len(s["iteration"])
    stop = None
    for m in range(every, n + 1, every):
        sub = {k: v[:m] for k, v in s.items()}
        action, st = judge_mean_drift(sub, lim)
        if action == "stop":
            stop = m
            break
    full = series_stats(s, lim.skip)
    out = {"stop": stop, "n": n, "full": {k: full[k]["mean"] for k in ("flow", "dp", "force")}}
    if stop:
        st = series_stats({k: v[:stop] for k, v in s.items()}, lim.skip)
        out["stopped"] = {k: st[k]["mean"] for k in ("flow", "dp", "force")}
        out["error"] = {k: out["stopped"][k] / out["full"][k] - 1 for k in ("flow", "force")}
    return out


MESH_STUDY_POINTS = ((0.1e-3, 6e5), (0.1e-3, 15e5), (0.4e-3, 6e5), (0.4e-3, 15e5), (0.85e-3, 6e5), (0.85e-3, 15e5))
REFINEMENTS = (2.0, math.sqrt(2.0), 1.0)  # fine, medium, coarse: h ratio sqrt(2) (cells x2 per step)
GCI_QUANTITIES = ("cd", "force_axial", "flow_force")


def _mesh_study_stroke(task) -> list[dict]:
    """The study points of one stroke, by dp, on every mesh (a worker of :func:`mesh_study`)."""
    cfg, x, dps, refinements, root, log = task
    chain = cfg["solver"].get("initial_fields") in ("previous_dp", "neighbours")
    previous: dict[float, tuple[Path, float]] = {}
    recs = []
    for dp in dps:
        runs = {}
        for f in sorted(refinements):
            c = _with(cfg, {"mesh.refinement": f})
            tag = f"ref{f:.3f}"
            src, src_dp = previous.get(f, (None, None)) if chain else (None, None)
            pt = run_point(c, x, dp, root / tag / _tag(x, dp), mesh_dir=root / tag / "mesh" / f"x{x * 1e6:04.0f}um",
                           init_from=src, init_dp=src_dp)
            if pt.get("status") != "failed":
                previous[f] = (root / tag / _tag(x, dp) / "case", dp)
            runs[f] = _slim(pt)
            (log or print)(f"mesh {tag} {_tag(x, dp)}: {pt['status']} cells={pt['cells']} it={pt['iterations']} "
                           f"t={pt['wall_time']:.0f}s cd={pt['cd']:.5f} F={pt['force_axial']:.3f} "
                           f"sem_cd={pt['sem_cd']:.2g}")
        fs = sorted(refinements, reverse=True)  # fine first
        rec = {"stroke": x, "pressure_drop": dp, "turbulence": runs[fs[0]]["turbulence"],
               "refinements": fs, "cells": [runs[f]["cells"] for f in fs], "runs": [runs[f] for f in fs]}
        hs = [cell_size(runs[f]["cells"]) for f in fs]
        for q in GCI_QUANTITIES:
            vals = [runs[f][q] for f in fs]
            if all(v is not None and math.isfinite(v) for v in vals):
                g = gci(vals, hs)
                rec[q] = g.as_dict()
                rec[q]["sem"] = [runs[f].get("sem_cd" if q == "cd" else "sem_force") for f in fs]
        recs.append(rec)
    return recs


def _map_cases(fn, tasks: list, jobs: int) -> list:
    """``[fn(t) for t in tasks]``, in ``jobs`` forked worker processes when > 1 (one OpenFOAM case
    each, taken in order)."""
    if jobs > 1 and len(tasks) > 1:
        import multiprocessing as mp

        with mp.get_context("fork").Pool(min(jobs, len(tasks))) as pool:
            return pool.map(fn, tasks, chunksize=1)
    return [fn(t) for t in tasks]


def mesh_study(cfg: dict, points=MESH_STUDY_POINTS, refinements=REFINEMENTS, out: str | Path | None = None,
               root: str | Path | None = None, log=None, jobs: int = 1) -> dict:
    """Three systematically refined meshes at each (stroke, dp); GCI of Cd, axial force and flow force
    per point (cell size h = cells^-1/2).  Coarse meshes first (cheap results early).

    Points are taken by stroke, then dp; with ``solver.initial_fields = previous_dp`` (as the workflow
    runs the table) a point starts from the solution of the previous dp at the same stroke and mesh.
    ``jobs`` > 1 runs the strokes in that many worker processes (one OpenFOAM case each)."""
    root = Path(root) if root else RESULTS / "mesh_study"
    by_stroke: dict[float, list[float]] = {}
    for x, dp in sorted(points):
        by_stroke.setdefault(x, []).append(dp)
    # largest strokes first (they take the most iterations): the workers finish together
    tasks = [(cfg, x, dps, tuple(refinements), root, log) for x, dps in sorted(by_stroke.items(), reverse=True)]
    parts = _map_cases(_mesh_study_stroke, tasks, jobs)
    recs = sorted((r for part in parts for r in part), key=lambda r: (r["stroke"], r["pressure_drop"]))
    data = {"points": recs, "refinements": sorted(refinements, reverse=True),
            "family": gci_family(cfg)}
    if out:
        _write_json(out, data)
    return data


MODEL_STUDY_POINTS = ((0.1e-3, 6e5), (0.25e-3, 9e5), (0.4e-3, 6e5), (0.55e-3, 9e5), (0.4e-3, 15e5),
                      (0.85e-3, 6e5), (0.85e-3, 15e5))


def _files_digest(folder) -> str:
    """12 hex digits of the STL files of ``folder`` (names and contents): imported surfaces that change
    make another mesh."""
    import hashlib

    h = hashlib.sha256()
    for f in sorted(Path(folder).glob("*.stl")):
        h.update(f.name.encode())
        h.update(f.read_bytes())
    return h.hexdigest()[:12]


def compare_3d(cfg: dict, stroke: float, dp: float, background: float = 1.0e-3, gap_level: int = 3,
               out: str | Path | None = None, root: str | Path | None = None, processes: int | None = None,
               ring_margin: float | None = None, feature_level: int | None = None, layers: int = 0,
               body: str = "quarter", eccentricity: float = 0.0, surfaces: str | Path | None = None,
               surface_scale: float = 1.0, location=None, log=print) -> dict:
    """The 3-D snappyHexMesh body (:mod:`valvelut.pipeline.snappy`: quarter, or half / full with an eccentric
    poppet) against the 2-D wedge at one point, same turbulence model, same set-up, stop rule and
    post-processing.  CPU time = wall x MPI ranks.  Half and full bodies also give the lateral force
    on the poppet (``force_lateral``, N, +x = the side the poppet is moved to).  ``surfaces``: the 3-D
    body from CAD surfaces (:func:`valvelut.pipeline.snappy.import_surfaces`) against the valve file's wedge."""
    from valvelut.pipeline import post, snappy, solve

    snappy.check_body(cfg, stroke, body, eccentricity)  # before any case runs

    root = Path(root) if root else RESULTS / "snappy"
    wedge = run_point(cfg, stroke, dp, root / "wedge" / _tag(stroke, dp))
    log(f"3d: wedge cd={wedge['cd']:.4f} F={wedge['force_axial']:.2f} cells={wedge['cells']} "
        f"t={wedge['wall_time']:.0f}s ({wedge['turbulence']})")
    nproc = processes or int(cfg["solver"]["processes"])
    c3 = _with(cfg, {"solver.turbulence": wedge["turbulence"], "solver.processes": nproc})
    mtag = (f"mesh_bg{background * 1e3:.2f}mm_l{gap_level}" + (f"_m{ring_margin * 1e3:.2f}mm" if ring_margin else "")
            + (f"_layers{layers}" if layers else "") + (f"_{body}" if body != "quarter" else "")
            + (f"_e{eccentricity * 1e6:.0f}um" if eccentricity else "")
            + (f"_cad-{_files_digest(surfaces)}" if surfaces is not None else ""))
    mdir = root / mtag / _tag(stroke, dp)
    t0 = time.time()
    from valvelut import config as vconfig

    spec3 = json.loads(json.dumps(vconfig.cfd_spec(c3), default=str))
    mspec = {"stroke": stroke, "geometry": spec3.get("geometry"), "background": background, "gap_level": gap_level,
             "ring_margin": ring_margin, "feature_level": feature_level, "layers": layers,
             "body": body, "eccentricity": eccentricity,
             "surfaces": None if surfaces is None else {"digest": _files_digest(surfaces), "scale": surface_scale,
                                                        "location": None if location is None else list(location)}}
    if not _mesh_is_current(mdir, mspec):
        minfo = snappy.build(c3, stroke, mdir, background=background, gap_level=gap_level,
                             ring_margin=ring_margin, feature_level=feature_level, layers=layers,
                             body=body, eccentricity=eccentricity, surfaces=surfaces,
                             surface_scale=surface_scale, location=location)
        _write_json(mdir / MESH_SPEC, mspec)
    else:
        minfo = json.loads((mdir / "mesh.json").read_text())
    t_mesh = time.time() - t0
    log(f"3d: snappy mesh {minfo['cells']} cells, checkMesh ok={minfo['check_mesh_ok']}, "
        f"volume {minfo['volume']:.4g} vs {minfo['volume_expected']:.4g} m3, {minfo.get('mesh_time', t_mesh):.0f}s")
    case = mdir.parent / (mdir.name + "_case")
    if (case / "point.json").is_file() and (case / "solve.json").is_file():  # finished before: reuse
        info = json.loads((case / "solve.json").read_text())
    else:
        solve.setup(c3, mdir, dp, case)
        info = run_case(c3, case)
    p3 = post.point(c3, case)
    p3.update(point_extra(c3, p3, info))
    # CPU seconds from the solver logs (ExecutionTime; wall clock is meaningless on a shared machine)
    cpu2 = cpu_time(root / "wedge" / _tag(stroke, dp) / "case") * int(cfg["solver"]["processes"])
    cpu3 = cpu_time(case) * nproc
    rec = {"stroke": stroke, "pressure_drop": dp, "turbulence": wedge["turbulence"],
           "wedge": _slim(wedge), "snappy": _slim(p3), "mesh_3d": minfo,
           "d_cd": (p3["cd"] - wedge["cd"]) / wedge["cd"],
           "d_force": (p3["force_axial"] - wedge["force_axial"]) / wedge["force_axial"],
           "d_flow_force": (p3["flow_force"] - wedge["flow_force"]) / abs(wedge["flow_force"]),
           "cpu_wedge": cpu2, "cpu_3d": cpu3, "cpu_ratio": cpu3 / cpu2, "processes_3d": nproc,
           "iterations_wedge": wedge["iterations"], "iterations_3d": p3["iterations"],
           "per_iteration_ratio": (cpu3 / max(p3["iterations"], 1)) / (cpu2 / max(wedge["iterations"], 1)),
           "body": body, "eccentricity": eccentricity, "force_lateral": None}
    if body != "quarter":  # the quarter's lateral integrals are zero by its symmetry, not measured
        means = json.loads((case / "solve.json").read_text()).get("means") or {}
        scale = float(minfo["scale_to_360"])
        fx = float(means.get("force_x", float("nan"))) * scale
        fy = float(means.get("force_y", float("nan"))) * scale if body == "full" else 0.0  # half: symy
        rec["force_lateral"] = {"x": fx, "y": fy, "magnitude": math.hypot(fx, fy),
                                "per_axial": math.hypot(fx, fy) / abs(p3["force_axial"])}
        log(f"3d: lateral force {fx:+.3f} N along x, {fy:+.3f} N along y "
            f"({100 * rec['force_lateral']['per_axial']:.2f} % of the axial force)")
    log(f"3d: snappy cd={p3['cd']:.4f} ({100 * rec['d_cd']:+.2f} %) F={p3['force_axial']:.2f} "
        f"({100 * rec['d_force']:+.2f} %) cpu {cpu3:.0f}s vs {cpu2:.0f}s = {rec['cpu_ratio']:.0f}x")
    if out:
        _write_json(out, rec)
    return rec


def re_collapse(cfg: dict, stroke: float = 0.4e-3, dp: float = 6e5, factors=(0.5, 1.0, 2.0),
                out: str | Path | None = None, root: str | Path | None = None, log=print) -> dict:
    """Viscosity axis by similarity: at one stroke, viscosities nu * f with pressure drops dp * f^2 have
    the same gap Reynolds number, so Cd and the force coefficient F / (dp A_seat) must agree (the
    incompressible solution depends on Re and the geometry only; the turbulence model's inlet values
    scale the same way).  Runs the points and reports the spread of Cd and of the force coefficient."""

    root = Path(root) if root else RESULTS / "re_collapse"
    nu0 = cfg["fluid"]["viscosity"]
    a_seat = Valve.from_config(cfg).seat_area
    recs = []
    for f in factors:
        c = _with(cfg, {"fluid.viscosity": nu0 * f})
        d = dp * f * f
        pt = run_point(c, stroke, d, root / f"nu{nu0 * f * 1e6:05.1f}cSt" / _tag(stroke, d))
        rec = _slim(pt) | {"viscosity": nu0 * f, "force_coefficient": pt["force_axial"] / (d * a_seat)}
        recs.append(rec)
        log(f"re: nu={nu0 * f * 1e6:.1f} cSt dp={d / 1e5:.2f} bar Re={pt['re_gap']:.0f} cd={pt['cd']:.5f} "
            f"Fc={rec['force_coefficient']:.5f} ({pt['turbulence']})")
    cds = np.array([r["cd"] for r in recs])
    fcs = np.array([r["force_coefficient"] for r in recs])
    res = {"stroke": stroke, "points": recs, "cd_spread": float(np.ptp(cds) / cds.mean()),
           "force_coefficient_spread": float(np.ptp(fcs) / fcs.mean())}
    if out:
        _write_json(out, res)
    return res


def cpu_time(case_dir: str | Path, app: str = "simpleFoam") -> float:
    """CPU seconds of the solver (the last ``ExecutionTime`` in its log; per rank for MPI runs)."""
    import re as _re

    try:
        text = (Path(case_dir) / f"log.{app}").read_text(errors="replace")
    except OSError:
        return float("nan")
    m = _re.findall(r"ExecutionTime = ([0-9.eE+-]+) s", text)
    return float(m[-1]) if m else float("nan")


# ------------------------------------------------------------------------------------ uncertainty in the lumped model

def prediction_band(cfg: dict, stroke, dp, cd, force, u_cd, u_force, q_array, cfg_of_lut: dict | None = None,
                    direction: str = "up") -> dict:
    """:func:`valvelut.lumped.steady.characteristic_band` (how the table's uncertainty carries into the lumped
    steady characteristic)."""
    from valvelut.lumped import steady

    return steady.characteristic_band(cfg, stroke, dp, cd, force, u_cd, u_force, q_array, cfg_of_lut, direction)


def mesh_uncertainty_grid(study_points: list[dict], strokes, dps, quantity: str = "cd") -> np.ndarray:
    """Relative mesh uncertainty (GCI of the default mesh) on a (stroke, dp) grid from a mesh study:
    at each stroke, the largest GCI over dp of the study points, linearly interpolated in stroke
    (constant beyond the studied strokes).  ``study_points``: records with ``stroke`` and
    ``gci_default`` {quantity: value}."""
    xs = sorted({p["stroke"] for p in study_points})
    g = [max(p["gci_default"][quantity] for p in study_points if p["stroke"] == x) for x in xs]
    col = np.interp(np.asarray(strokes, dtype=float), xs, g)
    return np.repeat(col[:, None], len(dps), axis=1)


# ------------------------------------------------------------------------------------ report tables

def gci_table(data: dict, default_refinement: float | None = None) -> str:
    """Markdown table of a mesh study JSON (:func:`mesh_study`): values on each mesh, observed order,
    extrapolated value and GCI of each mesh for Cd and the axial force."""
    rows = ["| stroke mm | dp bar | model | cells | Cd per mesh | p | Cd ext | GCI Cd % per mesh | "
            "F N per mesh | p | GCI F % per mesh |", "|" + "---|" * 11]
    for r in data["points"]:
        c, f = r.get("cd"), r.get("force_axial")
        if not c or not f:
            continue
        rows.append(
            f"| {r['stroke'] * 1e3:.2f} | {r['pressure_drop'] / 1e5:.0f} | {r['turbulence']} | "
            f"{'/'.join(str(n) for n in r['cells'])} | {' / '.join(f'{v:.4f}' for v in c['phi'])} | "
            f"{c['p_observed']:.2f}{'' if c['convergence'] == 'monotone' else ' (' + c['convergence'][:3] + ')'} | "
            f"{c['phi_ext']:.4f} | {' / '.join(f'{100 * v:.2f}' for v in c['gci'])} | "
            f"{' / '.join(f'{v:.1f}' for v in f['phi'])} | "
            f"{f['p_observed']:.2f}{'' if f['convergence'] == 'monotone' else ' (' + f['convergence'][:3] + ')'} | "
            f"{' / '.join(f'{100 * v:.2f}' for v in f['gci'])} |")
    return "\n".join(rows)


def model_table(data: dict) -> str:
    rows = ["| stroke mm | dp bar | Re_gap | laminar: status, it, Cd, F N | kOmegaSST: status, it, Cd, F N | "
            "dCd % | dF % |", "|" + "---|" * 7]
    for r in data["points"]:
        a, b = r.get("laminar"), r.get("kOmegaSST")
        if not a or not b:
            continue
        rows.append(f"| {r['stroke'] * 1e3:.2f} | {r['pressure_drop'] / 1e5:.0f} | {a['re_gap']:.0f} | "
                    f"{a['status']}, {a['iterations']}, {a['cd']:.4f} (+-{100 * a['sem_cd']:.2f} %), "
                    f"{a['force_axial']:.1f} | {b['status']}, {b['iterations']}, {b['cd']:.4f}, "
                    f"{b['force_axial']:.1f} | {100 * r['d_cd']:+.1f} | {100 * r['d_force']:+.1f} |")
    return "\n".join(rows)


def plot_cd_re(points: list[dict], path: str | Path, models: dict | None = None,
               seat_diameter: float | None = None) -> Path:
    """Cd and the force coefficient F/(dp A_seat) against the gap Reynolds number, one line per stroke
    (the table's points), with the laminar / kOmegaSST comparison points when given."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from valvelut import config as vconfig

    d = seat_diameter or vconfig.load()["geometry"]["seat_diameter"]
    a_seat = math.pi * d ** 2 / 4
    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    xs = sorted({p["stroke"] for p in points})
    for x in xs:
        ps = sorted((p for p in points if p["stroke"] == x and p.get("cd") is not None
                     and p.get("status") != "failed"), key=lambda p: p["re_gap"])
        if not ps:
            continue
        re_ = [p["re_gap"] for p in ps]
        ax[0].plot(re_, [p["cd"] for p in ps], "o-", ms=3, label=f"{x * 1e3:.2f} mm")
        ax[1].plot(re_, [p["force_axial"] / (p["pressure_drop"] * a_seat) for p in ps], "o-", ms=3)
    if models:
        for m, mk in (("laminar", "k^"), ("kOmegaSST", "rv")):
            pts = [r[m] for r in models["points"] if m in r]
            ax[0].plot([p["re_gap"] for p in pts], [p["cd"] for p in pts], mk, mfc="none", label=m + " (4,460 cells)")
            ax[1].plot([p["re_gap"] for p in pts], [p["force_axial"] / (p["pressure_drop"] * a_seat) for p in pts],
                       mk, mfc="none")
    ax[0].set_xlabel("gap Reynolds number 2Q/(pi d nu)")
    ax[0].set_ylabel("Cd (referred to pi d x)")
    ax[1].set_xlabel("gap Reynolds number 2Q/(pi d nu)")
    ax[1].set_ylabel("F / (dp A_seat)")
    ax[0].legend(fontsize=7)
    for a in ax:
        a.grid(alpha=0.3)
    fig.tight_layout()
    from valvelut.pipeline.plots import save_figure

    return save_figure(fig, path)


def check_same_family(studies: list[dict], sources: list[str]) -> dict:
    """The family record the mesh studies ``studies`` share; ValveLutError (one line, naming the file)
    for a study that is not a JSON object, has no family record, a malformed one, or another valve's
    or mesh family's than the first."""
    for data, src in zip(studies, sources):
        if not isinstance(data, dict):
            raise ValveLutError(f"{src}: not a study (a JSON object expected)")
        if data.get("family") is None:
            raise ValveLutError(f"{src}: mesh study without a 'family' record (rerun valvelut study mesh)")
    fam = studies[0]["family"]
    for data, src in zip(studies, sources):
        try:
            diff = _family_diff(fam, data["family"])
        except _MALFORMED as exc:
            raise ValveLutError(f"{src}: malformed mesh study ({type(exc).__name__}: {exc})") from None
        if diff:
            raise ValveLutError(f"{src}: mesh study of another valve or mesh family than {sources[0]} "
                                f"(differs in {'; '.join(diff[:3])})")
    return fam


def merge_mesh_studies(studies: list[dict], sources: list[str] | None = None) -> dict:
    """One mesh study from several of the same valve and mesh family (:func:`check_family` on each
    other): at every (stroke, dp) the record whose finest mesh has the most cells (a fourth, finer
    triplet run at some points supersedes the first study there); the others are kept."""
    if not studies:
        raise ValveLutError("merge: no mesh study given")
    sources = sources or [f"study #{k}" for k in range(len(studies))]
    fam = check_same_family(studies, sources)
    best: dict[tuple[float, float], tuple[dict, str]] = {}
    for data, src in zip(studies, sources):
        for r in data["points"]:
            key = (round(float(r["stroke"]), 12), round(float(r["pressure_drop"]), 6))
            if key not in best or max(r["cells"]) > max(best[key][0]["cells"]):
                best[key] = (r, src)
    recs = [dict(r, source=src) for _, (r, src) in sorted(best.items())]
    return {"points": recs, "refinements": sorted({float(f) for r in recs for f in r["refinements"]}, reverse=True),
            "family": fam, "merged_from": list(sources)}


def _family_diff(a: dict, b: dict, every_key_of_a: bool = False) -> list[str]:
    """"section.key: b's value vs a's" where two family records differ, on the keys the family does not
    ignore: those both hold, or with ``every_key_of_a`` all of ``a``'s (a valve's own family against a
    study's).  A key only ``b`` holds is schema growth since, at its default, and is not compared."""
    out = []
    for sec in sorted(a):
        skip = GCI_FAMILY_IGNORE.get(sec, ())
        if skip is None or (sec not in b and not every_key_of_a):
            continue
        bs = b.get(sec, {})
        for k in sorted(a[sec]):
            if k in skip or (k not in bs and not every_key_of_a):
                continue
            if bs.get(k) != a[sec][k]:
                out.append(f"{sec}.{k}: {bs.get(k)!r} vs {a[sec][k]!r}")
    return out


def default_gci(data: dict, refinement: float) -> list[dict]:
    """Per study point, the GCI of Cd and force on the mesh of ``refinement`` (one of the study's meshes,
    else :func:`gci_for_mesh` at its cell size, from the cell count scaling ~ refinement^2)."""
    out = []
    for r in data["points"]:
        rec = {"stroke": r["stroke"], "pressure_drop": r["pressure_drop"], "gci_default": {}}
        refs = [float(v) for v in r["refinements"]]
        for q, key in (("cd", "cd"), ("force_axial", "force")):
            if q not in r:
                continue
            g = r[q]
            hit = [k for k, f in enumerate(refs) if abs(f - refinement) < 1e-6]
            if hit:
                rec["gci_default"][key] = g["gci"][hit[0]]
            else:
                res = GciResult(**{k: (tuple(v) if isinstance(v, list) else v) for k, v in g.items()
                                   if k in GciResult.__dataclass_fields__})
                n = r["cells"][0] * (refinement / refs[0]) ** 2
                rec["gci_default"][key] = gci_for_mesh(res, cell_size(n))
        out.append(rec)
    return out


# What a mesh study's GCI is about: the valve, flow model and mesh family, not the sweep, the refinement
# of one mesh, or how long cases run.
GCI_FAMILY_IGNORE = {"sweep": None, "mesh": ("refinement",),
                     "solver": ("initial_fields", "neighbour_stroke_ratio", "coarse_start", "max_iterations",
                                "min_iterations", "min_iterations_started", "timeout", "processes",
                                "sem_tolerance", "sem_tolerance_started", "max_spread", "window", "tolerance",
                                "stop_rule")}


def gci_family(cfg: dict) -> dict:
    """The part of a valve's CFD spec that a mesh study's GCI holds for (see ``GCI_FAMILY_IGNORE``)."""
    from valvelut import config as vconfig

    spec = json.loads(json.dumps(vconfig.cfd_spec(cfg), default=float))
    for sec, keys in GCI_FAMILY_IGNORE.items():
        if keys is None:
            spec.pop(sec, None)
        else:
            for k in keys:
                spec.get(sec, {}).pop(k, None)
    return spec


def check_family(data: dict, cfg: dict, source: str, kind: str = "mesh") -> None:
    """ValveLutError unless the ``kind`` ("mesh", "path") study ``data`` was run on ``cfg``'s valve and
    mesh family."""
    fam = data.get("family")
    if fam is None:
        raise ValveLutError(f"{source}: {kind} study without a 'family' record (rerun valvelut study {kind})")
    diff = _family_diff(gci_family(cfg), fam, every_key_of_a=True)
    if diff:
        raise ValveLutError(f"{source}: {kind} study of another valve or mesh family (differs in {'; '.join(diff[:3])})")
    refs = [float(r) for r in data.get("refinements", [])]
    f = float(cfg["mesh"]["refinement"])
    if refs and not min(refs) - 1e-9 <= f <= max(refs) + 1e-9:
        raise ValveLutError(f"{source}: mesh.refinement {f:g} outside the study's meshes {min(refs):g}..{max(refs):g}")


def check_table_mesh(data: dict, cfg: dict, source: str, kind: str) -> None:
    """ValveLutError unless the ``kind`` study ``data`` (one run on a single mesh: path, transient) is of
    ``cfg``'s valve and mesh family (:func:`check_family`) and on the table's own mesh."""
    check_family(data, cfg, source, kind=kind)
    f = float(cfg["mesh"]["refinement"])
    if data.get("refinement") is None or abs(float(data["refinement"]) - f) > 1e-9:
        raise ValveLutError(f"{source}: {kind} study on mesh.refinement {data.get('refinement')}, the valve's table "
                            f"is on {f:g}")


def attach_uncertainty(points: list[dict], data: dict, refinement: float) -> None:
    """Per-point uncertainty for the LUT: gci_cd / gci_force from the mesh study (largest over dp at the
    studied strokes, interpolated in stroke) and the combined relative standard uncertainty
    uncertainty_* = sqrt(sem^2 + (GCI/2)^2) (GCI read as a ~95 % band, k = 2), for Cd also
    + flow_imbalance^2 / 3 (the inlet-outlet imbalance of the averaged solution, rectangular)."""
    recs = default_gci(data, refinement)
    xs = np.array([p["stroke"] for p in points])
    for key in ("cd", "force"):
        pts = [r for r in recs if key in r["gci_default"]]
        if not pts:
            continue
        g = mesh_uncertainty_grid(pts, xs, [0.0], key)[:, 0]
        for p, gi in zip(points, g):
            p[f"gci_{key}"] = float(gi)
            name = "uncertainty_cd" if key == "cd" else "uncertainty_force"
            sem = p.get(f"sem_{key}")
            if sem is None:  # a workflow point (valvelut.pipeline.post): its uncertainty so far is the iterative one
                sem = p.get(name)
            sem = float(sem) if sem is not None and math.isfinite(float(sem)) else 0.0
            p[f"sem_{key}"] = sem
            # Cd is from the inlet flow; an inlet-outlet imbalance left in the averaged solution is a
            # type-B uncertainty of it (rectangular over the imbalance: |imb| / sqrt(3))
            imb = abs(float(p.get("flow_imbalance") or 0.0)) if key == "cd" else 0.0
            imb = imb if math.isfinite(imb) else 0.0
            p[name] = math.sqrt(sem ** 2 + (gi / U_GCI) ** 2 + (imb / U_IMBALANCE) ** 2)


# ------------------------------------------------------------------------------------ start path

PATH_START_KEYS = ("initial_fields", "coarse_start", "neighbour_stroke_ratio", "min_iterations",
                   "min_iterations_started", "sem_tolerance", "sem_tolerance_started", "max_iterations")


def path_points(cfg: dict, every: bool = False) -> list[tuple[float, float]]:
    """The table points the workflow does not chain along a stroke: the first pressure drop of every
    stroke (they start from rest, from the coarse mesh or from the neighbouring stroke); with
    ``every``, all the table's points (the chained ones too: ``valvelut study path --points all``)."""
    dps = sorted(float(v) for v in cfg["sweep"]["pressure_drops"])
    return [(float(x), dp) for x in cfg["sweep"]["strokes"] for dp in (dps if every else dps[:1])]


def _path_point(task) -> dict:
    cfg, x, dp, root, log = task
    pt = run_point(cfg, x, dp, root / _tag(x, dp))
    (log or print)(f"path {_tag(x, dp)}: from rest {pt['status']} it={pt['iterations']} cd={pt['cd']:.5f} "
                   f"F={pt['force_axial']:.3f}")
    return pt


def path_study(cfg: dict, lut_path: str | Path, points=None, root: str | Path | None = None,
               out: str | Path | None = None, jobs: int = 1, log=None) -> dict:
    """Start-path uncertainty of a table: each point solved again from rest (no coarse-mesh start, no
    chain, the cold ramp) on the table's mesh, and compared with the value the table holds.

    Where the steady problem has more than one solution (the jet's attachment at Re ~ 550-650 on the
    reference valve) the value a table holds depends on the path to it; that difference is not in the
    iterative or mesh uncertainty.  ``path_cd`` / ``path_force`` = table / from rest - 1.  The LUT of
    ``lut_path`` must be of ``cfg``'s CFD spec (same cfd hash).  Default points: :func:`path_points`."""
    from valvelut import config as vconfig

    table = lutfile.read(lut_path, allow_holes=True)
    want = vconfig.cfd_hash(cfg)
    if table.attrs.get("cfd_hash") != want:
        raise ValveLutError(f"{lut_path}: table of cfd hash {table.attrs.get('cfd_hash')}, the valve's is {want} "
                            "(the path study compares against the table the valve builds)")
    pts = [(float(x), float(dp)) for x, dp in (points or path_points(cfg))]
    idx = []
    for x, dp in pts:
        i = np.flatnonzero(np.isclose(table.stroke, x, rtol=1e-9, atol=0))
        j = np.flatnonzero(np.isclose(table.pressure_drop, dp, rtol=1e-9, atol=0))
        if not (len(i) and len(j)):
            raise ValveLutError(f"path study point x={x * 1e3:g} mm dp={dp / 1e5:g} bar is not a point of {lut_path}")
        idx.append((int(i[0]), int(j[0])))
    root = Path(root) if root else RESULTS / "path"
    rest = _with(cfg, {"solver.coarse_start": 0.0})
    tasks = [(rest, x, dp, root, log) for x, dp in pts]
    order = sorted(range(len(tasks)), key=lambda k: -pts[k][0])  # largest strokes first (the costliest)
    runs = dict(zip(order, _map_cases(_path_point, [tasks[k] for k in order], jobs)))
    recs = []
    for k, ((x, dp), (i, j)) in enumerate(zip(pts, idx)):
        pt = runs[k]
        rec = {"stroke": x, "pressure_drop": dp, "status_rest": pt["status"], "iterations_rest": pt["iterations"],
               "cpu_time_rest": pt.get("cpu_time"), "status_table": int(table.tables["status"][i, j])}
        ok = bool(table.converged[i, j]) and pt["status"] != "failed"
        for q, tq in (("cd", "cd"), ("force", "force_axial")):
            vt, vr = float(table.tables[tq][i, j]), float(pt[tq])
            rec[f"{q}_table"], rec[f"{q}_rest"] = vt, vr
            rec[f"path_{q}"] = vt / vr - 1.0 if ok and vr else None
        recs.append(rec)
    data = {"points": recs, "lut": str(lut_path), "cfd_hash": want, "family": gci_family(cfg),
            "refinement": float(cfg["mesh"]["refinement"]),
            "start": {k: cfg["solver"].get(k) for k in PATH_START_KEYS}}
    if out:
        _write_json(out, data)
    return data


def check_path_study(data: dict, cfg: dict, source: str = "path study") -> None:
    """ValveLutError unless the path study ``data`` was run on ``cfg``'s valve and mesh with the same
    start settings (it measures what those settings put in the table)."""
    if "family" not in data or "start" not in data:
        raise ValveLutError(f"{source}: not a path study (no 'family'/'start' record; rerun valvelut study path)")
    check_table_mesh(data, cfg, source, kind="path")
    from valvelut.config import SCHEMA

    start = {k: cfg["solver"].get(k) for k in PATH_START_KEYS}
    # a key added to the schema after the study was run: the study ran at its default
    old = {k: data["start"].get(k, SCHEMA["solver"][k].default) for k in PATH_START_KEYS}
    diff = [f"solver.{k}: {old[k]!r} vs {v!r}" for k, v in start.items() if old[k] != v]
    if diff:
        raise ValveLutError(f"{source}: path study of other start settings (differs in {'; '.join(diff[:3])})")


def attach_path(points: list[dict], data: dict) -> int:
    """Start-path term of the LUT's per-point uncertainty: at each point of the path study,
    ``path_cd`` / ``path_force`` = |table / from rest - 1| and uncertainty_* grows by it, read as the
    half-width of the two states' band: u = sqrt(u^2 + (path/2)^2).  Points not in the study keep
    theirs (their tables hold NaN there).  Returns the number of points touched."""
    n = 0
    for rec in data.get("points", []):
        for p in points:
            if not (math.isclose(p.get("stroke", math.nan), rec["stroke"], rel_tol=1e-9)
                    and math.isclose(p.get("pressure_drop", math.nan), rec["pressure_drop"], rel_tol=1e-9)):
                continue
            for q, name in (("cd", "uncertainty_cd"), ("force", "uncertainty_force")):
                d = rec.get(f"path_{q}")
                if d is None or not math.isfinite(float(d)):
                    continue
                p[f"path_{q}"] = abs(float(d))
                u = p.get(name)
                u = float(u) if u is not None and math.isfinite(float(u)) else 0.0
                p[name] = math.sqrt(u ** 2 + (abs(float(d)) / U_PATH) ** 2)
            n += 1
    return n


# ------------------------------------------------------------------------------ finer-mesh check

def fine_mesh_deviation(data: dict, refinement: float) -> list[dict]:
    """Per point of a mesh study that has meshes finer than ``refinement`` (the table's, which must be
    one of its meshes there): the table mesh's observed relative difference from the finest mesh,
    ``dev_cd`` / ``dev_force`` = f(table mesh) / f(finest) - 1.  Points without a finer mesh, or
    without the table's mesh, are skipped."""
    out = []
    for r in data.get("points", []):
        refs = [float(v) for v in r["refinements"]]
        hit = [k for k, f in enumerate(refs) if abs(f - refinement) < 1e-6]
        fine = int(np.argmax(refs))
        if not hit or refs[fine] <= refinement + 1e-6:
            continue
        rec = {"stroke": float(r["stroke"]), "pressure_drop": float(r["pressure_drop"]), "finest": refs[fine]}
        for q, key in (("cd", "cd"), ("force_axial", "force")):
            phi = (r.get(q) or {}).get("phi")
            if phi and all(v is not None and math.isfinite(float(v)) for v in (phi[hit[0]], phi[fine])) and phi[fine]:
                rec[f"dev_{key}"] = float(phi[hit[0]]) / float(phi[fine]) - 1.0
        out.append(rec)
    return out


def attach_fine_mesh(points: list[dict], data: dict, refinement: float) -> int:
    """Finer-mesh term of the LUT's per-point uncertainty.  A three-mesh GCI can understate the error
    (on the reference valve the table's Cd at 0.85 mm is 1.3-1.8 % above a 4x finer mesh, where the
    first triplet's GCI said 0.55-0.89 %): where ``data`` (a mesh study with meshes finer than the
    table's) shows the table mesh's difference from its finest mesh, that difference is a floor of the
    mesh part of the uncertainty: u_mesh = max(GCI / 2, |dev|), u = sqrt(u^2 - (GCI/2)^2 + u_mesh^2).
    ``mesh_dev_cd`` / ``mesh_dev_force``: |dev|, largest over dp at each studied stroke, linear in
    stroke between the studied strokes and nothing outside them (no evidence there; the GCI stands).
    Call after :func:`attach_uncertainty`.  Returns the number of points touched."""
    recs = fine_mesh_deviation(data, refinement)
    n = set()
    for key in ("cd", "force"):
        rs = [r for r in recs if f"dev_{key}" in r]
        xs = sorted({r["stroke"] for r in rs})
        if not xs:
            continue
        dev = [max(abs(r[f"dev_{key}"]) for r in rs if r["stroke"] == x) for x in xs]
        name = "uncertainty_cd" if key == "cd" else "uncertainty_force"
        for k, p in enumerate(points):
            x = float(p.get("stroke", math.nan))
            if not (xs[0] * (1 - 1e-9) <= x <= xs[-1] * (1 + 1e-9)):
                continue
            d = float(np.interp(x, xs, dev))
            p[f"mesh_dev_{key}"] = d
            g = p.get(f"gci_{key}")
            half = float(g) / U_GCI if g is not None and math.isfinite(float(g)) else 0.0
            u = p.get(name)
            u = float(u) if u is not None and math.isfinite(float(u)) else 0.0
            if d > half:
                p[name] = math.sqrt(max(u ** 2 - half ** 2, 0.0) + d ** 2)
            n.add(k)
    return len(n)


# ------------------------------------------------------------------------------ model form

def merge_transient_studies(studies: list[dict], sources: list[str] | None = None) -> dict:
    """One transient (model-form) study from several of the same valve, mesh family and mesh
    (:func:`transient_study` results): every point with its own ``duration``; a point in several, the
    longest run."""
    if not studies:
        raise ValveLutError("merge: no transient study given")
    sources = sources or [f"study #{k}" for k in range(len(studies))]
    first = studies[0]
    best: dict[tuple[float, float], dict] = {}
    for data, src in zip(studies, sources):
        if "family" not in data or "duration" not in data:
            raise ValveLutError(f"{src}: not a transient study (no 'family'/'duration' record)")
        diff = _family_diff(first["family"], data["family"])
        if diff:
            raise ValveLutError(f"{src}: transient study of another valve or mesh family than {sources[0]} "
                                f"(differs in {'; '.join(diff[:3])})")
        if abs(float(data["refinement"]) - float(first["refinement"])) > 1e-9:
            raise ValveLutError(f"{src}: transient study on mesh.refinement {data['refinement']}, {sources[0]} "
                                f"on {first['refinement']}")
        for r in data["points"]:
            rec = dict(r, duration=float(r.get("duration", data["duration"])), source=src)
            key = (round(float(r["stroke"]), 12), round(float(r["pressure_drop"]), 6))
            if key not in best or rec["duration"] > best[key]["duration"]:
                best[key] = rec
    return {"points": [best[k] for k in sorted(best)], "family": first["family"],
            "refinement": float(first["refinement"]), "cfd_hash": first.get("cfd_hash"),
            "max_co": first.get("max_co"), "ddt": first.get("ddt"), "duration": None,
            "merged_from": list(sources)}


def check_model_study(data: dict, cfg: dict, source: str = "model study") -> None:
    """ValveLutError unless ``data`` is a transient study (:func:`transient_study`, or merged) of
    ``cfg``'s valve, flow model and table mesh with at least one usable point."""
    if "family" not in data or "points" not in data or not any("transient" in r for r in data["points"]):
        raise ValveLutError(f"{source}: not a transient study (rerun valvelut study transient)")
    check_table_mesh(data, cfg, source, kind="transient")
    if not model_form_terms(data):
        raise ValveLutError(f"{source}: no point with both a steady and a transient result")


MODEL_RE_GROUP = 1.1  # points whose gap Re lie within this ratio are one node of the model-form term


def model_form_terms(data: dict) -> list[tuple[float, float, float]]:
    """(gap Re, |d_cd|, |d_force|) of the usable transient-study points, sorted by Re: the steady
    model's (the table's) relative difference from the laminar time mean.  Points at nearly the same
    Re (within ``MODEL_RE_GROUP`` of the group's lowest; e.g. two strokes at the same Re, the check of
    the Re collapse) are one node at their geometric-mean Re with the larger difference of each."""
    pts = []
    for r in data.get("points", []):
        dc, df = r.get("d_cd_steady"), r.get("d_force_steady")
        re_ = (r.get("steady") or {}).get("re_gap")
        if None in (dc, df, re_) or not all(math.isfinite(float(v)) for v in (dc, df, re_)) or float(re_) <= 0:
            continue
        pts.append((float(re_), abs(float(dc)), abs(float(df))))
    groups: list[list[tuple[float, float, float]]] = []
    for t in sorted(pts):
        if groups and t[0] <= groups[-1][0][0] * MODEL_RE_GROUP:
            groups[-1].append(t)
        else:
            groups.append([t])
    return [(math.exp(sum(math.log(t[0]) for t in g) / len(g)), max(t[1] for t in g), max(t[2] for t in g))
            for g in groups]


def attach_model(points: list[dict], data: dict) -> int:
    """Model-form term of the LUT's per-point uncertainty: at each point the steady model's difference
    from a transient laminar time mean (:func:`transient_study`), interpolated in log gap Reynolds
    number between the studied points and constant beyond them (the band's Re sets it, not the
    stroke: both the jet's unsteadiness and the turbulence model's effect follow Re).  Read as a
    rectangular half-width (the table may be off by up to d either way): u = sqrt(u^2 + d^2 / 3);
    ``model_cd`` / ``model_force`` = d.  Returns the number of points touched."""
    terms = model_form_terms(data)
    if not terms:
        return 0
    lre = np.log([t[0] for t in terms])
    n = 0
    for p in points:
        re_ = p.get("re_gap")
        if re_ is None or not math.isfinite(float(re_)) or float(re_) <= 0:
            continue
        for col, q, name in ((1, "cd", "uncertainty_cd"), (2, "force", "uncertainty_force")):
            d = float(np.interp(math.log(float(re_)), lre, [t[col] for t in terms]))
            p[f"model_{q}"] = d
            u = p.get(name)
            u = float(u) if u is not None and math.isfinite(float(u)) else 0.0
            p[name] = math.sqrt(u ** 2 + (d / U_MODEL) ** 2)
        n += 1
    return n



# ------------------------------------------------------------------------------ the valve's studies

def uncertainty_studies(cfg: dict) -> dict[str, dict]:
    """The studies a valve names (``uncertainty.mesh_study``, ``path_study``, ``fine_mesh_study``,
    ``model_study``), read and checked against it: {key: data}.  A study of another valve, mesh or
    start setting is a one-line ValveLutError naming the key and the file (``valvelut run`` calls this
    before any case runs, ``valvelut cfd lut`` before it writes)."""
    from valvelut import config as vconfig
    from valvelut.io import read_json

    out = {}
    f = float(cfg["mesh"]["refinement"])
    for key in vconfig.UNCERTAINTY_FILES:
        path = cfg["uncertainty"][key]
        if not path:
            continue
        src = f"uncertainty.{key} {path}"
        data = read_json(path, "study")
        if not isinstance(data, dict):
            raise ValveLutError(f"{src}: not a study (a JSON object expected)")
        try:
            if key == "mesh_study":
                check_family(data, cfg, src)
                default_gci(data, f)
            elif key == "path_study":
                check_path_study(data, cfg, src)
            elif key == "fine_mesh_study":
                check_family(data, cfg, src)
                if not fine_mesh_deviation(data, f):
                    raise ValveLutError(f"{src}: no point with both the table's mesh (refinement {f:g}) and a finer one")
            elif key == "model_study":
                check_model_study(data, cfg, src)
        except ValveLutError:
            raise
        except _MALFORMED as exc:
            raise ValveLutError(f"{src}: malformed study ({type(exc).__name__}: {exc})") from None
        out[key] = data
    return out


_MALFORMED = (KeyError, TypeError, ValueError, IndexError, AttributeError)  # a study record not as the study wrote it


def attach_studies(points: list[dict], cfg: dict, studies: dict[str, dict] | None = None) -> None:
    """Every uncertainty term the valve's studies give (:func:`uncertainty_studies`), on the points
    with a result: the mesh GCI with the iterative and imbalance terms (:func:`attach_uncertainty`),
    the start path (:func:`attach_path`), the finer-mesh floor (:func:`attach_fine_mesh`) and the
    model form (:func:`attach_model`)."""
    studies = uncertainty_studies(cfg) if studies is None else studies
    pts = [p for p in points if p.get("cd") is not None]
    f = float(cfg["mesh"]["refinement"])
    steps = (("mesh_study", lambda d: attach_uncertainty(pts, d, f)), ("path_study", lambda d: attach_path(pts, d)),
             ("fine_mesh_study", lambda d: attach_fine_mesh(pts, d, f)), ("model_study", lambda d: attach_model(pts, d)))
    for key, attach in steps:
        if key in studies:
            try:
                attach(studies[key])
            except ValveLutError:
                raise
            except _MALFORMED as exc:
                raise ValveLutError(f"uncertainty.{key} {cfg['uncertainty'][key]}: malformed study "
                                    f"({type(exc).__name__}: {exc})") from None

RE_TURBULENT_RECOMMENDED = 700.0  # estimated gap Re above which laminar steady iterations stop settling (section 3)


def model_rule_check(data: dict, re_turbulent: float = RE_TURBULENT_RECOMMENDED) -> list[dict]:
    """For each laminar/SST comparison point: did laminar settle (stopped by the mean rule), and
    which model does the rule pick with ``re_turbulent``?  The rule is right where it picks laminar
    exactly at the points where laminar settled."""
    from valvelut.pipeline import solve
    from valvelut import config as vconfig

    cfg = vconfig.apply_overrides(vconfig.load(), {"solver.turbulence": "auto", "solver.re_turbulent": re_turbulent})
    out = []
    for r in data["points"]:
        lam = r.get("laminar")
        if not lam:
            continue
        picked, re_est = solve.choose_turbulence(cfg, r["stroke"], r["pressure_drop"])
        out.append({"stroke": r["stroke"], "pressure_drop": r["pressure_drop"], "re_est": re_est,
                    "laminar_settled": lam["status"] == "converged", "picked": picked})
    return out


# ------------------------------------------------------------------------------------ transient laminar

def uniform_series(s: dict, dt: float | None = None) -> dict:
    """A monitor series of an adjustable-time-step run (its 'iteration' column is the time)
    resampled on a uniform time grid (step: the median step, or ``dt``), so that means are time
    means and the autocorrelation time is in steps of one length.  Returns the same keys, 'time'
    for 'iteration'."""
    t = np.asarray(s["iteration"], dtype=float)
    keep = np.concatenate(([True], np.diff(t) > 0))  # a repeated time (a restart) counts once
    t = t[keep]
    if t.size < 2:
        raise ValveLutError("transient series: fewer than two time steps written")
    step = float(dt) if dt else float(np.median(np.diff(t)))
    grid = np.arange(t[0], t[-1] + 0.5 * step, step)
    out = {"time": grid}
    for k, v in s.items():
        if k != "iteration":
            out[k] = np.interp(grid, t, np.asarray(v, dtype=float)[keep])
    return out


def time_mean_stats(s: dict, start_fraction: float = 0.2) -> dict:
    """Time-mean statistics of a transient monitor series: resampled (:func:`uniform_series`), the
    first ``start_fraction`` of the duration (the start from the steady solution) always discarded,
    then the stationary part by MSER-5 and the autocorrelation-corrected standard error of flow, dp,
    force and Cd; plus the drift between the halves of the part averaged, in units of its sem."""
    from valvelut.pipeline import solve

    u = uniform_series(s)
    t = u["time"]
    i0 = int(np.searchsorted(t, t[0] + start_fraction * (t[-1] - t[0])))
    w = {k: v[i0:] for k, v in u.items()}
    w["iteration"] = w.pop("time")
    st = series_stats(w)
    start = max(st[k]["start"] for k in ("flow", "dp", "force"))
    out = {"stats": st, "t_start": float(w["iteration"][start]), "t_end": float(t[-1]),
           "n_resampled": int(len(t)), "dt_resampled": float(t[1] - t[0]) if len(t) > 1 else float("nan")}
    win = {k: v[start:] for k, v in w.items()}
    out["means"] = solve.window_means(win, len(win["iteration"]))
    half = len(win["iteration"]) // 2
    out["drift"] = {}
    for k, name in (("flow", "flow_in"), ("force", "force_z")):
        a, b = win[name][:half], win[name][half:]
        sem = st[k]["sem"]
        out["drift"][k] = float(abs(np.mean(b) - np.mean(a)) / sem) if sem and math.isfinite(sem) else float("inf")
    out["window"] = win
    return out


def run_transient(cfg: dict, case_dir: str | Path, timeout: float | None = None) -> dict:
    """Run pimpleFoam on a case made by :func:`valvelut.pipeline.solve.make_transient` to its end time and write
    ``solve.json`` in valvelut.pipeline.solve's format from the time means (:func:`time_mean_stats`), so
    :func:`valvelut.pipeline.post.point` reads it as it reads a steady case.  Status ``averaged`` when the
    relative standard errors of flow, dp and force are below solver.max_spread / 10, else ``failed``
    (as is a crash, a non-finite value or a flow imbalance of the means >= 5 %)."""
    from valvelut.pipeline import foam, solve

    case_dir = Path(case_dir)
    case = json.loads((case_dir / "case.json").read_text())
    if "transient" not in case:
        raise ValveLutError(f"{case_dir}: not a transient case (run valvelut.pipeline.solve.make_transient first)")
    solve._clean_results(case_dir)
    t0 = time.time()
    proc = foam.run("pimpleFoam", case_dir, check=False, timeout=timeout)
    wall = time.time() - t0
    if proc.returncode != 0:  # crashed or killed at the timeout: maybe while writing a time folder
        solve.drop_incomplete_times(case_dir)
    log = case_dir / "log.pimpleFoam"
    reader = solve.CaseReader(case_dir)
    reader.update()
    s = reader.series()
    out = {"status": "failed", "reason": "", "iterations": 0, "wall_time": wall, "returncode": proc.returncode,
           "turbulence": case["turbulence"], "pressure_drop": case["pressure_drop"], "stroke": case["stroke"],
           "stop_rule": "time_mean", "transient": case["transient"], "cpu_time": cpu_time(case_dir, "pimpleFoam"),
           "means": {}, "window": 0}
    n_steps = len(s.get("iteration", [])) if s else 0
    out["iterations"] = n_steps
    end = float(case["transient"]["duration"])
    if proc.returncode != 0:
        out["reason"] = f"pimpleFoam crashed (exit {proc.returncode}): {foam._last_error(log)}"
    elif n_steps < 50:
        out["reason"] = f"only {n_steps} time steps written"
    elif not all(np.all(np.isfinite(s[k])) for k in solve.REQUIRED):
        out["reason"] = "non-finite value in the monitored integrals"
    elif s["iteration"][-1] < 0.999 * end:
        out["reason"] = f"stopped at t = {s['iteration'][-1]:.4g} s before the end time {end:.4g} s"
    else:
        tm = time_mean_stats(s)
        st, m = tm["stats"], tm["means"]
        worst = max(st[k]["rel_sem"] for k in ("flow", "dp", "force"))
        imb = (m["flow_in"] - m["flow_out"]) / m["flow_in"] if m.get("flow_in") else float("inf")
        dts = np.diff(np.asarray(s["iteration"], dtype=float))
        out.update({"means": m, "window": int(len(tm["window"]["iteration"])), "t_start": tm["t_start"],
                    "t_end": tm["t_end"], "dt_mean": float(np.mean(dts)), "dt_min": float(np.min(dts)),
                    "drift": tm["drift"], "start": tm["t_start"]})
        out.update(_window_record(tm["window"], st, tau_unit=tm["dt_resampled"]))  # tau in seconds
        if not abs(imb) < solve.FINAL_IMBALANCE:
            out["reason"] = f"flow imbalance {imb:.3g} of the time means >= {solve.FINAL_IMBALANCE}"
        elif worst < 0.1 * float(cfg["solver"]["max_spread"]):
            out["status"] = "averaged"
            out["reason"] = (f"time mean over t = {tm['t_start'] * 1e3:.3g}-{tm['t_end'] * 1e3:.3g} ms, "
                             f"relative standard error {worst:.2g}")
        else:
            out["reason"] = f"time mean not settled: relative standard error {worst:.2g}"
    out["converged"] = out["status"] != "failed"
    out.update({**solve.final_residuals(reader), "latest_time": solve._latest_time(case_dir)})
    (case_dir / "solve.json").write_text(json.dumps(out, indent=1, default=float))
    return out


TRANSIENT_KEEP = KEEP + ("sem_flow", "t_start", "t_end", "dt_mean", "drift", "time_steps")


def transient_point(cfg: dict, stroke: float, dp: float, root: str | Path, duration: float,
                    max_co: float = 1.0, ddt: str = "backward", log=None) -> dict:
    """One point three ways on the valve's mesh: the steady solution of the valve's own model (the
    table's, from rest), the steady laminar iteration (its pseudo-time mean) and the time mean of a
    laminar pimpleFoam run of ``duration`` seconds started from the steady solution.  Returns the
    three slim point records and the differences of the steady ones from the time mean."""
    from valvelut.pipeline import post, solve
    from valvelut import config as vconfig

    root = Path(root)
    log = log or print
    tag = _tag(stroke, dp)
    steady = run_point(cfg, stroke, dp, root / "steady")
    lam_cfg = _with(cfg, {"solver.turbulence": "laminar"})
    lam = run_point(lam_cfg, stroke, dp, root / "steady_laminar", mesh_dir=root / "steady" / "mesh")
    log(f"transient {tag}: steady {steady['turbulence']} {steady['status']} cd={steady['cd']:.4f}; "
        f"steady laminar {lam['status']} cd={lam['cd']:.4f}")
    key = {"cfd": vconfig.cfd_hash(cfg), "stroke": stroke, "dp": dp, "duration": duration, "max_co": max_co, "ddt": ddt}
    case_dir = root / "transient"
    cache = root / "transient.json"
    if cache.is_file() and json.loads(cache.read_text()).get("key") == key:
        tr = json.loads(cache.read_text())["point"]
    else:
        if steady["status"] == "failed":
            raise ValveLutError(f"{tag}: the steady {steady['turbulence']} case failed; no solution to start the "
                                "transient run from")
        case = solve.setup(lam_cfg, root / "steady" / "mesh", dp, case_dir, init_from=root / "steady" / "case")
        if case["initial_fields"]["kind"] != "scaled":
            raise ValveLutError(f"{tag}: the transient case could not start from the steady solution "
                                f"({case['initial_fields'].get('note', case['initial_fields']['kind'])})")
        solve.make_transient(lam_cfg, case_dir, duration, max_co=max_co, ddt=ddt)
        res = run_transient(lam_cfg, case_dir)
        pt = post.point(lam_cfg, case_dir)
        tr = dict(pt, cpu_time=res.get("cpu_time"), sem_flow=res.get("sem_flow"), t_start=res.get("t_start"),
                  t_end=res.get("t_end"), dt_mean=res.get("dt_mean"), drift=res.get("drift"),
                  time_steps=res.get("iterations"), sem_cd=res.get("sem_cd"), sem_force=res.get("sem_force"))
        tr["p_min_abs"], tr["cavitation"] = cavitation(cfg, tr["p_min"])
        _write_json(cache, {"key": key, "point": tr})
    log(f"transient {tag}: {tr['status']} {tr.get('time_steps')} steps cd={tr['cd']:.4f} F={tr['force_axial']:.2f} "
        f"sem_cd={tr.get('sem_cd') or float('nan'):.2g} cpu={tr.get('cpu_time') or float('nan'):.0f}s")
    rec = {"stroke": stroke, "pressure_drop": dp, "duration": duration, "steady": _slim(steady), "steady_laminar": _slim(lam),
           "transient": {k: tr.get(k) for k in TRANSIENT_KEEP}}
    ok = tr["status"] != "failed"
    for name, pt in (("steady", steady), ("steady_laminar", lam)):
        for q, col in (("cd", "cd"), ("force", "force_axial")):
            good = ok and pt["status"] != "failed"
            rec[f"d_{q}_{name}"] = pt[col] / tr[col] - 1.0 if good and tr[col] else None
    return rec


def _transient_task(task) -> dict:
    cfg, x, dp, root, duration, max_co, ddt, log = task
    return transient_point(cfg, x, dp, root / _tag(x, dp), duration, max_co=max_co, ddt=ddt, log=log)


def transient_study(cfg: dict, points, duration: float, max_co: float = 1.0, ddt: str = "backward",
                    root: str | Path | None = None, out: str | Path | None = None, jobs: int = 1, log=None) -> dict:
    """Model-form check of the transitional band: at each (stroke, dp) the valve's steady model and
    the steady laminar iteration against the time mean of a transient laminar run
    (:func:`transient_point`); ``jobs`` points at once."""
    from valvelut import config as vconfig

    from valvelut.pipeline import solve

    solve.check_transient(duration, max_co, ddt)  # before any case runs
    pts = [(float(x), float(dp)) for x, dp in points]
    if not pts:
        raise ValveLutError("transient study: no points (--points stroke_mm:dp_bar,...)")
    for x, dp in pts:
        if not (math.isfinite(x) and x > 0 and math.isfinite(dp) and dp > 0):
            raise ValveLutError(f"transient study point x={x!r} m dp={dp!r} Pa: stroke and pressure drop must be > 0")
    root = Path(root) if root else RESULTS / "transient"
    tasks = [(cfg, x, dp, root, duration, max_co, ddt, log) for x, dp in pts]
    recs = _map_cases(_transient_task, tasks, jobs)
    data = {"points": recs, "cfd_hash": vconfig.cfd_hash(cfg), "family": gci_family(cfg),
            "refinement": float(cfg["mesh"]["refinement"]), "duration": duration, "max_co": max_co, "ddt": ddt}
    if out:
        _write_json(out, data)
    return data


def plot_transient(data: dict, root: str | Path, path: str | Path) -> Path:
    """Flow and axial force of each transient point against time (the cases under ``root``), with
    the averaged part, its time mean and the steady models' values."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from valvelut.pipeline import solve

    recs = data["points"]
    fig, ax = plt.subplots(2, len(recs), figsize=(5.5 * len(recs), 6), squeeze=False)
    for j, r in enumerate(recs):
        case = Path(root) / _tag(r["stroke"], r["pressure_drop"]) / "transient"
        reader = solve.CaseReader(case)
        reader.update()
        s = reader.series()
        scale = float(json.loads((case / "case.json").read_text())["wedge_scale"])
        t = np.asarray(s["iteration"]) * 1e3
        t0 = (r["transient"].get("t_start") or 0.0) * 1e3
        for i, (key, f, label, col) in enumerate((("flow_in", scale * 6e4, "Q [l/min]", "flow_rate"),
                                                   ("force_z", scale, "axial force [N]", "force_axial"))):
            a = ax[i][j]
            a.plot(t, np.asarray(s[key]) * f, lw=0.5, color="0.4", label="transient laminar")
            a.axvspan(t0, t[-1], color="C0", alpha=0.08, label="averaged")
            mean = r["transient"][col] * (6e4 if col == "flow_rate" else 1.0)
            a.axhline(mean, color="C0", lw=1.5, label=f"time mean {mean:.2f}")
            for name, c in (("steady", "C3"), ("steady_laminar", "C2")):
                pt = r[name]
                if pt["status"] != "failed":
                    v = pt[col] * (6e4 if col == "flow_rate" else 1.0)
                    a.axhline(v, color=c, ls="--", lw=1.2, label=f"steady {pt['turbulence']} {v:.2f}")
            vals = np.asarray(s[key])[t >= t0] * f
            if vals.size:
                pad = 0.6 * (vals.max() - vals.min()) + 1e-9
                a.set_ylim(vals.min() - pad, vals.max() + pad)
            a.set_ylabel(label)
            a.grid(alpha=0.3)
            a.legend(fontsize=7, loc="lower right")
        ax[0][j].set_title(f"x = {r['stroke'] * 1e3:g} mm, dp = {r['pressure_drop'] / 1e5:g} bar, "
                           f"Re = {r['transient']['re_gap']:.0f}")
        ax[1][j].set_xlabel("time [ms]")
    fig.tight_layout()
    from valvelut.pipeline.plots import save_figure

    return save_figure(fig, path)
