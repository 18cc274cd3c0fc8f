"""Dynamics of the poppet and the inlet volume: hybrid transients and the pseudo-dynamic scheme.

Public API (stable)::

    simulate(cfg, model, t_end, q_in=... | p_in=..., x0=None, v0=0, p0=None, t0=0, rtol=1e-6,
             atol=None, method="LSODA", max_step=inf, dt_out=None, v_rest=1e-5,
             max_events=200000, p_out=None) -> Transient
    pseudo_dynamic(cfg, model, q, direction="up", dt=1e-6, t_end=0.1, damping=None, tol=1e-9)
        -> valvelut.lumped.steady.SteadyPoint   (also via steady.solve(..., method="pseudo-dynamic"))
    bulk_modulus(cfg, p) -> B_eff [Pa]
    Transient: arrays t, x, x_sensor, v, p, p_out, q_in, q_out, q_seat, q_leak, mode; events;
        clamped; nfev; segments; wall; .columns() (CLI units), .count(kind)

Model (SI; x [m] true stroke, v [m/s], p [Pa gauge] inlet pressure)::

    m x''  = F(x, p - p_out) - (F0 + k x) - c v - F_fric          (poppet)
    C(p) p' = Q_in - Q_out(x, p - p_out) - A_seat v                (1st-order hydraulic capacity)
    C(p)   = V / B_eff(p)

with F from the force model, Q_out = seat flow + seat leak + bypass (``valvelut.lumped.steady.outflow``),
p_out = outlet.pressure (or ``p_out(t)``) + outlet.line_resistance Q_out^2 (solved implicitly),
and B_eff lowered by entrained air (:func:`bulk_modulus`, ``fluid.air_fraction``).  Inputs are
functions of time (``valvelut.lumped.inputs``): Q_in(t) into the capacity, or an imposed p_in(t).

Dry friction is Borello's model (seed eq. 6, ``valvelut.lumped.friction``) with true stick: the
simulator is hybrid, with modes slide (friction -FD sgn v), stick (x fixed, friction balances
the active force h while |h| <= FS) and rest on the seat / at the upper stop (the stop carries
the rest).  Segments between events are integrated by ``scipy.integrate.solve_ivp`` with
terminal events: v = 0 (stop: stick if |h| <= FS, else reverse), x = stroke_min / stroke_max
(impact: v -> -restitution v, rest below ``v_rest`` or when the hop would last < 1e-7 s; no
velocity is left at a stop), |h| = FS (breakaway / release from a stop).  Without friction
(FS = FD = 0) v = 0 is no event.  Input breakpoints restart the integrator.

``pseudo_dynamic`` is the seed paper's pseudo-dynamic scheme (Borello & Dalla Vedova): the same
equations integrated with a fixed step (symplectic Euler) from the closed valve until the state
stops changing; the damping (and mass) only serve the convergence, the transient has no
physical meaning.  The branch friction is a constant force +-friction.dynamic (see
``valvelut.lumped.steady``); the stops clamp x and zero v.  It returns a
:class:`valvelut.lumped.steady.SteadyPoint` (``method="pseudo-dynamic"``; ``residual`` = last velocity
[m/s]; status ``failed`` if the integration diverged).
"""
from __future__ import annotations

import math

import numpy as np

from .forces import adapt, sqrt_reg
from .steady import SteadyPoint, branch_friction


def bulk_modulus(cfg: dict, p):
    """Effective bulk modulus [Pa] at inlet gauge pressure p [Pa] (oil + isothermal free air).

    Air volume fraction a0 = fluid.air_fraction at atmospheric pressure; at absolute pressure
    P the air volume scales as P_atm/P, and 1/B_eff = (1 - a)/B + a/P, a the air fraction at P.
    """
    fl = cfg["fluid"]
    b = fl["bulk_modulus"]
    a0 = fl["air_fraction"]
    if a0 <= 0:
        return b + 0.0 * np.asarray(p, dtype=float)
    pabs = np.maximum(np.asarray(p, dtype=float) + fl["atmospheric_pressure"], 1e3)
    va = a0 * fl["atmospheric_pressure"] / pabs
    a = va / (1.0 - a0 + va)
    return 1.0 / ((1.0 - a) / b + a / pabs)


