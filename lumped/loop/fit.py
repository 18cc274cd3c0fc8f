"""Fitting effects to the data: least squares with the full model, the one finite-difference
Jacobian, first-order signatures and parameter intervals."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from valvelut import config as vconfig
from valvelut.errors import ValveLutError

from ..timeseries import input_jumps
from .problem import Problem


@dataclass
class Fit:
    effects: list
    u: np.ndarray
    cfg: dict
    chi2: float
    r: np.ndarray
    n_res: int
    success: bool = True
    message: str = ""
    nfev: int = 0
    phases: dict | None = None  # time series: the logged steps' phases fitted with the effects

    @property
    def k(self) -> int:
        return len(self.u)

    def values(self, prob: Problem, cfg_base: dict) -> dict:
        return param_values(self.effects, cfg_base, self.u, prob.ctx)


def param_values(effects, cfg_base, u, ctx) -> dict:
    """{config key: value} of the effects' parameters at the scaled parameters ``u``."""
    vals, k = {}, 0
    for e in effects:
        n = len(e.params)
        vals.update(e.values(cfg_base, u[k:k + n], ctx))
        k += n
    return vals


def apply_effects(effects, cfg_base, u, ctx) -> dict:
    vals = param_values(effects, cfg_base, np.asarray(u, float), ctx)
    if not vals:
        return cfg_base
    if "friction.static" in vals and "friction.dynamic" not in vals:
        vals["friction.dynamic"] = min(vals["friction.static"], cfg_base["friction"]["dynamic"])
    return vconfig.apply_overrides(cfg_base, vals, "effect " + "+".join(e.name for e in effects))


def bounds(effects, cfg_base, ctx):
    """(lower, upper, prior standard deviation) of the effects' scaled parameters."""
    lo, hi, sd = [], [], []
    for e in effects:
        a, b = e.bounds_u(cfg_base, ctx)
        lo += list(a)
        hi += list(b)
        sd += list(e.prior_sd())
    return np.array(lo), np.array(hi), np.array(sd)


def fd_jacobian(res, u: np.ndarray, r: np.ndarray, hi: np.ndarray, rel: float = 0.002,
                floor: float = 0.05) -> np.ndarray:
    """Forward-difference Jacobian of the residual function ``res`` at ``u`` (residual ``r``) in the
    scaled parameters: step ``rel`` (0.2 %) of the value, at least ``floor`` (0.05), taken
    backwards at an upper bound."""
    cols = []
    for j in range(len(u)):
        h = max(rel * abs(u[j]), floor)
        if u[j] + h > hi[j]:
            h = -h
        uj = u.copy()
        uj[j] += h
        cols.append((res(uj) - r) / h)
    return np.array(cols).T


def residual_function(prob: Problem, effects: list, cfg_base: dict, idx, cache: dict, nfev: list):
    """The data residuals as a function of the scaled parameters, memoised in ``cache`` (a model that
    refuses gives a large residual); ``nfev[0]`` counts the model evaluations."""
    def data_res(u):
        key = tuple(np.round(u, 12))
        if key not in cache:
            nfev[0] += 1
            try:
                cfg = apply_effects(effects, cfg_base, u, prob.ctx)
                cache[key] = prob.residuals(cfg, idx)
            except ValveLutError:
                n = (prob.data.n if idx is None else len(idx)) * len(prob.fit_outputs)
                cache[key] = np.full(n, 1e3)
        return cache[key]

    return data_res


def projected_step(J, r, u, sd, lo, hi, delta):
    """(new point, its change, the full step's size, gradient, normal matrix) of one regularised
    Gauss-Newton step in the trust region ``delta``, projected on the bounds."""
    k = len(u)
    A = J.T @ J + np.diag(1.0 / sd ** 2)
    g = J.T @ r + u / sd ** 2
    # active set: parameters at a bound with the gradient pushing outwards stay there
    free = ~(((u <= lo + 1e-12) & (g > 0)) | ((u >= hi - 1e-12) & (g < 0)))
    step = np.zeros(k)
    if np.any(free):
        step[free] = -np.linalg.lstsq(A[np.ix_(free, free)], g[free], rcond=None)[0]
    nrm = float(np.max(np.abs(step)))
    if nrm > delta:
        step *= delta / nrm
    un = np.clip(u + step, lo, hi)
    return un, un - u, nrm, g, A


