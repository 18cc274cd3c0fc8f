"""Steady states and the linearisation of any network.

    solve(net, t=0, branch=None, guess=None) -> NetSteady
        every part at rest (v = 0) with h_i = F_branch,i (+F_s on the up branch, -F_s down, 0 none:
        the breakaway curves, as the relief valve's ``valvelut.lumped.balance.branch_friction``), every
        capacity node's net inflow 0, every pipe segment's drop equal to its friction loss; a part pushed
        past a stop rests there (an active set: its equation becomes x = stop while the stop carries it).
        Newton (scipy ``root``, hybr) on scaled unknowns from ``guess`` (a previous state: continuation).
    jacobian(net, y, t=0, at=None, steps=None, one_sided=(), signs=None) -> (A, keep)  d f / d y of the
        frictionless right-hand side at y, the states of parts resting on a stop removed (``keep`` the kept
        state indices); the relief valve's linearisation (``valvelut.lumped.stability``) too
    eigen(net, y) -> eigenvalues of that A (unstable if any real part > 0)
"""
from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field

import numpy as np

from valvelut.errors import CaseFailedError


@dataclass
class NetSteady:
    y: np.ndarray  # the state (v = 0)
    out: dict  # named outputs (p_<node>, q_<link>, x_<part>, h_<part>)
    at: list  # per part: "free" | "lo" | "hi"
    status: str  # open | saturated (a part at a stop) | not_converged
    residual: float = 0.0  # largest scaled residual
    reason: str = ""
    branch: list = field(default_factory=list)


def _scales(net):
    xs = np.array([p.law.stroke_max - p.law.stroke_min for p in net.parts])
    fs = np.array([abs(p.law.preload) + p.law.stiffness * p.law.stroke_max + 1.0 for p in net.parts])
    return xs, fs


def _unpack(net, u, fixed, xs):
    y = np.zeros(net.size)
    k = 0
    for i, p in enumerate(net.parts):
        if fixed[i] is None:
            y[2 * i] = p.law.stroke_min + u[k] * xs[i]
            k += 1
        else:
            y[2 * i] = fixed[i]
    nc = len(net.cap_nodes)
    y[net.ip0:net.ip0 + nc] = u[k:k + nc] * 1e5
    k += nc
    y[net.iq0:] = u[k:] * 1e-4
    return y


def _pack(net, y, fixed, xs):
    u = [(y[2 * i] - p.law.stroke_min) / xs[i] for i, p in enumerate(net.parts) if fixed[i] is None]
    return np.array(u + list(y[net.ip0:net.iq0] / 1e5) + list(y[net.iq0:] / 1e-4))


def _residual(net, y, t, fb, fixed, fsc, qsc):
    P = net.pressures(t, y)
    Q = net.flows(y, P)
    r_in = net.net_inflow(t, y, P, Q)
    h = net.forces(t, y, P, Q)
    res = [(h[i] - fb[i]) / fsc[i] for i in range(net.n_parts) if fixed[i] is None]
    res += [r_in[k] / qsc for k in net.cap_nodes]
    for j in net.inertial:
        lk = net.links[j]
        res.append((P[lk.a] - P[lk.b] - lk.friction_dp(y[net.iq0 + net.inertial.index(j)])) / 1e5)
    return np.array(res), h


def _hydraulic(net, y, t, qscale):
    """y with the node pressures and pipe flows solved for the strokes of y (the parts held)."""
    from scipy.optimize import root

    fixed = [y[2 * i] for i in range(net.n_parts)]
    xs, fsc = _scales(net)
    fb = [0.0] * net.n_parts

    def fun(u):
        return _residual(net, _unpack(net, u, fixed, xs), t, fb, fixed, fsc, qscale)[0]

    sol = root(fun, _pack(net, y, fixed, xs), method="hybr", options={"xtol": 1e-12, "maxfev": 2000})
    return _unpack(net, sol.x, fixed, xs)


def _starts(net, t, guess, qscale):
    """Initial states to try: the caller's guess, then strokes at 1/2, 1/4, 3/4 of each range with their
    hydraulic solution (node pressures from the boundaries' mean)."""
    if guess is not None:
        yield np.asarray(guess, dtype=float).copy()
    pb = [net.signals[net.node_names[k]](t) for k in net.boundaries] or [0.0]
    levels = (0.5, 0.25, 0.75, 0.05, 0.95)
    for combo in itertools.islice(itertools.product(levels, repeat=net.n_parts), 40):
        y = np.zeros(net.size)
        y[net.ip0:net.iq0] = 0.5 * (max(pb) + min(pb))
        for i, p in enumerate(net.parts):
            y[2 * i] = p.law.stroke_min + combo[i] * (p.law.stroke_max - p.law.stroke_min)
        yield _hydraulic(net, y, t, qscale)