class _Hyd:
    """Scalar-fast constants of the hydraulic part."""

    def __init__(self, cfg: dict):
        h, fl, o = cfg["hydraulics"], cfg["fluid"], cfg["outlet"]
        self.cleak = h["leak_discharge_coefficient"] * h["leakage_area"] * math.sqrt(2.0 / fl["density"])
        self.kbyp = h["leak_coefficient"]
        self.p0 = o["pressure"]
        self.r = o["line_resistance"]
        self.vol = h["volume"]
        self.cfg = cfg
        self.air = fl["air_fraction"] > 0
        self.b = fl["bulk_modulus"]

    def leak(self, dp: float) -> float:
        return self.cleak * dp / math.sqrt(math.sqrt(dp * dp + 100.0)) + self.kbyp * dp

    def cap(self, p: float) -> float:
        """Hydraulic capacity V / B_eff [m3/Pa] (scalar form of :func:`bulk_modulus`)."""
        if not self.air:
            return self.vol / self.b
        fl = self.cfg["fluid"]
        a0, patm = fl["air_fraction"], fl["atmospheric_pressure"]
        pabs = max(p + patm, 1e3)
        va = a0 * patm / pabs
        a = va / (1.0 - a0 + va)
        return self.vol * ((1.0 - a) / self.b + a / pabs)


def pseudo_dynamic(cfg: dict, model, q: float, direction: str = "up", dt: float = 1e-6, t_end: float = 0.1,
                   damping: float | None = None, tol: float = 1e-9) -> SteadyPoint:
    """Seed paper's pseudo-dynamic steady scheme at inlet flow q [m3/s] (see module doc).

    ``damping`` [N s/m] replaces damping.viscous if given (it only affects the convergence).
    Stops early when |v| < tol*1 m/s and the relative pressure change per step < 1e-15 for
    1000 steps (the seed ran the full 0.1 s; ``tol=0`` forces that).
    """
    model = adapt(model, cfg)
    hy = _Hyd(cfg)
    sp, pop = cfg["spring"], cfg["poppet"]
    f0, k, m = sp["preload"], sp["stiffness"], pop["mass"]
    c = cfg["damping"]["viscous"] if damping is None else float(damping)
    fr = branch_friction(cfg, direction)
    xlo, xhi = pop["stroke_min"], pop["stroke_max"]
    area = model.seat_area
    x, v = xlo, 0.0
    p_out = hy.p0 + hy.r * q * q  # steady outlet (Q_out -> q); updated below with the actual outflow
    p = p_out
    n = int(round(t_end / dt))
    quiet = 0
    coeffs = model.coeffs1
    dref = math.pi * model.seat_diameter * math.sqrt(2.0 / model.density)
    status = "failed"
    for i in range(n):
        dp = p - p_out
        cd, cf = coeffs(x, dp, "quiet")
        qs = cd * dref * x * dp / (dp * dp + 100.0) ** 0.25
        qo = qs + hy.leak(dp)
        if hy.r:
            p_out = hy.p0 + hy.r * qo * abs(qo)
        dpdt = (q - qo - area * v) / hy.cap(p)
        a = (cf * dp * area - f0 - k * x - c * v - fr) / m
        p += dt * dpdt
        v += dt * a
        x += dt * v
        if x <= xlo:
            x, v = xlo, 0.0
        elif x >= xhi:
            x, v = xhi, 0.0
        if not math.isfinite(p):
            break
        if tol > 0 and abs(v) < tol and abs(dpdt * dt) < 1e-15 * max(abs(p), 1.0):
            quiet += 1
            if quiet > 1000:
                status = None
                break
        else:
            quiet = 0
    else:
        status = None
    dp = p - p_out
    if status is None:
        # strict query at the answer (OutOfTableError or a counted clamp)
        if q > 0 and x > 0:
            model.coefficients(x, dp)
        status = "closed" if x <= xlo else ("saturated" if x >= xhi else "open")
    return SteadyPoint(q=q, x=x, p=p, dp=dp, status=status, p_out=p_out, x_sensor=x + cfg["sensor"]["stroke_offset"],
                       direction=direction, method="pseudo-dynamic", residual=v)