def fit_effects(prob: Problem, effects: list, cfg_base: dict, idx=None, starts=None, max_nfev: int = 25,
                J0=None, known: dict | None = None) -> Fit:
    """Least-squares fit of the effects' scaled parameters with the full model (weak Gaussian prior).

    Levenberg-Marquardt with Broyden updates of the Jacobian (one model evaluation per step; the
    Jacobian is re-evaluated by finite differences when a step fails twice), projected on the
    bounds. ``J0``: a starting Jacobian of the data residuals (e.g. the signature); ``known``:
    already computed residuals {tuple(u): r}.
    """
    lo, hi, sd = bounds(effects, cfg_base, prob.ctx)
    k = len(lo)
    nfev = [0]
    data_res = residual_function(prob, effects, cfg_base, idx, dict(known or {}), nfev)

    def obj(u, r):
        return float(r @ r + np.sum((u / sd) ** 2))

    cands = [np.zeros(k)] if starts is None else [np.clip(np.asarray(s, float), lo, hi) for s in starts]
    u = min(cands, key=lambda c: obj(c, data_res(c)))
    r = data_res(u)
    if k == 0:
        return Fit(effects, u, cfg_base, float(r @ r), r, len(r))
    J = np.asarray(J0, float) if J0 is not None and np.shape(J0) == (len(r), k) else fd_jacobian(data_res, u, r, hi)
    F = obj(u, r)
    delta = max(10.0, 2.0 * float(np.max(np.abs(u))))  # trust radius in u
    fails = 0
    fresh = J0 is None
    msg = "max evaluations"
    while nfev[0] < max_nfev:
        un, du, nrm, g, A = projected_step(J, r, u, sd, lo, hi, delta)
        if np.max(np.abs(du)) < 1e-5:
            if not fresh:  # the secant Jacobian may be stale: one finite-difference refresh
                J, fresh = fd_jacobian(data_res, u, r, hi), True
                continue
            msg = "converged (step)" if nrm < 1e-5 else "converged (trust region collapsed)"
            break
        rn = data_res(un)
        Fn = obj(un, rn)
        if Fn < F:
            pred = -(2 * g @ du + du @ A @ du)
            ratio = (F - Fn) / pred if pred > 0 else 0.0
            J = J + np.outer(rn - r - J @ du, du) / float(du @ du)  # Broyden update on accepted steps
            fresh = False
            rel = (F - Fn) / max(F, 1e-300)
            u, r, F = un, rn, Fn
            fails = 0
            if ratio > 0.5:
                delta = max(delta, 2.0 * float(np.max(np.abs(du))))
            if rel < 1e-7:
                msg = "converged (objective)"
                break
        else:
            delta = float(np.max(np.abs(du))) / 4.0
            fails += 1
            if fails >= 2 and not fresh:
                J, fresh = fd_jacobian(data_res, u, r, hi), True
            if fails > 10:
                msg = "converged (no further decrease)"
                break
    cfg = apply_effects(effects, cfg_base, u, prob.ctx)
    return Fit(effects, u, cfg, float(r @ r), r, len(r), True, msg, nfev[0])


def fit_effects_windowed(prob: Problem, effects: list, cfg_base: dict, starts=None, **kw) -> Fit:
    """Time series: fit on growing windows (:meth:`Problem.time_windows`), each from the previous
    optimum; other modes: :func:`fit_effects`."""
    if prob.mode != "time":
        return fit_effects(prob, effects, cfg_base, starts=starts, **kw)
    wins = prob.time_windows()
    known = kw.pop("known", None)
    J0 = kw.pop("J0", None)
    for w in wins[:-1]:
        f = fit_effects(prob, effects, cfg_base, idx=w, starts=starts, **kw)
        starts = [f.u]
    f = fit_effects(prob, effects, cfg_base, starts=starts, known=known, J0=J0 if len(wins) == 1 else None, **kw)
    return fit_with_phases(prob, effects, cfg_base, f)


JOINT_MAX_NFEV = 40  # evaluations of the joint refit of the effects with the logged steps' phases


