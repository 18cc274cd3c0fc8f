"""Limit cycles of a network with dry friction: the oscillation threshold by two nonlinear methods.

Coulomb friction does not linearise.  Below a friction threshold F* a valve whose frictionless
linearisation is unstable keeps oscillating; above it every motion dies out in stick.  Two methods:

* **Periodic orbits (shooting on a Poincare section)** -- ``orbit`` / ``threshold_orbits``.  The section is
  the friction part's upward crossing of a reference stroke x_ref (its steady stroke).  The return map P
  takes a state on the section once round the cycle (the hybrid integrator: stick/slip, stops, every other
  part and node nonlinear).  A periodic orbit is a fixed point P(z) = z, found by Newton with a
  finite-difference Jacobian of P.  Continuation in the friction from a cycle that exists: the orbit
  branch ends at a fold, and F* is bracketed by bisection between the largest friction with an orbit and
  the smallest without one.
* **Transients** -- ``threshold_transients``: the valve started from its steady state with the friction
  part displaced by ``kick``, run for ``t_run``; it oscillates if the friction part's stroke still swings
  over more than ``tol`` of its range over the last third.  Bisection in the friction.

The describing function of ``valvelut.lumped.network.harmonic`` is the first-harmonic estimate of the same
threshold; it assumes sinusoidal motion, which a part that sticks at each turning point does not have.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from valvelut.errors import CaseFailedError

from . import hybrid


@dataclass
class Orbit:
    friction: float  # N
    period: float  # s
    z: np.ndarray  # the state on the section
    amplitude: float  # half the friction part's stroke swing over the orbit [m]
    iterations: int
    residual: float  # scaled |P(z) - z|


@dataclass
class Threshold:
    method: str
    friction: float  # F* [N], the middle of the bracket
    bracket: tuple  # (largest friction that oscillates, smallest that does not) [N]
    trials: list = field(default_factory=list)  # (friction, oscillates, amplitude)


def with_friction(net_factory, part: str, friction: float):
    """The network of ``net_factory(overrides)`` with ``part``'s static = dynamic friction set."""
    return net_factory({f"{part}.friction.static": friction, f"{part}.friction.dynamic": friction})


def _scales(net):
    s = np.empty(net.size)
    for i, p in enumerate(net.parts):
        s[2 * i] = 1e-3 * (p.law.stroke_max - p.law.stroke_min)
        s[2 * i + 1] = 1e-3
    s[net.ip0:net.iq0] = 1e3
    s[net.iq0:] = 1e-7
    return s


def return_map(net, z, i: int, x_ref: float, t_max: float, rtol: float = 1e-8):
    """(period, state) one cycle after the section state z (x_i = x_ref, v_i > 0), or None if no return."""
    y0 = np.array(z, dtype=float)
    y0[2 * i] = x_ref
    t_arm = 1e-3 * t_max

    def sec(t, y):
        return y[2 * i] - x_ref

    tr = hybrid.simulate(net, t_max, y0, rtol=rtol, until=(sec, 1, t_arm), outputs_wanted=False)
    if tr.stopped is None:
        return None
    te, ye = tr.stopped
    return te, ye


def orbit(net, part: str, z0, x_ref: float, period_guess: float, tol: float = 1e-2, max_iter: int = 12,
          relax: int = 2) -> Orbit | None:
    """The periodic orbit through the section near z0 (Newton on P(z) - z), or None if there is none."""
    i = net.part_index(part)
    sc = _scales(net)
    free = [k for k in range(net.size) if k != 2 * i]
    z = np.array(z0, dtype=float)
    z[2 * i] = x_ref
    t_max = 3.0 * period_guess
    res = np.inf
    period = period_guess
    for _ in range(relax):  # a few turns of the map first (a stable cycle attracts)
        m = return_map(net, z, i, x_ref, t_max)
        if m is None or m[1][2 * i + 1] <= 0:
            return None
        z = m[1]
        z[2 * i] = x_ref
    jac = None
    for it in range(max_iter):
        base = return_map(net, z, i, x_ref, t_max)
        if base is None or base[1][2 * i + 1] <= 0:
            return None
        period, zp = base
        g = (zp[free] - z[free]) / sc[free]
        res = float(np.max(np.abs(g)))
        if res <= tol:
            amp = _amplitude(net, z, i, x_ref, period)
            return Orbit(net.parts[i].law.static_friction, period, z, amp, it, res)
        if jac is None:  # central differences once (the map is noisy at the integrator's tolerance)
            jac = np.empty((len(free), len(free)))
            for c, k in enumerate(free):
                h = 0.1 * sc[k]
                cols = []
                for sgn in (1.0, -1.0):
                    zz = z.copy()
                    zz[k] += sgn * h
                    m = return_map(net, zz, i, x_ref, t_max)
                    if m is None:
                        return None
                    cols.append((m[1][free] - zz[free]) / sc[free])
                jac[:, c] = (cols[0] - cols[1]) / (2 * h / sc[k])
        try:
            step = np.linalg.solve(jac, -g)
        except np.linalg.LinAlgError:
            return None
        lam = 1.0
        while lam > 1.0 / 64:  # damped Newton on |g|
            zt = z.copy()
            zt[free] += lam * step * sc[free]
            m = return_map(net, zt, i, x_ref, t_max)
            if m is not None and m[1][2 * i + 1] > 0:
                gt = (m[1][free] - zt[free]) / sc[free]
                if np.max(np.abs(gt)) < res:
                    ds = lam * step
                    jac = jac + np.outer(gt - g - jac @ ds, ds) / float(ds @ ds)  # Broyden update
                    z = zt
                    break
            lam *= 0.5
        else:
            return None
        t_max = 3.0 * period
    return None