# ====================================================================== hybrid transients

from dataclasses import dataclass, field  # noqa: E402

from valvelut.errors import ValveLutError  # noqa: E402

from . import friction as fr_  # noqa: E402
from .friction import REST_HI, REST_LO, SLIDE, STICK  # noqa: E402


@dataclass
class Transient:
    """Result of :func:`simulate` (arrays over the output samples, SI units).

    ``t`` [s], ``x`` true stroke [m], ``x_sensor`` = x + sensor.stroke_offset, ``v`` [m/s],
    ``p`` inlet [Pa gauge], ``p_out`` [Pa gauge], ``q_in``, ``q_out`` (seat + leak + bypass),
    ``q_seat``, ``q_leak`` [m3/s], ``mode`` (0 stick, 1 slide, 2 rest on seat, 3 rest at max
    stroke), ``events``: list of dicts ``{t, kind, x, v_before, v_after, h}`` with kind in
    ``stick, reverse, impact_lo, impact_hi, rest_lo, rest_hi, breakaway, release_lo,
    release_hi``; ``clamped``: LUT queries of the accepted trajectory outside the table
    (clamped); ``nfev``, ``segments``, ``wall`` [s].
    """

    t: np.ndarray
    x: np.ndarray
    v: np.ndarray
    p: np.ndarray
    p_out: np.ndarray
    q_in: np.ndarray
    q_out: np.ndarray
    q_seat: np.ndarray
    q_leak: np.ndarray
    mode: np.ndarray
    x_sensor: np.ndarray
    events: list = field(default_factory=list)
    clamped: int = 0
    nfev: int = 0
    segments: int = 0
    wall: float = 0.0
    input: str = "q_in"

    def count(self, kind: str) -> int:
        return sum(1 for e in self.events if e["kind"] == kind)

    def columns(self) -> dict:
        """Output columns in CLI units (s, mm, m/s, bar, l/min)."""
        return {"t_s": self.t, "x_mm": self.x_sensor * 1e3, "x_true_mm": self.x * 1e3, "v_m_s": self.v,
                "p_bar": self.p / 1e5, "p_out_bar": self.p_out / 1e5, "q_in_lpm": self.q_in * 6e4,
                "q_out_lpm": self.q_out * 6e4, "q_seat_lpm": self.q_seat * 6e4, "q_leak_lpm": self.q_leak * 6e4,
                "mode": self.mode}


