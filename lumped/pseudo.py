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
SteadyPoint (``method="pseudo-dynamic"``; ``residual`` = last velocity [m/s]; status ``failed``
if the integration diverged).
"""
from __future__ import annotations

import dataclasses
import math

from .balance import Poppet, SteadyPoint, branch_friction
from .forces import adapt
from .hydraulics import Hydraulics


def pseudo_dynamic(cfg: dict, model, q: float, direction: str = "up", dt: float = 1e-6, t_end: float = 0.1,
                   damping: float | None = None, tol: float = 1e-9) -> SteadyPoint:
    """Seed paper's pseudo-dynamic steady scheme at inlet flow q [m3/s] (see module doc).

    ``damping`` [N s/m] replaces damping.viscous if given (it only affects the convergence).
    Stops early when |v| < tol*1 m/s and the relative pressure change per step < 1e-15 for
    1000 steps (the seed ran the full 0.1 s; ``tol=0`` forces that).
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
    n = int(round(t_end / dt))
    quiet = 0
    coeffs = model.coeffs1
    dref = math.sqrt(2.0 / model.density)
    area_of = model.geometry.reference_area
    status = "failed"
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
    return SteadyPoint(q=q, x=x, p=p, dp=dp, status=status, p_out=p_out, x_sensor=pop.sensor(x),
                       direction=direction, method="pseudo-dynamic", residual=v)
