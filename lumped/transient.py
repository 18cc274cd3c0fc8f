"""Hybrid transients of the poppet and the inlet volume: the relief valve as a network.

Public API (stable)::

    simulate(cfg, model, t_end, q_in=... | p_in=..., x0=None, v0=0, p0=None, t0=0, rtol=1e-6,
             atol=None, method="LSODA", max_step=inf, dt_out=None, v_rest=1e-5,
             max_events=200000, p_out=None) -> Transient
    Transient: arrays t, x, x_sensor, v, p, p_out, q_in, q_out, q_seat, q_leak, mode; events;
        clamped; nfev; segments; wall; .columns() (CLI units), .count(kind)
    EventCascadeError, output_times: ``valvelut.lumped.network.hybrid``'s (their home), named here too

Model (SI; x [m] true stroke, v [m/s], p [Pa gauge] inlet pressure)::

    m x''  = F(x, p - p_out) - (F0 + k x) - c v - F_fric          (poppet, valvelut.lumped.balance)
    C(p) p' = Q_in - Q_out(x, p - p_out) - A_seat v                (1st-order hydraulic capacity)
    C(p)   = V / B_eff(p)                                          (valvelut.lumped.hydraulics)

with F from the force model, Q_out = seat flow + seat leak + bypass, p_out = outlet.pressure (or
``p_out(t)``) + outlet.line_resistance Q_out^2 (a junction behind the seat and a quadratic line), and B_eff
lowered by entrained air (``bulk_modulus``, ``fluid.air_fraction``).  Inputs are functions of time
(``valvelut.lumped.inputs``): Q_in(t) into the capacity, or an imposed p_in(t) (then the inlet is a
pressure boundary and Q_in = seat + leak + A_seat v is an output).

The valve is the network of its standard sections (``valvelut.lumped.network.build.relief_parts``:
supply -> inlet -> seat [+ leak] -> outlet [port -> line]) and is integrated by the one hybrid
integrator of every network (``valvelut.lumped.network.hybrid``): Borello's dry friction (seed eq. 6,
``valvelut.lumped.friction``) with true stick, modes slide / stick / rest on the seat / at the upper
stop, terminal events v = 0 (stick or reverse), x = stroke_min / stroke_max (impact: v -> -restitution v,
rest below ``v_rest`` or when the hop would last < 1e-7 s), |h| = FS (breakaway / release).  Without
friction (FS = FD = 0) v = 0 is no event.  Input breakpoints restart the integrator.

The seed paper's pseudo-dynamic steady scheme integrates the same equations with a fixed step:
``valvelut.lumped.pseudo``.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from valvelut.errors import CaseFailedError, ValveLutError

from . import steady
from .balance import Poppet
from .forces import adapt, query_marks
from .friction import SLIDE
from .hydraulics import leak_flow
from .inputs import Constant
from .network import build, hybrid
from .network.hybrid import EventCascadeError, output_times

__all__ = ["EventCascadeError", "Transient", "output_times", "simulate"]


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
    net = build.network(cfg, model, relief_inlet="flow" if q_in is not None else "pressure")
    if q_in is not None:
        net.set_signal("supply", q_in)
    else:
        net.set_signal("inlet", p_in)
    if p_out is not None:
        net.set_signal("outlet", p_out)
    net.recompile()
    y0 = _initial(cfg, model, net, t0, x0, v0, p0)
    law = net.parts[0].law
    xlo, xhi = law.stroke_min, law.stroke_max
    if not (xlo <= y0[0] <= xhi):
        raise ValveLutError(f"transient: initial stroke {y0[0] * 1e3:g} mm outside the stroke limits")
    if atol is None:
        atol = [1e-9 * (xhi - xlo), 1e-7, 1.0]
    atol = np.asarray(atol, dtype=float)
    if atol.size > 1:
        atol = atol[:net.size]  # an imposed inlet pressure is no state
    nt = hybrid.simulate(net, t_end, y0, t0=t0, rtol=rtol, atol=atol, method=method, max_step=max_step, dt_out=dt_out,
                         v_rest=v_rest, max_events=max_events, keep_partial=keep_partial,
                         stop_at_max_events=stop_at_max_events, outputs_wanted=False, label="transient",
                         hint="; the poppet chatters: raise --max-events (max_events), shorten --t-end or add damping "
                              "(damping.viscous)")
    if law.static_friction == 0.0 == law.dynamic_friction and y0[1] == 0.0 and xlo < y0[0] < xhi:
        # the relief valve's event list starts with the frictionless poppet set free at rest (it always did)
        nt.events.insert(0, {"t": t0, "kind": "breakaway", "part": "poppet", "x": y0[0], "v_before": 0.0,
                             "v_after": 0.0, "h": net.active(t0, y0, 0)})
    tr = _result(cfg, net, nt, q_in)
    tr.wall = time.perf_counter() - wall0
    return tr


def _initial(cfg: dict, model, net, t0: float, x0, v0: float, p0) -> list:
    """The initial state (x, v[, p]): the steady point at the initial input where x0 / p0 are missing (with
    an imposed inlet pressure: the frictionless force balance, or a stop)."""
    law = net.parts[0].law
    if "supply" not in net.signals:
        if x0 is None:
            def g(x):
                return net.active(t0, [x, 0.0], 0)

            if g(law.stroke_min) <= 0:
                x0 = law.stroke_min
            elif g(law.stroke_max) >= 0:
                x0 = law.stroke_max
            else:
                from scipy.optimize import brentq

                x0 = brentq(g, law.stroke_min, law.stroke_max, xtol=1e-15)
        return [float(x0), float(v0)]
    if x0 is None or p0 is None:
        q = net.signals["supply"](t0)
        st = steady.solve(cfg, model, q)
        if st.status in ("not_converged", "failed"):
            raise CaseFailedError(f"transient: no initial steady state at {q * 6e4:g} l/min ({st.reason})")
        x0 = st.x if x0 is None else x0
        p0 = st.p if p0 is None else p0
    return [float(x0), float(v0), float(p0)]


def _result(cfg: dict, net, nt, q_in) -> Transient:
    """The Transient of a finished network run: flows at the samples, strict table check, per-row marks."""
    seat = next(lk for lk in net.links if lk.name == "seat")
    model = seat.model
    law = net.parts[0].law
    tt, md = nt.t, nt.modes[0]
    yy = nt.y.copy()
    xs_ = yy[0] = np.clip(yy[0], law.stroke_min, law.stroke_max)
    vs_ = yy[1] = np.where(md == SLIDE, yy[1], 0.0)
    if net.junctions:  # the back pressure of the line resistance: the network's junction at every sample
        out = hybrid.outputs(net, tt, yy)
        p_, po_, qs_ = out["p_inlet"], out["p_port"], out["q_seat"]
        ql_ = out["q_leak"] if "q_leak" in out else np.zeros(tt.size)
    else:  # vectorised: the seat's table and the leak law over all samples
        sig = net.signals
        p_ = yy[2].copy() if q_in is not None else np.array([sig["inlet"](tj) for tj in tt])
        po_ = np.array([sig["outlet"](tj) for tj in tt])
        qs_ = np.asarray(model.flow(xs_, p_ - po_, "quiet"), dtype=float)
        ql_ = np.asarray(leak_flow(cfg, p_ - po_), dtype=float)
    dpv = p_ - po_
    qin_ = np.array([q_in(tj) for tj in tt]) if q_in is not None else qs_ + ql_ + seat.seat_area * vs_
    sel = (xs_ > 0) & (dpv != 0)
    before = model.clamped
    if np.any(sel):  # the accepted trajectory must lie in the table (or is clamped and counted)
        getattr(model, "check", model.coefficients)(xs_[sel], dpv[sel], bool(model.clamp))  # no values needed
    src, rows = query_marks(model, xs_, dpv)
    return Transient(t=tt, x=xs_, v=vs_, p=p_, p_out=po_, q_in=qin_, q_out=qs_ + ql_, q_seat=qs_, q_leak=ql_,
                     mode=md, x_sensor=Poppet.from_config(cfg).sensor(xs_), events=nt.events,
                     clamped=model.clamped - before, source=src, clamped_rows=rows, nfev=nt.nfev,
                     segments=nt.segments, truncated=nt.status != "complete", status=nt.status, reason=nt.reason,
                     input="q_in" if q_in is not None else "p_in")