class _System:
    """Right-hand sides and event functions of the hybrid model (scalar fast paths)."""

    def __init__(self, cfg, model, q_in, p_in, p_out=None):
        self.cfg = cfg
        self.model = model
        self.hy = _Hyd(cfg)
        sp, pop = cfg["spring"], cfg["poppet"]
        self.f0, self.k, self.m = sp["preload"], sp["stiffness"], pop["mass"]
        self.c = cfg["damping"]["viscous"]
        self.fs, self.fd = cfg["friction"]["static"], cfg["friction"]["dynamic"]
        self.xlo, self.xhi = pop["stroke_min"], pop["stroke_max"]
        # force resolution: |h| below this counts as balanced (round-off of the force sum)
        self.htol = 1e-10 * (abs(self.f0) + self.k * self.xhi + 1.0)
        self.fs_eff = self.fs + self.htol
        self.frictionless = self.fs == 0.0 and self.fd == 0.0
        self.e = pop["restitution"]
        self.area = model.seat_area
        self.q_in, self.p_in = q_in, p_in
        self.p_out = p_out  # callable outlet pressure [Pa gauge] of time, or None (outlet.pressure)
        self.nfev = 0
        self._qo = 0.0
        self._akey, self._aval = None, 0.0

    def hyd(self, x, p):
        """(dp, p_out, q_seat, q_leak, F) at stroke x and inlet pressure p."""
        hy = self.hy
        qf1 = self.model.qf1
        po = hy.p0
        if x < 0.0:  # trial states of the integrator just past the seat, before the event is located
            x = 0.0
        if hy.r == 0.0:
            dp = p - po
            qs, f = qf1(x, dp, "quiet")
            return dp, po, qs, hy.leak(dp), f
        po = hy.p0 + hy.r * self._qo * abs(self._qo)  # start from the last outflow
        for _ in range(60):  # Newton on phi(po) = po - p0 - R Q|Q|, Q = Q_out(p - po)
            dp = p - po
            qs, f = qf1(x, dp, "quiet")
            ql = hy.leak(dp)
            q = qs + ql
            phi = po - hy.p0 - hy.r * q * abs(q)
            dq = 0.5 * abs(q) / max(abs(dp), 1.0) + hy.kbyp  # dQ/d(dp) of an orifice
            step = phi / (1.0 + 2.0 * hy.r * abs(q) * dq)
            po -= step
            if abs(step) <= 1e-13 * (abs(p) + 1e5):
                break
        dp = p - po
        qs, f = qf1(x, dp, "quiet")
        ql = hy.leak(dp)
        self._qo = qs + ql
        return dp, po, qs, ql, f

    def active(self, t, y):
        """Active force h [N] (all but friction and stop reactions)."""
        x, v, p = y[0], y[1], y[2]
        key = (t, x, v, p)
        if key == self._akey:  # the two stick events ask for the same point
            return self._aval
        if self.p_in is not None:
            p = self.p_in(t)
        if self.p_out is not None:
            self.hy.p0 = self.p_out(t)
        f = self.hyd(x, p)[4]
        h = f - self.f0 - self.k * x - self.c * v
        self._akey, self._aval = key, h
        return h

    def rhs(self, s):
        """Right-hand side for sliding with direction s (+1/-1) or sticking (s = 0)."""
        m, area, fd = self.m, self.area, self.fd
        q_in, p_in, hy, p_out = self.q_in, self.p_in, self.hy, self.p_out
        f0, k, c = self.f0, self.k, self.c

        def fun(t, y):
            self.nfev += 1
            x, v, p = y[0], y[1], y[2]
            if p_in is not None:
                p = p_in(t)
            if p_out is not None:
                hy.p0 = p_out(t)
            dp, po, qs, ql, f = self.hyd(x, p)
            if s == 0:
                a = 0.0
                v = 0.0
            else:
                a = (f - f0 - k * x - c * v - s * fd) / m
            dpdt = 0.0 if p_in is not None else (q_in(t) - qs - ql - area * v) / hy.cap(p)
            return [v, a, dpdt]

        return fun


def _event(fn, direction):
    fn.terminal = True
    fn.direction = direction
    return fn


def _initial(sysm, t0, x0, v0, p0):
    cfg, model = sysm.cfg, sysm.model
    from .steady import solve as steady_solve

    if sysm.p_out is not None:
        sysm.hy.p0 = sysm.p_out(t0)
    if sysm.p_in is not None:
        p = sysm.p_in(t0)
        if x0 is None:
            # force balance at the imposed pressure (no friction), or a stop
            def g(x):
                return sysm.active(t0, [x, 0.0, p])

            if g(sysm.xlo) <= 0:
                x0 = sysm.xlo
            elif g(sysm.xhi) >= 0:
                x0 = sysm.xhi
            else:
                from scipy.optimize import brentq

                x0 = brentq(g, sysm.xlo, sysm.xhi, xtol=1e-15)
        return float(x0), float(v0), float(p)
    if x0 is None or p0 is None:
        st = steady_solve(cfg, model, sysm.q_in(t0))
        x0 = st.x if x0 is None else x0
        p0 = st.p if p0 is None else p0
    return float(x0), float(v0), float(p0)


def _mode_at_rest(sysm, t, y):
    x = y[0]
    h = sysm.active(t, y)
    where = "lo" if x <= sysm.xlo else ("hi" if x >= sysm.xhi else None)
    if where is None and sysm.frictionless:  # no friction: v = 0 is just a turning point
        return SLIDE, fr_.breakaway_sign(h), h
    if fr_.stays(h, sysm.fs_eff, where):
        return (REST_LO if where == "lo" else REST_HI if where == "hi" else STICK), 0.0, h
    return SLIDE, fr_.breakaway_sign(h), h


