"""The closed loop: measured data -> residual -> effect the model lacks -> refit -> report.

``valvelut loop --measured FILE [--valve FILE] [--lut FILE [--fill nearest] | --model analytic]
[--report FILE] [--plots DIR] [--summary FILE] [--write-valve FILE] [--mode auto|spring|held-stroke|time]
[--effects a,b] [--max-effects 2] [--accuracy 0.002] [--model-uncertainty auto|off] [--set KEY=VALUE ...]``
and ``valvelut synth`` (synthetic data); see docs/closed_loop.md.

Every prediction is made by the lumped model (``valvelut.lumped.steady.characteristic`` /
``orifice_pressure``, ``valvelut.lumped.dynamics.simulate``); the loop has no force balance or orifice law
of its own: an effect is a change of declared config parameters (:mod:`valvelut.lumped.effects`).

1. **Mode**: ``spring`` (the poppet floats on its spring: p and x from the measured Q),
   ``held-stroke`` (the stroke is imposed, seed (a)'s spacer bench: p from the measured Q and x
   through the orifice relation, no spring; the model's stroke for the measured Q and p by inverting
   the same relation), ``time`` (a time series; the measured Q(t) is the input). ``auto``: ``time``
   with a ``t_s`` column, else ``held-stroke`` when the fluid force implied by the measured (x, p)
   changes far more than the spring force could (:func:`detect_mode`).
2. **Baseline**: the declared model at the measured conditions; percent errors
   100 |model - measured| / measured per point, RMS and max.
3. **Noise** (:func:`estimate_noise`): instrument accuracy (0.2 % of reading, seed b) propagated
   through the model's sensitivities, pooled, with >= 12 points per branch, with the scatter of the
   residual about a smooth curve (difference-based estimator; weights by the two estimates' relative
   variances); plus the LUT's own Cd uncertainty.
4. **Diagnosis**: every identifiable candidate is fitted with the full model (:func:`fit_effects`:
   trust-region Gauss-Newton with Broyden updates in scaled parameters, weak prior), scored by AICc,
   or by the leave-one-out chi^2 for <= 12 points; its first-order signature match says which
   residual pattern pointed to it.
5. **Decision**: the best candidate is selected when it gains >= ``SELECT_MARGIN`` over the
   declared model and either fits to the noise or removes >= ``EXPLAINED_MIN`` of the residual above
   it; further effects are added greedily by the same test (``--max-effects``); when no single
   candidate explains the residual, every pair is fitted jointly and one that reaches the noise and
   beats the best single candidate by the margin is selected. ``selected: null`` when nothing earns
   its parameter (then, with a CFD table, what the data select against the instruments alone is
   reported, not adopted); ``unexplained: true`` when the residual left is significantly above the
   noise (:func:`_within_noise`).
6. **Refit and report**: final errors, leave-one-out errors (small data sets), per-point table,
   plots, Markdown summary, and the fitted valve file, which ``valvelut simulate`` reads.
"""
from __future__ import annotations

import copy
import json
import math
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from valvelut import config as vconfig
from valvelut import paths
from valvelut.errors import ValveLutError
from valvelut.valve import Valve

from . import effects as fx
from .measured import BAR, LPM, MM, Measured, atomic_write_text, read_csv

DEFAULT_ACCURACY = 0.002  # relative standard uncertainty of each reading (seed b: 0.2 %)
SELECT_MARGIN = 10.0  # score units (chi^2) a candidate must gain over the declared model
EXPLAINED_MIN = 0.97  # share of the excess residual (above noise) a winner that leaves more than noise must remove
NOISE_MIN = 1.2  # "well above the noise": normalised RMS above this, chi^2 tail probability below
P_UNEXPLAINED = 1e-3  # this, and chi^2/dof - 1 above 3 standard deviations (incl. the noise estimate's)
INSTRUMENT_VAR = 0.25  # relative variance of sigma^2 when the noise level is the nominal instrument accuracy
LOO_MAX = 12  # data sets up to this many points are scored by leave-one-out
DATA_NOISE_MIN = 12  # points per branch needed to estimate the noise from the data
AMBIGUOUS = 2.0  # score difference below which two candidates are called indistinguishable
TS_FLOOR = 0.05  # time series: percent errors refer to max(|measured|, 5 % of the series maximum)


# ----------------------------------------------------------------------------------- mode

def detect_mode(data: Measured, cfg: dict, model) -> tuple[str, str]:
    """(mode, reason): ``time`` / ``held-stroke`` / ``spring`` (see module doc)."""
    from . import steady
    from .forces import adapt

    if data.is_time_series:
        return "time", "the file has a t_s column (time series)"
    if not data.has_x:
        return "spring", ("the file has no stroke column (x_mm): a pressure-flow characteristic of the valve on its "
                          "spring, fitted on p alone")
    m = adapt(model, cfg)
    xt = np.maximum(data.x - cfg["sensor"]["stroke_offset"], 0.0)
    dp = np.maximum(data.p - steady.outlet_pressure(cfg, data.q), 1.0)
    f = np.asarray(m.force(xt, dp, "quiet"), float)
    k = cfg["spring"]["stiffness"]
    fs = cfg["spring"]["preload"] + k * xt
    spreads = []
    for b in ("up", "down"):
        sel = data.directions() == b
        if np.count_nonzero(sel) >= 2:
            spreads.append((float(np.ptp(f[sel])), float(k * np.ptp(xt[sel]))))
    if not spreads:
        return "spring", "a single point: assumed to float on the spring"
    df = max(s[0] for s in spreads)
    ds = max(s[1] for s in spreads)
    tol = 3.0 * ds + 0.05 * float(np.mean(fs))
    if df > tol:
        return "held-stroke", (f"the fluid force implied by the measured strokes and pressures changes by {df:.1f} N "
                               f"over the data, the spring force only by {ds:.1f} N (k = {k:g} N/m): no spring "
                               f"equilibrium, the stroke was held (orifice mode: p from Q and x, no spring)")
    return "spring", (f"the fluid force implied by the data changes by {df:.1f} N, the spring force by {ds:.1f} N: "
                      f"consistent with a spring equilibrium")


# ----------------------------------------------------------------------------------- problem

