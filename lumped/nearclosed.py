"""The near-closed law: a CFD table's answer between the seat and its first stroke x1.

``LutForceModel`` (``valvelut.lumped.forces``, module doc "Near-closed law"; docs/reference_valve.md)
answers there with :func:`near_closed`, joined to the table's first row (its value and slope,
``LutForceModel.first_row1``), for any pressure drop:

* Cd = Cd_inf s / sqrt(1 + s^2), s = s1 (x / x1) sqrt(dp' / dp_a): the laminar-orifice law
  Cd = delta sqrt(Re) (Merritt 1967, Hydraulic Control Systems, section 3.4, after Wuest) at small gap
  Reynolds numbers (with Re = Cd R, R = 2 x sqrt(2 dp / rho) / nu, it reads Cd = delta^2 R), a
  constant Cd_inf at large ones; s1 and Cd_inf fitted to the row's value and log-slope m (s1 =
  sqrt(1/m - 1) for m in (0, 1)), else delta = :data:`MERRITT_DELTA` on the row's R (value joined only);
* 1 - cf ~ Cd x (the jet's momentum, seed eq. 4) times (1 + a t (1 - t)), t = x / x1, a fitted (bounded
  to +-2) to the row's slope; cf = 1 at the closed seat (F = dp A_seat);
* its ~95 % band: +-:data:`U_LAW` of Cd and of 1 - cf at the seat, linearly to 0 at x1 (assumed: no CFD
  below x1 checks the law), applied through ``model.law_perturbation = (sc, sf)``.

A valve with a nose (``geometry.nose_length`` > 0) leaks through the nose's annular clearance while the
nose is in the bore (x < nose_length): :func:`nose_law`, the laminar clearance in series with an orifice,

    dp = R(x) Q + rho Q^2 / (2 Cd_o^2 A(x)^2),   Q = 2 dp / (R + sqrt(R^2 + 2 rho dp / (Cd_o A)^2)),

with R(x) = 12 mu (nose_length - x) / (pi d_m c^3) (``Valve.clearance_resistance``: the engaged length
grows as the valve closes), A(x) the family's reference area A_min(x) and Cd_o the passage's orifice
coefficient, fitted so that the law meets the table's first row (x1 inside the overlap) or the orifice
law above at the clearing stroke (x1 beyond it): the value is continuous there, the slope is not joined.
The flow force keeps 1 - cf proportional to Q (the jet's momentum over a constant clearance), joined
in value; cf = 1 on the closed seat.  Where the table passes more than the concentric clearance allows
(an eccentric nose, up to 2.5 times), R is scaled down until the orifice takes
:data:`ORIFICE_SHARE_MIN` of the anchor's drop.
"""
from __future__ import annotations

import math

MERRITT_DELTA = 0.2  # Merritt's laminar-orifice constant for sharp-edged orifices (Cd = delta sqrt(Re))
U_LAW = 0.2  # the law's relative ~95 % band on Cd and on the flow force at the seat (assumed)
ORIFICE_SHARE_MIN = 1e-3  # the nose law's smallest share of the anchor's drop left to the orifice (well-posed Cd_o)


def near_closed(model, x: float, dpl: float) -> tuple[float, float]:
    """(cd, cf) at 0 <= x < x1 and equivalent drop dp' [Pa] for the table ``model`` (a LutForceModel)."""
    if x < model.geometry.nose_length:
        return nose_law(model, x, dpl)
    return orifice_law(model, x, dpl)


def series_flow(r: float, cd_o: float, area: float, dp: float, rho: float) -> float:
    """Q [m3/s] through a laminar resistance r [Pa s/m3] in series with an orifice (cd_o, area [m2]) at
    dp >= 0 [Pa]: the root of dp = r Q + rho Q^2 / (2 cd_o^2 area^2), in its cancellation-free form."""
    if dp <= 0.0 or area <= 0.0:
        return 0.0
    a = rho / (2.0 * (cd_o * area) ** 2)
    return 2.0 * dp / (r + math.sqrt(r * r + 4.0 * a * dp))


