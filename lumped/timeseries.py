"""Measured time series as the transient simulator's input, and the model's answer to them.

Shared by the closed loop (:mod:`valvelut.lumped.loop`) and the synthetic data
(:mod:`valvelut.lumped.synth`): ``step_input`` (a flow step), ``flow_input`` (the measured inlet
flow history as a piecewise-linear signal), ``simulate_time`` (model p(t), x(t) at the measured
times).

**When a logged step happened.** A flow step logged between two readings (one reading at the old
level, the next at the new one, the readings on either side flat: :func:`input_jumps`) happened at an
unknown time inside that sampling interval; a straight line between the two readings would make it a
ramp, up to half an interval late or early, and the valve rings at ~7 kHz.  Such a jump is rebuilt as
a step at t_k + phase (t_k+1 - t_k), its ``phase`` in [0, 1] a nuisance parameter of the data that the
loop fits (``valvelut.lumped.loop.timing``); 0.5 until it is fitted.  Changes spread over several
readings (ramps) stay straight lines through the readings.
"""
from __future__ import annotations

import copy
import math

import numpy as np

from valvelut.errors import ValveLutError

from . import transient
from .inputs import PiecewiseLinear, Ramp, Step
from .instruments import reported_pressure, true_flow
from .measured import LPM, Measured


def step_input(q0_lpm: float = 20.0, q1_lpm: float = 40.0, t_step: float = 0.002, t_end: float = 0.010,
               n: int = 401, t_rise: float = 0.0):
    """Sample times [s], the readings of the inlet flow [m3/s] and the true inlet flow signal of a flow
    step at ``t_step`` (a ramp over ``t_rise`` [s] when > 0), for synthetic step responses."""
    t = np.linspace(0.0, t_end, n)
    sig = Ramp(t_step, t_step + t_rise, q0_lpm * LPM, q1_lpm * LPM) if t_rise > 0 else \
        Step(t_step, q0_lpm * LPM, q1_lpm * LPM)
    return t, np.array([sig(v) for v in t]), sig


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


JUMP_SIGMAS = 10.0  # a jump changes the flow by more than this many standard deviations of a reading difference
JUMP_ISOLATION = 0.2  # ... and its neighbouring differences are below this fraction of it
DEFAULT_PHASE = 0.5  # a jump's time inside its sampling interval until it is fitted (the middle)


def flow_noise(q: np.ndarray) -> float:
    """Standard deviation [m3/s] of one flow reading's noise, from the differences of successive
    readings (median absolute deviation: steps and ramps do not count)."""
    if len(q) <= 2:
        return 0.0
    d = np.diff(q)
    return 1.4826 * float(np.median(np.abs(d - np.median(d)))) / math.sqrt(2.0)


def input_jumps(data: Measured) -> list[int]:
    """Indices k of the flow jumps logged between readings k and k + 1 (module doc): a change above
    :data:`JUMP_SIGMAS` noise standard deviations (and 0.1 % of the largest flow) whose neighbouring
    changes are below :data:`JUMP_ISOLATION` of it."""
    q = np.asarray(data.q, float)
    if data.t is None or len(q) < 3:
        return []
    d = np.diff(q)
    big = max(JUMP_SIGMAS * math.sqrt(2.0) * flow_noise(q), 1e-3 * float(np.max(np.abs(q))))
    out = []
    for k, dk in enumerate(d):
        a = abs(dk)
        if a <= big:
            continue
        nb = max(abs(d[k - 1]) if k > 0 else 0.0, abs(d[k + 1]) if k + 1 < len(d) else 0.0)
        if nb < JUMP_ISOLATION * a:
            out.append(k)
    return out


def flow_input(data: Measured, phases=None):
    """The measured inlet flow history as the simulator's input: a piecewise-linear signal through
    the readings, simplified within 6 noise standard deviations (knot values refitted by least squares) (so the noise of the flow meter does
    not become a thousand input breakpoints); a jump between two readings (:func:`input_jumps`) is a
    step at ``phases[k]`` (k its first reading's index; module doc; default :data:`DEFAULT_PHASE`).
    Returns (signal, knots)."""
    q = data.q
    noise = flow_noise(q)
    tol = max(6.0 * noise, 1e-3 * float(np.max(np.abs(q))) if len(q) else 0.0)
    jumps = input_jumps(data)
    keep = simplify(data.t, q, tol)
    idx = np.unique(np.concatenate([keep, np.array(jumps, int), np.array(jumps, int) + 1])) if jumps else keep
    tk = data.t[idx]
    # values at the knots by least squares over all readings (averages the flow meter's noise)
    basis = np.empty((len(q), len(tk)))
    for j in range(len(tk)):
        e = np.zeros(len(tk))
        e[j] = 1.0
        basis[:, j] = np.interp(data.t, tk, e)
    vals = np.maximum(np.linalg.lstsq(basis, q, rcond=None)[0], 0.0)
    if not jumps:
        return PiecewiseLinear(tk, vals), len(idx)
    phases = phases or {}
    start = {int(np.searchsorted(idx, k)): float(phases.get(k, DEFAULT_PHASE)) for k in jumps}  # knot of its first reading
    times, values = [], []
    for i, (ti, vi) in enumerate(zip(tk.tolist(), vals.tolist())):
        times.append(ti)
        values.append(vi)
        if i in start:
            tau = ti + min(max(start[i], 0.0), 1.0) * (tk[i + 1] - ti)
            times += [tau, tau]
            values += [vi, float(vals[i + 1])]
    return PiecewiseLinear(times, values), len(idx)