def simulate(cfg: dict, model, t_end: float, q_in=None, p_in=None, x0: float | None = None, v0: float = 0.0,
             p0: float | None = None, t0: float = 0.0, rtol: float = 1e-6, atol=None, method: str = "LSODA",
             max_step: float = np.inf, dt_out: float | None = None, v_rest: float = 1e-5,
             max_events: int = 200000, p_out=None) -> Transient:
    """Hybrid transient of the valve from t0 to t_end [s] (see module doc).

    Give exactly one input: ``q_in(t)`` [m3/s] (inlet flow into the capacity) or ``p_in(t)``
    [Pa gauge] (imposed inlet pressure; then p is not a state and q_in is an output).
    ``p_out(t)`` [Pa gauge] optionally replaces the constant outlet.pressure (the line
    resistance back pressure is added on top).
    Initial state: ``x0`` [m], ``v0`` [m/s], ``p0`` [Pa]; missing values from the steady point
    at the initial input.  Segments between events are integrated with ``solve_ivp`` (``method``,
    default LSODA, which switches to BDF where the capacity makes the system stiff) with terminal events for stop (v = 0),
    impacts at the stroke limits and breakaway/release (|h| = FS).  At an impact
    v -> -restitution v; below ``v_rest`` [m/s] the poppet rests on the stop (v = 0 exactly).
    ``dt_out``: uniform output samples (else the solver's steps).  LUT queries of the accepted
    trajectory outside the table raise OutOfTableError unless the model clamps (then counted
    in ``Transient.clamped``).
    """
    import time as _time

    from scipy.integrate import solve_ivp

    from .forces import adapt
    from .inputs import Constant

    wall0 = _time.perf_counter()
    if (q_in is None) == (p_in is None):
        raise ValveLutError("transient: give exactly one input, q_in(t) or p_in(t)")
    if not (t_end > t0):
        raise ValveLutError(f"transient: t_end ({t_end:g} s) must exceed t0 ({t0:g} s)")
    if isinstance(q_in, (int, float)):
        q_in = Constant(float(q_in))
    if isinstance(p_in, (int, float)):
        p_in = Constant(float(p_in))
    model = adapt(model, cfg)
    if isinstance(p_out, (int, float)):
        p_out = Constant(float(p_out))
    sysm = _System(cfg, model, q_in, p_in, p_out)
    x, v, p = _initial(sysm, t0, x0, v0, p0)
    xlo, xhi = sysm.xlo, sysm.xhi
    if not (xlo <= x <= xhi):
        raise ValveLutError(f"transient: initial stroke {x * 1e3:g} mm outside the stroke limits")
    sig = q_in if q_in is not None else p_in
    bp_all = list(getattr(sig, "breakpoints", [])) + list(getattr(p_out, "breakpoints", []) if p_out else [])
    bps = sorted(set(b for b in bp_all if t0 < b < t_end)) + [t_end]
    if atol is None:
        atol = [1e-9 * (xhi - xlo), 1e-7, 1.0]
    y = np.array([x, v, p], dtype=float)
    events = []
    if v != 0.0:
        mode, s = SLIDE, math.copysign(1.0, v)
    else:
        mode, s, h0 = _mode_at_rest(sysm, t0, y)
        if mode == SLIDE:
            kind = "release_lo" if x <= xlo else ("release_hi" if x >= xhi else "breakaway")
            events.append({"t": t0, "kind": kind, "x": x, "v_before": 0.0, "v_after": 0.0, "h": h0})
    ts, ys, modes = [np.array([t0])], [y[:, None].copy()], [np.array([mode])]
    t = t0
    segments = 0
    fs = sysm.fs + 2.0 * sysm.htol  # release threshold: a margin above the stick test (fs_eff)
    # event offsets, far below any physical resolution, so that a segment never starts on a root
    eps_x = 1e-16 * max(xhi, 1e-3)
    eps_v = 1e-13
    s_box = [1.0]
    t_out = None if dt_out is None else np.arange(t0, t_end + 0.5 * dt_out, dt_out)

    def ev_vzero(tt, yy):
        return yy[1] + s_box[0] * eps_v

    def ev_lo(tt, yy):
        return yy[0] - xlo + eps_x

    def ev_hi(tt, yy):
        return yy[0] - xhi - eps_x

    def ev_up(tt, yy):
        return sysm.active(tt, yy) - fs

    def ev_dn(tt, yy):
        return -sysm.active(tt, yy) - fs

    while t < t_end and len(events) < max_events:
        t_seg = next(b for b in bps if b > t + 1e-15 * max(1.0, abs(t))) if any(b > t for b in bps) else t_end
        if mode == SLIDE:
            fun = sysm.rhs(s)
            s_box[0] = s
            evs = [_event(ev_lo, -1), _event(ev_hi, 1)]
            if not sysm.frictionless:  # without friction no event is needed where v = 0
                evs.insert(0, _event(ev_vzero, -s))
        else:
            fun = sysm.rhs(0)
            evs = []
            if mode != REST_HI:
                evs.append(_event(ev_up, 1))
            if mode != REST_LO:
                evs.append(_event(ev_dn, 1))
            y[1] = 0.0
        te_ = None if t_out is None else t_out[(t_out > t) & (t_out <= t_seg)]
        kw = dict(method=method, events=evs, max_step=max_step, t_eval=te_ if te_ is not None and te_.size else None)
        try:
            sol = solve_ivp(fun, (t, t_seg), y, rtol=rtol, atol=atol, **kw)
        except ValueError:  # event root not bracketed on the dense output (round-off): other steps
            sol = solve_ivp(fun, (t, t_seg), y, rtol=rtol * 0.1, atol=np.asarray(atol) * 0.1, **kw)
        segments += 1
        if sol.status < 0:
            raise ValveLutError(f"transient: integrator failed at t = {t:.6g} s ({sol.message})")
        sol_t = np.asarray(sol.t, dtype=float)
        sol_y = np.asarray(sol.y, dtype=float).reshape(3, sol_t.size)
        if sol_t.size:
            keep = sol_t > t if t_out is None else np.ones(sol_t.size, bool)
            ts.append(sol_t[keep])
            ys.append(sol_y[:, keep])
            modes.append(np.full(int(keep.sum()), mode))
        if sol.status == 1 and len(events) > 20 and events[-20]["t"] >= t - 1e-12 * max(1.0, abs(t)):
            raise ValveLutError(f"transient: event cascade (Zeno) at t = {t:.9g} s, x = {y[0] * 1e3:.6g} mm; "
                                "last events: " + ", ".join(e["kind"] for e in events[-5:]))
        if sol.status == 1:
            hit = [i for i, te in enumerate(sol.t_events) if te.size]
            i = min(hit, key=lambda j: sol.t_events[j][0])
            te, ye = float(sol.t_events[i][0]), sol.y_events[i][0].copy()
            kind_fn = evs[i]
            t = te
            if mode == SLIDE:
                if kind_fn is ev_vzero:
                    ye[1] = 0.0
                    ye[0] = min(max(ye[0], xlo), xhi)
                    new, s_new, h = _mode_at_rest(sysm, te, ye)
                    events.append({"t": te, "kind": "stick" if new != SLIDE else "reverse", "x": ye[0],
                                   "v_before": 0.0, "v_after": 0.0, "h": h})
                    mode, s = new, s_new
                else:
                    lo = kind_fn is ev_lo
                    ye[0] = xlo if lo else xhi
                    vb = ye[1]
                    if (vb >= 0 if lo else vb <= 0):  # a hop below the integrator's resolution
                        vb = 0.0
                    va = -sysm.e * vb
                    h_in = sysm.active(te, ye)
                    # hop time 2|va| m / |h| (h pushing into the stop): below 1e-7 s it is a rest
                    push = -h_in if lo else h_in
                    hop = 2.0 * abs(va) * sysm.m / push if push > 0 else math.inf
                    bounce = abs(va) >= v_rest and hop > 1e-7
                    events.append({"t": te, "kind": "impact_lo" if lo else "impact_hi", "x": ye[0],
                                   "v_before": vb, "v_after": va if bounce else 0.0, "h": h_in})
                    if bounce:
                        ye[1] = va
                        mode, s = SLIDE, (1.0 if lo else -1.0)
                    else:
                        ye[1] = 0.0
                        new, s_new, h = _mode_at_rest(sysm, te, ye)
                        events.append({"t": te, "kind": ("rest_lo" if lo else "rest_hi") if new != SLIDE else
                                       ("release_lo" if lo else "release_hi"), "x": ye[0], "v_before": 0.0,
                                       "v_after": 0.0, "h": h})
                        mode, s = new, s_new
            else:
                ye[1] = 0.0
                h = sysm.active(te, ye)
                kind = {STICK: "breakaway", REST_LO: "release_lo", REST_HI: "release_hi"}[mode]
                events.append({"t": te, "kind": kind, "x": ye[0], "v_before": 0.0, "v_after": 0.0, "h": h})
                mode, s = SLIDE, fr_.breakaway_sign(h)
            y = ye
            ts.append(np.array([te]))
            ys.append(ye[:, None].copy())
            modes.append(np.array([mode]))
        else:
            t = t_seg
            y = sol_y[:, -1].copy() if sol_t.size else y
            if t_out is not None and (not sol_t.size or sol_t[-1] < t_seg):
                ts.append(np.array([t_seg]))
                ys.append(y[:, None].copy())
                modes.append(np.array([mode]))
            if mode == SLIDE and sysm.frictionless:
                # no v = 0 events without friction, so the sliding sign is not tracked and means
                # nothing: the poppet simply moves on (zeroing v here whenever it pointed the other
                # way threw away the velocity at input breakpoints, e.g. the end of a flow step)
                if y[1] != 0.0:
                    s = math.copysign(1.0, y[1])
            elif mode == SLIDE and y[1] * s <= 0:  # crossed zero exactly at a breakpoint
                y[1] = 0.0
                mode, s, _ = _mode_at_rest(sysm, t, y)
    if t < t_end:
        raise ValveLutError(f"transient: {len(events)} events before t = {t:.6g} s (max_events={max_events}); "
                            "the poppet chatters: raise max_events or shorten t_end")
    tt = np.concatenate(ts)
    yy = np.concatenate(ys, axis=1)
    md = np.concatenate(modes)
    if t_out is not None:  # keep the uniform samples (events stay in the events list)
        sel = np.isin(tt, t_out)
        sel[0] = True
        _, first = np.unique(tt[sel], return_index=True)
        idx = np.flatnonzero(sel)[first]
        tt, yy, md = tt[idx], yy[:, idx], md[idx]
    xs_ = np.clip(yy[0], xlo, xhi)
    vs_ = np.where(md == SLIDE, yy[1], 0.0)
    n = tt.size
    strict = not model.clamp
    if sysm.hy.r == 0.0:  # vectorised outputs
        from .steady import leak_flow

        p_ = np.array([p_in(tj) for tj in tt]) if p_in is not None else yy[2].copy()
        po_ = np.array([p_out(tj) for tj in tt]) if p_out is not None else np.full(n, sysm.hy.p0)
        dpv = p_ - po_
        qs_ = np.asarray(model.flow(xs_, dpv, "quiet"), dtype=float)
        ql_ = np.asarray(leak_flow(cfg, dpv), dtype=float)
    else:
        p_, po_, qs_, ql_, dpv = (np.empty(n) for _ in range(5))
        for j in range(n):
            pj = p_in(tt[j]) if p_in is not None else yy[2, j]
            if p_out is not None:
                sysm.hy.p0 = p_out(tt[j])
            dpv[j], po_[j], qs_[j], ql_[j], _ = sysm.hyd(xs_[j], pj)
            p_[j] = pj
    if q_in is not None:
        qin_ = np.array([q_in(tj) for tj in tt])
    else:
        qin_ = qs_ + ql_ + sysm.area * vs_
    sel = (xs_ > 0) & (dpv != 0)
    before = model.clamped
    if np.any(sel):  # the accepted trajectory must lie in the table (or is clamped and counted)
        model.coefficients(xs_[sel], dpv[sel], False if strict else True)
    clamped = model.clamped - before
    return Transient(t=tt, x=xs_, v=vs_, p=p_, p_out=po_, q_in=qin_, q_out=qs_ + ql_, q_seat=qs_, q_leak=ql_,
                     mode=md, x_sensor=xs_ + cfg["sensor"]["stroke_offset"], events=events, clamped=clamped,
                     nfev=sysm.nfev, segments=segments, wall=_time.perf_counter() - wall0,
                     input="q_in" if q_in is not None else "p_in")
