"""The hybrid integrator of a network with any number of moving parts (stick/slip, stops, impacts).

Each moving part i has its own mode: slide (sign s_i, friction -F_d s_i), stick (x fixed, friction
balances the active force h_i while |h_i| <= F_s), or rest at its lower / upper stop (the stop carries
the rest): Borello's dry friction with true stick (``valvelut.lumped.friction``, the thrust-regulator
paper's eq. (19) is the same logic).  Segments between events are integrated by
``scipy.integrate.solve_ivp`` with terminal events of every part: v_i = 0 (stop: stick or reverse),
x_i = stroke_min / stroke_max (impact: v -> -restitution v, rest below ``v_rest`` or when the hop would
last < 1e-7 s), |h_i| = F_s (breakaway / release).  Input breakpoints restart the integrator.  These
are the rules the relief valve always had (``valvelut.lumped.transient`` runs it here), per part.  The default
method is LSODA (the relief valve's), and Radau (implicit, L-stable) for a network with pipes: their have lightly damped water-hammer modes (laminar
friction of water), on which LSODA's switching took 10x more steps (the regulator's command sweep:
median step 6e-5 s against Radau's 5e-4 s, 8000 against 2100 evaluations for 1 s).

    simulate(net, t_end, y0, t0=0, rtol=1e-6, atol=None, method=None, max_step=inf, dt_out=None,
             v_rest=1e-5, max_events=200000, keep_partial=False) -> NetTransient
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from valvelut.errors import CaseFailedError

from .. import friction as fr_
from ..friction import REST_HI, REST_LO, SLIDE, STICK
from ..ivp import solve_ivp  # scipy's loop, events checked on floats: the same results, faster


class EventCascadeError(CaseFailedError):
    """Events pile up at one instant (Zeno: a part chattering on a stop or in stick-slip faster than the
    run resolves); ``valvelut.lumped.stability`` classes such a cell as chattering."""


def output_times(t0: float, t_end: float, dt_out: float) -> np.ndarray:
    """Uniform output times t0, t0 + dt_out, ... that end exactly at t_end (the last interval may be
    shorter; a sample within 1e-9 dt_out of t_end is t_end itself)."""
    n = int(math.floor((t_end - t0) / dt_out + 1e-9))
    t = t0 + dt_out * np.arange(n + 1)
    t = t[t < t_end - 1e-9 * dt_out]
    return np.append(t, t_end)


def run_keeping(run, bps, t_end: float, max_events: int, keep_partial: bool, **ivp) -> tuple[str, str]:
    """Run a hybrid integration (``HybridRun``): ("complete", "") or, when it failed and ``keep_partial``,
    ("failed", why, with the time the samples reach); else the failure raises."""
    try:
        run.run(bps, t_end, max_events, **ivp)
    except CaseFailedError as exc:
        if not keep_partial:
            raise
        return "failed", f"{exc}; samples kept up to t = {run.t:.6g} s of {t_end:g} s"
    return "complete", ""


@dataclass
class NetTransient:
    """Samples of a network transient: ``t`` [s], ``y`` (state x samples), ``modes`` (parts x samples), events
    ``{t, kind, part, x, v_before, v_after, h}``, and ``out`` the named outputs per sample (p_<node>,
    q_<link>, x_<part>, ...) in SI."""

    t: np.ndarray
    y: np.ndarray
    modes: np.ndarray
    out: dict
    events: list = field(default_factory=list)
    nfev: int = 0
    segments: int = 0
    wall: float = 0.0
    status: str = "complete"
    reason: str = ""
    stopped: tuple | None = None  # (t, y) where the caller's ``until`` event ended the run
    njev: int = 0  # Jacobians the implicit method built (by finite differences: one rhs evaluation per state)

    def count(self, kind: str, part: str | None = None) -> int:
        return sum(1 for e in self.events if e["kind"] == kind and (part is None or e["part"] == part))


def _event(fn, direction):
    fn.terminal = True
    fn.direction = direction
    return fn


class _Part:
    """Per-part constants of the integration."""

    def __init__(self, law):
        self.xlo, self.xhi = law.stroke_min, law.stroke_max
        self.fs, self.fd = law.static_friction, law.dynamic_friction
        self.m, self.e = law.mass, law.restitution
        self.frictionless = self.fs == 0.0 and self.fd == 0.0
        self.htol = 1e-10 * (abs(law.preload) + law.stiffness * self.xhi + 1.0)
        self.fs_eff = self.fs + self.htol


class HybridRun:
    """The state of one hybrid integration of a network: modes and signs per part, samples, events."""

    def __init__(self, net, t0: float, y, t_end: float, dt_out, v_rest: float, until=None,
                 label: str = "network transient"):
        self.net = net
        self.label = label  # the head of its error messages
        self.until = until  # (fun(t, y), direction, t_arm): a terminal event of the caller that ends the run
        self.stopped = None  # (t, y) where it did
        self.P = [_Part(p.law) for p in net.parts]
        self.t, self.y = t0, np.asarray(y, dtype=float).copy()
        self.v_rest = v_rest
        self.events: list = []
        n = net.n_parts
        self.mode = [SLIDE] * n
        self.s = [1.0] * n
        for i in range(n):
            v = self.y[2 * i + 1]
            if v != 0.0:
                self.s[i] = math.copysign(1.0, v)
            else:
                self._settle(i, t0, self.y, initial=True)
        self.ts, self.ys = [np.array([t0])], [self.y[:, None].copy()]
        self.ms = [np.array(self.mode)[:, None]]
        self.segments = 0
        self.njev = 0
        self.t_out = None if dt_out is None else output_times(t0, t_end, dt_out)

    # ---- modes --------------------------------------------------------------------------------
    def _where(self, i, x):
        p = self.P[i]
        return "lo" if x <= p.xlo else ("hi" if x >= p.xhi else None)

    def _settle(self, i, t, y, initial=False, kind_if_slide=None):
        """Part i at v = 0: stick / rest at a stop, or slide off; records the event."""
        p = self.P[i]
        y[2 * i + 1] = 0.0
        h = self.net.active(t, self._masked(y), i)
        where = self._where(i, y[2 * i])
        if where is None and p.frictionless:
            self.mode[i], self.s[i] = SLIDE, fr_.breakaway_sign(h)
            return
        if fr_.stays(h, p.fs_eff, where):
            self.mode[i], self.s[i] = (REST_LO if where == "lo" else REST_HI if where == "hi" else STICK), 0.0
        else:
            self.mode[i], self.s[i] = SLIDE, fr_.breakaway_sign(h)
            if initial:
                kind = "release_lo" if where == "lo" else ("release_hi" if where == "hi" else "breakaway")
                self._record(t, kind, i, y, h)
        return h

    def _masked(self, y):
        y = y.copy()
        for i, m in enumerate(self.mode):
            if m != SLIDE:
                y[2 * i + 1] = 0.0
        return y

    def _record(self, t, kind, i, y, h, vb=0.0, va=0.0):
        self.events.append({"t": t, "kind": kind, "part": self.net.part_names[i], "x": float(y[2 * i]),
                            "v_before": vb, "v_after": va, "h": float(h)})

    def _signs(self):
        return [self.s[i] if self.mode[i] == SLIDE else 0 for i in range(len(self.mode))]

    # ---- events -------------------------------------------------------------------------------
    def _events(self):
        evs, tags = [], []
        net = self.net
        for i, p in enumerate(self.P):
            if self.mode[i] == SLIDE:
                s = self.s[i]
                eps_x, eps_v = 1e-16 * max(p.xhi, 1e-3), 1e-13
                if not p.frictionless:
                    evs.append(_event(lambda t, y, i=i, s=s: y[2 * i + 1] + s * eps_v, -s))
                    tags.append(("vzero", i))
                evs.append(_event(lambda t, y, i=i, lo=p.xlo, e=eps_x: y[2 * i] - lo + e, -1))
                tags.append(("lo", i))
                evs.append(_event(lambda t, y, i=i, hi=p.xhi, e=eps_x: y[2 * i] - hi - e, 1))
                tags.append(("hi", i))
            else:
                fs = p.fs + 2.0 * p.htol
                if self.mode[i] != REST_HI:
                    evs.append(_event(lambda t, y, i=i, fs=fs: net.active(t, y, i) - fs, 1))
                    tags.append(("up", i))
                if self.mode[i] != REST_LO:
                    evs.append(_event(lambda t, y, i=i, fs=fs: -net.active(t, y, i) - fs, 1))
                    tags.append(("dn", i))
        if self.until is not None and self.t >= self.until[2]:
            fun, direction, _ = self.until
            evs.append(_event(lambda t, y, f=fun: f(t, y), direction))
            tags.append(("until", -1))
        return evs, tags

    def run(self, bps, t_end, max_events, **ivp):
        while self.t < t_end and len(self.events) < max_events and self.stopped is None:
            t = self.t
            later = [b for b in bps if b > t + 1e-15 * max(1.0, abs(t))]
            t_seg = later[0] if later else t_end
            sol, tags = self.segment(t_seg, **ivp)
            ev = self.events
            if sol.status == 1 and len(ev) > 20 and ev[-20]["t"] >= t - 1e-12 * max(1.0, abs(t)):
                raise EventCascadeError(f"{self.label}: event cascade (Zeno) at t = {t:.9g} s; last events: "
                                        + ", ".join(f"{e['part']}:{e['kind']}" for e in ev[-5:]))
            if sol.status == 1:
                hit = [k for k, te in enumerate(sol.t_events) if te.size]
                k = min(hit, key=lambda j: sol.t_events[j][0])
                te, ye = float(sol.t_events[k][0]), sol.y_events[k][0].copy()
                self.t = te
                if tags[k][0] == "until":
                    self.y = ye
                    self._sample(te, ye)
                    self.stopped = (te, ye)
                    return
                self.on_event(tags[k], te, ye)
                self.y = ye
                self._sample(te, ye)
            else:
                self.t = t_seg
                if sol.t.size:
                    self.y = sol.y[:, -1].copy()
                if self.t_out is not None and (not sol.t.size or sol.t[-1] < t_seg):
                    self._sample(t_seg, self.y)
                for i, p in enumerate(self.P):  # a part that crossed v = 0 exactly at a breakpoint
                    if self.mode[i] == SLIDE:
                        v = self.y[2 * i + 1]
                        if p.frictionless:
                            if v != 0.0:
                                self.s[i] = math.copysign(1.0, v)
                        elif v * self.s[i] <= 0:
                            self._settle(i, t_seg, self.y)

    def _sample(self, t, y):
        self.ts.append(np.array([t]))
        self.ys.append(self._masked(y)[:, None])
        self.ms.append(np.array(self.mode)[:, None])

    def segment(self, t_seg, method, rtol, atol, max_step):
        net, t, y = self.net, self.t, self._masked(self.y)
        fun = net.segment_rhs(self._signs())  # the constants as compiled at the start: no copy per segment
        evs, tags = self._events()
        t_out = self.t_out
        te_ = None if t_out is None else t_out[(t_out > t) & (t_out <= t_seg)]
        kw = dict(method=method, events=evs or None, max_step=max_step,
                  t_eval=te_ if te_ is not None and te_.size else None)
        try:
            sol = solve_ivp(fun, (t, t_seg), y, rtol=rtol, atol=atol, **kw)
        except ValueError:  # an event root not bracketed on the dense output (round-off)
            sol = solve_ivp(fun, (t, t_seg), y, rtol=rtol * 0.1, atol=np.asarray(atol) * 0.1, **kw)
        self.segments += 1
        self.njev += int(getattr(sol, "njev", 0) or 0)
        if sol.status < 0:
            raise CaseFailedError(f"{self.label}: integrator failed at t = {t:.6g} s ({sol.message})")
        sol_t = np.asarray(sol.t, dtype=float)
        if sol_t.size:
            keep = sol_t > t if t_out is None else np.ones(sol_t.size, bool)
            yk = np.asarray(sol.y, dtype=float).reshape(net.size, sol_t.size)[:, keep]
            self.ts.append(sol_t[keep])
            self.ys.append(yk)
            self.ms.append(np.repeat(np.array(self.mode)[:, None], int(keep.sum()), axis=1))
        return sol, tags

    def on_event(self, tag, te, ye):
        kind, i = tag
        p = self.P[i]
        if kind == "vzero":
            ye[2 * i] = min(max(ye[2 * i], p.xlo), p.xhi)
            h = self._settle(i, te, ye)
            self._record(te, "stick" if self.mode[i] != SLIDE else "reverse", i, ye, h if h is not None else 0.0)
            return
        if kind in ("up", "dn"):
            ye[2 * i + 1] = 0.0
            h = self.net.active(te, self._masked(ye), i)
            name = {STICK: "breakaway", REST_LO: "release_lo", REST_HI: "release_hi"}[self.mode[i]]
            self._record(te, name, i, ye, h)
            self.mode[i], self.s[i] = SLIDE, fr_.breakaway_sign(h)
            return
        lo = kind == "lo"
        ye[2 * i] = p.xlo if lo else p.xhi
        vb = ye[2 * i + 1]
        if (vb >= 0 if lo else vb <= 0):
            vb = 0.0
        va = -p.e * vb
        h_in = self.net.active(te, ye, i)
        push = -h_in if lo else h_in
        hop = 2.0 * abs(va) * p.m / push if push > 0 else math.inf
        bounce = abs(va) >= self.v_rest and hop > 1e-7
        self._record(te, "impact_lo" if lo else "impact_hi", i, ye, h_in, vb, va if bounce else 0.0)
        if bounce:
            ye[2 * i + 1] = va
            self.mode[i], self.s[i] = SLIDE, (1.0 if lo else -1.0)
            return
        h = self._settle(i, te, ye)
        name = ("rest_lo" if lo else "rest_hi") if self.mode[i] != SLIDE else ("release_lo" if lo else "release_hi")
        self._record(te, name, i, ye, h if h is not None else 0.0)


def default_atol(net) -> np.ndarray:
    """Absolute tolerances per state: 1e-9 of each stroke range, 1e-7 m/s, 1 Pa, 1e-9 m3/s."""
    atol = []
    for p in net.parts:
        atol += [1e-9 * (p.law.stroke_max - p.law.stroke_min), 1e-7]
    atol += [1.0] * len(net.cap_nodes) + [1e-9] * len(net.inertial)
    return np.array(atol)


def simulate(net, t_end: float, y0, t0: float = 0.0, rtol: float = 1e-6, atol=None, method: str | None = None,
             max_step: float = np.inf, dt_out: float | None = None, v_rest: float = 1e-5,
             max_events: int = 200000, keep_partial: bool = False, until=None,
             outputs_wanted: bool = True, stop_at_max_events: bool = False, label: str = "network transient",
             hint: str = ": raise --max-events, shorten --t-end or add damping") -> NetTransient:
    """Hybrid transient of ``net`` from the state ``y0`` at t0 to t_end [s] (see module doc).

    ``until=(fun, direction, t_arm)``: a terminal event fun(t, y) = 0 (crossed in ``direction``), armed from
    t_arm on, that ends the run early (``NetTransient.stopped`` is then its (t, y)).  More than ``max_events``
    events raise CaseFailedError (``label`` heads the message, ``hint`` ends it) unless ``keep_partial`` or
    ``stop_at_max_events`` (then ``status`` is "truncated")."""
    wall0, nfev0 = time.perf_counter(), net.nfev
    net.recompile()  # the fast path's constants as they are now (a caller may have changed a link or part)
    method = method or ("Radau" if net.inertial else "LSODA")
    if not (t_end > t0):
        raise CaseFailedError(f"{label}: t_end ({t_end:g} s) must exceed t0 ({t0:g} s)")
    y0 = np.asarray(y0, dtype=float)
    for i, p in enumerate(net.parts):
        lo, hi = p.law.stroke_min, p.law.stroke_max
        y0[2 * i] = min(max(y0[2 * i], lo), hi)
    extra = [until[2]] if until is not None else []
    bps = sorted({b for b in net.breakpoints() + extra if t0 < b < t_end}) + [t_end]
    atol = default_atol(net) if atol is None else atol
    run = HybridRun(net, t0, y0, t_end, dt_out, v_rest, until, label)
    status, reason = run_keeping(run, bps, t_end, max_events, keep_partial, method=method, rtol=rtol, atol=atol,
                                 max_step=max_step)
    if status == "complete" and run.t < t_end and run.stopped is None:
        status = "truncated"
        reason = (f"{label}: {len(run.events)} events before t = {run.t:.6g} s of {t_end:g} s "
                  f"(max_events={max_events}){hint}")
        if not (keep_partial or stop_at_max_events):
            raise CaseFailedError(reason)
    tt = np.concatenate(run.ts)
    yy = np.concatenate(run.ys, axis=1)
    mm = np.concatenate(run.ms, axis=1)
    if run.t_out is not None:
        sel = np.isin(tt, run.t_out)
        sel[0] = True
        _, first = np.unique(tt[sel], return_index=True)
        idx = np.flatnonzero(sel)[first]
        tt, yy, mm = tt[idx], yy[:, idx], mm[:, idx]
    out = outputs(net, tt, yy) if outputs_wanted else {}
    return NetTransient(t=tt, y=yy, modes=mm, out=out, events=run.events, nfev=net.nfev - nfev0, segments=run.segments,
                        wall=time.perf_counter() - wall0, status=status, reason=reason, stopped=run.stopped,
                        njev=run.njev)


def outputs(net, tt, yy) -> dict:
    """The named outputs of ``net`` at every sample (arrays)."""
    one = net.recompile().outputs if getattr(net, "fast", False) else net.outputs  # one check of the constants
    rows = [one(tt[j], yy[:, j]) for j in range(tt.size)]
    return {k: np.array([r[k] for r in rows]) for k in (rows[0] if rows else {})}
