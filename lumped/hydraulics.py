"""Hydraulics of the valve: outlet back pressure, seat leak and bypass, the inlet capacity.

Public API (stable)::

    outlet_pressure(cfg, q_out) -> p_out         outlet.pressure + outlet.line_resistance Q|Q|
    leak_flow(cfg, dp) -> Q_leak + Q_bypass      seat leak + laminar bypass (vectorised)
    outflow(cfg, model, x, dp) -> Q_out          seat flow + seat leak + bypass
    dp_for_flow(cfg, model, x, q) -> dp          drop pushing the outflow q through the held stroke x
    bulk_modulus(cfg, p) -> B_eff [Pa]           oil + isothermal entrained air
    leak_constant(cfg) -> Cd_l A_l sqrt(2/rho)   [m3/s / Pa^0.5]
    Hydraulics(cfg)                              scalar fast paths of the transient simulator:
        .back_pressure(q_out) [Pa], .leak(dp), .seat_leak(dp) [m3/s], .cap(p) = V / B_eff(p) [m3/Pa],
        .p0, .r, .kbyp, .cleak, .vol

Units: x [m], dp = p - p_out [Pa], p [Pa gauge], flows [m3/s].  The seat leak is the orifice law
on hydraulics.leakage_area with hydraulics.leak_discharge_coefficient (so that x = 0 is defined)
and the regularised square root of ``valvelut.lumped.forces.sqrt_reg``; the bypass is laminar,
hydraulics.leak_coefficient * dp.  The inlet volume hydraulics.volume with the effective bulk
modulus is the first-order capacity C(p) = V / B_eff(p) of the transient model
(``valvelut.lumped.transient``).
"""
from __future__ import annotations

import math

import numpy as np
from scipy.optimize import brentq

from valvelut.errors import ValveLutError

from .forces import DP_REG, sqrt_reg

LPM = 1.0 / 60000.0  # m3/s per l/min
MM = 1.0e-3


def outlet_pressure(cfg: dict, q_out):
    """Outlet gauge pressure [Pa] = outlet.pressure + line_resistance * q_out^2."""
    o = cfg["outlet"]
    q_out = np.asarray(q_out, dtype=float)
    return o["pressure"] + o["line_resistance"] * q_out * np.abs(q_out)


def leak_constant(cfg: dict) -> float:
    """Seat-leak orifice constant Cd_l A_l sqrt(2 / rho) [m3/s per Pa^0.5]."""
    h = cfg["hydraulics"]
    return h["leak_discharge_coefficient"] * h["leakage_area"] * math.sqrt(2.0 / cfg["fluid"]["density"])


def leak_flow(cfg: dict, dp):
    """Seat leak (orifice law on hydraulics.leakage_area) + laminar bypass K dp [m3/s]."""
    return leak_constant(cfg) * sqrt_reg(dp) + cfg["hydraulics"]["leak_coefficient"] * np.asarray(dp, dtype=float)


def outflow(cfg: dict, model, x, dp, clamp=None):
    """Total flow leaving the inlet volume through the valve [m3/s] at stroke x and drop dp."""
    return model.flow(x, dp, clamp) + leak_flow(cfg, dp)


def dp_for_flow(cfg: dict, model, x: float, q: float, clamp="quiet", hy: "Hydraulics | None" = None) -> float:
    """Pressure drop [Pa] that pushes total outflow q through the valve held at stroke x.

    ``hy``: the :class:`Hydraulics` of ``cfg`` if the caller has it (saves building it per call)."""
    if q <= 0:
        return 0.0
    h = cfg["hydraulics"]
    if x <= 0 and h["leakage_area"] <= 0 and h["leak_coefficient"] <= 0:
        return math.inf

    hy = Hydraulics(cfg) if hy is None else hy
    seat_leak, kb = hy.seat_leak, hy.kbyp
    qf1 = model.qf1

    def resid(u):
        dp = u * u
        return qf1(x, dp, clamp)[0] + seat_leak(dp) + kb * dp - q

    # fixed-point start (exact for a pure orifice with constant Cd), then secant on u = sqrt(dp)
    u0 = 1.0e3
    r0 = resid(u0)
    u1 = u0 * q / (r0 + q) if r0 + q > 0 else u0 * 10.0
    for _ in range(60):
        r1 = resid(u1)
        if abs(r1) <= 1e-13 * q:
            return u1 * u1
        if r1 == r0:
            break
        u2 = u1 - r1 * (u1 - u0) / (r1 - r0)
        if not (u2 > 0 and math.isfinite(u2)):
            u2 = 0.5 * u1 if r1 > 0 else 2.0 * u1
        u0, r0, u1 = u1, r1, u2
    # fallback: bracket and Brent
    hi = 1.0e3
    while resid(hi) < 0:
        hi *= 4.0
        if hi > 1e12:
            raise ValveLutError(f"no pressure drop pushes {q / LPM:g} l/min through stroke {x / MM:g} mm")
    u = brentq(resid, 0.0, hi, xtol=1e-14, rtol=1e-14)
    return u * u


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


def node_capacity(vol: float, bulk: float, a0: float, patm: float, p: float) -> float:
    """Capacity V / B_eff(p) [m3/Pa] of a liquid volume ``vol`` of bulk modulus ``bulk`` with the entrained air
    fraction a0 at the atmospheric pressure patm (isothermal; scalar form of :func:`bulk_modulus`)."""
    if a0 <= 0.0:
        return vol / bulk
    pabs = max(p + patm, 1e3)
    va = a0 * patm / pabs
    a = va / (1.0 - a0 + va)
    return vol * ((1.0 - a) / bulk + a / pabs)


class Hydraulics:
    """Scalar-fast constants of the hydraulic part (see module doc).

    ``p0`` is the outlet pressure [Pa gauge] the back pressure is added to; the transient
    simulator sets it from its outlet signal p_out(t).
    """

    def __init__(self, cfg: dict):
        h, fl, o = cfg["hydraulics"], cfg["fluid"], cfg["outlet"]
        self.cleak = leak_constant(cfg)
        self.kbyp = h["leak_coefficient"]
        self.p0 = o["pressure"]
        self.r = o["line_resistance"]
        self.vol = h["volume"]
        self.air = fl["air_fraction"] > 0
        self.a0, self.patm = fl["air_fraction"], fl["atmospheric_pressure"]
        self.b = fl["bulk_modulus"]

    def back_pressure(self, q_out: float) -> float:
        """Outlet gauge pressure [Pa] at outflow q_out (scalar form of :func:`outlet_pressure`)."""
        return self.p0 + self.r * q_out * abs(q_out)

    def seat_leak(self, dp: float) -> float:
        """Seat leak alone [m3/s] at drop dp [Pa] (scalar; the steady solver's rounding)."""
        return self.cleak * dp / (dp * dp + DP_REG * DP_REG) ** 0.25

    def leak(self, dp: float) -> float:
        """Seat leak + bypass [m3/s] at drop dp [Pa] (scalar form of :func:`leak_flow`, the transient's
        rounding: sqrt(sqrt()) instead of the power 1/4 of :meth:`seat_leak`, kept so that no result
        changes in its last bit)."""
        return self.cleak * dp / math.sqrt(math.sqrt(dp * dp + DP_REG * DP_REG)) + self.kbyp * dp

    def cap(self, p: float) -> float:
        """Hydraulic capacity V / B_eff [m3/Pa] (scalar form of :func:`bulk_modulus`)."""
        if not self.air:
            return self.vol / self.b
        return node_capacity(self.vol, self.b, self.a0, self.patm, p)