@dataclass
class Problem:
    """Measured data + model + mode: predictions and normalised residuals for any config."""

    data: Measured
    model: object
    mode: str
    cfg0: dict
    accuracy: float = DEFAULT_ACCURACY
    sigma_p: np.ndarray | None = None  # relative standard deviation of each p residual
    sigma_x: np.ndarray | None = None
    ctx: dict = field(default_factory=dict)
    evals: int = 0
    fit_outputs: tuple = ("p", "x")
    time_opts: dict = field(default_factory=dict)
    model_uncertainty: bool = True

    def __post_init__(self):
        self._memo = {}
        self.ctx = fx.scale_context(self.data.q, self.data.p, self.data.x)
        if self.mode == "held-stroke" or not self.data.has_x:
            self.fit_outputs = ("p",)
        n = self.data.n
        if self.sigma_p is None:
            self.sigma_p = np.full(n, self.accuracy)
        if self.sigma_x is None:
            self.sigma_x = np.full(n, self.accuracy)
        d = self.data.directions()
        self.branches = [(b, np.flatnonzero(d == b)) for b in ("up", "down") if np.any(d == b)]

    # ---- predictions
    def predict(self, cfg: dict, idx=None, want_x: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """Model p [Pa] and reported stroke x [m] at the measured points ``idx`` (default all)."""
        from . import steady

        idx = np.arange(self.data.n) if idx is None else np.asarray(idx)
        key = (json.dumps(cfg, sort_keys=True), tuple(idx.tolist()), bool(want_x))
        hit = self._memo.get(key)
        if hit is None and not want_x:
            hit = self._memo.get((key[0], key[1], True))
        if hit is not None:
            return hit[0].copy(), hit[1].copy()
        out = self._predict(cfg, idx, want_x)
        if len(self._memo) > 64:
            self._memo.pop(next(iter(self._memo)))
        self._memo[key] = out
        return out[0].copy(), out[1].copy()

    def _predict(self, cfg, idx, want_x):
        from . import steady

        self.evals += 1
        q = self.data.q[idx]
        if self.mode == "time":
            return self._predict_time(cfg, idx)
        if self.mode == "held-stroke":
            off = cfg["sensor"]["stroke_offset"]
            xt = np.maximum(self.data.x[idx] - off, 0.0)
            p = np.atleast_1d(steady.orifice_pressure(cfg, self.model, q, xt))
            x = self._invert_stroke(cfg, q, self.data.p[idx], xt) + off if want_x else np.full(len(idx), np.nan)
            return p, x
        p = np.empty(len(idx))
        x = np.empty(len(idx))
        d = self.data.directions()[idx]
        for b in ("up", "down"):
            sel = np.flatnonzero(d == b)
            if len(sel):
                ch = steady.characteristic(cfg, self.model, q[sel], direction=b)
                p[sel] = ch.p
                x[sel] = ch.x_sensor
        return p, x

    def _invert_stroke(self, cfg, q, p_meas, x0) -> np.ndarray:
        """True stroke at which the held-stroke model passes q at the measured p (secant in 1/sqrt(dp))."""
        from . import steady

        pout = np.asarray(steady.outlet_pressure(cfg, q), float)
        impossible = p_meas - pout <= 1e-3 * p_meas  # the outlet alone is above the measured inlet pressure
        dpm = np.maximum(p_meas - pout, 1.0)
        x = np.maximum(np.asarray(x0, float), 1e-7)
        pa = np.atleast_1d(steady.orifice_pressure(cfg, self.model, q, x))
        # orifice law dp ~ 1/x^2 gives the first step; then secant steps on g(x) = dp(x)^-1/2 - dpm^-1/2
        xb = np.maximum(x * np.sqrt(np.maximum(pa - pout, 1.0) / dpm), 1e-7)
        ga = 1 / np.sqrt(np.maximum(pa - pout, 1.0)) - 1 / np.sqrt(dpm)
        for _ in range(12):
            pb = np.atleast_1d(steady.orifice_pressure(cfg, self.model, q, xb))
            gb = 1 / np.sqrt(np.maximum(pb - pout, 1.0)) - 1 / np.sqrt(dpm)
            if np.all(np.abs(pb - p_meas) <= 1e-9 * p_meas):
                break
            den = gb - ga
            step = np.where(np.abs(den) > 0, gb * (xb - x) / np.where(den == 0, 1.0, den), 0.0)
            xn = np.maximum(xb - step, 0.5 * xb)
            x, ga, xb = xb, gb, xn
        return np.where(impossible, np.inf, xb)

    def _predict_time(self, cfg, idx):
        last = int(np.max(idx))
        data = self.data if last >= self.data.n - 1 else self.data.subset(np.arange(last + 1))
        if last < 2:
            data = self.data.subset(np.arange(min(3, self.data.n)))
        p, x = simulate_time(cfg, self.model, data, **self.time_opts)
        return p[idx], x[idx]

    def input_change_time(self) -> float | None:
        """Time [s] at which the inlet flow history first leaves its initial value (the knot before the
        first change), or None when it never changes."""
        qin, _ = flow_input(self.data)
        vk = qin.values
        moved = np.flatnonzero(np.abs(vk - vk[0]) > 1e-3 * max(float(np.max(np.abs(vk))), 1e-12))
        return float(qin.times[max(int(moved[0]) - 1, 0)]) if len(moved) else None

    def time_windows(self) -> list:
        """Growing windows of a time series (10 %, 30 %, 100 % of the record after the input first
        changes): transients are fitted on the early response first, where the model depends
        smoothly on the capacity and damping, before the phase of later oscillations counts."""
        t = self.data.t
        tc = self.input_change_time()
        t_change = float(t[0]) if tc is None else tc
        out = []
        for f in (0.1, 0.3):
            t_w = t_change + f * (float(t[-1]) - t_change)
            idx = np.flatnonzero(t <= t_w)
            if 10 <= len(idx) < self.data.n and (not out or len(idx) > len(out[-1])):
                out.append(idx)
        out.append(np.arange(self.data.n))
        return out

    # ---- residuals
    def rel_errors(self, p, x, idx=None):
        """Signed relative errors (model - measured)/measured of p and x (time series: floored)."""
        idx = np.arange(self.data.n) if idx is None else np.asarray(idx)
        pm, xm = self.data.p[idx], self.data.x[idx]
        if self.mode == "time":
            pm_d = np.maximum(np.abs(pm), TS_FLOOR * np.max(np.abs(self.data.p)))
            xm_d = np.maximum(np.abs(xm), TS_FLOOR * np.max(np.abs(self.data.x)))
        else:
            pm_d, xm_d = pm, xm
        return (p - pm) / pm_d, (x - xm) / xm_d

    def residuals(self, cfg, idx=None) -> np.ndarray:
        """Normalised residual vector (relative error / noise) of the fitted outputs."""
        idx = np.arange(self.data.n) if idx is None else np.asarray(idx)
        return self.normalised(*self.predict(cfg, idx, want_x="x" in self.fit_outputs), idx)

    def normalised(self, p, x, idx) -> np.ndarray:
        """The residual vector of :meth:`residuals` for predictions ``p``, ``x`` at the points ``idx``."""
        ep, ex = self.rel_errors(p, x, idx)
        parts = [ep / self.sigma_p[idx]]
        if "x" in self.fit_outputs:
            parts.append(ex / self.sigma_x[idx])
        r = np.concatenate(parts)
        return np.where(np.isfinite(r), r, 1e3)

    def point_residuals(self, r: np.ndarray, n_idx: int) -> np.ndarray:
        """Per-point sum of squares of a residual vector laid out as in :meth:`residuals`."""
        k = len(self.fit_outputs)
        return (r.reshape(k, n_idx) ** 2).sum(axis=0)


# ----------------------------------------------------------------------------------- time series

def step_input(q0_lpm: float = 20.0, q1_lpm: float = 40.0, t_step: float = 0.002, t_end: float = 0.010,
               n: int = 401):
    """Sample times [s] and inlet flow [m3/s] of a flow step (for synthetic step responses)."""
    t = np.linspace(0.0, t_end, n)
    q = np.where(t < t_step, q0_lpm, q1_lpm) * LPM
    return t, q


def _simplify(t: np.ndarray, y: np.ndarray, tol: float) -> np.ndarray:
    """Indices of a Ramer-Douglas-Peucker simplification of the polyline (t, y) within tol in y."""
    keep = np.zeros(len(t), bool)
    keep[0] = keep[-1] = True
    stack = [(0, len(t) - 1)]
    while stack:
        a, b = stack.pop()
        if b - a < 2:
            continue
        tt, yy = t[a + 1:b], y[a + 1:b]
        line = y[a] + (y[b] - y[a]) * (tt - t[a]) / (t[b] - t[a]) if t[b] > t[a] else np.full(len(tt), y[a])
        d = np.abs(yy - line)
        i = int(np.argmax(d))
        if d[i] > tol:
            k = a + 1 + i
            keep[k] = True
            stack += [(a, k), (k, b)]
    return np.flatnonzero(keep)


def flow_input(data: Measured):
    """The measured inlet flow history as the simulator's input: a piecewise-linear signal through
    the readings, simplified within 6 noise standard deviations (knot values refitted by least squares) (so the noise of the flow meter does
    not become a thousand input breakpoints)."""
    from .inputs import PiecewiseLinear

    q = data.q
    if len(q) > 2:
        noise = 1.4826 * float(np.median(np.abs(np.diff(q) - np.median(np.diff(q))))) / math.sqrt(2.0)
    else:
        noise = 0.0
    tol = max(6.0 * noise, 1e-3 * float(np.max(np.abs(q))) if len(q) else 0.0)
    idx = _simplify(data.t, q, tol)
    tk = data.t[idx]
    # values at the knots by least squares over all readings (averages the flow meter's noise)
    basis = np.empty((len(q), len(tk)))
    for j in range(len(tk)):
        e = np.zeros(len(tk))
        e[j] = 1.0
        basis[:, j] = np.interp(data.t, tk, e)
    vals = np.linalg.lstsq(basis, q, rcond=None)[0]
    return PiecewiseLinear(tk, np.maximum(vals, 0.0)), len(idx)


def simulate_time(cfg: dict, model, data: Measured, **opts):
    """Model p(t) [Pa] and reported x(t) [m] at the measured times for the measured inlet flow history.

    Runs the hybrid transient simulator (``valvelut.lumped.dynamics.simulate``) from the steady state at the
    first flow reading, with uniform output at the smallest sampling interval, interpolated onto the
    measured times.
    """
    from . import dynamics

    if not hasattr(dynamics, "simulate"):
        raise ValveLutError("time series: the transient simulator (valvelut.lumped.dynamics.simulate) is not available")
    t = data.t
    if len(t) < 3:
        raise ValveLutError(f"{data.source}: a time series needs at least 3 samples")
    qin, _ = flow_input(data)
    dt = float(np.min(np.diff(t)))
    # output from the solver's dense solution at the sampling interval: the reference valve rings at
    # ~7 kHz after a flow step, and straight lines between the solver's own steps were off by up to
    # 0.24 % (2e-5 with the dense output, against DOP853 at rtol 1e-10)
    kw = {"method": "LSODA", "rtol": 1e-5, "max_step": 10.0 * dt, "dt_out": dt}
    kw.update(opts)
    tr = dynamics.simulate(cfg, model, float(t[-1]), q_in=qin, t0=float(t[0]), **kw)
    p = np.interp(t, tr.t, tr.p)
    x = np.interp(t, tr.t, tr.x_sensor)
    return p, x


# ----------------------------------------------------------------------------------- noise

def _diff_noise(y: np.ndarray, s: np.ndarray) -> tuple[float, int]:
    """Difference-based noise estimate of y sampled at s (Gasser, Sroka, Jennen-Steinmetz 1986).

    Pseudo-residuals e_i = a y_{i-1} + b y_{i+1} - y_i (a, b the linear-interpolation weights),
    normalised by sqrt(a^2 + b^2 + 1), remove any smooth trend; their mean square, after dropping
    outliers beyond 4 robust (MAD) standard deviations (kinks, steps), estimates sigma^2.
    Returns (sigma, number of pseudo-residuals used).
    """
    if len(y) < 3:
        return math.nan, 0
    e = []
    for i in range(1, len(y) - 1):
        h = s[i + 1] - s[i - 1]
        a = (s[i + 1] - s[i]) / h if h > 0 else 0.5
        b = 1.0 - a
        e.append((a * y[i - 1] + b * y[i + 1] - y[i]) / math.sqrt(a * a + b * b + 1.0))
    e = np.asarray(e)
    mad = 1.4826 * float(np.median(np.abs(e - np.median(e))))
    keep = np.abs(e) <= 4.0 * mad if mad > 0 else np.ones(len(e), bool)
    if np.count_nonzero(keep) < 2:
        return mad, len(e)
    return float(np.sqrt(np.mean(e[keep] ** 2))), int(np.count_nonzero(keep))


def estimate_noise(prob: Problem, cfg: dict, p0: np.ndarray, x0: np.ndarray) -> dict:
    """Noise level of the p and x residuals (relative), from the instruments and from the data."""
    from . import steady

    a = prob.accuracy
    data = prob.data
    h = 1e-3
    # sensitivities of the model outputs to the measured inputs (instrument noise propagation)
    if prob.mode == "held-stroke":
        off = cfg["sensor"]["stroke_offset"]
        xt = np.maximum(data.x - off, 1e-9)
        pq = np.atleast_1d(steady.orifice_pressure(cfg, prob.model, data.q * (1 + h), xt))
        px = np.atleast_1d(steady.orifice_pressure(cfg, prob.model, data.q, xt * (1 + h)))
        s_pq = (pq / p0 - 1) / h
        s_px = (px / p0 - 1) / h * (data.x / xt)
        sig_p = a * np.sqrt(1 + s_pq ** 2 + s_px ** 2)
        # inverted stroke: x depends on q and p through the same relation: dlnx = -(s_pq dlnq + dlnp)/s_px
        sig_x = a * np.sqrt(1 + (1 + s_pq ** 2) / np.maximum(s_px ** 2, 1e-6))
        sens = {"dlnp_dlnq": s_pq, "dlnp_dlnx": s_px}
    elif prob.mode == "spring":
        pq, xq = Problem(data=_scaled_q(data, 1 + h), model=prob.model, mode="spring", cfg0=cfg).predict(cfg)
        s_pq = (pq / p0 - 1) / h
        s_xq = (xq / x0 - 1) / h
        sig_p = a * np.sqrt(1 + s_pq ** 2)
        sig_x = a * np.sqrt(1 + s_xq ** 2)
        sens = {"dlnp_dlnq": s_pq, "dlnx_dlnq": s_xq}
    else:  # time series: the reading accuracy of the outputs, plus the flow history's own error
        # propagated through the dynamics: the input is rebuilt from the flow readings (knot values
        # averaged over the readings of each segment, relative error ~ a / sqrt(readings per knot));
        # where the response is fast (a step's first pressure swings, an impact) a tiny input error
        # moves p and x by much more than their reading accuracy
        _, n_knots = flow_input(data)
        h_in = a / math.sqrt(max(data.n / max(n_knots, 1), 1.0))
        pq, xq = simulate_time(cfg, prob.model, _scaled_q(data, 1 + h))
        s_pq = (pq / p0 - 1) / h
        s_xq = (xq / np.where(x0 > 0, x0, np.nan) - 1) / h
        s_xq = np.nan_to_num(s_xq, nan=0.0)
        in_p, in_x = h_in * s_pq, h_in * s_xq
        sig_p = np.sqrt(2.0 * a * a + in_p ** 2)
        sig_x = np.sqrt(2.0 * a * a + in_x ** 2)
        sens = {"dlnp_dlnq": s_pq, "dlnx_dlnq": s_xq, "input_rel_error": np.array([h_in])}
    ep, ex = prob.rel_errors(p0, x0)
    est = {}
    for name, e in (("p", ep), ("x", ex)):
        vals, ns = [], []
        if name == "x" and not data.has_x:
            est["x"], est["x_n"] = None, 0
            continue
        if prob.mode == "time":
            groups = [np.arange(data.n)]
            coord = data.t
        else:
            groups = [sel for _, sel in prob.branches]
            coord = data.q
        for sel in groups:
            if len(sel) >= DATA_NOISE_MIN:
                order = sel[np.argsort(coord[sel], kind="stable")]
                v, nn = _diff_noise(e[order], coord[order])
                if nn and math.isfinite(v):
                    vals.append(v * v * nn)
                    ns.append(nn)
        est[name] = math.sqrt(sum(vals) / sum(ns)) if ns else None
        est[name + "_n"] = int(sum(ns))
    out = {"accuracy": a, "instrument_p_pct": 100 * float(np.sqrt(np.mean(sig_p ** 2))),
           "instrument_x_pct": 100 * float(np.sqrt(np.mean(sig_x ** 2))),
           "data_p_pct": None if est["p"] is None else 100 * est["p"],
           "data_x_pct": None if est["x"] is None else 100 * est["x"],
           "source": "data" if est["p"] is not None else "instrument",
           "sensitivities": {k: ([float(v) for v in np.atleast_1d(s)] if data.n <= 100 else
                                 {"mean": float(np.mean(s)), "min": float(np.min(s)), "max": float(np.max(s))})
                             for k, s in sens.items()}}
    n_pseudo = est["p_n"] + (est["x_n"] if "x" in prob.fit_outputs else 0)
    if est["p"] is not None:
        # the scatter of the data and the propagated instrument accuracy are two estimates of the
        # same noise: pooled with weights 1 / their relative variances (difference-based estimator:
        # 2 35/18 / n; the instrument figure: INSTRUMENT_VAR), so that a data set of a dozen or two
        # points, whose scatter is itself uncertain by tens of percent, does not replace the
        # instrument's figure outright; with many points the data dominate.  A degenerate estimate
        # (noise-free synthetic data) is held at 1/10 of the instrument figure.  Time series: the
        # rebuilt input's propagated error is the model's, not in the data's scatter: added after.
        v_d = 2.0 * 35.0 / 18.0 / max(n_pseudo, 1)
        w_d = (1.0 / v_d) / (1.0 / v_d + 1.0 / INSTRUMENT_VAR)
        out["data_weight"] = w_d
        if prob.mode == "time":
            sig_p = np.full(data.n, a * math.sqrt(2.0))
            sig_x = np.full(data.n, a * math.sqrt(2.0))

        def pool(sig, e):
            e2 = max(e, 0.1 * float(np.min(sig))) ** 2
            return np.sqrt(w_d * e2 + (1.0 - w_d) * sig ** 2)

        sig_p = pool(sig_p, est["p"])
        if est["x"] is not None:
            sig_x = pool(sig_x, est["x"])
        if prob.mode == "time":
            sig_p = np.sqrt(sig_p ** 2 + in_p ** 2)
            sig_x = np.sqrt(sig_x ** 2 + in_x ** 2)
    # difference-based estimator: efficiency about 18/35 of a known-mean variance estimate; pooled
    # with the instrument figure, the relative variance of the pooled noise level
    out["rel_var"] = (1.0 / (1.0 / (2.0 * 35.0 / 18.0 / n_pseudo) + 1.0 / INSTRUMENT_VAR)
                      if (est["p"] is not None and n_pseudo) else INSTRUMENT_VAR)
    out["explanation"] = (
        f"instrument accuracy {100 * a:g} % of reading on Q, p and x, propagated through the model's sensitivities"
        + ("; pooled with the scatter of the residuals about a smooth curve (difference-based, robust, "
           f"estimated from {est['p_n']} points; weight {out.get('data_weight', 0):.2f} by the two estimates' "
           "relative variances)" if est["p"] is not None else
           f"; too few points per branch (< {DATA_NOISE_MIN}) to estimate the scatter from the data"))
    u_cd = model_uncertainty(prob, cfg) if prob.model_uncertainty else None
    if u_cd is not None:
        # the table's own (smooth) uncertainty adds to the random scatter: Cd enters p as 1/Cd^2
        # at a held stroke and the stroke as 1/Cd on the spring
        if prob.mode == "held-stroke":
            sig_p = np.sqrt(sig_p ** 2 + (2.0 * u_cd) ** 2)
        sig_x = np.sqrt(sig_x ** 2 + u_cd ** 2)
        out["model_cd_pct"] = 100 * float(np.sqrt(np.mean(u_cd ** 2)))
        out["rel_var"] = max(out["rel_var"], INSTRUMENT_VAR)  # the table's uncertainty is itself an estimate
        out["source"] += " + LUT uncertainty"
        out["explanation"] += ("; plus the LUT's own relative uncertainty of Cd at the data (rms "
                               f"{out['model_cd_pct']:.2f} %: the table's uncertainty budget, iterative, mesh, start path and model form)")
    out["sigma_p"] = sig_p
    out["sigma_x"] = sig_x
    out["p_pct"] = 100 * float(np.sqrt(np.mean(sig_p ** 2)))
    # no stroke reading: no x noise (the x residuals are not fitted; sigma_x stays for the model's own use)
    out["x_pct"] = 100 * float(np.sqrt(np.mean(sig_x ** 2))) if data.has_x else None
    return out


def model_uncertainty(prob: "Problem", cfg: dict):
    """Relative standard uncertainty of the LUT's Cd at the measured points (None without a LUT)."""
    from scipy.interpolate import RegularGridInterpolator

    from . import steady

    lut = getattr(prob.model, "lut", None)
    tables = getattr(lut, "tables", None) or {}
    if "uncertainty_cd" not in tables:
        return None
    u = np.array(tables["uncertainty_cd"], float)
    if not np.any(np.isfinite(u)):
        return None
    u = np.where(np.isfinite(u), u, np.nanmax(u))
    xs, ps = np.asarray(lut.axes["stroke"], float), np.asarray(lut.axes["pressure_drop"], float)
    d = prob.data
    x_rep = d.x if d.has_x else prob.predict(cfg)[1]  # no stroke reading: where the model puts the poppet
    xt = np.clip(np.nan_to_num(x_rep - cfg["sensor"]["stroke_offset"], nan=xs[0]), xs[0], xs[-1])
    dp = np.clip(d.p - np.asarray(steady.outlet_pressure(cfg, d.q), float), ps[0], ps[-1])
    return RegularGridInterpolator((xs, ps), u)(np.column_stack([xt, dp]))


def _scaled_q(data: Measured, f: float) -> Measured:
    d = copy.copy(data)
    d.q = data.q * f
    return d


# ----------------------------------------------------------------------------------- fitting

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

    @property
    def k(self) -> int:
        return len(self.u)

    def values(self, prob: Problem, cfg_base: dict) -> dict:
        return _values(self.effects, cfg_base, self.u, prob.ctx)


def _values(effects, cfg_base, u, ctx) -> dict:
    vals, k = {}, 0
    for e in effects:
        n = len(e.params)
        vals.update(e.values(cfg_base, u[k:k + n], ctx))
        k += n
    return vals


def apply_effects(effects, cfg_base, u, ctx) -> dict:
    vals = _values(effects, cfg_base, np.asarray(u, float), ctx)
    if not vals:
        return cfg_base
    if "friction.static" in vals and "friction.dynamic" not in vals:
        vals["friction.dynamic"] = min(vals["friction.static"], cfg_base["friction"]["dynamic"])
    return vconfig.apply_overrides(cfg_base, vals, "effect " + "+".join(e.name for e in effects))


def _bounds(effects, cfg_base, ctx):
    lo, hi, sd = [], [], []
    for e in effects:
        a, b = e.bounds_u(cfg_base, ctx)
        lo += list(a)
        hi += list(b)
        sd += list(e.prior_sd())
    return np.array(lo), np.array(hi), np.array(sd)


def _fd_jacobian(res, u: np.ndarray, r: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Forward-difference Jacobian of the residual function ``res`` at ``u`` (residual ``r``) in the
    scaled parameters: step 0.2 % of the value, at least 0.05, taken backwards at an upper bound."""
    cols = []
    for j in range(len(u)):
        h = max(0.002 * abs(u[j]), 0.05)
        if u[j] + h > hi[j]:
            h = -h
        uj = u.copy()
        uj[j] += h
        cols.append((res(uj) - r) / h)
    return np.array(cols).T


def fit_effects(prob: Problem, effects: list, cfg_base: dict, idx=None, starts=None, max_nfev: int = 25,
                J0=None, known: dict | None = None) -> Fit:
    """Least-squares fit of the effects' scaled parameters with the full model (weak Gaussian prior).

    Levenberg-Marquardt with Broyden updates of the Jacobian (one model evaluation per step; the
    Jacobian is re-evaluated by finite differences when a step fails twice), projected on the
    bounds. ``J0``: a starting Jacobian of the data residuals (e.g. the signature); ``known``:
    already computed residuals {tuple(u): r}.
    """
    lo, hi, sd = _bounds(effects, cfg_base, prob.ctx)
    k = len(lo)
    cache = dict(known or {})
    nfev = [0]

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

    def obj(u, r):
        return float(r @ r + np.sum((u / sd) ** 2))

    cands = [np.zeros(k)] if starts is None else [np.clip(np.asarray(s, float), lo, hi) for s in starts]
    u = min(cands, key=lambda c: obj(c, data_res(c)))
    r = data_res(u)
    if k == 0:
        return Fit(effects, u, cfg_base, float(r @ r), r, len(r))

    def fd_jac(u, r):
        return _fd_jacobian(data_res, u, r, hi)

    J = np.asarray(J0, float) if J0 is not None and np.shape(J0) == (len(r), k) else fd_jac(u, r)
    F = obj(u, r)
    delta = max(10.0, 2.0 * float(np.max(np.abs(u))))  # trust radius in u
    fails = 0
    fresh = J0 is None
    msg = "max evaluations"
    while nfev[0] < max_nfev:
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
        du = un - u
        if np.max(np.abs(du)) < 1e-5:
            if not fresh:  # the secant Jacobian may be stale: one finite-difference refresh
                J, fresh = fd_jac(u, r), True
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
                J, fresh = fd_jac(u, r), True
            if fails > 10:
                msg = "converged (no further decrease)"
                break
    cfg = apply_effects(effects, cfg_base, u, prob.ctx)
    return Fit(effects, u, cfg, float(r @ r), r, len(r), True, msg, nfev[0])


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
    lo, hi, sd = _bounds(fit.effects, cfg_base, prob.ctx)
    u = np.asarray(fit.u, float)
    r = fit.r
    try:
        J = _fd_jacobian(lambda v: prob.residuals(apply_effects(fit.effects, cfg_base, v, prob.ctx)), u, r, hi)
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
    v0 = _values(fit.effects, cfg_base, u, prob.ctx)
    for j, key in enumerate(names):
        ends = []
        open_sides = []
        for z in (-1.0, 1.0, -1.96, 1.96):
            uj = u.copy()
            uj[j] = float(np.clip(u[j] + z * su[j], lo[j], hi[j]))
            ends.append(_values(fit.effects, cfg_base, uj, prob.ctx)[key])
            if abs(z) > 1.5 and _flat_outside_table(prob, fit, cfg_base, uj, j, z * su[j], J[:, j], lo, hi):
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


def _clamped_at(prob: Problem, cfg: dict) -> tuple[int, np.ndarray | None]:
    """(number of LUT queries clamped to the table's edge, residual vector) of one evaluation of the
    model at the data for ``cfg`` (fresh, not from the prediction cache, so that its clamps count);
    (a large count, None) when the model refuses."""
    idx = np.arange(prob.data.n)
    before = int(getattr(prob.model, "clamped", 0))
    try:
        p, x = prob._predict(cfg, idx, "x" in prob.fit_outputs)
    except ValveLutError:
        return 1 << 30, None
    return int(getattr(prob.model, "clamped", 0)) - before, prob.normalised(p, x, idx)


def _flat_outside_table(prob: Problem, fit: Fit, cfg_base: dict, u_end: np.ndarray, j: int, step: float,
                        jac_j: np.ndarray, lo, hi) -> bool:
    """True when, at the end ``u_end`` of parameter j's interval, the model has left the CFD table
    (some query clamped to its edge) *and* stops responding there: one more half step outwards
    (inwards at the parameter's bound) changes the residuals by at most a quarter of what the
    Jacobian at the optimum predicts.  A transient that touches the table's edge for a few samples
    at every parameter value still responds, and is not flagged."""
    n_clamped, r_end = _clamped_at(prob, apply_effects(fit.effects, cfg_base, u_end, prob.ctx))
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
    return fit_effects(prob, effects, cfg_base, starts=starts, known=known, J0=J0 if len(wins) == 1 else None, **kw)


def signature(prob: Problem, effect, cfg_base: dict, r0: np.ndarray, idx=None) -> dict:
    """First-order residual signature of an effect (finite difference of the full model) vs r0
    (the residual at the points ``idx``, default all)."""
    lo, hi, _ = _bounds([effect], cfg_base, prob.ctx)
    u = np.zeros(len(lo))
    cols = []
    known = {}
    for j in range(len(lo)):
        step = 3.0 if hi[j] >= 3.0 else -3.0
        uj = u.copy()
        uj[j] = step
        try:
            rj = prob.residuals(apply_effects([effect], cfg_base, uj, prob.ctx), idx)
        except ValveLutError:
            rj = r0
        cols.append((rj - r0) / step)
        if idx is None:
            known[tuple(np.round(uj, 12))] = rj
    J = np.array(cols).T
    if not np.any(J):
        return {"match": 0.0, "u_linear": np.zeros(len(lo)), "J": J, "known": known}
    ulin, *_ = np.linalg.lstsq(J, -r0, rcond=None)
    ulin = np.clip(ulin, lo, hi)
    pred = J @ ulin
    rr = float(r0 @ r0)
    match = 1.0 - float((r0 + pred) @ (r0 + pred)) / rr if rr > 0 else 0.0
    return {"match": max(match, 0.0), "u_linear": ulin, "J": J, "known": known}


def discriminating_points(prob: Problem, cfg_win: dict, alternatives: list, n_grid: int = 25) -> list:
    """Where a further measurement would tell the selected explanation from each alternative that the
    data cannot rule out: the two fitted models are evaluated along the data's own path (spring data:
    flows from half the smallest to 1.5x the largest measured flow; held stroke: the same, with the
    stroke following a straight line x(Q) through the data) and the point where they differ most,
    relative to the instrument accuracy, is returned with the difference in p and x [%].  Points the
    model would have to clamp (outside the table) or where the valve closes are skipped.
    ``alternatives``: [(name, cfg)]."""
    if prob.mode == "time" or not alternatives:
        return []
    d = prob.data
    qmin, qmax = float(np.min(d.q)), float(np.max(d.q))
    qg = np.linspace(0.5 * qmin, 1.5 * qmax, n_grid)
    if prob.mode == "held-stroke":
        if d.n < 2 or np.ptp(d.q) <= 0:
            return []
        c1, c0 = np.polyfit(d.q, d.x, 1)
        xg = c1 * qg + c0
    else:  # spring mode: the stroke is an output, not an input of the grid points
        xg = np.full(n_grid, float(np.median(d.x)) if d.has_x else 1e-4)
    model = prob.model
    acc = prob.accuracy

    def at(cfg, i):
        g = Measured(q=qg[i:i + 1], p=np.ones(1), x=xg[i:i + 1], source="grid")
        pr = Problem(data=g, model=model, mode=prob.mode, cfg0=prob.cfg0, accuracy=acc, model_uncertainty=False)
        before = int(getattr(model, "clamped", 0))
        try:
            pp, xx = pr.predict(cfg)
        except ValveLutError:
            return None
        if int(getattr(model, "clamped", 0)) != before or not np.isfinite(pp[0]) or \
                (prob.mode != "held-stroke" and not np.isfinite(xx[0])):
            return None
        return float(pp[0]), float(xx[0])

    ok = [i for i in range(n_grid) if xg[i] > 0]
    win = {i: at(cfg_win, i) for i in ok}
    out = []
    for name, cfg_alt in alternatives:
        best = None
        for i in ok:
            a = win[i]
            b = at(cfg_alt, i) if a else None
            if not a or not b or a[0] <= 0:
                continue
            dp = (b[0] - a[0]) / a[0]
            dx = (b[1] - a[1]) / a[1] if prob.mode != "held-stroke" and a[1] > 0 else 0.0
            z = math.hypot(dp, dx) / acc
            if best is None or z > best["separation_sigma"]:
                best = {"alternative": name, "q_lpm": float(qg[i] / LPM), "x_mm": float(xg[i] * 1e3),
                        "p_diff_pct": 100 * dp, "x_diff_pct": 100 * dx if prob.mode != "held-stroke" else None,
                        "separation_sigma": z, "inside_data_range": bool(qmin <= qg[i] <= qmax)}
        if best:
            out.append(best)
    return out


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


def summary(ep, ex) -> dict:
    ep = 100 * np.abs(np.asarray(ep, float))
    ex = 100 * np.abs(np.asarray(ex, float))

    def rms(a):  # None when the model has no answer at some point (e.g. no stroke passes the flow)
        return float(np.sqrt(np.mean(a ** 2))) if len(a) and np.all(np.isfinite(a)) else None

    def mx(a):
        return float(np.max(a)) if len(a) and np.all(np.isfinite(a)) else None

    return {"p_rms_pct": rms(ep), "p_max_pct": mx(ep), "x_rms_pct": rms(ex), "x_max_pct": mx(ex)}


# ----------------------------------------------------------------------------------- the loop

def _chi2_sf(chi2: float, dof: int) -> float:
    from scipy.stats import chi2 as c2

    return float(c2.sf(chi2, max(dof, 1)))


def _norm_rms(chi2: float, dof: int) -> float:
    return math.sqrt(chi2 / max(dof, 1))


def _within_noise(chi2: float, dof: int, noise_var: float = 0.0) -> bool:
    """False when the residual is significantly above the noise.

    Significant: chi^2 tail probability < P_UNEXPLAINED, normalised RMS > NOISE_MIN, and chi^2/dof - 1
    more than 3 standard deviations of chi^2/dof, counting the uncertainty of the noise level
    itself (relative variance of sigma^2, ``noise_var``).
    """
    if dof <= 0:
        return True
    ratio = chi2 / dof
    sd = math.sqrt(2.0 / dof + noise_var)
    return not (_chi2_sf(chi2, dof) < P_UNEXPLAINED and math.sqrt(ratio) > NOISE_MIN and ratio - 1.0 > 3.0 * sd)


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


def _fit_candidate(prob: Problem, e, cfg0: dict, r0: np.ndarray, use_loo: bool) -> dict:
    if prob.mode == "time":  # transients: the signature of the early response (before phases drift)
        w = prob.time_windows()[0]
        sig = signature(prob, e, cfg0, prob.residuals(cfg0, w), idx=w)
        sig["J"] = None  # not a Jacobian of the full record: the fit builds its own
    else:
        sig = signature(prob, e, cfg0, r0)
    lo, hi, _ = _bounds([e], cfg0, prob.ctx)
    ulin = sig["u_linear"]
    known = {tuple(np.zeros(len(lo))): r0, **sig["known"]}
    if sig["J"] is not None and not np.any(sig["J"]):  # the data do not see this effect at all
        f = fit_effects(prob, [e], cfg0, starts=[np.zeros(len(lo))], max_nfev=0, J0=sig["J"], known=known)
        return {"fit": f, "signature": sig, "pred": prob.predict(f.cfg), **({"loo": leave_one_out(prob, [], cfg0, f.u)} if use_loo else {})}
    starts = [np.zeros(len(lo)), ulin, 0.5 * ulin]
    if prob.mode == "time" and len(lo) == 1:
        # transients are far from linear in the capacity and the damping: add a coarse grid of starts
        grid = (-20.0, -12.0, -6.0, 6.0, 12.0) if e.params[0].transform == "log" else (-8.0, -4.0, 4.0, 10.0, 25.0)
        starts += [np.array([g]) for g in grid if lo[0] <= g <= hi[0]]
    f = fit_effects_windowed(prob, [e], cfg0, starts=starts, J0=sig["J"], known=known)
    out = {"fit": f, "signature": {k: v for k, v in sig.items() if k != "known"}}
    out["pred"] = prob.predict(f.cfg)
    if use_loo:
        out["loo"] = leave_one_out(prob, [e], cfg0, f.u)
    return out


def _worker(args):
    prob, name, cfg0, r0, use_loo = args
    e = fx.LIBRARY[name]
    t = time.perf_counter()
    out = _fit_candidate(prob, e, cfg0, r0, use_loo)
    out["seconds"] = time.perf_counter() - t
    out["fit"].effects = [name]  # keep it picklable and light
    return name, out


def _joint_trial(prob: "Problem", effects: list, cfg0: dict, starts, use_loo: bool, n_res: int,
                 ref_score: float, excess: float) -> dict:
    """Several effects fitted together with the full model (greedy rounds, pairs): its score (LOO chi^2
    or AICc), gain over ``ref_score``, share of the residual ``excess`` above the noise explained,
    fitted values, errors; the fit and leave-one-out result under ``_fit``, ``_loo``."""
    f2 = fit_effects_windowed(prob, effects, cfg0, starts=starts)
    lo2 = leave_one_out(prob, effects, cfg0, f2.u) if use_loo else None
    sc = lo2["chi2"] if use_loo else aicc(f2.chi2, f2.k, n_res)
    pe, xe = prob.predict(f2.cfg)
    return {"effects": [e.name for e in effects], "score": sc, "delta_score": ref_score - sc, "chi2": f2.chi2,
            "k": f2.k, "explained": 1.0 - (f2.chi2 - (n_res - f2.k)) / excess if excess > 0 else 0.0,
            "params": f2.values(prob, cfg0), **summary(*prob.rel_errors(pe, xe)),
            **({"loo": summary(lo2["ep"], lo2["ex"])} if lo2 else {}), "_fit": f2, "_loo": lo2}


def run_loop(data: Measured, model, cfg0: dict, mode: str = "auto", accuracy: float = DEFAULT_ACCURACY,
             effect_names=None, loo: str = "auto", workers: int | None = None, time_opts: dict | None = None,
             max_effects: int = 2, model_uncertainty: bool = True, log=None) -> dict:
    """The whole loop; returns a dict with the report and the objects needed for plots/valve file.

    The fits may wander outside the CFD table, so the model clamps (and counts) while the loop runs;
    its ``clamp`` setting is restored afterwards (a caller that then makes data with it still gets
    an error outside the table, not a silent clamp)."""
    from .forces import clamping

    with clamping(model, True):  # the final evaluation reports the clamps
        return _run_loop(data, model, cfg0, mode, accuracy, effect_names, loo, workers, time_opts, max_effects,
                         model_uncertainty, log)


def _run_loop(data, model, cfg0, mode, accuracy, effect_names, loo, workers, time_opts, max_effects,
              model_uncertainty, log) -> dict:
    log = log or (lambda msg: None)
    t0 = time.perf_counter()
    if data.n < 2:
        raise ValveLutError(f"{data.source}: {data.n} data row(s); the closed loop needs at least 2 (and more to tell "
                            f"an effect from noise)")
    if mode == "auto":
        mode, mode_reason = detect_mode(data, cfg0, model)
    else:
        if mode == "time" and not data.is_time_series:
            raise ValveLutError(f"{data.source}: --mode time needs a t_s column")
        if mode != "time" and data.is_time_series:
            raise ValveLutError(f"{data.source}: the file has a t_s column (a time series); use --mode time or auto")
        mode_reason = "given by --mode"
        if mode == "held-stroke" and not data.has_x:
            raise ValveLutError(f"{data.source}: --mode held-stroke needs the stroke column x_mm (the stroke is the "
                                f"input of an orifice point)")
    log(f"mode: {mode} ({mode_reason})")
    prob = Problem(data=data, model=model, mode=mode, cfg0=cfg0, accuracy=accuracy, time_opts=time_opts or {},
                   model_uncertainty=model_uncertainty)
    n = data.n

    # baseline
    p0, x0 = prob.predict(cfg0)
    ep0, ex0 = prob.rel_errors(p0, x0)
    noise = estimate_noise(prob, cfg0, p0, x0)
    prob.sigma_p, prob.sigma_x = noise.pop("sigma_p"), noise.pop("sigma_x")
    r0 = prob.residuals(cfg0)
    n_res = len(r0)
    chi2_0 = float(r0 @ r0)
    use_loo = (loo == "on") or (loo == "auto" and n <= LOO_MAX)
    criterion = "LOO" if use_loo else "AICc"
    score0 = chi2_0 if use_loo else aicc(chi2_0, 0, n_res)
    log(f"baseline: p rms {100 * np.sqrt(np.mean(ep0 ** 2)):.3f} %, x rms {100 * np.sqrt(np.mean(ex0 ** 2)):.3f} %, "
        f"noise p {noise['p_pct']:.3f} % x {_pct(noise['x_pct'])} %")

    cands, excluded = fx.candidates(mode, data.has_branches, effect_names, has_x=data.has_x)
    results = {}
    jobs = [(prob, e.name, cfg0, r0, use_loo) for e in cands]
    # candidate fits are independent: spread them over processes for large data sets only
    auto = min(len(jobs), os.cpu_count() or 1, 4) if n * len(jobs) > 3000 else 1
    nworkers = workers if workers is not None else auto
    if nworkers > 1 and len(jobs) > 1 and mode != "held-stroke":
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(max_workers=nworkers, mp_context=mp.get_context("fork")) as ex:
            for name, out in ex.map(_worker, jobs):
                results[name] = out
    else:
        for j in jobs:
            name, out = _worker(j)
            results[name] = out

    rows = []
    for e in cands:
        out = results[e.name]
        f = out["fit"]
        f.effects = [e]
        pe, xe = out["pred"]
        epe, exe = prob.rel_errors(pe, xe)
        s = summary(epe, exe)
        k = f.k
        row = {"effect": e.name, "params": f.values(prob, cfg0), "score": None,
               "p_rms_pct": s["p_rms_pct"], "p_max_pct": s["p_max_pct"],
               "x_rms_pct": s["x_rms_pct"], "x_max_pct": s["x_max_pct"],
               "chi2": f.chi2, "k": k, "aicc": aicc(f.chi2, k, n_res), "bic": bic(f.chi2, k, n_res),
               "signature_match": out["signature"]["match"], "signature": e.signature, "physics": e.physics,
               "change": e.describe_change(cfg0, f.values(prob, cfg0)),
               "size": _size_label(e, cfg0, f.values(prob, cfg0)), "fit_evaluations": f.nfev,
               "seconds": out.get("seconds")}
        if use_loo:
            lo_ = out["loo"]
            row["loo_chi2"] = lo_["chi2"]
            row["loo"] = summary(lo_["ep"], lo_["ex"])
            row["score"] = lo_["chi2"]
        else:
            row["score"] = row["aicc"]
        row["delta_score"] = score0 - row["score"]
        row["_fit"] = f
        row["_loo"] = out.get("loo")
        rows.append(row)
    rows.sort(key=lambda r: r["score"])

    dof0 = n_res
    excess0 = chi2_0 - dof0
    nv = noise["rel_var"]
    base_ok = _within_noise(chi2_0, dof0, nv)
    selected, reason, unexplained, best_partial = None, "", False, None
    final_fit = None
    if rows:
        best = rows[0]
        f = best["_fit"]
        explained = 1.0 - (f.chi2 - (n_res - f.k)) / excess0 if excess0 > 0 else 0.0
        best["explained"] = explained
        decisive = best["delta_score"] >= SELECT_MARGIN
        fits_noise = _within_noise(f.chi2, n_res - f.k, nv)
        if decisive and (fits_noise or explained >= EXPLAINED_MIN):
            selected = best["effect"]
            final_fit = f
        elif decisive:
            best_partial = best["effect"]
    for r in rows:
        if "explained" not in r:
            f = r["_fit"]
            r["explained"] = 1.0 - (f.chi2 - (n_res - f.k)) / excess0 if excess0 > 0 else 0.0

    ambiguous, also = [], []
    if selected:
        ambiguous = [r["effect"] for r in rows[1:] if rows[0]["score"] - r["score"] > -AMBIGUOUS]
        # runners-up that also bring the residual to the noise and are not decisively worse: the data
        # prefer the winner, but do not rule these out (named, so that no small effect is a confident answer)
        also = [{"effect": r["effect"], "score_gap": r["score"] - rows[0]["score"], "size": r["size"]}
                for r in rows[1:] if r["effect"] not in ambiguous and r["score"] - rows[0]["score"] < SELECT_MARGIN
                and _within_noise(r["chi2"], n_res - r["k"], nv)]
    # two effects at once: when no single candidate explains the residual, every pair is fitted
    # jointly; a pair is selected only if it brings the residual to the noise and beats the best
    # single candidate by the selection margin (each member must earn its parameters)
    pair_round, pair = [], None
    if selected is None and best_partial and max_effects >= 2 and len(cands) >= 2:
        single = {r["effect"]: r for r in rows}
        order = [fx.LIBRARY[r["effect"]] for r in rows]  # better single first within each pair
        for i, a in enumerate(order):
            for b in order[i + 1:]:
                ua, ub = single[a.name]["_fit"].u, single[b.name]["_fit"].u
                starts = [np.concatenate([ua, ub]), np.concatenate([ua, np.zeros_like(ub)]),
                          np.concatenate([np.zeros_like(ua), ub])]
                t = _joint_trial(prob, [a, b], cfg0, starts, use_loo, n_res, rows[0]["score"], excess0)
                t.update(effect=f"{a.name}+{b.name}", fits_noise=_within_noise(t["chi2"], n_res - t["k"], nv),
                         size=f"{_size_label(a, cfg0, t['params'])}; {_size_label(b, cfg0, t['params'])}")
                pair_round.append(t)
        pair_round.sort(key=lambda t: t["score"])
        t = pair_round[0] if pair_round else None
        if t is not None and t["fits_noise"] and t["delta_score"] >= SELECT_MARGIN:
            pair = t
            selected, best_partial = t["effects"][0], None
            final_fit = t["_fit"]
            ambiguous = [u["effect"] for u in pair_round[1:] if t["score"] - u["score"] > -AMBIGUOUS]
    # further effects (greedy forward selection): only after a main effect, only while a significant
    # residual remains, and each must pass the same test against the model with the effects so far
    chain = [fx.LIBRARY[selected]] if selected else []
    chain_loo = rows[0]["_loo"] if (selected and use_loo) else None
    second_round = []
    chain_score = rows[0]["score"] if selected else score0
    if pair is not None:
        chain = [fx.LIBRARY[e] for e in pair["effects"]]
        chain_loo, chain_score = pair["_loo"], pair["score"]
    held_back = None
    while final_fit is not None and len(chain) < max_effects:
        # a further effect is tried in any case (reported), but added only while the residual left is
        # significantly above the noise: below it, a gain in score is the fit of what the noise level
        # already allows for (the instruments and, with a CFD table, its own uncertainty)
        residual_left = not _within_noise(final_fit.chi2, n_res - final_fit.k, nv)
        r_cur = final_fit.r
        excess_cur = final_fit.chi2 - (n_res - final_fit.k)
        trials = []
        for e in cands:
            if e in chain:
                continue
            sig = signature(prob, e, final_fit.cfg, r_cur)
            if not np.any(sig["J"]):
                continue
            starts = [np.concatenate([final_fit.u, z]) for z in (np.zeros(len(sig["u_linear"])), sig["u_linear"],
                                                                 0.5 * sig["u_linear"])]
            t = _joint_trial(prob, chain + [e], cfg0, starts, use_loo, n_res, chain_score, excess_cur)
            t.update(effect=e.name, signature_match=sig["match"], size=_size_label(e, cfg0, t["params"]))
            trials.append(t)
        if not trials:
            break
        trials.sort(key=lambda t: t["score"])
        second_round.append([{k: v for k, v in t.items() if not k.startswith("_")} for t in trials])
        t = trials[0]
        ok = t["delta_score"] >= SELECT_MARGIN and (_within_noise(t["chi2"], n_res - t["k"], nv)
                                                    or t["explained"] >= EXPLAINED_MIN)
        if ok and not residual_left:
            held_back = {"effect": t["effect"], "delta_score": t["delta_score"], "size": t["size"],
                         "p_rms_pct": t["p_rms_pct"], "x_rms_pct": t["x_rms_pct"], "loo": t.get("loo"),
                         "reason": "the residual left by the effects so far is within the noise level (instruments"
                                   " and the model's own uncertainty): not added"}
            ok = False
        if not ok:
            break
        chain.append(fx.LIBRARY[t["effect"]])
        final_fit, chain_loo, chain_score = t["_fit"], t["_loo"], t["score"]

    # final model
    cfg_final = final_fit.cfg if final_fit else cfg0
    if hasattr(model, "clamped"):
        model.clamped = 0
    prob._memo.clear()
    p1, x1 = prob.predict(cfg_final)
    clamped = int(getattr(model, "clamped", 0))
    ep1, ex1 = prob.rel_errors(p1, x1)
    r1 = prob.residuals(cfg_final)
    chi2_1 = float(r1 @ r1)
    k1 = final_fit.k if final_fit else 0
    dof1 = n_res - k1
    left_rms = _norm_rms(chi2_1, dof1)
    left_p = _chi2_sf(chi2_1, dof1)
    unexplained = not _within_noise(chi2_1, dof1, nv)

    # the argument
    if pair is not None:
        a, b = (next(r for r in rows if r["effect"] == e) for e in pair["effects"])
        reason = (f"no single candidate explains the residual (the best, {rows[0]['effect']}, removes "
                  f"{100 * rows[0]['explained']:.0f} % of the residual above the noise and leaves a normalised RMS of "
                  f"{_norm_rms(rows[0]['chi2'], n_res - rows[0]['k']):.2f}), but two together do: "
                  f"{a['effect']} ({a['physics']}; fitted {_size_label(fx.LIBRARY[a['effect']], cfg0, pair['params'])}) "
                  f"and {b['effect']} ({b['physics']}; fitted {_size_label(fx.LIBRARY[b['effect']], cfg0, pair['params'])}). "
                  f"Signatures: {a['effect']}: {a['signature']}; {b['effect']}: {b['signature']}. The pair lowers the "
                  f"{criterion} score by {pair['delta_score']:.1f} below the best single candidate (needed "
                  f"{SELECT_MARGIN:g}) and leaves a residual within the noise.")
        if ambiguous:
            reason += f" Not distinguishable from {', '.join(ambiguous)} with these data (score within {AMBIGUOUS:g})."
        if unexplained:
            reason += " A residual well above the noise remains: something else is missing too."
    elif selected:
        b = rows[0]
        reason = (f"{selected}: {b['physics']}. Signature: {b['signature']}. Fitted {b['size']}; it lowers the "
                  f"{criterion} score by {b['delta_score']:.1f} (needed {SELECT_MARGIN:g}) and removes "
                  f"{100 * b['explained']:.0f} % of the residual above the noise")
        if mode == "time":
            tf = step_features(prob, p0, x0)
            reason += (f"; step response: measured initial pressure rise {tf['measured']['rise_bar_per_ms']:.3g} "
                       f"bar/ms vs {tf['model']['rise_bar_per_ms']:.3g} in the declared model")
            if data.has_x:
                reason += (f", stroke overshoot {tf['measured']['x_overshoot']:.2f} vs "
                           f"{tf['model']['x_overshoot']:.2f}, oscillation period "
                           f"{_fmt_ms(tf['measured']['period_ms'])} vs {_fmt_ms(tf['model']['period_ms'])}")
            reason += "."
        else:
            reason += (f"; its first-order signature matches {100 * b['signature_match']:.0f} % of the baseline "
                       f"residual pattern.")
        if len(rows) > 1:
            r2 = rows[1]
            reason += f" Runner-up {r2['effect']} (score {r2['score']:.1f} vs {b['score']:.1f})."
        if ambiguous:
            reason += f" Not distinguishable from {', '.join(ambiguous)} with these data (score within {AMBIGUOUS:g})."
        if also:
            reason += (" Also consistent with the data within the noise, though less likely: "
                       + ", ".join(f"{a['effect']} ({a['size']}, score {a['score_gap']:+.1f})" for a in also)
                       + f" (also_consistent; a gap below {SELECT_MARGIN:g} is not decisive).")
        if len(chain) > 1:
            for c in chain[1:]:
                t = next(t for rnd in second_round for t in rnd if t["effect"] == c.name
                         and t["effects"] == [e.name for e in chain[:chain.index(c) + 1]])
                reason += (f" A significant residual remained, and adding {c.name} ({c.physics}; fitted "
                           f"{t['size']}) lowered the score by a further {t['delta_score']:.1f}.")
        if held_back:
            reason += (f" Adding {held_back['effect']} ({held_back['size']}) would lower the score by a further "
                       f"{held_back['delta_score']:.1f}, but the residual is already within the noise level, so it is "
                       "not added (further_held_back).")
        if unexplained:
            reason += " A residual well above the noise remains: something else is missing too."
    elif best_partial:
        reason = (f"no candidate explains the residual: the best, {best_partial}, lowers the score by "
                  f"{rows[0]['delta_score']:.1f} but leaves a residual well above the noise (normalised RMS "
                  f"{_norm_rms(rows[0]['chi2'], n_res - rows[0]['k']):.2f}) and removes only "
                  f"{100 * rows[0]['explained']:.0f} % of the residual above the noise (a main effect must bring "
                  f"the residual to the noise or remove {100 * EXPLAINED_MIN:.0f} % of it)")
    elif base_ok:
        reason = ("the declared model agrees with the data within the noise; no candidate lowers the score by "
                  f"{SELECT_MARGIN:g} or more")
    else:
        reason = (f"the residual is above the noise (normalised RMS {_norm_rms(chi2_0, dof0):.2f}) but no candidate "
                  f"lowers the score by {SELECT_MARGIN:g} or more")

    report = {
        "baseline": summary(ep0, ex0),
        "candidates": [{k: v for k, v in r.items() if not k.startswith("_")} for r in rows],
        "selected": selected,
        "final": summary(ep1, ex1),
        "unexplained": bool(unexplained),
        "mode": mode,
        "mode_reason": mode_reason,
        "criterion": criterion,
        "selected_reason": reason,
        "selected_effects": [c.name for c in chain],
        "further_rounds": second_round,
        "further_held_back": held_back,
        "pair_round": [{k: v for k, v in t.items() if not k.startswith("_")} for t in pair_round],
        "best_partial": best_partial,
        "ambiguous_with": ambiguous,
        "also_consistent": also,
        "excluded": excluded,
        "noise": noise,
        "n_points": n,
        "n_residuals": n_res,
        "fit_outputs": list(prob.fit_outputs),
        "baseline_chi2": chi2_0,
        "baseline_norm_rms": _norm_rms(chi2_0, dof0),
        "baseline_score": score0,
        "final_chi2": chi2_1,
        "final_norm_rms": left_rms,
        "final_chi2_p": left_p,
        "final_clamped_queries": clamped,
        "thresholds": {"select_margin": SELECT_MARGIN, "explained_min": EXPLAINED_MIN, "noise_min": NOISE_MIN, "instrument_noise_var": INSTRUMENT_VAR,
                       "p_unexplained": P_UNEXPLAINED, "loo_max_points": LOO_MAX},
        "data": {"source": data.source, "notes": data.notes, "has_branches": data.has_branches},
    }
    if mode == "held-stroke" and n >= 2:
        from . import steady as _st

        a_meas = data.q / np.sqrt(2 * np.maximum(data.p - np.asarray(_st.outlet_pressure(cfg0, data.q), float), 1.0)
                                  / cfg0["fluid"]["density"])
        c1, c0 = np.polyfit(data.x, a_meas, 1)
        report["flow_area_check"] = {
            "zero_flow_stroke_mm": float(-c0 / c1 * 1e3) if c1 else None,
            "explanation": "straight line through the measured flow area Q/sqrt(2 dp/rho) (= Cd pi d x_true) against "
                           "the reported stroke; where it crosses zero is where flow starts (flow_area.png)"}
        report["free_orifice"] = free_orifice_reference(
            data.q, data.p, data.x, np.asarray(_st.outlet_pressure(cfg0, data.q), float) * np.ones(n),
            cfg0["fluid"]["density"], loo=use_loo)
    if mode == "held-stroke":
        report["mode_note"] = ("held-stroke (orifice) mode: the stroke is imposed, p is predicted from the measured Q and x "
                               "through the model's orifice relation, and the model stroke is the one that passes the "
                               "measured Q at the measured p. Effects acting on the spring force balance (preload_error, spring_rate, "
                               "dry_friction) cannot be identified in this mode and are not candidates.")
    if use_loo:
        if final_fit:
            report["final_loo"] = summary(chain_loo["ep"], chain_loo["ex"])
        else:
            report["final_loo"] = summary(ep1, ex1)
    report["per_point"] = _per_point(prob, ep0, ex0, ep1, ex1, p0, x0, p1, x1,
                                     chain_loo if (use_loo and final_fit) else None)
    if final_fit:
        report["final_params"] = _values(chain, cfg0, final_fit.u, prob.ctx)
        report["final_params_uncertainty"] = param_intervals(prob, final_fit, cfg0)
        for key, pu in report["final_params_uncertainty"].items():
            if pu.get("open"):
                bound = {("upper",): f"a lower bound ({pu['ci95'][0]:.4g})",
                         ("lower",): f"an upper bound ({pu['ci95'][1]:.4g})"}.get(tuple(pu["open"]), "no bound")
                report["selected_reason"] = (report["selected_reason"].rstrip().rstrip(".") + f". For {key} the data "
                                             f"give only {bound}: the 95 % interval is open {' and '.join(pu['open'])}, "
                                             f"where the model leaves the CFD table and stops responding (a table "
                                             f"over a wider range would decide).")
    if mode == "time":
        u_sel = {e.name: u for e, u in zip(chain, np.split(final_fit.u, np.cumsum([len(c.params) for c in chain])[:-1]))} \
            if final_fit else {}
        st = [np.zeros(2), np.array([float(u_sel.get("entrained_air", [0.0])[0]), float(u_sel.get("damping", [0.0])[0])])]
        report["dynamics_identified"] = identify_dynamics(prob, cfg0, nv, starts=st)
        tf0 = step_features(prob, p0, x0)
        report["step_features"] = {"measured": tf0["measured"], "declared_model": tf0["model"],
                                   "final_model": step_features(prob, p1, x1)["model"]}
        lv = static_levels(prob, ep1, ex1)
        report["static_levels"] = lv
        if lv["significant"] and unexplained:
            parts = [f"{v} {lv[f'{v}_before_pct']:+.2f} % before, {lv[f'{v}_after_pct']:+.2f} % after"
                     for v in ("p", "x") if lv.get(f"{v}_before_pct") is not None
                     and lv.get(f"{v}_after_pct") is not None]
            report["selected_reason"] = (report["selected_reason"].rstrip().rstrip(".") +
                                         f". The steady levels before and after the step differ from the model "
                                         f"({'; '.join(parts)}): an effect on the static characteristic (preload, "
                                         f"spring rate, back pressure, leakage, viscosity, stroke zero), which a step "
                                         f"response's candidates (capacity, damping) cannot make; run the loop on "
                                         f"static data of the same valve to identify it (static_levels).")
    alts = [r for r in rows[1:] if r["effect"] in ambiguous + [a["effect"] for a in also]] if selected and not pair \
        and len(chain) == 1 else []
    if alts:
        report["discriminating_points"] = discriminating_points(prob, cfg_final, [(r["effect"], r["_fit"].cfg)
                                                                                 for r in alts])
        parts = [f"{t['alternative']}: at {t['q_lpm']:.3g} l/min" + (f", x {t['x_mm']:.3g} mm" if mode == "held-stroke"
                                                                      else "")
                 + f" the two differ by {t['p_diff_pct']:+.2f} % in p"
                 + (f" and {t['x_diff_pct']:+.2f} % in x" if t.get("x_diff_pct") is not None else "")
                 + f" ({t['separation_sigma']:.1f} x the instrument accuracy"
                 + ("" if t["inside_data_range"] else ", outside the measured flows") + ")"
                 for t in report["discriminating_points"]]
        if parts:
            report["selected_reason"] += " A measurement that would decide (discriminating_points): " + \
                "; ".join(parts) + "."
    if prob.model_uncertainty and "model_cd_pct" in noise and not selected:
        # nothing selected with the CFD table's own uncertainty in the noise level: what the same data
        # say against the instruments alone (the table taken as exact), so that an effect the table's
        # uncertainty hides is named, not lost
        sub = run_loop(data, model, cfg0, mode=mode, accuracy=accuracy, effect_names=effect_names, loo=loo,
                       workers=workers, time_opts=time_opts, max_effects=max_effects, model_uncertainty=False)
        sr = sub["report"]
        report["against_instruments_only"] = {
            "selected": sr["selected"], "selected_effects": sr["selected_effects"], "unexplained": sr["unexplained"],
            "final": sr["final"], "final_params": sr.get("final_params"), "noise_p_pct": sr["noise"]["p_pct"],
            "noise_x_pct": sr["noise"]["x_pct"]}
        if sr["selected"]:
            sizes = "; ".join(c["size"] for c in sr["candidates"] if c["effect"] in sr["selected_effects"][:1])
            if not report["selected_reason"].rstrip().endswith("."):
                report["selected_reason"] = report["selected_reason"].rstrip() + "."
            report["selected_reason"] += (
                f" Against the instruments alone (the CFD table taken as exact: noise p {sr['noise']['p_pct']:.2f} %, "
                f"x {_pct(sr['noise']['x_pct'], 2)} % instead of {noise['p_pct']:.2f} %, {_pct(noise['x_pct'], 2)} %) the data "
                f"would select {' + '.join(sr['selected_effects'])} ({sizes}; p rms {sr['final']['p_rms_pct']:.2f} %): "
                "an effect of the size of the table's own uncertainty, which these data cannot tell from the table's "
                "error (against_instruments_only; --model-uncertainty off to adopt it).")
    report["seconds"] = time.perf_counter() - t0
    return {"report": report, "prob": prob, "cfg_final": cfg_final, "cfg0": cfg0,
            "pred0": (p0, x0), "pred1": (p1, x1), "rows": rows}


def _open_note(pu: dict) -> str:
    """Note on an interval whose end leaves the CFD table (see :func:`param_intervals`)."""
    sides = pu.get("open") or []
    if not sides:
        return ""
    return (f"; open {' and '.join(sides)}: there the model leaves the CFD table and stops responding, so the data "
            f"do not bound the size on that side")


def _pct(v, digits: int = 3) -> str:
    """A percentage for a message, or n/a (e.g. x figures of data without a stroke column)."""
    return "n/a" if v is None or not math.isfinite(v) else f"{v:.{digits}f}"


def _fmt_ms(v) -> str:
    return "none" if v is None else f"{v:.3g} ms"


def step_features(prob: Problem, p_model: np.ndarray, x_model: np.ndarray) -> dict:
    """Features of a step response that point to capacity and damping, measured vs model.

    ``rise_bar_per_ms``: largest pressure slope in the first 20 % of the record after the input
    changes (capacity: dp/dt = dQ B/V before the poppet moves); ``x_overshoot``: stroke peak over its
    final change (damping); ``period_ms``: mean interval between successive crossings of the final
    stroke (oscillation, twice the crossing interval), None without oscillation.
    """
    d = prob.data
    t = d.t
    wins = prob.time_windows()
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

    del wins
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
    vals = _values(effs, cfg0, f.u, prob.ctx)
    out = {"fluid.bulk_modulus": vals["fluid.bulk_modulus"], "damping.viscous": vals["damping.viscous"],
           "capacity_m3_per_Pa": cfg0["hydraulics"]["volume"] / vals["fluid.bulk_modulus"],
           "chi2": f.chi2, "norm_rms": _norm_rms(f.chi2, f.n_res - 2),
           "within_noise": _within_noise(f.chi2, f.n_res - 2, noise_var)}
    # standard errors by finite differences at the optimum
    try:
        lo, hi, sd = _bounds(effs, cfg0, prob.ctx)
        cols = []
        for j in range(2):
            h = 0.5 if f.u[j] + 0.5 <= hi[j] else -0.5
            uj = f.u.copy()
            uj[j] += h
            cols.append((prob.residuals(apply_effects(effs, cfg0, uj, prob.ctx)) - f.r) / h)
        J = np.array(cols).T
        cov = np.linalg.pinv(J.T @ J) * max(f.chi2 / max(f.n_res - 2, 1), 1.0)
        su = np.sqrt(np.maximum(np.diag(cov), 0.0))
        sc = np.concatenate([e.scales(cfg0, prob.ctx) for e in effs])
        out["bulk_modulus_rel_se"] = float(sc[0] * su[0])  # log parameter: relative error
        out["damping_se"] = float(sc[1] * su[1])
    except (ValveLutError, np.linalg.LinAlgError):
        pass
    return out


def _size_label(e, cfg0, vals) -> str:
    parts = []
    for p in e.params:
        v = vals[p.key]
        d = p.declared(cfg0)
        if e.name == "viscosity":
            parts.append(f"nu = {v * 1e6:.4g} cSt (declared {d * 1e6:.4g} cSt)")
        elif e.name == "entrained_air":
            parts.append(f"B_eff = {v / 1e9:.4g} GPa (declared {d / 1e9:.4g} GPa)")
        elif e.name == "stroke_offset":
            parts.append(f"stroke offset {v * 1e3:+.4f} mm")
        elif e.name == "back_pressure":
            parts.append(f"line resistance {v:.4g} Pa s2/m6 ({v * (60e-3 / 60) ** 2 / 1e5:.4g} bar at 60 l/min)")
        elif e.name == "leakage":
            parts.append(f"leak coefficient {v:.4g} m3/(s Pa) ({v * 1e6 * 6e4:.4g} l/min at 10 bar)")
        elif e.name == "preload_error":
            parts.append(f"preload {v:.4g} N (declared {d:.4g} N, {v - d:+.3g} N)")
        elif e.name == "spring_rate":
            parts.append(f"spring rate {v:.5g} N/m (declared {d:.5g} N/m, x {v / d:.3g})")
        elif e.name == "dry_friction":
            parts.append(f"friction {v:.4g} N")
        elif e.name == "damping":
            parts.append(f"damping {v:.4g} N s/m (declared {d:.4g})")
        else:
            parts.append(f"{p.key} = {v:.6g} {p.unit}")
    return ", ".join(parts)


def _per_point(prob, ep0, ex0, ep1, ex1, p0, x0, p1, x1, loo) -> list:
    d = prob.data
    if d.n > 500:
        return []
    out = []
    for i in range(d.n):
        row = {"row": int(d.rows[i]), "q_lpm": d.q[i] / LPM, "p_bar": d.p[i] / BAR, "x_mm": d.x[i] / MM,
               "p_model0_bar": p0[i] / BAR, "x_model0_mm": x0[i] / MM,
               "p_err0_pct": 100 * ep0[i], "x_err0_pct": 100 * ex0[i],
               "p_model_bar": p1[i] / BAR, "x_model_mm": x1[i] / MM,
               "p_err_pct": 100 * ep1[i], "x_err_pct": 100 * ex1[i]}
        if d.direction is not None:
            row["direction"] = d.direction[i]
        if d.t is not None:
            row["t_s"] = float(d.t[i])
        if loo is not None:
            row["p_err_loo_pct"] = 100 * loo["ep"][i]
            row["x_err_loo_pct"] = 100 * loo["ex"][i]
        out.append(row)
    return out


# ----------------------------------------------------------------------------------- outputs

def _jsonable(o):
    if isinstance(o, dict):
        return {str(k): _jsonable(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_jsonable(v) for v in o]
    if isinstance(o, np.ndarray):
        return [_jsonable(v) for v in o.tolist()]
    if isinstance(o, (np.floating, float)):
        v = float(o)
        return v if math.isfinite(v) else None
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.bool_):
        return bool(o)
    return o


def write_report(path, report: dict) -> None:
    atomic_write_text(path, json.dumps(_jsonable(report), indent=2) + "\n")


valve_toml = vconfig.valve_toml
write_valve = vconfig.write_valve


def _savefig(fig, path: Path) -> None:
    from valvelut.io import atomic_path

    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110)


def write_plots(result: dict, outdir, title: str = "") -> list[str]:
    """residuals.png, characteristic.png (static) or timeseries.png (time series)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    outdir = Path(outdir)
    prob: Problem = result["prob"]
    rep = result["report"]
    d = prob.data
    ep0, ex0 = prob.rel_errors(*result["pred0"])
    ep1, ex1 = prob.rel_errors(*result["pred1"])
    sel = rep["selected"] or "nothing added"
    files = []
    xcoord = d.t if prob.mode == "time" else d.q / LPM
    xlabel = "t [s]" if prob.mode == "time" else "Q [l/min]"
    dirs = d.directions()
    marks = {"up": ("o", "^"), "down": ("s", "v")}

    fig, axes = plt.subplots(2, 1, figsize=(7.5, 6.5), sharex=True)
    for ax, e0, e1, name, sig in ((axes[0], ep0, ep1, "p", prob.sigma_p), (axes[1], ex0, ex1, "x", prob.sigma_x)):
        if name == "x" and not d.has_x:
            ax.text(0.5, 0.5, "no stroke column (x_mm) in the data: p alone was fitted", transform=ax.transAxes,
                    ha="center", va="center", fontsize=9, color="0.3")
            ax.set_ylabel("x: (model - measured)/measured [%]")
            ax.set_xlim(float(np.min(xcoord)), float(np.max(xcoord)))
            continue
        for b in ("up", "down"):
            s = dirs == b
            if not np.any(s):
                continue
            lab = f" ({b})" if d.has_branches else ""
            ms = 3 if d.n > 60 else 6
            ax.plot(xcoord[s], 100 * e0[s], marks[b][0], mfc="none", color="tab:red", ms=ms,
                    label=f"declared model{lab}")
            ax.plot(xcoord[s], 100 * e1[s], marks[b][1], color="tab:blue", ms=ms, label=f"+ {sel}{lab}")
            pp = rep.get("per_point") or []
            key = f"{name}_err_loo_pct"
            if rep["selected"] and pp and key in pp[0]:
                loo = np.array([r[key] for r in pp], float)
                ax.plot(xcoord[s], loo[s], "D", mfc="none", color="tab:green", ms=ms + 1,
                        label=f"+ {sel}, leave-one-out{lab}")
        order = np.argsort(xcoord)
        ax.fill_between(xcoord[order], -200 * sig[order], 200 * sig[order], color="0.85", label="±2σ noise level")
        ax.axhline(0, color="k", lw=0.6)
        ax.set_ylabel(f"{name}: (model - measured)/measured [%]")
        if name == "p" and prob.mode == "held-stroke":
            ax.set_title("held-stroke mode: p from measured Q, x", fontsize=9)
        ax.legend(fontsize=7, loc="best")
        ax.grid(alpha=0.3)
    axes[1].set_xlabel(xlabel)
    fig.suptitle(title or f"closed loop residuals ({prob.mode} mode)", fontsize=10)
    fig.tight_layout()
    _savefig(fig, outdir / "residuals.png")
    plt.close(fig)
    files.append(str(outdir / "residuals.png"))

    fig, axes = plt.subplots(2, 1, figsize=(7.5, 6.5), sharex=True)
    p0, x0 = result["pred0"]
    p1, x1 = result["pred1"]
    if prob.mode == "time":
        axes[0].plot(d.t, d.p / BAR, ".", color="k", ms=2, label="measured")
        axes[0].plot(d.t, p0 / BAR, "-", color="tab:red", label="declared model")
        axes[0].plot(d.t, p1 / BAR, "-", color="tab:blue", label=f"+ {sel}")
        axes[1].plot(d.t, d.x / MM, ".", color="k", ms=2, label="measured")
        axes[1].plot(d.t, x0 / MM, "-", color="tab:red")
        axes[1].plot(d.t, x1 / MM, "-", color="tab:blue")
        name = "timeseries.png"
    else:
        curves = _model_curves(prob, result["cfg0"], result["cfg_final"])
        for b in ("up", "down"):
            s = dirs == b
            if not np.any(s):
                continue
            lab = f" ({b})" if d.has_branches else ""
            axes[0].plot(d.q[s] / LPM, d.p[s] / BAR, marks[b][0], color="k", mfc="none", label=f"measured{lab}")
            if d.has_x:
                axes[1].plot(d.q[s] / LPM, d.x[s] / MM, marks[b][0], color="k", mfc="none")
            for key, color, what in (("base", "tab:red", "declared model"), ("final", "tab:blue", f"+ {sel}")):
                if (key, b) in curves:
                    qq, pp, xx = curves[(key, b)]
                    ls = "-" if b == "up" else "--"
                    axes[0].plot(qq / LPM, pp / BAR, ls, color=color, label=f"{what}{lab}")
                    if prob.mode != "held-stroke":
                        axes[1].plot(qq / LPM, xx / MM, ls, color=color)
            if prob.mode == "held-stroke":
                # the model's stroke for the measured Q and p (the orifice relation inverted), at the points
                axes[1].plot(d.q[s] / LPM, x0[s] / MM, "x", color="tab:red", ms=8, label="declared model")
                if rep["selected"]:
                    axes[1].plot(d.q[s] / LPM, x1[s] / MM, "+", color="tab:blue", ms=10, mew=1.5, label=f"+ {sel}")
                axes[1].legend(fontsize=7)
        name = "characteristic.png"
        if not d.has_x:
            axes[1].set_title("the model's stroke (the data have no stroke column)", fontsize=8)
        if prob.mode == "held-stroke":
            axes[0].set_title("held stroke: p of the model along the measured (Q, x) path", fontsize=8)
            axes[1].set_title("model stroke: the one that passes the measured Q at the measured p", fontsize=8)
    axes[0].set_ylabel("inlet pressure p [bar]")
    axes[1].set_ylabel("stroke x [mm]")
    axes[1].set_xlabel(xlabel)
    axes[0].legend(fontsize=7)
    for ax in axes:
        ax.grid(alpha=0.3)
    fig.suptitle(title or ("step response: data and model" if prob.mode == "time" else
                          f"characteristic and data ({prob.mode} mode)"), fontsize=10)
    fig.tight_layout()
    _savefig(fig, outdir / name)
    plt.close(fig)
    files.append(str(outdir / name))
    if prob.mode == "held-stroke":
        files.append(_plot_flow_area(result, outdir, plt))
    return files


def _plot_flow_area(result: dict, outdir: Path, plt) -> str:
    """Held stroke: the measured 'flow area' Q / sqrt(2 dp/rho) (= Cd pi d x_true by the definition of
    Cd) against the reported stroke, with a straight line through it: where it crosses zero is where
    flow starts; the model's values (declared and final) at the same points."""
    from . import steady

    prob: Problem = result["prob"]
    d = prob.data
    rho = result["cfg0"]["fluid"]["density"]

    def area(cfg, p):
        dp = np.maximum(p - np.asarray(steady.outlet_pressure(cfg, d.q), float), 1.0)
        return d.q / np.sqrt(2 * dp / rho) * 1e6  # mm2

    a_meas = area(result["cfg0"], d.p)
    coef = np.polyfit(d.x, a_meas, 1) if d.n >= 2 else np.array([np.nan, np.nan])
    x0 = -coef[1] / coef[0] if coef[0] else np.nan
    fig, ax = plt.subplots(figsize=(7.5, 4.5))
    ax.plot(d.x / MM, a_meas, "o", color="k", mfc="none", label="measured: Q / sqrt(2 p / rho)")
    xx = np.linspace(min(0.0, x0 * 1e3 if np.isfinite(x0) else 0.0), float(np.max(d.x / MM)) * 1.05, 50)
    ax.plot(xx, np.polyval(coef, xx * MM), ":", color="0.4",
            label=f"straight line: zero flow area at x = {x0 * 1e3:.3f} mm reported")
    p0, _ = result["pred0"]
    p1, _ = result["pred1"]
    ax.plot(d.x / MM, area(result["cfg0"], p0), "x", color="tab:red", ms=8, label="declared model (same Q, x)")
    if result["report"]["selected"]:
        ax.plot(d.x / MM, area(result["cfg_final"], p1), "+", color="tab:blue", ms=10, mew=1.5,
                label=f"+ {result['report']['selected']}")
    elif result["report"].get("best_partial") and result.get("rows"):
        f = result["rows"][0]["_fit"]
        pb, _ = prob.predict(f.cfg, want_x=False)
        ax.plot(d.x / MM, area(f.cfg, pb), "+", color="tab:orange", ms=10, mew=1.5,
                label=f"+ {result['report']['best_partial']} (best partial, not selected)")
    ax.axhline(0, color="k", lw=0.6)
    ax.axvline(0, color="k", lw=0.6)
    ax.set_xlabel("reported stroke x [mm]")
    ax.set_ylabel("flow area Cd pi d x_true [mm2]")
    ax.set_title("held stroke: where does the flow start?", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    path = Path(outdir) / "flow_area.png"
    _savefig(fig, path)
    plt.close(fig)
    return str(path)


def _model_curves(prob: Problem, cfg0, cfg1) -> dict:
    from . import steady

    from .forces import clamping

    with clamping(prob.model, "quiet"):  # as in the fits: a curve may reach just past the table's edge
        return _curves(prob, cfg0, cfg1)


def _curves(prob: Problem, cfg0, cfg1) -> dict:
    from . import steady

    d = prob.data
    out = {}
    dirs = d.directions()
    for b in ("up", "down"):
        s = np.flatnonzero(dirs == b)
        if not len(s):
            continue
        qlo, qhi = d.q[s].min(), d.q[s].max()
        qq = np.linspace(qlo, qhi, 40 if prob.mode == "spring" else 60)
        for key, cfg in (("base", cfg0), ("final", cfg1)):
            if key == "final" and cfg is cfg0:
                continue
            try:
                if prob.mode == "spring":
                    ch = steady.characteristic(cfg, prob.model, qq, direction=b)
                    out[(key, b)] = (qq, ch.p, ch.x_sensor)
                else:
                    order = s[np.argsort(d.q[s])]
                    xs = np.interp(qq, d.q[order], d.x[order])
                    off = cfg["sensor"]["stroke_offset"]
                    pp = np.atleast_1d(steady.orifice_pressure(cfg, prob.model, qq, np.maximum(xs - off, 0)))
                    out[(key, b)] = (qq, pp, xs)
            except ValveLutError:
                pass
    return out


# ----------------------------------------------------------------------------------- CLI

def _print_summary(rep: dict) -> None:
    def fmt(s):
        f = lambda v: "n/a" if v is None else f"{v:.3f}"  # noqa: E731
        return (f"p rms {f(s['p_rms_pct'])} % max {f(s['p_max_pct'])} % | "
                f"x rms {f(s['x_rms_pct'])} % max {f(s['x_max_pct'])} %")

    print(f"mode: {rep['mode']} - {rep['mode_reason']}")
    for note in (rep.get("data") or {}).get("notes") or []:
        print(f"data: {note}")
    print(f"noise: p {rep['noise']['p_pct']:.3f} %, x {_pct(rep['noise']['x_pct'])} % ({rep['noise']['source']})")
    print(f"baseline: {fmt(rep['baseline'])}")
    print(f"{'effect':16s} {'score':>10s} {'d_score':>9s} {'p_rms%':>8s} {'x_rms%':>8s} {'sig.match':>9s}  size")
    for c in rep["candidates"]:
        xr = "n/a" if c["x_rms_pct"] is None else f"{c['x_rms_pct']:.3f}"
        pr = "n/a" if c["p_rms_pct"] is None else f"{c['p_rms_pct']:.3f}"
        print(f"{c['effect']:16s} {c['score']:10.2f} {c['delta_score']:9.2f} {pr:>8s} {xr:>8s} "
              f"{c['signature_match']:9.2f}  {c['size']}")
    for e in rep["excluded"]:
        print(f"{e['effect']:16s} not a candidate: {e['reason']}")
    pairs = rep.get("pair_round") or []
    if pairs:
        print("pairs fitted jointly (no single candidate explains the residual):")
        for c in pairs[:6]:
            print(f"  {c['effect']:30s} {c['score']:10.2f} {c['delta_score']:9.2f} "
                  f"{'n/a' if c['p_rms_pct'] is None else format(c['p_rms_pct'], '.3f'):>8s} "
                  f"{'n/a' if c['x_rms_pct'] is None else format(c['x_rms_pct'], '.3f'):>8s}  "
                  f"{'within the noise' if c['fits_noise'] else 'above the noise'}; {c['size']}")
    base = 2 if (pairs and rep["selected"]) else 1
    for i, rnd in enumerate(rep.get("further_rounds", [])):
        print(f"round {i + base + 1} (added to {', '.join(rep['selected_effects'][:i + base])}):")
        for c in rnd:
            print(f"  + {c['effect']:14s} {c['score']:10.2f} {c['delta_score']:9.2f} "
                  f"{'n/a' if c['p_rms_pct'] is None else format(c['p_rms_pct'], '.3f'):>8s} "
                  f"{'n/a' if c['x_rms_pct'] is None else format(c['x_rms_pct'], '.3f'):>8s}  {c['size']}")
    extra = rep.get("selected_effects", [])[1:]
    print(f"selected: {rep['selected']}" + (f" (+ {', '.join(extra)})" if extra else "")
          + f"   unexplained: {str(rep['unexplained']).lower()}")
    print(f"why: {rep['selected_reason']}")
    print(f"final: {fmt(rep['final'])}")
    for key, pu in (rep.get("final_params_uncertainty") or {}).items():
        print(f"fitted {key} = {pu['value']:.5g} (standard uncertainty {pu['sd']:.2g}; 95 % interval "
              f"{pu['ci95'][0]:.4g} to {pu['ci95'][1]:.4g}{_open_note(pu)})")
    if "dynamics_identified" in rep:
        dy = rep["dynamics_identified"]
        print(f"step response identifies: effective bulk modulus {dy['fluid.bulk_modulus'] / 1e9:.4g} GPa "
              f"(capacity V/B = {dy['capacity_m3_per_Pa']:.3g} m3/Pa), damping {dy['damping.viscous']:.4g} N s/m"
              f" (normalised RMS {dy['norm_rms']:.2f})")
    if "final_loo" in rep:
        print(f"final, leave-one-out: {fmt(rep['final_loo'])}")


def markdown_summary(rep: dict, title: str = "Closed loop") -> str:
    """A short Markdown account of a loop report (for committed reference runs)."""
    def f(v, d=2):
        return _pct(v, d)

    L = [f"# {title}", ""]
    inp = rep.get("inputs", {})
    if inp:
        L += [f"Measured data `{inp.get('measured')}`, valve `{inp.get('valve')}`, force model "
              f"`{inp.get('force_model')}`" + (f", overrides {inp.get('set')}" if inp.get("set") else "") + ".", ""]
    mr = rep["mode_reason"]
    L += [f"**Mode: {rep['mode']}.** {mr[:1].upper() + mr[1:]}.", ""]
    for note in (rep.get("data") or {}).get("notes") or []:
        L += [f"**Data:** {note}.", ""]
    if rep.get("mode_note"):
        L += [rep["mode_note"], ""]
    fa = rep.get("flow_area_check")
    if fa and fa.get("zero_flow_stroke_mm") is not None:
        L += [f"**Flow-area check:** {fa['explanation']}: zero flow at x = {fa['zero_flow_stroke_mm']:.3f} mm "
              f"reported.", ""]
    fo = rep.get("free_orifice") or {}
    if fo.get("k_s"):
        parts = []
        for key, label in (("k_s", "Cd pi d and stroke zero"), ("k_s_R", "+ series restriction")):
            r = fo.get(key)
            if r:
                parts.append(f"{label}: p {f(r['p_rms_pct'])} / {f(r['p_max_pct'])} % rms / max"
                             + (f", leave-one-out {f(r['loo_p_rms_pct'])} / {f(r['loo_p_max_pct'])} %"
                                if "loo_p_rms_pct" in r else ""))
        L += [f"**Free-orifice reference** ({fo['explanation']}): " + "; ".join(parts) + ".", ""]
    n = rep["noise"]
    L += [f"**Noise level:** p {f(n['p_pct'])} %, x {f(n['x_pct'])} % ({n['explanation']}).", ""]
    L += ["| | p rms % | p max % | x rms % | x max % |", "|---|---|---|---|---|"]
    for name, key in (("declared model (baseline)", "baseline"), ("final (fit to all points)", "final"),
                      ("final, leave-one-out", "final_loo")):
        if key in rep:
            s_ = rep[key]
            L.append(f"| {name} | {f(s_['p_rms_pct'])} | {f(s_['p_max_pct'])} | {f(s_['x_rms_pct'])} | "
                     f"{f(s_['x_max_pct'])} |")
    L += ["", f"**Selected: {rep['selected']}**" + (f" (+ {', '.join(rep['selected_effects'][1:])})"
                                                  if len(rep.get('selected_effects', [])) > 1 else "")
          + f"; unexplained: {str(rep['unexplained']).lower()}.", "", rep["selected_reason"], ""]
    pus = rep.get("final_params_uncertainty") or {}
    if pus:
        L += ["Fitted parameters (linearised at the optimum, scaled by the reduced chi-square when above 1):", "",
              "| parameter | value | standard uncertainty | 95 % interval |", "|---|---|---|---|"]
        L += [f"| `{k}` | {v['value']:.5g} | {v['sd']:.2g} | {v['ci95'][0]:.4g} to {v['ci95'][1]:.4g}"
              f"{_open_note(v)} |" for k, v in pus.items()]
        L += [""]
    L += [f"Candidates ({rep['criterion']} score, lower is better; baseline {f(rep['baseline_score'], 1)}):", "",
          "| effect | score | gain | p rms % | x rms % | signature match | fitted |", "|---|---|---|---|---|---|---|"]
    for c in rep["candidates"]:
        L.append(f"| {c['effect']} | {f(c['score'], 1)} | {f(c['delta_score'], 1)} | {f(c['p_rms_pct'])} | "
                 f"{f(c['x_rms_pct'])} | {f(c['signature_match'])} | {c['size']} |")
    pairs = rep.get("pair_round") or []
    if pairs:
        L += ["", "No single candidate explains the residual: pairs fitted jointly (gain over the best single "
                  "candidate):", "", "| pair | score | gain | p rms % | x rms % | residual | fitted |",
              "|---|---|---|---|---|---|---|"]
        for c in pairs:
            L.append(f"| {c['effect']} | {f(c['score'], 1)} | {f(c['delta_score'], 1)} | {f(c['p_rms_pct'])} | "
                     f"{f(c['x_rms_pct'])} | {'within the noise' if c['fits_noise'] else 'above the noise'} | {c['size']} |")
    base = 2 if (pairs and rep["selected"]) else 1
    for i, rnd in enumerate(rep.get("further_rounds", [])):
        L += ["", f"Further effects tried together with {', '.join(rep['selected_effects'][:i + base])}:", "",
              "| + effect | score | gain | p rms % | x rms % | fitted |", "|---|---|---|---|---|---|"]
        for c in rnd:
            L.append(f"| {c['effect']} | {f(c['score'], 1)} | {f(c['delta_score'], 1)} | {f(c['p_rms_pct'])} | "
                     f"{f(c['x_rms_pct'])} | {c['size']} |")
    if rep["excluded"]:
        L += ["", "Not candidates in this mode:", ""]
        L += [f"- `{e['effect']}`: {e['reason']}" for e in rep["excluded"]]
    pp = rep.get("per_point") or []
    if pp:
        loo = "p_err_loo_pct" in pp[0]
        L += ["", "Per point (errors = 100 (model - measured)/measured):", "",
              "| line | Q l/min | p bar | x mm | p model0 | x model0 | p model | x model | err p % | err x % |"
              + (" LOO p % | LOO x % |" if loo else ""),
              "|---|---|---|---|---|---|---|---|---|---|" + ("---|---|" if loo else "")]
        def g(v, spec):  # a number of the per-point table, or "–" (no stroke reading, no model answer)
            return "–" if v is None or not math.isfinite(v) else format(v, spec)

        for r in pp:
            L.append(f"| {r['row']} | {g(r['q_lpm'], '.2f')} | {g(r['p_bar'], '.3f')} | {g(r['x_mm'], '.4f')} | "
                     f"{g(r['p_model0_bar'], '.3f')} | {g(r['x_model0_mm'], '.4f')} | {g(r['p_model_bar'], '.3f')} | "
                     f"{g(r['x_model_mm'], '.4f')} | {g(r['p_err_pct'], '+.2f')} | {g(r['x_err_pct'], '+.2f')} |"
                     + (f" {g(r['p_err_loo_pct'], '+.2f')} | {g(r['x_err_loo_pct'], '+.2f')} |" if loo else ""))
    if rep.get("plots"):
        L += ["", "Plots: " + ", ".join(f"[{Path(p).name}]({Path(p).name})" for p in rep["plots"])]
    return "\n".join(L) + "\n"


def load_model(args, cfg: dict):
    """The force model of ``valvelut.lumped.commands.load_model``; with ``--fill`` a LUT with failed CFD
    points is read with those points filled along the stroke (listed in the report)."""
    from . import commands

    if getattr(args, "fill", None) and getattr(args, "model", "lut") == "lut":
        from valvelut import lutfile as lutmod

        from .forces import LutForceModel

        path = Path(args.lut) if args.lut else vconfig.REFERENCE_LUT
        lut = lutmod.read(path, fill=args.fill)
        commands._check_geometry(cfg, lut.valve, path)
        return LutForceModel(lut)
    return commands.load_model(args, cfg)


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
    from .forces import LutForceModel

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


def _rel(path) -> str:
    """A path relative to the repository when it lies inside it (reports stay portable)."""
    return paths.relative_to_checkout(path)


def cmd_loop(args) -> int:
    cfg = vconfig.load(args.valve, args.set)
    data = read_csv(args.measured)
    if not (0 < args.accuracy < 0.5):
        raise ValveLutError(f"--accuracy {args.accuracy:g}: expected a relative accuracy in (0, 0.5), e.g. 0.002")
    model = load_model(args, cfg)
    smooth_info = None
    if args.smooth_lut:
        model, smooth_info = smoothed_lut_model(model)
    names = [s.strip() for s in args.effects.split(",") if s.strip()] if args.effects else None
    log = (lambda m: print(m, file=sys.stderr)) if args.verbose else None
    if args.max_effects < 1:
        raise ValveLutError(f"--max-effects {args.max_effects}: must be >= 1")
    res = run_loop(data, model, cfg, mode=args.mode, accuracy=args.accuracy, effect_names=names, loo=args.loo,
                   workers=args.workers, max_effects=args.max_effects,
                   model_uncertainty=args.model_uncertainty == "auto", log=log)
    rep = res["report"]
    if smooth_info:
        rep["lut_smoothing"] = smooth_info
    filled = getattr(getattr(model, "lut", None), "filled", None)
    if filled:
        rep["lut_filled_points"] = [list(map(float, f)) if isinstance(f, (tuple, list)) else f for f in filled]
    rep["inputs"] = {"measured": _rel(args.measured), "valve": _rel(args.valve or vconfig.REFERENCE_VALVE),
                     "force_model": "analytic" if getattr(args, "model", "lut") == "analytic" else
                     _rel(args.lut or vconfig.REFERENCE_LUT), "set": list(args.set),
                     "options": {k: getattr(args, k) for k in ("mode", "fill", "smooth_lut", "accuracy", "loo",
                                                               "model_uncertainty", "max_effects", "effects")}}
    if args.write_valve:
        head = [f"valve fitted by `valvelut loop --measured {args.measured}`",
                f"selected effect: {rep['selected']}; {rep['selected_reason'][:200]}"]
        if rep["selected"]:
            for k, v in rep["final_params"].items():
                head.append(f"{k} = {v:.6g} (fitted)")
        write_valve(args.write_valve, res["cfg_final"], head)
        rep["valve_written"] = str(args.write_valve)
    if args.plots:
        rep["plots"] = write_plots(res, args.plots)
    if args.report:
        write_report(args.report, rep)
    if args.summary:
        atomic_write_text(args.summary, markdown_summary(rep))
    _print_summary(rep)
    return 0


def held_strokes(cfg: dict, model, q) -> np.ndarray:
    """Strokes [m] a held-stroke bench would set for the flows ``q``: the screw turned so that the
    pressure rises evenly with the flow across the model's range (a CFD table's pressure drops, from 30 %
    inside its ends; the analytic model: 0.5-1.5 x the cracking pressure), like the seed bench's
    8.4-13.6 bar, each within what the flow can give between the smallest and largest stroke.  Not
    the spring's equilibria (data on those could not be told from spring data)."""
    from scipy.optimize import brentq

    from . import forces, steady

    q = np.atleast_1d(np.asarray(q, float))
    rng = getattr(model, "dp_range", None)
    p_out = cfg["outlet"]["pressure"]
    if rng and all(math.isfinite(v) and v > 0 for v in rng):
        # the table is read at the pressure drop of equal Reynolds number for this valve's oil
        adapted = forces.adapt(model, cfg)
        f = adapted._dp_scale() if hasattr(adapted, "_dp_scale") else 1.0
        lo, hi = rng[0] * 1.3 / f + p_out, rng[1] * 0.85 / f + p_out
        x_lo, x_hi = model.x_range
    else:
        pc = cfg["spring"]["preload"] / Valve.from_config(cfg).seat_area
        lo, hi = 0.5 * pc + p_out, 1.5 * pc + p_out
        x_lo, x_hi = 0.05 * cfg["poppet"]["stroke_max"], cfg["poppet"]["stroke_max"]
    def p_at(qi, x):
        return float(steady.orifice_pressure(cfg, model, qi, x))

    out = []
    with forces.clamping(model, "quiet"):  # the bounds may lie outside the table; the chosen points do not
        for i, qi in enumerate(q):
            frac = i / (q.size - 1) if q.size > 1 else 0.5
            p_min, p_max = p_at(qi, x_hi), p_at(qi, x_lo)
            pt = min(max(lo + frac * (hi - lo), p_min * 1.01, lo), p_max * 0.99, hi)
            if not (p_min < pt < p_max):
                raise ValveLutError(
                    f"synthetic held-stroke data: {qi / LPM:.4g} l/min gives {p_min / 1e5:.4g}-{p_max / 1e5:.4g} bar "
                    f"between strokes {x_lo * 1e3:g} and {x_hi * 1e3:g} mm, outside the model's {lo / 1e5:.4g}-"
                    f"{hi / 1e5:.4g} bar; give the strokes with --x-mm")
            out.append(brentq(lambda x: p_at(qi, x) - pt, x_lo, x_hi, xtol=1e-12))
    return np.array(out)


def cmd_synth(args) -> int:
    from . import synth

    cfg = vconfig.load(args.valve, args.set)
    model = load_model(args, cfg)
    q = [float(v) * LPM for v in args.q_lpm.split(",")] if args.q_lpm else None
    x_held = None
    if args.mode == "held-stroke":
        from . import steady

        qq = np.asarray(q) if q is not None else np.linspace(10.0, 65.0, args.n) * LPM
        if args.x_mm == "auto":  # set on the true valve, so that its pressures stay inside the table
            x_held = held_strokes(synth.true_config(cfg, args.effect, args.size, args.truth_set), model, qq)
        else:
            from .commands import parse_floats

            x_held = np.asarray(parse_floats(args.x_mm, "--x-mm", positive=True)) * 1e-3
            if x_held.size == 1:
                x_held = np.full(qq.size, float(x_held[0]))
            if x_held.size != qq.size:
                raise ValveLutError(f"--x-mm: {x_held.size} strokes for {qq.size} flows")
        q = qq
    time_opts = {k: v for k, v in (("q0_lpm", args.q0_lpm), ("q1_lpm", args.q1_lpm),
                                   ("t_step", None if args.t_step_ms is None else args.t_step_ms * 1e-3),
                                   ("t_end", None if args.t_end_ms is None else args.t_end_ms * 1e-3)) if v is not None}
    data, truth = synth.generate(cfg, model, effect=args.effect, size=args.size, truth_set=args.truth_set,
                                 mode=args.mode, q=q, n=args.n, branches=args.branches, noise=args.noise,
                                 seed=args.seed, x_held=x_held, time_opts=time_opts)
    data.write_csv(args.out)
    if getattr(model, "clamped", 0):
        truth["clamped_queries"] = int(model.clamped)
        print(f"valvelut: warning: {model.clamped} LUT queries clamped to the table edge (--clamp)", file=sys.stderr)
    print(json.dumps(_jsonable(truth)))
    return 0


def register(subparsers) -> None:
    p = subparsers.add_parser("loop", help="closed loop: compare with measured data, find and add the missing effect")
    p.add_argument("--measured", required=True,
                   help="measured CSV (q_lpm,p_bar[,x_mm][,direction][,t_s]; without x_mm p is fitted alone; "
                        "without direction a loop logged in time order takes its branches from the row order)")
    p.add_argument("--valve", help="valve definition TOML (default: cases/reference_prv.toml)")
    p.add_argument("--lut", help="LUT HDF5 (default: luts/reference_prv.h5)")
    p.add_argument("--model", choices=("lut", "analytic"), default="lut",
                   help="force model: CFD table (default) or the seed paper's formulas")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a parameter (SI)")
    p.add_argument("--fill", choices=("nearest", "linear"),
                   help="read a LUT with failed CFD points, filling them along the stroke (reported)")
    p.add_argument("--smooth-lut", action="store_true",
                   help="use a weighted smooth surface through the CFD points (polynomial in x, ln dp; degree "
                        "by leave-one-out over the table) instead of interpolating every point (reported)")
    p.add_argument("--report", help="write the report JSON here")
    p.add_argument("--plots", help="write PNG plots into this folder")
    p.add_argument("--summary", help="write a Markdown summary of the report here")
    p.add_argument("--mode", choices=("auto", "spring", "held-stroke", "time"), default="auto")
    p.add_argument("--write-valve", help="write the valve file with the selected effect's fitted parameters")
    p.add_argument("--effects", help="comma-separated candidate effects (default: the whole library)")
    p.add_argument("--accuracy", type=float, default=DEFAULT_ACCURACY,
                   help="relative instrument accuracy of Q, p, x readings (default 0.002)")
    p.add_argument("--loo", choices=("auto", "on", "off"), default="auto",
                   help=f"leave-one-out scoring (auto: data sets up to {LOO_MAX} points)")
    p.add_argument("--model-uncertainty", choices=("auto", "off"), default="auto",
                   help="add the LUT's own Cd uncertainty (table uncertainty_cd) to the noise level (auto)")
    p.add_argument("--max-effects", type=int, default=2,
                   help="effects added at most (a further one only while a significant residual remains; when no "
                        "single effect explains the data, pairs are fitted jointly)")
    p.add_argument("--workers", type=int, default=None, help="processes for the candidate fits (default: 1, up to 4 for large data sets)")
    p.add_argument("--verbose", "-v", action="store_true")
    p.set_defaults(func=cmd_loop, clamp=False)

    p = subparsers.add_parser("synth", help="synthetic measured data: the model plus one effect plus noise")
    p.add_argument("--valve")
    p.add_argument("--lut")
    p.add_argument("--model", choices=("lut", "analytic"), default="lut")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument("--effect", help="effect of the library to add (see lumped/effects.py)")
    p.add_argument("--size", type=float, help="the effect's parameter value (SI, its config key)")
    p.add_argument("--truth-set", action="append", default=[], metavar="KEY=VALUE",
                   help="any other parameter change in the 'true' valve (e.g. an effect outside the library)")
    p.add_argument("--mode", choices=("spring", "held-stroke", "time"), default="spring")
    p.add_argument("--q-lpm", help="flows [l/min], comma-separated (default: --n points 10..65 l/min)")
    p.add_argument("--n", type=int, default=50)
    p.add_argument("--branches", action="store_true", help="up and down branch (a loop)")
    p.add_argument("--noise", type=float, default=0.002, help="relative noise on Q, p, x (default 0.002)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--x-mm", default="auto",
                   help="held-stroke mode: the true strokes, mm (one, or one per flow), or 'auto' (default): "
                        "set so that the pressure rises evenly with the flow across the model's range")
    p.add_argument("--q0-lpm", type=float, help="time mode: flow before the step, l/min (default 20)")
    p.add_argument("--q1-lpm", type=float, help="time mode: flow after the step, l/min (default 40)")
    p.add_argument("--t-step-ms", type=float, help="time mode: time of the step, ms (default 2)")
    p.add_argument("--t-end-ms", type=float, help="time mode: end of the record, ms (default 10)")
    p.add_argument("--clamp", action="store_true", help="clamp LUT queries outside the table (counted) instead of refusing")
    p.add_argument("--out", required=True)
    p.set_defaults(func=cmd_synth)
