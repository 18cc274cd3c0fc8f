"""Steady operating points of the relief valve (force balance + flow equation).

Public API (stable)::

    solve(cfg, model, q, direction="up", method="direct", **opts) -> SteadyPoint
    characteristic(cfg, model, q_array, direction="up", method="direct", **opts) -> Characteristic
    orifice_pressure(cfg, model, q, x) -> p      (held stroke, no spring; vectorised)
    saturation_flow(cfg, model, direction="up") -> q at which x reaches poppet.stroke_max
    outflow, leak_flow, outlet_pressure, dp_for_flow   (from ``valvelut.lumped.hydraulics``)
    SteadyPoint, branch_friction                       (from ``valvelut.lumped.balance``)

Units: q [m3/s] inlet flow, x [m] true stroke, p [Pa gauge] inlet pressure, dp = p - p_out [Pa].

Equations (steady, all the inlet flow leaves through the valve, Q_out = q):

* outlet: p_out = outlet.pressure + outlet.line_resistance * q^2 (back pressure of the line);
* flow: q = model.flow(x, dp) + Cd_l A_l sqrt(2 dp/rho) + K dp, with A_l =
  hydraulics.leakage_area (seat leak, so that x = 0 is defined), Cd_l =
  hydraulics.leak_discharge_coefficient, K = hydraulics.leak_coefficient (laminar bypass);
* force: model.force(x, dp) = spring.preload + spring.stiffness * x + s * friction.static,
  s = +1 for ``direction="up"`` (approached from lower flow: the poppet is pushed open, friction
  pushes down), s = -1 for ``"down"``.  So the up branch with friction F is the frictionless
  branch with the preload raised by F (a loop of width 2F/A_eff in p, seed b).  The branches are
  the *breakaway* curves: the pressure at which a poppet at rest at stroke x starts to move, so
  the static friction friction.static is used.  With friction.static > friction.dynamic a slow
  flow sweep (``valvelut.lumped.transient``) sticks and slips: its p(q) is a sawtooth whose peaks
  touch the up branch on the way up (and whose troughs touch the down branch on the way down)
  and lies between the branches otherwise; with friction.static = friction.dynamic it follows
  the branches.  The spring law and the branch friction are those of ``valvelut.lumped.balance``
  (``branch_friction``).
* stops: if the balance cannot be met in [poppet.stroke_min, poppet.stroke_max] the point is
  ``closed`` (at stroke_min, the seat carries the rest) or ``saturated`` (at stroke_max).

The fluid of ``cfg`` is applied to the model by ``valvelut.lumped.forces.adapt`` (viscosity through the
gap Reynolds number), so ``--set fluid.viscosity=...`` acts here.

``method="direct"``: nested root finding (flow equation for dp at a given x, then the force
balance for x with Brent's method, tolerance ~1e-12 relative).  ``method="pseudo-dynamic"``:
the seed paper's scheme (``valvelut.lumped.pseudo.pseudo_dynamic``: fixed-step integration of the
dynamic equations with the branch friction as a constant force, damping only used to converge).

:class:`SteadyPoint` fields: ``q, x (true stroke), x_sensor (= x + sensor.stroke_offset), p, dp,
p_out, status ("open" | "closed" | "saturated" | "not_converged" | "failed"), direction, method,
residual`` (force balance residual [N], 0 for stops), ``reason`` (why a point is not_converged or
failed; empty otherwise).  An ``open`` point has |residual| <= SETTLE_F x spring force; a direct
solve whose residual is larger (Brent's method not converged, a jump of the fluid force) is
``not_converged``, one without a finite pressure drop ``failed``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

import numpy as np
from scipy.optimize import brentq

from valvelut.errors import ValveLutError

from .balance import Poppet, SteadyPoint, branch_friction
from .forces import LutForceModel, adapt, query_marks
from .hydraulics import LPM, MM, Hydraulics, dp_for_flow, leak_flow, outflow, outlet_pressure
from .pseudo import pseudo_dynamic

BAR = 1.0e5
SETTLE_F = 1e-6  # an open point's force residual must be within this fraction of the spring force

# the steady API keeps offering the hydraulic functions and the point type it returns
__all__ = ["BAR", "LPM", "MM", "DIRECTIONS", "METHODS", "SteadyPoint", "Characteristic", "solve", "characteristic",
           "characteristic_band", "orifice_pressure", "saturation_flow", "outflow", "leak_flow", "outlet_pressure",
           "dp_for_flow", "branch_friction"]

DIRECTIONS = ("up", "down")
METHODS = ("direct", "pseudo-dynamic")


@dataclass
class Characteristic:
    """Arrays over the requested flows (same names as :class:`SteadyPoint`)."""

    q: np.ndarray
    x: np.ndarray
    p: np.ndarray
    dp: np.ndarray
    status: list
    p_out: np.ndarray
    x_sensor: np.ndarray
    direction: str = "up"
    method: str = "direct"
    residual: np.ndarray = field(default_factory=lambda: np.zeros(0))
    points: list = field(default_factory=list)
    source: list = field(default_factory=list)  # per point: cfd | law (near-closed law) | analytic
    clamped: list = field(default_factory=list)  # per point: 1 where its LUT query was clamped

    def rows(self) -> list[dict]:
        """CSV rows in CLI units: q_lpm, p_bar, x_mm (sensor), x_true_mm, dp_bar, p_out_bar, direction,
        method, status, source (cfd | law | analytic), clamped (0 | 1)."""
        src = self.source or ["analytic"] * len(self.points)
        clp = self.clamped or [0] * len(self.points)
        return [{"q_lpm": pt.q / LPM, "p_bar": pt.p / BAR, "x_mm": pt.x_sensor / MM, "x_true_mm": pt.x / MM,
                 "dp_bar": pt.dp / BAR, "p_out_bar": pt.p_out / BAR, "direction": pt.direction,
                 "method": pt.method, "status": pt.status, "source": s, "clamped": int(c)}
                for pt, s, c in zip(self.points, src, clp)]


# ------------------------------------------------------------------ held stroke

def orifice_pressure(cfg: dict, model, q, x):
    """Inlet gauge pressure [Pa] for inlet flow q [m3/s] at a held stroke x [m] (no spring).

    This is the bench of seed (a): the stroke is set by a screw.  Vectorised over q and x.
    """
    model = adapt(model, cfg)
    q_arr, x_arr = np.broadcast_arrays(np.asarray(q, dtype=float), np.asarray(x, dtype=float))
    out = np.empty(q_arr.shape)
    hy = Hydraulics(cfg)
    for i, (qi, xi) in enumerate(zip(q_arr.ravel(), x_arr.ravel())):
        if xi < 0:
            raise ValveLutError(f"stroke {xi / MM:g} mm is negative")
        dp = dp_for_flow(cfg, model, float(xi), float(qi), hy=hy)
        if xi > 0 and 0 < dp < math.inf:
            model.coeffs1(float(xi), dp)  # strict check of the final query (OutOfTableError / counted clamp)
        out.ravel()[i] = hy.back_pressure(qi) + dp
    return float(out) if out.ndim == 0 else out


# ------------------------------------------------------------------ steady solve

def _check(q, direction, method):
    if direction not in DIRECTIONS:
        raise ValveLutError(f"direction {direction!r} is not up or down")
    if method not in METHODS:
        raise ValveLutError(f"method {method!r} is not direct or pseudo-dynamic")
    if not (math.isfinite(q) and q >= 0):
        raise ValveLutError(f"flow {q / LPM:g} l/min must be >= 0")


def solve(cfg: dict, model, q: float, direction: str = "up", method: str = "direct", **opts) -> SteadyPoint:
    """Steady point at inlet flow q [m3/s] (see module doc). ``opts`` go to the pseudo-dynamic scheme."""
    q = float(q)
    _check(q, direction, method)
    model = adapt(model, cfg)
    if method == "pseudo-dynamic":
        return pseudo_dynamic(cfg, model, q, direction=direction, **opts)
    return _solve_direct(cfg, model, q, direction)


def _solve_direct(cfg, model, q, direction) -> SteadyPoint:
    pop = Poppet.from_config(cfg)
    spring = pop.spring
    fr = branch_friction(cfg, direction)
    x_lo, x_hi = pop.stroke_min, pop.stroke_max
    hy = Hydraulics(cfg)
    p_out = hy.back_pressure(q)  # all the inlet flow leaves through the valve

    def g(x):
        dp = dp_for_flow(cfg, model, x, q, hy=hy)
        if not math.isfinite(dp):
            return math.inf
        return model.qf1(x, dp, "quiet")[1] - spring(x) - fr

    def point(x, status, res=None, dp=None, reason=""):
        if dp is None:
            dp = dp_for_flow(cfg, model, x, q, hy=hy)
        if not math.isfinite(dp):
            status, res = "failed", math.nan
            reason = reason or f"no finite pressure drop passes {q / LPM:g} l/min at stroke {x / MM:.6g} mm"
        if res is None:
            res = model.qf1(x, dp, "quiet")[1] - spring(x) - fr if status == "open" else 0.0
        if status == "open" and not abs(res) <= SETTLE_F * (spring(x) + abs(fr)):
            status = "not_converged"
            reason = reason or (f"force balance residual {res:.3g} N at stroke {x / MM:.6g} mm (spring "
                                f"{spring(x) + abs(fr):.4g} N): the fluid force jumps there, no root")
        if q > 0 and math.isfinite(dp) and status not in ("not_converged", "failed"):
            model.coeffs1(x, dp)  # strict query at the answer: OutOfTableError or a counted clamp
        return SteadyPoint(q=q, x=x, p=p_out + dp, dp=dp, status=status, p_out=p_out, x_sensor=pop.sensor(x),
                           direction=direction, method="direct", residual=res, reason=reason)

    if q == 0:
        return point(x_lo, "closed")
    xn = _newton(hy, pop, model, q, fr)
    if xn is not None:
        return point(xn[0], "open", dp=xn[1])
    g_lo = g(x_lo)
    if g_lo <= 0:
        return point(x_lo, "closed")
    g_hi = g(x_hi)
    if g_hi >= 0:
        return point(x_hi, "saturated")
    x, r = brentq(g, x_lo, x_hi, xtol=1e-16, rtol=1e-13, maxiter=200, full_output=True, disp=False)
    if not r.converged:
        return point(x, "not_converged", reason=f"Brent's method did not converge in {r.iterations} iterations "
                     f"(last stroke {x / MM:.6g} mm, {r.flag})")
    return point(x, "open")


def _newton(hy: Hydraulics, pop: Poppet, model, q, fr):
    """2-D Newton on (x, u = sqrt(dp)) for the open valve; None if it does not converge inside
    the stroke limits (the caller then brackets with Brent's method, which also finds stops)."""
    seat_leak, kb = hy.seat_leak, hy.kbyp
    x_lo, x_hi = pop.stroke_min, pop.stroke_max
    qf1 = model.qf1
    spring = pop.spring
    fscale = spring(x_hi) + abs(fr) + 1e-9

    def res(x, u):
        dp = u * u
        qs, f = qf1(x, dp, "quiet")
        return (qs + seat_leak(dp) + kb * dp) / q - 1.0, \
            (pop.active(f, x, 0.0) - fr) / fscale

    # start: constant-coefficient estimate at mid stroke
    x = 0.5 * (x_lo + x_hi)
    if x <= 0:
        return None
    for _ in range(3):
        cd, cf = model.coeffs1(x, 1e6, "quiet")
        dp = max((spring(x) + fr) / (max(cf, 1e-3) * model.seat_area), 1.0)
        qs1 = qf1(1.0, dp, "quiet")[0] / cd if cd > 0 else 0.0
        if qs1 <= 0:
            return None
        x = min(max(q / (cd * qs1), x_lo + 1e-3 * (x_hi - x_lo)), x_hi)
    u = math.sqrt(dp)
    r1, r2 = res(x, u)
    for _ in range(30):
        hx = 1e-7 * max(x, 1e-5)
        hu = 1e-7 * u
        a1, a2 = res(x + hx, u)
        b1, b2 = res(x, u + hu)
        j11, j21 = (a1 - r1) / hx, (a2 - r2) / hx
        j12, j22 = (b1 - r1) / hu, (b2 - r2) / hu
        det = j11 * j22 - j12 * j21
        if det == 0 or not math.isfinite(det):
            return None
        dx = (r1 * j22 - r2 * j12) / det
        du = (j11 * r2 - j21 * r1) / det
        lam = 1.0
        while lam > 1e-3:
            xn, un = x - lam * dx, u - lam * du
            if un > 0 and xn > 0:
                n1, n2 = res(xn, un)
                if abs(n1) + abs(n2) < abs(r1) + abs(r2) or abs(n1) + abs(n2) < 1e-14:
                    break
            lam *= 0.5
        else:
            return None
        x, u, r1, r2 = xn, un, n1, n2
        if abs(r1) < 1e-14 and abs(r2) < 1e-14 and abs(lam * dx) < 1e-13 * x:
            break
    else:
        if not (abs(r1) < 1e-11 and abs(r2) < 1e-11):
            return None
    if not (x_lo < x < x_hi):
        return None
    return x, u * u


def saturation_flow(cfg: dict, model, direction: str = "up") -> float:
    """Inlet flow [m3/s] at which the valve reaches poppet.stroke_max on the given branch."""
    model = adapt(model, cfg)
    pop = Poppet.from_config(cfg)
    x = pop.stroke_max
    target = pop.spring(x) + branch_friction(cfg, direction)

    def g(dp):
        return model.qf1(x, dp, "quiet")[1] - target

    hi = 1e5
    while g(hi) < 0:
        hi *= 2
        if hi > 1e10:
            raise ValveLutError("the valve never reaches its maximum stroke (fluid force too small)")
    dp = brentq(g, 0.0, hi, xtol=1e-9, rtol=1e-13)
    # outflow at the stop; the back pressure raises p_out by R q^2 but not dp
    return float(outflow(cfg, model, x, dp, "quiet"))


def characteristic(cfg: dict, model, q_array, direction: str = "up", method: str = "direct",
                   **opts) -> Characteristic:
    """Steady points at each flow of ``q_array`` [m3/s] (see :func:`solve`)."""
    pts = [solve(cfg, model, float(q), direction, method, **opts) for q in np.atleast_1d(q_array)]
    arr = {f.name: np.array([getattr(p, f.name) for p in pts], dtype=float)
           for f in fields(SteadyPoint) if f.name in ("q", "x", "p", "dp", "p_out", "x_sensor", "residual")}
    src, clp = query_marks(adapt(model, cfg), arr["x"], arr["dp"]) if pts else ([], [])
    return Characteristic(status=[p.status for p in pts], direction=direction, method=method, points=pts,
                          source=[str(s) for s in src], clamped=[int(c) for c in clp], **arr)


def characteristic_band(cfg: dict, stroke, dp, cd, force, u_cd, u_force, q_array, cfg_of_lut: dict | None = None,
                        direction: str = "up", method: str = "direct") -> dict:
    """How a table's uncertainty carries into the steady characteristic: the characteristic with the Cd
    and force tables perturbed by +-u (relative, per point: scalars or grids on (stroke, dp)) in the four
    sign combinations; returns the nominal q, p, x (true stroke), x_sensor and the largest deviations
    ``p_band``, ``x_band`` [Pa, m] (the band half-widths for that u)."""
    base = cfg_of_lut or cfg
    cd, force = np.asarray(cd, dtype=float), np.asarray(force, dtype=float)
    u_cd = np.nan_to_num(np.broadcast_to(np.asarray(u_cd, dtype=float), cd.shape))
    u_f = np.nan_to_num(np.broadcast_to(np.asarray(u_force, dtype=float), cd.shape))

    def char(sc, sf):
        m = LutForceModel.from_arrays(stroke, dp, cd * (1 + sc * u_cd), force * (1 + sf * u_f), base, clamp=True)
        m.law_perturbation = (sc, sf)  # below the first CFD stroke: the near-closed law's own band
        return characteristic(cfg, m, q_array, direction, method)

    settled = ("open", "closed", "saturated")
    nom = char(0, 0)
    dps, dxs = np.zeros(len(nom.p)), np.zeros(len(nom.p))
    ok = np.array([st in settled for st in nom.status])
    for sc in (-1, 1):
        for sf in (-1, 1):
            c = char(sc, sf)
            dps = np.maximum(dps, np.abs(c.p - nom.p))
            dxs = np.maximum(dxs, np.abs(c.x - nom.x))
            ok &= np.array([st in settled for st in c.status])
    # a band from a perturbed point that did not converge would only look like one: NaN, the caller says so
    dps, dxs = np.where(ok, dps, np.nan), np.where(ok, dxs, np.nan)
    return {"q": np.asarray(nom.q), "p": np.asarray(nom.p), "x": np.asarray(nom.x), "p_band": dps, "x_band": dxs,
            "status": list(nom.status), "band_ok": ok}