def _solve_from(net, t, fb, y, qscale):
    """Newton with an active set of stops from the state y: (y, residuals, h, fixed)."""
    from scipy.optimize import root

    n = net.n_parts
    xs, fsc = _scales(net)
    fixed: list = [None] * n
    best = None
    for _ in range(4 * n + 4):
        u0 = _pack(net, y, fixed, xs)

        def fun(u):
            return _residual(net, _unpack(net, u, fixed, xs), t, fb, fixed, fsc, qscale)[0]

        sol = root(fun, u0, method="hybr", options={"xtol": 1e-13, "maxfev": 4000})
        y = _unpack(net, sol.x, fixed, xs)
        res, h = _residual(net, y, t, fb, fixed, fsc, qscale)
        best = (y, res, h, list(fixed))
        if not np.all(np.isfinite(res)) or np.max(np.abs(res), initial=0.0) > 1e-6:
            break  # no root from here: the next start
        changed = False
        for i, p in enumerate(net.parts):
            lo, hi = p.law.stroke_min, p.law.stroke_max
            if fixed[i] is None and y[2 * i] < lo:
                fixed[i], changed = lo, True
                y[2 * i] = lo
            elif fixed[i] is None and y[2 * i] > hi:
                fixed[i], changed = hi, True
                y[2 * i] = hi
            elif fixed[i] == lo and h[i] - fb[i] > 0:  # pushed off the lower stop
                fixed[i], changed = None, True
            elif fixed[i] == hi and h[i] - fb[i] < 0:
                fixed[i], changed = None, True
        if not changed:
            break
    return best


def solve(net, t: float = 0.0, branch=None, guess=None, qscale: float = 1e-4) -> NetSteady:
    """The steady state of ``net`` at the inputs of time t (see module doc)."""
    n = net.n_parts
    branch = list(branch) if branch is not None else ["none"] * n
    fb = [(p.law.static_friction if b == "up" else -p.law.static_friction if b == "down" else 0.0)
          for p, b in zip(net.parts, branch)]
    best = None
    for y0 in _starts(net, t, guess, qscale):
        y, res, h, fixed = _solve_from(net, t, fb, y0, qscale)
        worst = float(np.max(np.abs(res), initial=0.0)) if np.all(np.isfinite(res)) else math.inf
        inside = all(p.law.stroke_min - 1e-12 <= y[2 * i] <= p.law.stroke_max + 1e-12 for i, p in enumerate(net.parts))
        if best is None or (inside, -worst) > (best[4], -best[5]):
            best = (y, res, h, fixed, inside, worst)
        if worst <= 1e-8 and inside:
            break
    y, res, h, fixed, inside, worst = best
    at = ["free" if f is None else ("lo" if f == net.parts[i].law.stroke_min else "hi") for i, f in enumerate(fixed)]
    status, reason = ("saturated" if any(a != "free" for a in at) else "open"), ""
    if not np.all(np.isfinite(y)) or worst > 1e-8 or not inside:
        status = "not_converged"
        reason = f"steady network state not found (largest scaled residual {worst:.2e} > 1e-8)"
    return NetSteady(y=y, out=net.outputs(t, y), at=at, status=status, residual=worst, reason=reason, branch=branch)


def solve_or_raise(net, t: float = 0.0, branch=None, guess=None) -> NetSteady:
    st = solve(net, t, branch, guess)
    if st.status == "not_converged" and guess is not None:
        st = solve(net, t, branch, None)
    if st.status == "not_converged":
        raise CaseFailedError(f"network: {st.reason}")
    return st


def jacobian(net, y, t: float = 0.0, at=None, steps=None, one_sided=(), signs=None):
    """(A, keep): d f / d y of the frictionless right-hand side at y; states of parts at a stop removed.

    Central differences with ``steps`` per state (default: 1e-6 of each stroke range, 1e-6 m/s, 1e-6 of each
    pressure / flow or 1 Pa / 1e-10 m3/s); the states in ``one_sided`` forward only (a stroke on its seat).
    ``signs``: the slide signs of the right-hand side (default +1: the dry-friction term is a constant, it
    drops out of d f / d y)."""
    at = at or ["free"] * net.n_parts
    fun = net.rhs(signs if signs is not None else [1.0] * net.n_parts)
    y = np.asarray(y, dtype=float)
    n = y.size
    A = np.empty((n, n))
    if steps is not None:
        scale = np.asarray(steps, dtype=float)
    else:
        scale = np.ones(n)
        for i, p in enumerate(net.parts):
            scale[2 * i] = 1e-6 * (p.law.stroke_max - p.law.stroke_min)
            scale[2 * i + 1] = 1e-6
        scale[net.ip0:net.iq0] = np.maximum(1e-6 * np.abs(y[net.ip0:net.iq0]), 1.0)
        scale[net.iq0:] = np.maximum(1e-6 * np.abs(y[net.iq0:]), 1e-10)
    for c in range(n):
        yp, ym = y.copy(), y.copy()
        yp[c] += scale[c]
        if c in one_sided:
            A[:, c] = (fun(t, yp) - fun(t, ym)) / scale[c]
            continue
        ym[c] -= scale[c]
        A[:, c] = (fun(t, yp) - fun(t, ym)) / (2 * scale[c])
    keep = [k for k in range(n) if not (k < 2 * net.n_parts and at[k // 2] != "free")]
    return A[np.ix_(keep, keep)], keep


def eigen(net, y, t: float = 0.0, at=None) -> np.ndarray:
    A, _ = jacobian(net, y, t, at)
    return np.linalg.eigvals(A)
