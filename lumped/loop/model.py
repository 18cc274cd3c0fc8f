"""The force model of ``valvelut loop``: the LUT (optionally with failed points filled, or smoothed)
or the analytic seed model.

The table itself comes through :func:`valvelut.lumped.forces.load_model` (one place for every command).
"""
from __future__ import annotations

import numpy as np

from valvelut.errors import ValveLutError

from ..forces import LutForceModel


def _poly_terms(degree: int):
    return [(i, j) for i in range(degree + 1) for j in range(degree + 1 - i)]


def smoothed_lut_model(model, degree: int | None = None):
    """A LutForceModel through a smooth surface fitted to the CFD table (optional, ``--smooth-lut``).

    The CFD points carry their own uncertainty (unsteady jet, window-averaged cases: ``uncertainty_cd``,
    ``uncertainty_force``); a weighted least-squares polynomial of total degree ``degree`` in
    (x, ln dp) through the converged points of Cd and of the force coefficient cf = F/(dp A_seat)
    estimates the underlying smooth dependence. Default degree: the one of 1..3 that predicts the
    left-out CFD points best (weighted leave-one-out over the table). The result is the lumped model's own
    ``LutForceModel.from_arrays`` on the same grid; returns (model, info).
    """
    lut = getattr(model, "lut", None)
    if lut is None:
        raise ValveLutError("--smooth-lut needs a LUT force model (not --model analytic)")
    xs = np.asarray(lut.axes["stroke"], float)
    ps = np.asarray(lut.axes["pressure_drop"], float)
    X, P = np.meshgrid(xs, ps, indexing="ij")
    conv = np.asarray(lut.converged, bool) & ~np.asarray(getattr(lut, "filled_mask", None) if
                                                       getattr(lut, "filled_mask", None) is not None else
                                                       np.zeros_like(X, bool), bool)
    a_seat = model.seat_area
    cd = np.asarray(lut.tables["cd"], float)
    cf = np.asarray(lut.tables["force_axial"], float) / (P * a_seat)
    u_cd = np.asarray(lut.tables.get("uncertainty_cd", np.full(X.shape, 0.02)), float)
    u_f = np.asarray(lut.tables.get("uncertainty_force", np.full(X.shape, 0.02)), float)
    xn = (X - xs.mean()) / np.ptp(xs)
    pn = (np.log(P) - np.log(ps).mean()) / max(np.ptp(np.log(ps)), 1e-12)
    ok = conv & np.isfinite(cd) & np.isfinite(cf)
    w_cd = 1.0 / np.maximum(np.where(np.isfinite(u_cd), u_cd, 0.05), 0.005)
    cv = {}
    if degree is None:
        # the degree that best predicts each CFD point left out (weighted by its uncertainty): the
        # table's own evidence, not the measured data's
        pts = np.argwhere(ok)
        for dg in (1, 2, 3):
            A = np.stack([xn ** i * pn ** j for i, j in _poly_terms(dg)], -1)
            if len(pts) <= len(_poly_terms(dg)) + 2:
                continue
            err = []
            for a, b in pts:
                m_ = ok.copy()
                m_[a, b] = False
                c = np.linalg.lstsq(A[m_] * w_cd[m_, None], cd[m_] * w_cd[m_], rcond=None)[0]
                err.append((A[a, b] @ c - cd[a, b]) / cd[a, b] * w_cd[a, b])
            cv[dg] = float(np.mean(np.square(err)))
        if not cv:
            raise ValveLutError(f"--smooth-lut: {np.count_nonzero(ok)} converged points are too few for a surface")
        degree = min(cv, key=cv.get)
    terms = _poly_terms(degree)
    A = np.stack([xn ** i * pn ** j for i, j in terms], -1)
    if np.count_nonzero(ok) <= len(terms):
        raise ValveLutError(f"--smooth-lut: {np.count_nonzero(ok)} converged points, need more than {len(terms)}")
    info = {"degree": degree, "points": int(np.count_nonzero(ok)), "terms": len(terms),
            "degree_loo_chi2_per_point": cv}
    out = {}
    for name, y, u in (("cd", cd, u_cd), ("cf", cf, u_f)):
        w = 1.0 / np.maximum(np.where(np.isfinite(u), u, 0.05), 0.005)
        coef = np.linalg.lstsq(A[ok] * w[ok, None], y[ok] * w[ok], rcond=None)[0]
        fit = A @ coef
        rel = (y[ok] - fit[ok]) / fit[ok]
        out[name] = fit
        info[f"{name}_rms_rel_residual_pct"] = 100 * float(np.sqrt(np.mean(rel ** 2)))
        info[f"{name}_chi2_per_dof"] = float(np.sum((rel * w[ok]) ** 2) / max(np.count_nonzero(ok) - len(terms), 1))
    m = LutForceModel.from_arrays(xs, ps, out["cd"], out["cf"] * P * a_seat, lut.valve, clamp=model.clamp)
    m.lut = lut  # keeps the table's uncertainty for the noise level
    return m, info