def fit_with_phases(prob: Problem, effects: list, cfg_base: dict, f: Fit) -> Fit:
    """A time series with logged flow steps: the effects refitted jointly with the steps' phases (bounded
    least squares from the fit ``f`` and the current phases; ``valvelut.lumped.loop.timing``), the phases
    recorded for the fitted model (:meth:`Problem.remember_phases`); ``f`` itself without steps."""
    from scipy.optimize import least_squares  # heavy: only for time series with steps

    jumps = input_jumps(prob.data) if prob.mode == "time" else []
    if not jumps or not effects:
        return f
    lo, hi, sd = bounds(effects, cfg_base, prob.ctx)
    k = len(f.u)
    saved = dict(prob.input_phases)
    n_res = prob.data.n * len(prob.fit_outputs)

    def res(z):
        prob.input_phases = {**saved, **{j: float(v) for j, v in zip(jumps, z[k:])}}
        try:
            r = prob.residuals(apply_effects(effects, cfg_base, z[:k], prob.ctx))
        except ValveLutError:
            r = np.full(n_res, 1e3)
        return np.concatenate([r, z[:k] / sd])  # the effects' prior, as in fit_effects

    zlo, zhi = np.concatenate([lo, np.zeros(len(jumps))]), np.concatenate([hi, np.ones(len(jumps))])
    z0 = np.clip(np.concatenate([f.u, [saved.get(j, 0.5) for j in jumps]]), zlo, zhi)
    try:
        sol = least_squares(res, z0, bounds=(zlo, zhi), diff_step=1e-2, max_nfev=JOINT_MAX_NFEV)
        z = sol.x if float(sol.fun @ sol.fun) <= float(res(z0) @ res(z0)) else z0
        nfev = int(sol.nfev)
    finally:
        prob.input_phases = saved
    phases = {j: float(v) for j, v in zip(jumps, z[k:])}
    cfg = apply_effects(effects, cfg_base, z[:k], prob.ctx)
    prob.input_phases = {**saved, **phases}
    try:
        r = prob.residuals(cfg)
    finally:
        prob.input_phases = saved
    prob.remember_phases(cfg, phases, float(r @ r))
    r = prob.residuals(cfg)  # with the phases the model now has (the better of two fits that end at it)
    return Fit(effects, z[:k].copy(), cfg, float(r @ r), r, len(r), f.success, f.message + "; refitted with the step phases",
               f.nfev + nfev, phases)


def signature(prob: Problem, effect, cfg_base: dict, r0: np.ndarray, idx=None) -> dict:
    """First-order residual signature of an effect (finite difference of the full model) vs r0
    (the residual at the points ``idx``, default all)."""
    lo, hi, _ = bounds([effect], cfg_base, prob.ctx)
    u = np.zeros(len(lo))
    known = {}

    def res(uj):
        try:
            rj = prob.residuals(apply_effects([effect], cfg_base, uj, prob.ctx), idx)
        except ValveLutError:
            rj = r0
        if idx is None:
            known[tuple(np.round(uj, 12))] = rj
        return rj

    J = fd_jacobian(res, u, r0, hi, rel=0.0, floor=3.0)  # a step of 3 prior units (backwards at a bound)
    if not np.any(J):
        return {"match": 0.0, "u_linear": np.zeros(len(lo)), "J": J, "known": known}
    ulin, *_ = np.linalg.lstsq(J, -r0, rcond=None)
    ulin = np.clip(ulin, lo, hi)
    pred = J @ ulin
    rr = float(r0 @ r0)
    match = 1.0 - float((r0 + pred) @ (r0 + pred)) / rr if rr > 0 else 0.0
    return {"match": max(match, 0.0), "u_linear": ulin, "J": J, "known": known}