def nose_law(model, x: float, dpl: float) -> tuple[float, float]:
    """(cd, cf) of the clearance law (module doc) at 0 <= x < min(x1, nose_length) and drop dp' [Pa]."""
    if dpl <= 0.0:
        return 0.0, 1.0  # no flow; the closed seat's force (F = cf dp A_seat = 0 here)
    geo = model.geometry
    x0 = model.x_range[0]
    rho, mu = model.density_lut, model.density_lut * model.viscosity_lut
    if x0 <= geo.nose_length:  # the table starts inside the overlap: anchored on its first row
        pa, cd_a, _, cf_a, _ = model.first_row1(dpl)
        xa = x0
    else:  # the nose clears below the table: anchored on the orifice law at the clearing stroke
        pa, xa = dpl, geo.nose_length
        cd_a, cf_a = orifice_law(model, xa, pa, banded=False)
    area_a = geo.reference_area(xa)
    qa = cd_a * area_a * math.sqrt(2.0 * pa / rho)
    ra = geo.clearance_resistance(xa, mu)
    scale = 1.0
    if ra * qa > (1.0 - ORIFICE_SHARE_MIN) * pa:  # more flow than the concentric clearance passes (module doc)
        scale = (1.0 - ORIFICE_SHARE_MIN) * pa / (ra * qa)
    cd_o = qa / (area_a * math.sqrt(2.0 * (pa - scale * ra * qa) / rho))
    area = geo.reference_area(x)
    q = series_flow(scale * geo.clearance_resistance(x, mu), cd_o, area, dpl, rho)
    cd = q / (area * math.sqrt(2.0 * dpl / rho)) if area > 0 else 0.0
    q_anchor = cd_a * area_a * math.sqrt(2.0 * dpl / rho)  # the anchor's flow at this drop
    sc, sf = model.law_perturbation
    w = U_LAW * (1.0 - x / x0)
    g = (1.0 - cf_a) * (q / q_anchor) * (1.0 + sf * w)
    return cd * (1.0 + sc * w), 1.0 - g


def orifice_law(model, x: float, dpl: float, banded: bool = True) -> tuple[float, float]:
    """(cd, cf) of the orifice law (module doc) at 0 <= x < x1 and drop dp' [Pa]; ``banded=False``: without
    the band's perturbation (the nose law's anchor)."""
    x0 = model.x_range[0]
    pa, cd1, m, cf1, k = model.first_row1(dpl)
    if 0.0 < m < 1.0:
        s1 = math.sqrt(1.0 / m - 1.0)
    else:  # the row's slope is no law's: Merritt's delta on the row's Reynolds number, value joined only
        r1 = 2.0 * x0 * math.sqrt(2.0 * pa / model.density_lut) / model.viscosity_lut
        a = MERRITT_DELTA ** 2 * r1 / cd1
        s1 = math.sqrt(a * a - 1.0) if a > 1.0 else 0.0
    t = x / x0
    rp = math.sqrt(dpl / pa) if dpl > 0 else 0.0
    if s1 > 0.0:
        s = s1 * t * rp
        cd = cd1 * math.sqrt(1.0 + s1 * s1) / s1 * s / math.sqrt(1.0 + s * s)
        mlaw = 1.0 / (1.0 + s1 * s1)
    else:
        cd = cd1 * t * rp
        mlaw = 1.0
    a_f = min(2.0, max(-2.0, 1.0 + mlaw - k))  # slope join of 1 - cf (bounded: the factor stays > 0)
    sc, sf = model.law_perturbation if banded else (0.0, 0.0)
    w = U_LAW * (1.0 - t)
    cd *= 1.0 + sc * w
    g = (1.0 - cf1) * (cd / cd1) * t * (1.0 + a_f * t * (1.0 - t)) * (1.0 + sf * w)
    return cd, 1.0 - g
