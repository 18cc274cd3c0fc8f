"""Held stroke: what the data themselves allow, without the model (flow-area line, free orifice)."""
from __future__ import annotations

import numpy as np

from .. import hydraulics
from ..measured import Measured


def free_orifice_reference(q: np.ndarray, p: np.ndarray, x: np.ndarray, p_out: np.ndarray, rho: float,
                           loo: bool = True) -> dict:
    """What the data themselves allow, without the model: held-stroke points fitted by the most
    flexible orifice the effect library can make of a table with a *constant* discharge coefficient,
    p = p_out + R Q^2 + rho/2 (Q / (k (x - s)))^2, with k = Cd pi d free, the stroke zero s free
    and a series restriction R >= 0 free (nested: k, s; then k, s, R).  Percent errors in p of the
    fit and, for small data sets, leave-one-out (down to n - 1 = number of parameters: the others then
    fix the law exactly and the left-out point is a true prediction).  If even this family cannot follow the data to the
    noise, the loop's residual is in the data's shape (scatter, or a flow area that is not straight
    in x), not only in the table; if it can and the table cannot, the table's Cd trend is what is
    wrong."""
    from scipy.optimize import least_squares

    q, p, x, p_out = (np.asarray(a, float) for a in (q, p, x, p_out))
    n = len(q)
    a_meas = q / np.sqrt(2 * np.maximum(p - p_out, 1.0) / rho)
    c1, c0 = np.polyfit(x, a_meas, 1) if n >= 2 else (np.nan, np.nan)
    k0 = c1 if np.isfinite(c1) and c1 > 0 else float(np.median(a_meas / np.maximum(x, 1e-9)))
    s0 = -c0 / c1 if np.isfinite(c1) and c1 > 0 else 0.0
    s0 = min(s0, 0.9 * float(x.min()))

    def pred(th, i):
        k, s_, r = th[0], th[1], (th[2] if len(th) > 2 else 0.0)
        return p_out[i] + r * q[i] ** 2 + 0.5 * rho * (q[i] / (k * np.maximum(x[i] - s_, 1e-9))) ** 2

    r0 = 0.05 * float(np.median(p - p_out)) / max(float(np.max(q)), 1e-12) ** 2  # 5 % of dp at the largest flow

    def fit(i, nparam):
        th0 = [k0, s0, r0][:nparam]
        lo = [1e-12, -np.inf, 0.0][:nparam]
        hi = [np.inf, float(x[i].min()) * (1 - 1e-6), np.inf][:nparam]
        th0[1] = min(th0[1], hi[1] - 1e-12 * abs(hi[1]))
        scale = [k0, max(float(x.max()), 1e-6), 20 * r0 if r0 > 0 else 1.0]
        sol = least_squares(lambda th: (pred(th, i) - p[i]) / p[i], th0, bounds=(lo, hi), x_scale=scale[:nparam])
        return sol.x

    out = {"explanation": "free orifice with a constant discharge coefficient fitted to the data alone "
                          "(k = Cd pi d, stroke zero s, series restriction R): how close any such law can follow them"}
    every = np.arange(n)
    for name, nparam in (("k_s", 2), ("k_s_R", 3)):
        if n <= nparam:
            continue
        th = fit(every, nparam)
        e = 100 * (pred(th, every) - p) / p
        rec = {"params": {"k_m": float(th[0]), "s_mm": float(th[1] * 1e3),
                          **({"R_bar_at_60_lpm": float(th[2] * (60 / 6e4) ** 2 / 1e5)} if nparam > 2 else {})},
               "p_rms_pct": float(np.sqrt(np.mean(e ** 2))), "p_max_pct": float(np.max(np.abs(e)))}
        if loo and n - 1 >= nparam:  # n - 1 = nparam: the left-out point is predicted by the exact fit
            el = []
            for j in range(n):
                keep = np.delete(every, j)
                el.append(100 * (pred(fit(keep, nparam), np.array([j]))[0] - p[j]) / p[j])
            el = np.asarray(el)
            rec.update(loo_p_rms_pct=float(np.sqrt(np.mean(el ** 2))), loo_p_max_pct=float(np.max(np.abs(el))))
        out[name] = rec
    return out


def flow_area_check(data: Measured, cfg0: dict) -> dict:
    """Where a straight line through the measured flow area Q/sqrt(2 dp/rho) against the reported
    stroke crosses zero (the stroke at which the flow starts)."""
    a_meas = data.q / np.sqrt(2 * np.maximum(data.p - np.asarray(hydraulics.outlet_pressure(cfg0, data.q), float), 1.0)
                              / cfg0["fluid"]["density"])
    c1, c0 = np.polyfit(data.x, a_meas, 1)
    return {"zero_flow_stroke_mm": float(-c0 / c1 * 1e3) if c1 else None,
            "explanation": "straight line through the measured flow area Q/sqrt(2 dp/rho) (= Cd pi d x_true) against "
                           "the reported stroke; where it crosses zero is where flow starts (flow_area.png)"}


def free_orifice_of(data: Measured, cfg0: dict, loo: bool) -> dict:
    """:func:`free_orifice_reference` for the measured data (outlet pressure of the declared valve)."""
    return free_orifice_reference(data.q, data.p, data.x,
                                  np.asarray(hydraulics.outlet_pressure(cfg0, data.q), float) * np.ones(data.n),
                                  cfg0["fluid"]["density"], loo=loo)
