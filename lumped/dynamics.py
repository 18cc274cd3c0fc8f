"""Dynamics of the poppet and the inlet volume: pseudo-dynamic steady scheme (seed paper).

The hybrid transient simulator (stick/slip/impact events) is in :mod:`lumped.transient`.

Model (SI; x [m] true stroke, v [m/s], p [Pa gauge] inlet pressure)::

    m x''  = F(x, p - p_out) - (F0 + k x) - c v - F_fric          (poppet)
    C(p) p' = Q_in - Q_out(x, p - p_out) - A_seat v                (1st-order hydraulic capacity)
    C(p)   = V / B_eff(p)

with F from the force model, Q_out = seat flow + seat leak + bypass (``lumped.steady.outflow``),
p_out = outlet.pressure + outlet.line_resistance Q_out^2, and B_eff lowered by entrained air
(:func:`bulk_modulus`).

``pseudo_dynamic(cfg, model, q, direction, dt=1e-6, t_end=0.1)`` is the seed paper's
pseudo-dynamic scheme (Borello & Dalla Vedova): the same equations integrated with a fixed step
(symplectic Euler) from the closed valve until the state stops changing; the damping (and mass)
only serve the convergence, the transient has no physical meaning.  The branch friction is a
constant force +-friction.dynamic (see ``lumped.steady``); the stops clamp x and zero v.
Returns a :class:`lumped.steady.SteadyPoint` (``method="pseudo-dynamic"``); its ``residual`` is
the last velocity [m/s]; status ``failed`` if the integration diverged.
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
        return self.cleak * dp / (dp * dp + 100.0) ** 0.25 + self.kbyp * dp

    def cap(self, p: float) -> float:
        """Hydraulic capacity V / B_eff [m3/Pa]."""
        if not self.air:
            return self.vol / self.b
        return self.vol / float(bulk_modulus(self.cfg, p))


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
