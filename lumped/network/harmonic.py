"""Dry-friction oscillation threshold of a network by harmonic balance (describing function).

Coulomb friction does not linearise, so the threshold below which a valve oscillates is found by
the describing-function method, with the rest of the network kept nonlinear:

1. The moving part that carries the friction is driven along x(t) = x0 + Y sin(w t) about its steady
   stroke x0 (its loop is opened); every other state of the network follows by the hybrid integrator
   (its stops, other parts, orifice saturation: all nonlinear).  After ``settle`` periods the first
   harmonic of the part's active force h (everything but inertia and friction; ``Network.forces``)
   is h1 = a sin(w t) + b cos(w t), over ``periods`` periods.
2. Harmonic balance of m x'' = h - F_fric with the describing function of Coulomb friction, whose
   first harmonic is -(4 F / pi) cos(w t) (it opposes v = Y w cos(w t)):
       in phase with x:   a(Y, w) + m w^2 Y = 0     -> the frequency w(Y) of a cycle of amplitude Y
       in phase with v:   b(Y, w) = 4 F / pi        -> the friction F(Y) = pi b / 4 that balances it
   b > 0 means the network feeds energy into the motion (negative damping); the dry friction takes
   4 F Y per cycle out.
3. A limit cycle of amplitude Y exists for F = F(Y).  The oscillation threshold is F* = max_Y F(Y):
   below it the valve has a self-sustained oscillation (the largest Y with F(Y) = F is the stable
   cycle, bounded by the network's own saturation), above it every motion dies out in stick.

    threshold(net, y_ss, part, amplitudes, ...) -> HarmonicResult (F(Y), w(Y), F*, Y*)
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from valvelut.errors import CaseFailedError

from . import hybrid


@dataclass
class HarmonicResult:
    part: str
    amplitudes: np.ndarray  # Y [m]
    omegas: np.ndarray  # w(Y) [rad/s]
    frictions: np.ndarray  # F(Y) [N]
    threshold: float  # F* [N]
    amplitude_at_threshold: float  # Y* [m]
    x0: float  # the steady stroke [m]
    rows: list = field(default_factory=list)


class _Driven:
    """A view of a network whose part i moves along a prescribed x(t) (frictionless, no stop events)."""

    def __init__(self, net, i: int, x0: float, amp: float, omega: float):
        self._net = net
        self._i, self._x0, self._amp, self._w = i, x0, amp, omega
        self.parts = list(net.parts)
        law = net.parts[i].law
        self.parts[i] = dataclasses.replace(net.parts[i], law=dataclasses.replace(
            law, static_friction=0.0, dynamic_friction=0.0, stroke_min=x0 - 2 * amp - 1e-9,
            stroke_max=x0 + 2 * amp + 1e-9))

    def __getattr__(self, name):
        return getattr(self._net, name)

    def segment_rhs(self, signs):
        """The network's segment rhs with part i's motion imposed (what ``hybrid`` integrates)."""
        signs = list(signs)
        signs[self._i] = 1.0
        fun = self._net.segment_rhs(signs)
        i, x0, amp, w = self._i, self._x0, self._amp, self._w

        def driven(t, y):
            out = fun(t, y)
            out[2 * i] = amp * w * math.cos(w * t)
            out[2 * i + 1] = -amp * w * w * math.sin(w * t)
            return out

        return driven


def forced_harmonic(net, y_ss, i: int, amp: float, omega: float, settle: int = 6, periods: int = 4,
                    samples: int = 64, rtol: float = 1e-7) -> tuple[float, float]:
    """(a, b): first harmonic of part i's active force when it is driven at amplitude ``amp`` [m] and
    ``omega`` [rad/s] about its steady stroke (see module doc)."""
    x0 = float(y_ss[2 * i])
    drv = _Driven(net, i, x0, amp, omega)
    y0 = np.asarray(y_ss, dtype=float).copy()
    y0[2 * i], y0[2 * i + 1] = x0, amp * omega
    period = 2 * math.pi / omega
    t_end = (settle + periods) * period
    dt = period / samples
    tr = hybrid.simulate(drv, t_end, y0, dt_out=dt, rtol=rtol, max_events=100000)
    name = net.part_names[i]
    sel = tr.t >= settle * period - 1e-12 * period
    t, h = tr.t[sel], tr.out[f"h_{name}"][sel]
    if t.size < samples * periods // 2:
        raise CaseFailedError(f"harmonic balance: too few samples of {name} at Y = {amp * 1e3:g} mm")
    # trapezoidal Fourier integrals over whole periods (uniform samples)
    n = samples * periods
    t, h = t[: n + 1], h[: n + 1]
    w = np.full(t.size, 1.0)
    w[0] = w[-1] = 0.5
    T = t[-1] - t[0]
    a = 2.0 / T * float(np.sum(w * h * np.sin(omega * t)) * dt)
    b = 2.0 / T * float(np.sum(w * h * np.cos(omega * t)) * dt)
    return a, b


def threshold(net, y_ss, part: str, amplitudes, omega_guess: float, settle: int = 6, periods: int = 4,
              samples: int = 64) -> HarmonicResult:
    """Harmonic balance over ``amplitudes`` [m] (see module doc); ``omega_guess`` [rad/s]: e.g. the imaginary
    part of the linearisation's unstable eigenvalue."""
    from scipy.optimize import brentq

    i = net.part_index(part)
    m = net.parts[i].law.mass
    rows = []
    w_prev = omega_guess
    for amp in amplitudes:
        def g(w):
            a, _ = forced_harmonic(net, y_ss, i, amp, w, settle, periods, samples)
            return (a + m * w * w * amp) / (m * w * w * amp)

        lo, hi = 0.8 * w_prev, 1.25 * w_prev
        glo, ghi = g(lo), g(hi)
        k = 0
        while glo * ghi > 0 and k < 8:  # widen the bracket
            lo, hi = lo / 1.4, hi * 1.4
            glo, ghi = g(lo), g(hi)
            k += 1
        if glo * ghi > 0:
            rows.append({"Y": amp, "omega": math.nan, "F": math.nan})
            continue
        w = brentq(g, lo, hi, xtol=1e-4 * w_prev, rtol=1e-5)
        _, b = forced_harmonic(net, y_ss, i, amp, w, settle, periods, samples)
        rows.append({"Y": amp, "omega": w, "F": math.pi * b / 4.0})
        w_prev = w
    ys = np.array([r["Y"] for r in rows])
    ws = np.array([r["omega"] for r in rows])
    fs = np.array([r["F"] for r in rows])
    ok = np.isfinite(fs)
    if not ok.any():
        raise CaseFailedError(f"harmonic balance: no frequency balances the motion of {part} at any amplitude")
    k = int(np.nanargmax(np.where(ok, fs, -np.inf)))
    return HarmonicResult(part=part, amplitudes=ys, omegas=ws, frictions=fs, threshold=max(float(fs[k]), 0.0),
                          amplitude_at_threshold=float(ys[k]), x0=float(y_ss[2 * i]), rows=rows)
