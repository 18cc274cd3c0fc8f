"""Hybrid transients of the poppet and the inlet volume.

Public API (stable)::

    simulate(cfg, model, t_end, q_in=... | p_in=..., x0=None, v0=0, p0=None, t0=0, rtol=1e-6,
             atol=None, method="LSODA", max_step=inf, dt_out=None, v_rest=1e-5,
             max_events=200000, p_out=None) -> Transient
    Transient: arrays t, x, x_sensor, v, p, p_out, q_in, q_out, q_seat, q_leak, mode; events;
        clamped; nfev; segments; wall; .columns() (CLI units), .count(kind)
    System(cfg, model, q_in, p_in, p_out=None): the right-hand sides of the hybrid model
        (.rhs(s) -> f(t, y) for sliding with sign s or sticking, s = 0; .active(t, y) the active
        force; .hyd(x, p)); ``valvelut.lumped.stability`` linearises it.

Model (SI; x [m] true stroke, v [m/s], p [Pa gauge] inlet pressure)::

    m x''  = F(x, p - p_out) - (F0 + k x) - c v - F_fric          (poppet, valvelut.lumped.balance)
    C(p) p' = Q_in - Q_out(x, p - p_out) - A_seat v                (1st-order hydraulic capacity)
    C(p)   = V / B_eff(p)                                          (valvelut.lumped.hydraulics)

with F from the force model, Q_out = seat flow + seat leak + bypass (``valvelut.lumped.hydraulics.outflow``),
p_out = outlet.pressure (or ``p_out(t)``) + outlet.line_resistance Q_out^2 (solved implicitly),
and B_eff lowered by entrained air (``bulk_modulus``, ``fluid.air_fraction``).  Inputs are
functions of time (``valvelut.lumped.inputs``): Q_in(t) into the capacity, or an imposed p_in(t).

Dry friction is Borello's model (seed eq. 6, ``valvelut.lumped.friction``) with true stick: the
simulator is hybrid, with modes slide (friction -FD sgn v), stick (x fixed, friction balances
the active force h while |h| <= FS) and rest on the seat / at the upper stop (the stop carries
the rest).  Segments between events are integrated by ``scipy.integrate.solve_ivp``'s loop
(``valvelut.lumped.ivp``: its event checks on floats) with
terminal events: v = 0 (stop: stick if |h| <= FS, else reverse), x = stroke_min / stroke_max
(impact: v -> -restitution v, rest below ``v_rest`` or when the hop would last < 1e-7 s; no
velocity is left at a stop), |h| = FS (breakaway / release from a stop).  Without friction
(FS = FD = 0) v = 0 is no event.  Input breakpoints restart the integrator.

The seed paper's pseudo-dynamic steady scheme integrates the same equations with a fixed step:
``valvelut.lumped.pseudo``.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from valvelut.errors import CaseFailedError, ValveLutError

from . import friction as fr_
from . import steady
from .balance import Poppet
from .forces import adapt, query_marks
from .friction import REST_HI, REST_LO, SLIDE, STICK
from .hydraulics import Hydraulics, leak_flow
from .inputs import Constant
from .ivp import solve_ivp  # scipy's loop, events checked on floats: the same results, faster


class EventCascadeError(CaseFailedError):
    """Events pile up at one instant (Zeno: a poppet chattering on a stop or in stick-slip faster than the
    run resolves); ``valvelut.lumped.stability`` classes such a cell as chattering."""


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
    source: np.ndarray | None = None  # per row: cfd | law (below the first CFD stroke) | analytic
    clamped_rows: np.ndarray | None = None  # per row: 1 where the state's LUT query was clamped
    truncated: bool = False  # ended before t_end (max_events, or a failure kept with keep_partial=True)
    reason: str = ""  # why it ended before t_end (empty when it reached t_end)
    status: str = "complete"  # complete | truncated (max_events) | failed (integrator failure, event cascade)

    def count(self, kind: str) -> int:
        return sum(1 for e in self.events if e["kind"] == kind)

    def columns(self) -> dict:
        """Output columns in CLI units (s, mm, m/s, bar, l/min)."""
        return {"t_s": self.t, "x_mm": self.x_sensor * 1e3, "x_true_mm": self.x * 1e3, "v_m_s": self.v,
                "p_bar": self.p / 1e5, "p_out_bar": self.p_out / 1e5, "q_in_lpm": self.q_in * 6e4,
                "q_out_lpm": self.q_out * 6e4, "q_seat_lpm": self.q_seat * 6e4, "q_leak_lpm": self.q_leak * 6e4,
                "mode": self.mode,
                "source": self.source if self.source is not None else np.full(len(self.t), "analytic"),
                "clamped": (self.clamped_rows if self.clamped_rows is not None
                            else np.zeros(len(self.t), dtype=int))}


class System:
    """Right-hand sides and event functions of the hybrid model (scalar fast paths)."""

    def __init__(self, cfg, model, q_in, p_in, p_out=None):
        self.cfg = cfg
        self.model = model
        self.hy = Hydraulics(cfg)
        self.pop = pop = Poppet.from_config(cfg)
        self.m = pop.mass
        self.fs, self.fd = pop.static_friction, pop.dynamic_friction
        self.xlo, self.xhi = pop.stroke_min, pop.stroke_max
        # force resolution: |h| below this counts as balanced (round-off of the force sum)
        self.htol = 1e-10 * (abs(pop.preload) + pop.stiffness * self.xhi + 1.0)
        self.fs_eff = self.fs + self.htol
        self.frictionless = self.fs == 0.0 and self.fd == 0.0
        self.e = pop.restitution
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
        po = hy.back_pressure(self._qo)  # start from the last outflow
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
        x, v, p = y.tolist() if isinstance(y, np.ndarray) else (y[0], y[1], y[2])  # floats: cheaper arithmetic
        key = (t, x, v, p)
        if key == self._akey:  # the two stick events ask for the same point
            return self._aval
        if self.p_in is not None:
            p = self.p_in(t)
        if self.p_out is not None:
            self.hy.p0 = self.p_out(t)
        f = self.hyd(x, p)[4]
        h = self.pop.active(f, x, v)
        self._akey, self._aval = key, h
        return h

    def rhs(self, s):
        """Right-hand side for sliding with direction s (+1/-1) or sticking (s = 0)."""
        area, fd = self.area, self.fd
        q_in, p_in, hy, p_out = self.q_in, self.p_in, self.hy, self.p_out
        accel = self.pop.acceleration

        def fun(t, y):
            self.nfev += 1
            x, v, p = y.tolist()  # Python floats: the same values, several times cheaper arithmetic than numpy scalars
            if p_in is not None:
                p = p_in(t)
            if p_out is not None:
                hy.p0 = p_out(t)
            dp, po, qs, ql, f = self.hyd(x, p)
            if s == 0:
                a = 0.0
                v = 0.0
            else:
                a = accel(f, x, v, s * fd)
            dpdt = 0.0 if p_in is not None else (q_in(t) - qs - ql - area * v) / hy.cap(p)
            return [v, a, dpdt]

        return fun


def _event(fn, direction):
    fn.terminal = True
    fn.direction = direction
    return fn


def _initial(sysm, t0, x0, v0, p0):
    cfg, model = sysm.cfg, sysm.model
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
        st = steady.solve(cfg, model, sysm.q_in(t0))
        if st.status in ("not_converged", "failed"):
            raise CaseFailedError(f"transient: no initial steady state at {sysm.q_in(t0) * 6e4:g} l/min ({st.reason})")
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


def _event_record(t, kind, x, h, v_before=0.0, v_after=0.0):
    return {"t": t, "kind": kind, "x": x, "v_before": v_before, "v_after": v_after, "h": h}


class _Run:
    """The state of one hybrid integration: mode, sliding sign, samples and events."""

    def __init__(self, sysm: System, t0: float, y, t_end: float, dt_out, v_rest: float):
        self.sysm = sysm
        self.t, self.y = t0, y
        self.v_rest = v_rest
        self.events = []
        xlo, xhi = sysm.xlo, sysm.xhi
        x, v = y[0], y[1]
        if v != 0.0:
            self.mode, self.s = SLIDE, math.copysign(1.0, v)
        else:
            self.mode, self.s, h0 = _mode_at_rest(sysm, t0, y)
            if self.mode == SLIDE:
                kind = "release_lo" if x <= xlo else ("release_hi" if x >= xhi else "breakaway")
                self.events.append(_event_record(t0, kind, x, h0))
        self.ts, self.ys, self.modes = [np.array([t0])], [y[:, None].copy()], [np.array([self.mode])]
        self.segments = 0
        self.t_out = None if dt_out is None else output_times(t0, t_end, dt_out)
        fs = sysm.fs + 2.0 * sysm.htol  # release threshold: a margin above the stick test (fs_eff)
        # event offsets, far below any physical resolution, so that a segment never starts on a root
        eps_x = 1e-16 * max(xhi, 1e-3)
        eps_v = 1e-13
        s_box = self.s_box = [1.0]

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

        self.ev_vzero, self.ev_lo, self.ev_hi, self.ev_up, self.ev_dn = ev_vzero, ev_lo, ev_hi, ev_up, ev_dn

    def sample(self, t, y):
        """Add the sample (t, y) in the current mode."""
        self.ts.append(np.array([t]))
        self.ys.append(y[:, None].copy())
        self.modes.append(np.array([self.mode]))

    def run(self, bps, t_end, max_events, **ivp):
        """Integrate segment after segment until t_end (or max_events events)."""
        events = self.events
        while self.t < t_end and len(events) < max_events:
            t = self.t
            t_seg = next(b for b in bps if b > t + 1e-15 * max(1.0, abs(t))) if any(b > t for b in bps) else t_end
            sol, evs, sol_t, sol_y = self.segment(t_seg, **ivp)
            if sol.status == 1 and len(events) > 20 and events[-20]["t"] >= t - 1e-12 * max(1.0, abs(t)):
                raise EventCascadeError(f"transient: event cascade (Zeno) at t = {t:.9g} s, "
                                        f"x = {self.y[0] * 1e3:.6g} mm; last events: "
                                        + ", ".join(e["kind"] for e in events[-5:]))
            if sol.status == 1:
                hit = [i for i, te in enumerate(sol.t_events) if te.size]
                i = min(hit, key=lambda j: sol.t_events[j][0])
                te, ye = float(sol.t_events[i][0]), sol.y_events[i][0].copy()
                self.t = te
                if self.mode == SLIDE:
                    self.slide_event(evs[i], te, ye)
                else:
                    self.release(te, ye)
                self.y = ye
                self.sample(te, ye)
            else:
                self.segment_end(t_seg, sol_t, sol_y)

    def segment(self, t_seg, method, rtol, atol, max_step):
        """Integrate the current mode from self.t to t_seg (stopping at its first event)."""
        sysm, t, y = self.sysm, self.t, self.y
        if self.mode == SLIDE:
            fun = sysm.rhs(self.s)
            self.s_box[0] = self.s
            evs = [_event(self.ev_lo, -1), _event(self.ev_hi, 1)]
            if not sysm.frictionless:  # without friction no event is needed where v = 0
                evs.insert(0, _event(self.ev_vzero, -self.s))
        else:
            fun = sysm.rhs(0)
            evs = []
            if self.mode != REST_HI:
                evs.append(_event(self.ev_up, 1))
            if self.mode != REST_LO:
                evs.append(_event(self.ev_dn, 1))
            y[1] = 0.0
        t_out = self.t_out
        te_ = None if t_out is None else t_out[(t_out > t) & (t_out <= t_seg)]
        kw = dict(method=method, events=evs, max_step=max_step, t_eval=te_ if te_ is not None and te_.size else None)
        try:
            sol = solve_ivp(fun, (t, t_seg), y, rtol=rtol, atol=atol, **kw)
        except ValueError:  # event root not bracketed on the dense output (round-off): other steps
            sol = solve_ivp(fun, (t, t_seg), y, rtol=rtol * 0.1, atol=np.asarray(atol) * 0.1, **kw)
        self.segments += 1
        if sol.status < 0:
            raise CaseFailedError(f"transient: integrator failed at t = {t:.6g} s ({sol.message})")
        sol_t = np.asarray(sol.t, dtype=float)
        sol_y = np.asarray(sol.y, dtype=float).reshape(3, sol_t.size)
        if sol_t.size:
            keep = sol_t > t if t_out is None else np.ones(sol_t.size, bool)
            self.ts.append(sol_t[keep])
            self.ys.append(sol_y[:, keep])
            self.modes.append(np.full(int(keep.sum()), self.mode))
        return sol, evs, sol_t, sol_y

    def slide_event(self, kind_fn, te, ye):
        """A sliding segment ended on an event: v = 0 (stick or reverse) or a stop (impact)."""
        sysm, xlo, xhi = self.sysm, self.sysm.xlo, self.sysm.xhi
        if kind_fn is self.ev_vzero:
            ye[1] = 0.0
            ye[0] = min(max(ye[0], xlo), xhi)
            new, s_new, h = _mode_at_rest(sysm, te, ye)
            self.events.append(_event_record(te, "stick" if new != SLIDE else "reverse", ye[0], h))
            self.mode, self.s = new, s_new
            return
        lo = kind_fn is self.ev_lo
        ye[0] = xlo if lo else xhi
        vb = ye[1]
        if (vb >= 0 if lo else vb <= 0):  # a hop below the integrator's resolution
            vb = 0.0
        va = -sysm.e * vb
        h_in = sysm.active(te, ye)
        # hop time 2|va| m / |h| (h pushing into the stop): below 1e-7 s it is a rest
        push = -h_in if lo else h_in
        hop = 2.0 * abs(va) * sysm.m / push if push > 0 else math.inf
        bounce = abs(va) >= self.v_rest and hop > 1e-7
        self.events.append(_event_record(te, "impact_lo" if lo else "impact_hi", ye[0], h_in, vb,
                                         va if bounce else 0.0))
        if bounce:
            ye[1] = va
            self.mode, self.s = SLIDE, (1.0 if lo else -1.0)
            return
        ye[1] = 0.0
        new, s_new, h = _mode_at_rest(sysm, te, ye)
        kind = ("rest_lo" if lo else "rest_hi") if new != SLIDE else ("release_lo" if lo else "release_hi")
        self.events.append(_event_record(te, kind, ye[0], h))
        self.mode, self.s = new, s_new

    def release(self, te, ye):
        """A resting segment (stick or at a stop) ended: |h| reached the static friction."""
        ye[1] = 0.0
        h = self.sysm.active(te, ye)
        kind = {STICK: "breakaway", REST_LO: "release_lo", REST_HI: "release_hi"}[self.mode]
        self.events.append(_event_record(te, kind, ye[0], h))
        self.mode, self.s = SLIDE, fr_.breakaway_sign(h)

    def segment_end(self, t_seg, sol_t, sol_y):
        """A segment reached its end time (an input breakpoint or t_end) without an event."""
        self.t = t_seg
        y = self.y = sol_y[:, -1].copy() if sol_t.size else self.y
        if self.t_out is not None and (not sol_t.size or sol_t[-1] < t_seg):
            self.sample(t_seg, y)
        if self.mode == SLIDE and self.sysm.frictionless:
            # no v = 0 events without friction, so the sliding sign is not tracked and means
            # nothing: the poppet simply moves on (zeroing v here whenever it pointed the other
            # way threw away the velocity at input breakpoints, e.g. the end of a flow step)
            if y[1] != 0.0:
                self.s = math.copysign(1.0, y[1])
        elif self.mode == SLIDE and y[1] * self.s <= 0:  # crossed zero exactly at a breakpoint
            y[1] = 0.0
            self.mode, self.s, _ = _mode_at_rest(self.sysm, t_seg, y)


def output_times(t0: float, t_end: float, dt_out: float) -> np.ndarray:
    """Uniform output times t0, t0 + dt_out, ... that end exactly at t_end (the last interval may be
    shorter; a sample within 1e-9 dt_out of t_end is t_end itself)."""
    n = int(math.floor((t_end - t0) / dt_out + 1e-9))
    t = t0 + dt_out * np.arange(n + 1)
    t = t[t < t_end - 1e-9 * dt_out]
    return np.append(t, t_end)


def _signals(q_in, p_in, p_out, t0, t_end):
    """Check the inputs and turn numbers into constant signals."""
    if (q_in is None) == (p_in is None):
        raise ValveLutError("transient: give exactly one input, q_in(t) or p_in(t)")
    if not (t_end > t0):
        raise ValveLutError(f"transient: t_end ({t_end:g} s) must exceed t0 ({t0:g} s)")
    if isinstance(q_in, (int, float)):
        q_in = Constant(float(q_in))
    if isinstance(p_in, (int, float)):
        p_in = Constant(float(p_in))
    if isinstance(p_out, (int, float)):
        p_out = Constant(float(p_out))
    return q_in, p_in, p_out


def simulate(cfg: dict, model, t_end: float, q_in=None, p_in=None, x0: float | None = None, v0: float = 0.0,
             p0: float | None = None, t0: float = 0.0, rtol: float = 1e-6, atol=None, method: str = "LSODA",
             max_step: float = np.inf, dt_out: float | None = None, v_rest: float = 1e-5,
             max_events: int = 200000, p_out=None, stop_at_max_events: bool = False,
             keep_partial: bool = False) -> Transient:
    """Hybrid transient of the valve from t0 to t_end [s] (see module doc).

    Give exactly one input: ``q_in(t)`` [m3/s] (inlet flow into the capacity) or ``p_in(t)``
    [Pa gauge] (imposed inlet pressure; then p is not a state and q_in is an output).
    ``p_out(t)`` [Pa gauge] optionally replaces the constant outlet.pressure (the line
    resistance back pressure is added on top).
    Initial state: ``x0`` [m], ``v0`` [m/s], ``p0`` [Pa]; missing values from the steady point
    at the initial input.  Segments between events are integrated with ``solve_ivp`` (``method``,
    default LSODA, which switches to BDF where the capacity makes the system stiff) with terminal
    events for stop (v = 0), impacts at the stroke limits and breakaway/release (|h| = FS).  At an impact
    v -> -restitution v; below ``v_rest`` [m/s] the poppet rests on the stop (v = 0 exactly).
    ``dt_out``: uniform output samples (else the solver's steps).  LUT queries of the accepted
    trajectory outside the table raise OutOfTableError unless the model clamps (then counted
    in ``Transient.clamped``).  More than ``max_events`` events (a poppet chattering on its seat)
    raise ValveLutError, or with ``stop_at_max_events`` end the run there (``Transient.truncated``).
    """
    wall0 = time.perf_counter()
    q_in, p_in, p_out = _signals(q_in, p_in, p_out, t0, t_end)
    model = adapt(model, cfg)
    sysm = System(cfg, model, q_in, p_in, p_out)
    x, v, p = _initial(sysm, t0, x0, v0, p0)
    xlo, xhi = sysm.xlo, sysm.xhi
    if not (xlo <= x <= xhi):
        raise ValveLutError(f"transient: initial stroke {x * 1e3:g} mm outside the stroke limits")
    sig = q_in if q_in is not None else p_in
    bp_all = list(getattr(sig, "breakpoints", [])) + list(getattr(p_out, "breakpoints", []) if p_out else [])
    bps = sorted(set(b for b in bp_all if t0 < b < t_end)) + [t_end]
    if atol is None:
        atol = [1e-9 * (xhi - xlo), 1e-7, 1.0]
    run = _Run(sysm, t0, np.array([x, v, p], dtype=float), t_end, dt_out, v_rest)
    status, reason = run_keeping(run, bps, t_end, max_events, keep_partial, method=method, rtol=rtol, atol=atol,
                                 max_step=max_step)
    if status == "complete" and run.t < t_end:
        status = "truncated"
        reason = (f"transient: {len(run.events)} events before t = {run.t:.6g} s of {t_end:g} s (max_events="
                  f"{max_events}); the poppet chatters: raise --max-events (max_events), shorten --t-end or add damping (damping.viscous)")
        if not (stop_at_max_events or keep_partial):
            raise CaseFailedError(reason)
    tr = _result(sysm, run, wall0)
    tr.truncated = status != "complete"
    tr.status, tr.reason = status, reason
    return tr


def run_keeping(run, bps, t_end: float, max_events: int, keep_partial: bool, **ivp) -> tuple[str, str]:
    """Run a hybrid integration (this module's ``_Run`` or a network's ``HybridRun``): ("complete", "") or, when
    it failed and ``keep_partial``, ("failed", why, with the time the samples reach); else the failure raises."""
    try:
        run.run(bps, t_end, max_events, **ivp)
    except CaseFailedError as exc:
        if not keep_partial:
            raise
        return "failed", f"{exc}; samples kept up to t = {run.t:.6g} s of {t_end:g} s"
    return "complete", ""


def _result(sysm: System, run: _Run, wall0: float) -> Transient:
    """The Transient of a finished run: samples (uniform ones if dt_out), flows, strict table check."""
    cfg, model, q_in, p_in, p_out = sysm.cfg, sysm.model, sysm.q_in, sysm.p_in, sysm.p_out
    tt = np.concatenate(run.ts)
    yy = np.concatenate(run.ys, axis=1)
    md = np.concatenate(run.modes)
    t_out = run.t_out
    if t_out is not None:  # keep the uniform samples (events stay in the events list)
        sel = np.isin(tt, t_out)
        sel[0] = True
        _, first = np.unique(tt[sel], return_index=True)
        idx = np.flatnonzero(sel)[first]
        tt, yy, md = tt[idx], yy[:, idx], md[idx]
    xs_ = np.clip(yy[0], sysm.xlo, sysm.xhi)
    vs_ = np.where(md == SLIDE, yy[1], 0.0)
    n = tt.size
    strict = not model.clamp
    if sysm.hy.r == 0.0:  # vectorised outputs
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
        getattr(model, "check", model.coefficients)(xs_[sel], dpv[sel], False if strict else True)  # no values needed
    clamped = model.clamped - before
    src, rows = query_marks(model, xs_, dpv)
    return Transient(t=tt, x=xs_, v=vs_, p=p_, p_out=po_, q_in=qin_, q_out=qs_ + ql_, q_seat=qs_, q_leak=ql_,
                     mode=md, x_sensor=sysm.pop.sensor(xs_), events=run.events, clamped=clamped,
                     source=src, clamped_rows=rows,
                     nfev=sysm.nfev, segments=run.segments, wall=time.perf_counter() - wall0,
                     input="q_in" if q_in is not None else "p_in")
