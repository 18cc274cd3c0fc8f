"""The seed paper's pseudo-dynamic steady scheme (Borello & Dalla Vedova).

Public API (stable)::

    pseudo_dynamic(cfg, model, q, direction="up", dt=1e-6, t_end=0.1, damping=None, tol=1e-9)
        -> valvelut.lumped.balance.SteadyPoint   (also via steady.solve(..., method="pseudo-dynamic"))

The equations of the transient model (``valvelut.lumped.transient``: the poppet's force balance
of ``valvelut.lumped.balance`` and the inlet capacity of ``valvelut.lumped.hydraulics``) are
integrated with a fixed step (symplectic Euler) from the closed valve until the state stops
changing; the damping (and mass) only serve the convergence, the transient has no physical
meaning.  The branch friction is a constant force +-friction.static (breakaway)
(:func:`valvelut.lumped.balance.branch_friction`); the stops clamp x and zero v.  It returns a
SteadyPoint (``method="pseudo-dynamic"``; ``residual`` = force balance residual [N] at the last
state, 0 at a stop).

Convergence (a point is only ``open``/``closed``/``saturated`` when it is met):

* settled: either the early stop (|v| < tol and the pressure change per step < 1e-15 relative for
  1000 steps), or, at t_end, over the last window (the last 5 % of the steps, at least 1000) the
  stroke amplitude (max - min)/2 <= ``SETTLE_X`` x (stroke_max - stroke_min) and the pressure
  amplitude <= ``SETTLE_P`` x max(p, 1 bar);
* balanced: the force residual f - F0 - k x - friction at the last state is within ``SETTLE_F`` x
  (F0 + k x + |friction|) (open), <= that (closed: the seat carries the rest) or >= minus that
  (saturated).

Otherwise the status is ``not_converged`` with ``reason`` (e.g. "still oscillating at t_end =
0.1 s: x amplitude 17.8 um, p amplitude 9.47 bar, residual 335 N (spring 285.1 N); use --method
direct (the steady answer), or more damping (--set damping.viscous=...)"; through the API a longer
``t_end`` may also help); a diverged integration (p or x not finite) is ``failed``.  Zero viscous
damping leaves the poppet and the inlet capacity of the reference valve in a limit cycle at 1-2
l/min (x 12-48 um, p -1.4..17.5 bar, the same every 10 ms: the flow forces do not damp it): that is
``not_converged``, the direct method gives the steady answer (8.01 bar).
"""
from __future__ import annotations

import dataclasses
import math

from valvelut.errors import ValveLutError

from .balance import Poppet, SteadyPoint, branch_friction
from .forces import adapt
from .hydraulics import Hydraulics

SETTLE_X = 1e-6  # stroke amplitude over the last window / stroke range
SETTLE_P = 1e-6  # pressure amplitude over the last window / max(p, 1 bar)
SETTLE_F = 1e-6  # force residual / spring force
REMEDY = "use --method direct (the steady answer), or more damping (--set damping.viscous=...)"


