"""Scores and tests: AICc / BIC, leave-one-out, error summaries, "within the noise"."""
from __future__ import annotations

import math

import numpy as np

from .fit import fit_effects
from .problem import Problem
from .thresholds import NOISE_MIN, P_UNEXPLAINED


def aicc(chi2: float, k: int, n: int) -> float:
    d = n - k - 1
    return chi2 + 2 * k + (2 * k * (k + 1) / d if d > 0 else math.inf)


def bic(chi2: float, k: int, n: int) -> float:
    return chi2 + k * math.log(max(n, 1))


def leave_one_out(prob: Problem, effects: list, cfg_base: dict, u_full: np.ndarray) -> dict:
    """Refit without each point in turn and predict it: normalised and percent LOO errors."""
    n = prob.data.n
    chi2 = 0.0
    ep, ex, us = np.empty(n), np.empty(n), []
    for i in range(n):
        keep = np.array([j for j in range(n) if j != i])
        if effects:
            f = fit_effects(prob, effects, cfg_base, idx=keep, starts=[u_full], max_nfev=20)
            cfg, u = f.cfg, f.u
        else:
            cfg, u = cfg_base, np.zeros(0)
        us.append(u)
        r = prob.residuals(cfg, [i])
        chi2 += float(r @ r)
        p, x = prob.predict(cfg, [i])
        e1, e2 = prob.rel_errors(p, x, [i])
        ep[i], ex[i] = e1[0], e2[0]
    return {"chi2": chi2, "ep": ep, "ex": ex, "u": us}


def error_summary(ep, ex) -> dict:
    """RMS and maximum percent errors of p and x (None where the model has no answer at some point)."""
    ep = 100 * np.abs(np.asarray(ep, float))
    ex = 100 * np.abs(np.asarray(ex, float))

    def rms(a):  # None when the model has no answer at some point (e.g. no stroke passes the flow)
        return float(np.sqrt(np.mean(a ** 2))) if len(a) and np.all(np.isfinite(a)) else None

    def mx(a):
        return float(np.max(a)) if len(a) and np.all(np.isfinite(a)) else None

    return {"p_rms_pct": rms(ep), "p_max_pct": mx(ep), "x_rms_pct": rms(ex), "x_max_pct": mx(ex)}


def chi2_sf(chi2: float, dof: int) -> float:
    from scipy.stats import chi2 as c2

    return float(c2.sf(chi2, max(dof, 1)))


def norm_rms(chi2: float, dof: int) -> float:
    return math.sqrt(chi2 / max(dof, 1))


def explained(chi2: float, k: int, n_res: int, excess: float) -> float:
    """Share of the residual ``excess`` above the noise that a fit of chi^2 ``chi2`` with ``k``
    parameters removes."""
    return 1.0 - (chi2 - (n_res - k)) / excess if excess > 0 else 0.0


def within_noise(chi2: float, dof: int, noise_var: float = 0.0) -> bool:
    """False when the residual is significantly above the noise.

    Significant: chi^2 tail probability < P_UNEXPLAINED, normalised RMS > NOISE_MIN, and chi^2/dof - 1
    more than 3 standard deviations of chi^2/dof, counting the uncertainty of the noise level
    itself (relative variance of sigma^2, ``noise_var``).
    """
    if dof <= 0:
        return True
    ratio = chi2 / dof
    sd = math.sqrt(2.0 / dof + noise_var)
    return not (chi2_sf(chi2, dof) < P_UNEXPLAINED and math.sqrt(ratio) > NOISE_MIN and ratio - 1.0 > 3.0 * sd)