def simulate_time(cfg: dict, model, data: Measured, phases=None, **opts):
    """Model p(t) [Pa] and reported x(t) [m] at the measured times for the measured inlet flow history
    (its logged steps at ``phases``: :func:`flow_input`).

    Runs the hybrid transient simulator (``valvelut.lumped.transient.simulate``) from the steady state at the
    first flow reading, with uniform output at the smallest sampling interval, interpolated onto the
    measured times.
    """
    t = data.t
    if len(t) < 3:
        raise ValveLutError(f"{data.source}: a time series needs at least 3 samples")
    if true_flow(cfg, data.q) is not data.q:  # the flow meter's gain and zero
        data = copy.copy(data)
        data.q = true_flow(cfg, data.q)
    qin, _ = flow_input(data, phases)
    return simulate_signal(cfg, model, t, qin, **opts)


def simulate_signal(cfg: dict, model, t: np.ndarray, q_in, **opts):
    """Model p(t) [Pa] and reported x(t) [m] at the times ``t`` for the inlet flow signal ``q_in(t)``
    [m3/s], from the steady state at its first value (what :func:`simulate_time` runs, and what the
    synthetic step responses are made with from the true input)."""
    dt = float(np.min(np.diff(t)))
    # output from the solver's dense solution at the sampling interval: the reference valve rings at
    # ~7 kHz after a flow step, and straight lines between the solver's own steps were off by up to
    # 0.24 % (2e-5 with the dense output, against DOP853 at rtol 1e-10)
    kw = {"method": "LSODA", "rtol": 1e-5, "max_step": 10.0 * dt, "dt_out": dt}
    kw.update(opts)
    tr = transient.simulate(cfg, model, float(t[-1]), q_in=q_in, t0=float(t[0]), **kw)
    p_rep, x_rep = sensor_response(cfg, tr.t, tr.p, tr.x_sensor)
    p = np.interp(t, tr.t, p_rep)
    x = np.interp(t, tr.t, x_rep)
    return p, x


def first_order_lag(t: np.ndarray, u: np.ndarray, tau: float) -> np.ndarray:
    """The response of 1/(1 + s tau) to the signal u, linear between its samples at the times t, from
    rest at u[0] (exact for piecewise-linear u); u itself when tau = 0."""
    if tau <= 0.0 or len(u) < 2:
        return np.asarray(u, float)
    y = np.empty(len(u))
    y[0] = u[0]
    tl, ul = t.tolist(), u.tolist()
    yn = ul[0]
    for n in range(len(ul) - 1):
        h = tl[n + 1] - tl[n]
        if h <= 0.0:
            y[n + 1] = yn
            continue
        a = math.exp(-h / tau)
        m = (ul[n + 1] - ul[n]) / h
        yn = ul[n + 1] - m * tau + a * (yn - ul[n] + m * tau)
        y[n + 1] = yn
    return y


def sensor_response(cfg: dict, t: np.ndarray, p: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """What the instruments report of the true p(t) and reported-stroke x(t) samples: each reading
    through its first-order lag (``sensor.pressure_lag``, ``sensor.stroke_lag``; the pressure with its
    gain and zero, ``valvelut.lumped.instruments``), the stroke channel
    logged ``sensor.stroke_skew`` late (reported x(t) = x(t - skew), held at its first value before)."""
    se = cfg["sensor"]
    p_rep = reported_pressure(cfg, first_order_lag(t, p, se["pressure_lag"]))
    x_rep = first_order_lag(t, x, se["stroke_lag"])
    if se["stroke_skew"] != 0.0:
        x_rep = np.interp(t - se["stroke_skew"], t, x_rep)
    return p_rep, x_rep
