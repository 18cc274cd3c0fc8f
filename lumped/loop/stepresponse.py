"""Time series: features of a step response, steady levels, and the capacity and damping it identifies."""
from __future__ import annotations

import math

import numpy as np

from valvelut.errors import ValveLutError

from .. import effects as fx
from .fit import apply_effects, bounds, fd_jacobian, fit_effects, fit_effects_windowed, param_values
from .problem import Problem
from .scoring import norm_rms, within_noise


def step_features(prob: Problem, p_model: np.ndarray, x_model: np.ndarray) -> dict:
    """Features of a step response that point to capacity and damping, measured vs model.

    ``rise_bar_per_ms``: largest pressure slope in the first 20 % of the record after the input
    changes (capacity: dp/dt = dQ B/V before the poppet moves); ``x_overshoot``: stroke peak over its
    final change (damping); ``period_ms``: mean interval between successive crossings of the final
    stroke (oscillation, twice the crossing interval), None without oscillation.
    """
    d = prob.data
    t = d.t
    tc = prob.input_change_time()
    t0 = float(t[0]) if tc is None else tc

    def feats(p, x):
        k = 5
        ps = np.convolve(p, np.ones(k) / k, mode="same")
        early = (t >= t0) & (t <= t0 + 0.2 * (t[-1] - t0))
        slope = np.gradient(ps, t)
        rise = float(np.max(np.abs(slope[early]))) / 1e5 / 1e3 if np.any(early) else math.nan
        pre = x[t < t0]
        x_a = float(np.mean(pre)) if len(pre) else float(x[0])
        tail = x[t >= t0 + 0.8 * (t[-1] - t0)]
        x_b = float(np.mean(tail))
        after = x[t >= t0]
        dx = x_b - x_a
        over = float((np.max(after) - x_b) / dx) if dx > 0 else float((np.min(after) - x_b) / dx) if dx < 0 else 0.0
        s = np.sign(np.convolve(after - x_b, np.ones(k) / k, mode="same"))
        cross = np.flatnonzero(np.diff(s) != 0)
        period = float(2 * np.mean(np.diff(t[t >= t0][cross])) * 1e3) if len(cross) >= 3 else None
        return {"rise_bar_per_ms": rise, "x_overshoot": over, "period_ms": period}

    measured = feats(d.p, d.x)
    if not d.has_x:  # no stroke reading: no measured stroke features
        measured.update(x_overshoot=None, period_ms=None)
    return {"measured": measured, "model": feats(p_model, x_model)}


def static_levels(prob: Problem, ep: np.ndarray, ex: np.ndarray) -> dict:
    """Time series: mean relative error of p and x in the steady parts of the record, before the input
    changes and in its last 20 %, with its standard error from the noise level.  ``significant`` when
    one of them is off by more than 4 standard errors and by more than the noise level itself: the
    model's static characteristic, not its dynamics, is what differs."""
    d = prob.data
    tc = prob.input_change_time()
    t_change = float(d.t[-1]) if tc is None else tc  # no change: the whole record is "before"
    windows = {"before": d.t < t_change, "after": d.t >= t_change + 0.8 * (float(d.t[-1]) - t_change)}
    out = {"significant": False,
           "explanation": "mean (model - measured)/measured in the steady parts of the record: before the input "
                          "changes and in its last 20 %"}
    for name, e, sig in (("p", ep, prob.sigma_p), ("x", ex, prob.sigma_x)):
        for w, sel in windows.items():
            key = f"{name}_{w}_pct"
            ok = sel & np.isfinite(e)
            if np.count_nonzero(ok) < 3:
                out[key] = None
                continue
            m = float(np.mean(e[ok]))
            se = float(np.sqrt(np.mean(sig[ok] ** 2)) / math.sqrt(np.count_nonzero(ok)))
            out[key] = 100 * m
            out[key.replace("_pct", "_se_pct")] = 100 * se
            if abs(m) > 4 * se and abs(m) > float(np.sqrt(np.mean(sig[ok] ** 2))):
                out["significant"] = True
    return out


def identify_dynamics(prob: Problem, cfg0: dict, noise_var: float, starts=None) -> dict:
    """Step response: joint fit of the hydraulic capacity (effective bulk modulus) and the damping.

    Reported whatever the selection says, with approximate standard errors from the Jacobian
    (scaled by the residual when it is above the noise).
    """
    effs = [fx.LIBRARY["entrained_air"], fx.LIBRARY["damping"]]
    near = starts is not None and len(starts) > 1 and np.any(starts[1])
    fit = fit_effects if near else fit_effects_windowed  # from a selected effect's optimum: no continuation
    f = fit(prob, effs, cfg0, starts=starts, max_nfev=30)
    vals = param_values(effs, cfg0, f.u, prob.ctx)
    out = {"fluid.bulk_modulus": vals["fluid.bulk_modulus"], "damping.viscous": vals["damping.viscous"],
           "capacity_m3_per_Pa": cfg0["hydraulics"]["volume"] / vals["fluid.bulk_modulus"],
           "chi2": f.chi2, "norm_rms": norm_rms(f.chi2, f.n_res - 2),
           "within_noise": within_noise(f.chi2, f.n_res - 2, noise_var)}
    # standard errors by finite differences at the optimum
    try:
        lo, hi, sd = bounds(effs, cfg0, prob.ctx)
        J = fd_jacobian(lambda v: prob.residuals(apply_effects(effs, cfg0, v, prob.ctx)), f.u, f.r, hi,
                        rel=0.0, floor=0.5)  # steps of half a prior unit (backwards at a bound)
        cov = np.linalg.pinv(J.T @ J) * max(f.chi2 / max(f.n_res - 2, 1), 1.0)
        su = np.sqrt(np.maximum(np.diag(cov), 0.0))
        sc = np.concatenate([e.scales(cfg0, prob.ctx) for e in effs])
        out["bulk_modulus_rel_se"] = float(sc[0] * su[0])  # log parameter: relative error
        out["damping_se"] = float(sc[1] * su[1])
    except (ValveLutError, np.linalg.LinAlgError):
        pass
    return out