def _amplitude(net, z, i, x_ref, period):
    tr = hybrid.simulate(net, period, z, dt_out=period / 200.0, rtol=1e-8)
    x = tr.y[2 * i]
    return 0.5 * float(np.max(x) - np.min(x))


def section_state(net, tr, part: str, x_ref: float):
    """A state of transient ``tr`` on the section (the last upward crossing of x_ref by ``part``), or None."""
    i = net.part_index(part)
    x, v = tr.y[2 * i], tr.y[2 * i + 1]
    up = np.flatnonzero((x[:-1] < x_ref) & (x[1:] >= x_ref) & (v[1:] > 0))
    if up.size < 2:
        return None
    k = up[-1] + 1
    period = float(tr.t[up[-1] + 1] - tr.t[up[-2] + 1])
    return tr.y[:, k].copy(), period


def threshold_orbits(net_factory, part: str, y_ss, f_lo: float, f_hi: float, kick: float, t_run: float,
                     rel_tol: float = 0.02) -> Threshold:
    """F* by continuation of the periodic orbit in the friction (see module doc).  The orbit at f_lo (which
    must oscillate) comes from a transient; f_hi must have no orbit."""
    net = with_friction(net_factory, part, f_lo)
    i = net.part_index(part)
    x_ref = float(y_ss[2 * i])
    y0 = np.array(y_ss, dtype=float)
    y0[2 * i] += kick
    tr = hybrid.simulate(net, t_run, y0, dt_out=t_run / 4000.0)
    sec = section_state(net, tr, part, x_ref)
    if sec is None:
        raise CaseFailedError(f"limit cycles: no oscillation of {part} at friction {f_lo:g} N to start the orbit from")
    z, period = sec
    trials = []
    ob = orbit(net, part, z, x_ref, period)
    if ob is None:
        raise CaseFailedError(f"limit cycles: Newton found no periodic orbit of {part} at friction {f_lo:g} N")
    trials.append((f_lo, True, ob.amplitude))
    lo, hi, best = f_lo, f_hi, ob
    while hi - lo > rel_tol * lo:
        mid = 0.5 * (lo + hi)
        ob = orbit(with_friction(net_factory, part, mid), part, best.z, x_ref, best.period)
        trials.append((mid, ob is not None, ob.amplitude if ob else 0.0))
        if ob is not None:
            lo, best = mid, ob
        else:
            hi = mid
    return Threshold("periodic orbits (Poincare shooting)", 0.5 * (lo + hi), (lo, hi), trials)


def oscillates(net, part: str, y_ss, kick: float, t_run: float, tol: float = 1e-3) -> tuple[bool, float]:
    """(persists, amplitude): the valve kicked by ``kick`` [m] still swings at the end of t_run with an amplitude
    that no longer decays (the last third's swing >= 0.95 of the middle third's, and more than ``tol`` of the
    part's stroke range): a limit cycle, not a slowly dying transient."""
    i = net.part_index(part)
    y0 = np.array(y_ss, dtype=float)
    y0[2 * i] += kick
    tr = hybrid.simulate(net, t_run, y0, dt_out=t_run / 3000.0, max_events=500000, outputs_wanted=False)
    x = tr.y[2 * i]
    mid = (tr.t >= t_run / 3.0) & (tr.t < 2.0 * t_run / 3.0)
    late = tr.t >= 2.0 * t_run / 3.0
    amp_mid = 0.5 * float(np.max(x[mid]) - np.min(x[mid]))
    amp = 0.5 * float(np.max(x[late]) - np.min(x[late]))
    p = net.parts[i].law
    return bool(amp > tol * (p.stroke_max - p.stroke_min) and amp >= 0.95 * amp_mid), amp


def threshold_transients(net_factory, part: str, y_ss, f_lo: float, f_hi: float, kick: float, t_run: float,
                         rel_tol: float = 0.02) -> Threshold:
    """F* by bisection on transients (see module doc); f_lo must oscillate and f_hi not."""
    trials = []
    for f in (f_lo, f_hi):
        osc, amp = oscillates(with_friction(net_factory, part, f), part, y_ss, kick, t_run)
        trials.append((f, osc, amp))
    if not trials[0][1] or trials[1][1]:
        raise CaseFailedError(f"limit cycles: the friction range {f_lo:g}-{f_hi:g} N does not bracket the "
                              f"threshold (oscillates: {trials[0][1]} at {f_lo:g} N, {trials[1][1]} at {f_hi:g} N)")
    lo, hi = f_lo, f_hi
    while hi - lo > rel_tol * lo:
        mid = 0.5 * (lo + hi)
        osc, amp = oscillates(with_friction(net_factory, part, mid), part, y_ss, kick, t_run)
        trials.append((mid, osc, amp))
        lo, hi = (mid, hi) if osc else (lo, mid)
    return Threshold("transients", 0.5 * (lo + hi), (lo, hi), trials)
