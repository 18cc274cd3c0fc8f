"""Measured time series as the transient simulator's input, and the model's answer to them.

Shared by the closed loop (:mod:`valvelut.lumped.loop`) and the synthetic data
(:mod:`valvelut.lumped.synth`): ``step_input`` (a flow step), ``flow_input`` (the measured inlet
flow history as a piecewise-linear signal), ``simulate_time`` (model p(t), x(t) at the measured
times).
"""
from __future__ import annotations

import math

import numpy as np

from valvelut.errors import ValveLutError

from . import transient
from .inputs import PiecewiseLinear
from .measured import LPM, Measured


def step_input(q0_lpm: float = 20.0, q1_lpm: float = 40.0, t_step: float = 0.002, t_end: float = 0.010,
               n: int = 401):
    """Sample times [s] and inlet flow [m3/s] of a flow step (for synthetic step responses)."""
    t = np.linspace(0.0, t_end, n)
    q = np.where(t < t_step, q0_lpm, q1_lpm) * LPM
    return t, q


def simplify(t: np.ndarray, y: np.ndarray, tol: float) -> np.ndarray:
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
    q = data.q
    if len(q) > 2:
        noise = 1.4826 * float(np.median(np.abs(np.diff(q) - np.median(np.diff(q))))) / math.sqrt(2.0)
    else:
        noise = 0.0
    tol = max(6.0 * noise, 1e-3 * float(np.max(np.abs(q))) if len(q) else 0.0)
    idx = simplify(data.t, q, tol)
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

    Runs the hybrid transient simulator (``valvelut.lumped.transient.simulate``) from the steady state at the
    first flow reading, with uniform output at the smallest sampling interval, interpolated onto the
    measured times.
    """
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
    tr = transient.simulate(cfg, model, float(t[-1]), q_in=qin, t0=float(t[0]), **kw)
    p = np.interp(t, tr.t, tr.p)
    x = np.interp(t, tr.t, tr.x_sensor)
    return p, x