def param_intervals(prob: Problem, fit: Fit, cfg_base: dict) -> dict:
    """Standard uncertainty and 95 % interval of each fitted parameter (SI, its config key).

    Linearised at the optimum: the Jacobian of the normalised residuals by finite differences of the
    full model, the same weak prior as the fit, covariance (J'J + P)^-1 scaled by the reduced
    chi-square where the residual is above the noise (so a poor fit widens the interval). The
    interval is mapped through each parameter's transform (log for viscosity and bulk modulus, so
    it is asymmetric there) and clipped to its bounds."""
    k = fit.k
    if k == 0:
        return {}
    lo, hi, sd = bounds(fit.effects, cfg_base, prob.ctx)
    u = np.asarray(fit.u, float)
    r = fit.r
    try:
        J = fd_jacobian(lambda v: prob.residuals(apply_effects(fit.effects, cfg_base, v, prob.ctx)), u, r, hi)
    except ValveLutError:
        return {}
    A = J.T @ J + np.diag(1.0 / sd ** 2)
    try:
        cov = np.linalg.inv(A)
    except np.linalg.LinAlgError:
        return {}
    dof = max(fit.n_res - k, 1)
    scale = max(1.0, fit.chi2 / dof)
    su = np.sqrt(np.maximum(np.diag(cov) * scale, 0.0))
    out = {}
    names = []
    for e in fit.effects:
        names += [p.key for p in e.params]
    v0 = param_values(fit.effects, cfg_base, u, prob.ctx)
    for j, key in enumerate(names):
        ends = []
        open_sides = []
        for z in (-1.0, 1.0, -1.96, 1.96):
            uj = u.copy()
            uj[j] = float(np.clip(u[j] + z * su[j], lo[j], hi[j]))
            ends.append(param_values(fit.effects, cfg_base, uj, prob.ctx)[key])
            if abs(z) > 1.5 and flat_outside_table(prob, fit, cfg_base, uj, j, z * su[j], J[:, j], lo, hi):
                open_sides.append("upper" if ends[-1] > v0[key] else "lower")
        out[key] = {"value": float(v0[key]), "sd": float(abs(ends[1] - ends[0]) / 2.0),
                    "ci95": [float(min(ends[2], ends[3])), float(max(ends[2], ends[3]))],
                    "scaled_by_reduced_chi2": float(scale)}
        if open_sides:
            # at that end of the interval the model queries the CFD table outside its range (clamped to
            # its edge): there the model stops responding to the parameter, the data cannot bound it
            # on that side, and the linearised interval is not to be trusted beyond the fitted value
            out[key]["open"] = sorted(set(open_sides))
    return out


def clamped_at(prob: Problem, cfg: dict) -> tuple[int, np.ndarray | None]:
    """(number of LUT queries clamped to the table's edge, residual vector) of one evaluation of the
    model at the data for ``cfg`` (fresh, not from the prediction cache, so that its clamps count);
    (a large count, None) when the model refuses."""
    idx = np.arange(prob.data.n)
    before = int(getattr(prob.model, "clamped", 0))
    try:
        p, x = prob.evaluate(cfg, idx, "x" in prob.fit_outputs)
    except ValveLutError:
        return 1 << 30, None
    return int(getattr(prob.model, "clamped", 0)) - before, prob.normalised(p, x, idx)


def flat_outside_table(prob: Problem, fit: Fit, cfg_base: dict, u_end: np.ndarray, j: int, step: float,
                        jac_j: np.ndarray, lo, hi) -> bool:
    """True when, at the end ``u_end`` of parameter j's interval, the model has left the CFD table
    (some query clamped to its edge) *and* stops responding there: one more half step outwards
    (inwards at the parameter's bound) changes the residuals by at most a quarter of what the
    Jacobian at the optimum predicts.  A transient that touches the table's edge for a few samples
    at every parameter value still responds, and is not flagged."""
    n_clamped, r_end = clamped_at(prob, apply_effects(fit.effects, cfg_base, u_end, prob.ctx))
    if n_clamped == 0:
        return False
    if r_end is None:
        return True
    u_far = u_end.copy()
    u_far[j] = float(np.clip(u_end[j] + 0.5 * step, lo[j], hi[j]))
    if abs(u_far[j] - u_end[j]) <= 0:  # the end is at the parameter's bound: look at the half step inwards
        u_far[j] = u_end[j] - 0.5 * step
    d = abs(u_far[j] - u_end[j])
    if d <= 0:
        return False
    try:
        r_far = prob.residuals(apply_effects(fit.effects, cfg_base, u_far, prob.ctx))
    except ValveLutError:
        return True
    expected = float(np.linalg.norm(jac_j)) * d
    return float(np.linalg.norm(r_far - r_end)) <= 0.25 * expected + 1e-9 * (1.0 + float(np.linalg.norm(r_end)))
