"""What is fitted: the measured data, the model and the mode, with the noise level of each residual.

:class:`Problem` gives the model's predictions at the measured points for any config (cached) and
the normalised residual vector the fits minimise.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field

import numpy as np

from .. import effects as fx
from .. import hydraulics, steady
from ..balance import Poppet
from ..instruments import at_test_point, reported_pressure, test_order, true_flow, true_pressure
from ..measured import Measured
from ..timeseries import flow_input, simulate_time
from .thresholds import DEFAULT_ACCURACY, TS_FLOOR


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
    input_phases: dict = field(default_factory=dict)  # time series: each logged step's phase (valvelut.lumped.loop.timing)
    cfg_phases: dict = field(default_factory=dict)  # the best phases fitted with a model {config JSON: (chi2, phases)}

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
        idx = np.arange(self.data.n) if idx is None else np.asarray(idx)
        js = json.dumps(cfg, sort_keys=True)
        key = (js, tuple(idx.tolist()), bool(want_x), tuple(sorted(self.phases_for(cfg, js).items())))
        hit = self._memo.get(key)
        if hit is None and not want_x:
            hit = self._memo.get((key[0], key[1], True, key[3]))
        if hit is not None:
            return hit[0].copy(), hit[1].copy()
        out = self.evaluate(cfg, idx, want_x)
        if len(self._memo) > 64:
            self._memo.pop(next(iter(self._memo)))
        self._memo[key] = out
        return out[0].copy(), out[1].copy()

    def clear_cache(self) -> None:
        """Forget the cached predictions (the next ones are evaluated afresh, their clamps counted)."""
        self._memo.clear()

    def evaluate(self, cfg: dict, idx, want_x: bool):
        """Model p and x at the points ``idx``, evaluated afresh (not from the prediction cache)."""
        self.evals += 1
        if cfg["fluid"]["viscosity_drift"] != 0.0 and self.mode != "time":  # each row at its own oil viscosity
            s = test_order(self.data.rows)
            out = [self.evaluate(at_test_point(cfg, float(s[i])), np.array([i]), want_x) for i in np.asarray(idx)]
            self.evals -= len(out)
            return (np.concatenate([o[0] for o in out]) if out else np.empty(0),
                    np.concatenate([o[1] for o in out]) if out else np.empty(0))
        q = true_flow(cfg, self.data.q[idx])  # what the flow meter's reading means (its gain and zero)
        if self.mode == "time":
            return self._predict_time(cfg, idx)
        if self.mode == "held-stroke":
            pop = Poppet.from_config(cfg)
            xt = np.maximum(pop.true_stroke(self.data.x[idx]), 0.0)
            p = reported_pressure(cfg, np.atleast_1d(steady.orifice_pressure(cfg, self.model, q, xt)))
            x = pop.sensor(self._invert_stroke(cfg, q, true_pressure(cfg, self.data.p[idx]), xt)) if want_x \
                else np.full(len(idx), np.nan)
            return p, x
        p = np.empty(len(idx))
        x = np.empty(len(idx))
        d = self.data.directions()[idx]
        for b in ("up", "down"):
            sel = np.flatnonzero(d == b)
            if len(sel):
                ch = steady.characteristic(cfg, self.model, q[sel], direction=b)
                p[sel] = reported_pressure(cfg, ch.p)
                x[sel] = ch.x_sensor
        return p, x

    def _invert_stroke(self, cfg, q, p_meas, x0) -> np.ndarray:
        """True stroke at which the held-stroke model passes q at the measured p (secant in 1/sqrt(dp))."""
        pout = np.asarray(hydraulics.outlet_pressure(cfg, q), float)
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
        p, x = simulate_time(cfg, self.model, data, phases=self.phases_for(cfg), **self.time_opts)
        return p[idx], x[idx]

    def phases_for(self, cfg: dict, js: str | None = None) -> dict:
        """The logged steps' phases a model is evaluated with: the best fitted with it (``cfg_phases``,
        :func:`valvelut.lumped.loop.fit.fit_with_phases`), else the current ``input_phases`` (``js``: the
        config's JSON when the caller has it)."""
        if not self.cfg_phases:
            return self.input_phases
        hit = self.cfg_phases.get(js if js is not None else json.dumps(cfg, sort_keys=True))
        return self.input_phases if hit is None else hit[1]

    def remember_phases(self, cfg: dict, phases: dict | None, chi2: float) -> None:
        """Record the phases fitted with the model ``cfg`` at its chi^2 (a fit made in another process
        brings them); two fits that end at the same model keep the better phases."""
        if phases:
            key = json.dumps(cfg, sort_keys=True)
            old = self.cfg_phases.get(key)
            if old is None or chi2 < old[0]:
                self.cfg_phases[key] = (float(chi2), dict(phases))
                self._memo.clear()

    def input_change_time(self) -> float | None:
        """Time [s] at which the inlet flow history first leaves its initial value (the knot before the
        first change), or None when it never changes."""
        qin, _ = flow_input(self.data, self.input_phases)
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