def pseudo_dynamic(cfg: dict, model, q: float, direction: str = "up", dt: float = 1e-6, t_end: float = 0.1,
                   damping: float | None = None, tol: float = 1e-9) -> SteadyPoint:
    """Seed paper's pseudo-dynamic steady scheme at inlet flow q [m3/s] (see module doc).

    ``damping`` [N s/m] replaces damping.viscous if given (it only affects the convergence).
    Stops early when |v| < tol*1 m/s and the relative pressure change per step < 1e-15 for
    1000 steps (the seed ran the full 0.1 s; ``tol=0`` forces that).  Status ``not_converged``
    or ``failed`` with a ``reason`` when the convergence criterion (module doc) is not met.
    """
    model = adapt(model, cfg)
    hy = Hydraulics(cfg)
    pop = Poppet.from_config(cfg)
    if damping is not None:
        pop = dataclasses.replace(pop, damping=float(damping))
    accel = pop.acceleration
    fr = branch_friction(cfg, direction)
    xlo, xhi = pop.stroke_min, pop.stroke_max
    area = model.seat_area
    x, v = xlo, 0.0
    p_out = hy.back_pressure(q)  # steady outlet (Q_out -> q); updated below with the actual outflow
    p = p_out
    n = int(round(t_end / dt)) if dt > 0 and math.isfinite(t_end / dt) else 0
    if n < 1000:
        raise ValveLutError(f"pseudo-dynamic scheme: t_end {t_end:g} s must be at least 1000 steps of dt {dt:g} s")
    quiet = 0
    coeffs = model.coeffs1
    dref = math.sqrt(2.0 / model.density)
    area_of = model.geometry.reference_area
    status = "failed"
    w0 = n - max(1000, n // 20)  # first step of the settling window
    xmin = pmin = math.inf
    xmax = pmax = -math.inf
    for i in range(n):
        dp = p - p_out
        cd, cf = coeffs(x, dp, "quiet")
        qs = cd * dref * area_of(x) * dp / (dp * dp + 100.0) ** 0.25
        qo = qs + hy.leak(dp)
        if hy.r:
            p_out = hy.back_pressure(qo)
        dpdt = (q - qo - area * v) / hy.cap(p)
        a = accel(cf * dp * area, x, v, fr)
        p += dt * dpdt
        v += dt * a
        x += dt * v
        if x <= xlo:
            x, v = xlo, 0.0
        elif x >= xhi:
            x, v = xhi, 0.0
        if not (math.isfinite(p) and math.isfinite(x)):
            break
        if i >= w0:
            xmin, xmax, pmin, pmax = min(xmin, x), max(xmax, x), min(pmin, p), max(pmax, p)
        if tol > 0 and abs(v) < tol and abs(dpdt * dt) < 1e-15 * max(abs(p), 1.0):
            quiet += 1
            if quiet > 1000:
                status = "quiet"
                break
        else:
            quiet = 0
    else:
        status = "t_end"
    dp = p - p_out
    if status == "failed":
        res, reason = 0.0, f"integration diverged at t = {(i + 1) * dt:.4g} s (p or x not finite); {REMEDY}"
    else:
        amp = (0.0, 0.0) if status == "quiet" else (0.5 * (xmax - xmin), 0.5 * (pmax - pmin))
        t = f"t = {(i + 1) * dt:.4g} s" if status == "quiet" else f"t_end = {n * dt:.4g} s"
        status, res, reason = _verdict(model, pop, fr, q, x, p, dp, amp, t)
    return SteadyPoint(q=q, x=x, p=p, dp=dp, status=status, p_out=p_out, x_sensor=pop.sensor(x),
                       direction=direction, method="pseudo-dynamic", residual=res, reason=reason)


def _verdict(model, pop: Poppet, fr: float, q: float, x: float, p: float, dp: float, amp, t: str):
    """(status, residual [N], reason) of the last state (x, p) at time ``t`` ("t_end = 0.1 s") by the convergence criterion
    of the module doc; ``amp`` = (x, p) amplitudes over the settling window (0, 0 after the early stop)."""
    xlo, xhi = pop.stroke_min, pop.stroke_max
    f = model.coeffs1(x, dp, "quiet")[1] * dp * model.seat_area
    spring = pop.spring(x) + abs(fr)
    res = f - pop.spring(x) - fr
    where = "closed" if x <= xlo else ("saturated" if x >= xhi else "open")
    tol_f = SETTLE_F * spring
    balanced = {"open": abs(res) <= tol_f, "closed": res <= tol_f, "saturated": res >= -tol_f}[where]
    ax, ap = amp
    settled = ax <= SETTLE_X * (xhi - xlo) and ap <= SETTLE_P * max(abs(p), 1e5)
    if not (settled and balanced):
        what = "still oscillating" if not settled else "not in force balance"
        return "not_converged", res, (f"{what} at {t}: x amplitude {ax * 1e6:.3g} um, p amplitude "
                                      f"{ap / 1e5:.3g} bar, residual {res:.3g} N (spring {spring:.4g} N); {REMEDY}")
    if q > 0 and x > 0:  # strict query at the answer (OutOfTableError or a counted clamp)
        model.coefficients(x, dp)
    return where, (res if where == "open" else 0.0), ""
