"""Input signals of time for the transient simulator: Q_in(t) [m3/s] or p_in(t) [Pa gauge].

Any callable ``f(t) -> float`` works; these classes also carry ``breakpoints`` (times where the
signal jumps or kinks) so that the simulator restarts its integrator there.

* :class:`Constant` (value)
* :class:`Step` (t0, before, after)
* :class:`Ramp` (t0, t1, start, end) - linear between t0 and t1, constant outside
* :class:`PiecewiseLinear` (times, values)
* :func:`updown` - the thrust-regulator hysteresis test (seed b): from the nominal command raise
  it until the valve saturates, lower it until it saturates again, then back to nominal.
"""
from __future__ import annotations

from bisect import bisect_right

import numpy as np


class PiecewiseLinear:
    def __init__(self, times, values):
        self.times = np.asarray(times, dtype=float)
        self.values = np.asarray(values, dtype=float)
        if self.times.ndim != 1 or self.times.size != self.values.size or self.times.size < 1:
            raise ValueError("times and values must be 1-D of equal size")
        if np.any(np.diff(self.times) < 0):
            raise ValueError("times must be non-decreasing")
        self.breakpoints = sorted(set(self.times.tolist()))
        self._t = self.times.tolist()
        self._v = self.values.tolist()

    def __call__(self, t: float) -> float:
        tt, vv = self._t, self._v
        if t <= tt[0]:
            return vv[0]
        if t >= tt[-1]:
            return vv[-1]
        i = bisect_right(tt, t) - 1
        t0, t1 = tt[i], tt[i + 1]
        if t1 == t0:
            return vv[i + 1]
        return vv[i] + (vv[i + 1] - vv[i]) * (t - t0) / (t1 - t0)


class Constant(PiecewiseLinear):
    def __init__(self, value: float):
        super().__init__([0.0], [value])
        self.breakpoints = []


class Step(PiecewiseLinear):
    """``before`` until t0, ``after`` from t0 on."""

    def __init__(self, t0: float, before: float, after: float):
        super().__init__([t0, t0], [before, after])


class Ramp(PiecewiseLinear):
    def __init__(self, t0: float, t1: float, start: float, end: float):
        super().__init__([t0, t1], [start, end])


def updown(nominal: float, high: float, low: float, t_ramp: float, t_hold: float = 0.0,
           t_start: float = 0.0) -> PiecewiseLinear:
    """Hysteresis test command: nominal -> high (saturated open) -> low (saturated closed) -> nominal.

    ``t_ramp`` is the time for the full high-low span; the legs are timed at the same rate.
    """
    rate = abs(high - low) / t_ramp
    t = [t_start]
    v = [nominal]
    for target in (high, low, nominal):
        if t_hold > 0:
            t.append(t[-1] + t_hold)
            v.append(v[-1])
        t.append(t[-1] + abs(target - v[-1]) / rate)
        v.append(target)
    return PiecewiseLinear(t, v)
