"""Known answers (issue 21, item 6): free-streamline theory and the reference LUT's cone.

The values, their sources and the tolerances are in docs/reference_values.md.  Measured Cd and
flow-force data of conical poppets (Stone 1960, Urata 1969, Johnston, Edge & Vaughan 1991) could
not be obtained here; the cone is checked against its ideal-fluid (von Mises) Cd at high gap
Reynolds number and against the momentum balance F_flow = rho Q^2 cos(theta) / (Cd A).

Every check is a function returning its violations, run on the committed table and, to show it can
fail, on a perturbed copy.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

import valvelut as vl
from valvelut import freestreamline as fs
from valvelut.errors import ValveLutError

# --------------------------------------------------------------------------- published values
# name: (value, tolerance, source) -- docs/reference_values.md, section 1
FREE_STREAMLINE = {
    "slot_contraction": (math.pi / (math.pi + 2), 1e-6,
                         "Helmholtz 1868 / Kirchhoff 1869; Lamb, Hydrodynamics (1932), ch. IV: pi/(pi+2)"),
    "borda_contraction": (0.5, 1e-6, "Borda's re-entrant mouthpiece: 1/2 (Encyclopaedia Britannica 1911, "
                                     "'Hydraulics', sec. 37)"),
    "corner_jet_angle_deg": (69.0, 0.5, "von Mises 1917 via Merritt 1967: 69 deg (zero radial clearance)"),
    "corner_jet_angle_simscape_deg": (math.degrees(0.3663 + 0.8373), 0.5,
                                      "MathWorks Spool Orifice Flow Force (IL): the fit's limit h/c -> inf"),
}

CONE_HALF_ANGLE_DEG = 45.0  # the reference valve (luts/reference_prv.h5)
CD_TOLERANCE = 0.05  # relative, LUT Cd against the ideal-fluid Cd for Re_gap >= RE_HIGH
RE_HIGH = 1000.0
ANGLE_BAND_DEG = 12.0  # implied jet angle at every point: beta +- 12 deg (flow force -23 % .. +19 %)
ANGLE_MEAN_BAND_DEG = 5.0  # mean implied jet angle over Re_gap >= RE_HIGH: beta +- 5 deg
# The envelope's table (issue 21) reaches Re_gap 41 and, at its first stroke (0.099 mm, gap 70 um), 58 bar:
# at low Re_gap the viscous force on the poppet is as large as the flow force and the momentum form
# does not define a jet angle (12.9 deg at Re 41, 32.9 deg at 0.72 mm / 0.67 bar, Re 349): the per-point
# band holds from Re_gap 400; at the first two strokes (0.099 and 0.138 mm, gaps of
# 70 and 98 um) and 10-58 bar the implied angle rises to 53-65 deg, toward the unguided free-streamline
# jet (69 deg): so narrow a gap barely guides the jet along the cone. From 0.19 mm on, beta +- 12 holds.
RE_MOMENTUM = 400.0
MIN_GUIDED_STROKE = 0.19e-3  # m


def _free_streamline_values() -> dict[str, float]:
    corner = fs.corner_orifice()
    return {"slot_contraction": fs.symmetric_orifice(math.pi / 2).contraction,
            "borda_contraction": fs.symmetric_orifice(math.pi).contraction,
            "corner_jet_angle_deg": corner.angle_deg,
            "corner_jet_angle_simscape_deg": corner.angle_deg}


def free_streamline_violations(table: dict) -> list[str]:
    got = _free_streamline_values()
    return [f"{k}: computed {got[k]:.5f}, published {v:.5f} +- {tol:g} ({src})"
            for k, (v, tol, src) in table.items() if abs(got[k] - v) > tol]


# --------------------------------------------------------------------------- the reference LUT
@pytest.fixture(scope="module")
def lut_data() -> dict:
    lut = vl.open_lut()
    geo = lut.valve.geometry
    xs, ps = lut.axes["stroke"], lut.axes["pressure_drop"]
    x, dp = np.meshgrid(xs, ps, indexing="ij")
    return {"x": x, "dp": dp, "dp_actual": lut["pressure_drop_actual"], "cd": lut["cd"], "q": lut["flow_rate"], "force": lut["force_axial"],
            "flow_force": lut["flow_force"], "re": lut["re_gap"], "rho": float(lut.valve["fluid.density"]),
            "nu": float(lut.valve["fluid.viscosity"]), "geo": geo, "converged": lut.converged.astype(bool)}


def implied_jet_angle_deg(d: dict) -> np.ndarray:
    """theta from the seed's momentum form F_flow = rho Q^2 cos(theta) / (Cd A), F_flow = dp A_seat - F
    (dp: the solution's inlet - outlet static pressure, as in the table's flow_force)."""
    a_ref = d["geo"].reference_area(d["x"])
    flow_force = d["dp_actual"] * d["geo"].seat_area - d["force"]
    cos_t = flow_force * d["cd"] * a_ref / (d["rho"] * d["q"] ** 2)
    return np.degrees(np.arccos(np.clip(cos_t, -1.0, 1.0)))


def cd_violations(d: dict) -> list[str]:
    cd_ideal = fs.cone_on_sharp_seat_cd(math.radians(CONE_HALF_ANGLE_DEG))
    high = d["converged"] & (d["re"] >= RE_HIGH)
    out = [] if high.any() else [f"no converged point at Re_gap >= {RE_HIGH:g}"]
    for i, j in zip(*np.nonzero(high)):
        if abs(d["cd"][i, j] / cd_ideal - 1.0) > CD_TOLERANCE:
            out.append(f"x={d['x'][i, j] * 1e3:.3g} mm dp={d['dp'][i, j] / 1e5:.3g} bar Re={d['re'][i, j]:.0f}: "
                       f"Cd {d['cd'][i, j]:.4f}, ideal {cd_ideal:.4f} +- {CD_TOLERANCE:.0%}")
    return out


def angle_violations(d: dict) -> list[str]:
    """Every point of Re_gap >= RE_MOMENTUM within beta +- ANGLE_BAND_DEG where the stroke is at least
    MIN_GUIDED_STROKE, and at most the unguided free-streamline angle (69 deg) at the smallest strokes;
    the mean over Re_gap >= RE_HIGH within beta +- ANGLE_MEAN_BAND_DEG."""
    theta = implied_jet_angle_deg(d)
    beta = CONE_HALF_ANGLE_DEG
    lo, hi = beta - ANGLE_BAND_DEG, np.where(d["x"] >= MIN_GUIDED_STROKE, beta + ANGLE_BAND_DEG,
                                              fs.corner_orifice().angle_deg + 0.5)
    bad = d["converged"] & (d["re"] >= RE_MOMENTUM) & ((theta < lo) | (theta > hi))
    out = [f"x={d['x'][i, j] * 1e3:.3g} mm dp={d['dp'][i, j] / 1e5:.3g} bar: implied jet angle {theta[i, j]:.1f} deg, "
           f"expected {lo:g}..{hi[i, j]:g}" for i, j in zip(*np.nonzero(bad))]
    high = d["converged"] & (d["re"] >= RE_HIGH)
    mean = float(np.mean(theta[high]))
    if abs(mean - beta) > ANGLE_MEAN_BAND_DEG:
        out.append(f"mean implied jet angle at Re_gap >= {RE_HIGH:g}: {mean:.1f} deg, expected {beta:g} "
                   f"+- {ANGLE_MEAN_BAND_DEG:g}")
    return out


# --------------------------------------------------------------------------- free-streamline theory
def test_free_streamline_solver_matches_the_published_values():
    assert free_streamline_violations(FREE_STREAMLINE) == []


def test_free_streamline_check_fails_on_a_perturbed_table():
    perturbed = dict(FREE_STREAMLINE)
    perturbed["slot_contraction"] = (0.64, 1e-6, "perturbed")
    perturbed["corner_jet_angle_deg"] = (65.0, 0.5, "perturbed")
    bad = free_streamline_violations(perturbed)
    assert len(bad) == 2 and bad[0].startswith("slot_contraction") and bad[1].startswith("corner_jet_angle_deg")


def test_symmetric_orifice_leaves_on_its_axis_and_contracts_less_when_the_walls_converge():
    cc = [fs.symmetric_orifice(math.radians(d)).contraction for d in (30, 45, 90, 135, 180)]
    assert all(a > b for a, b in zip(cc, cc[1:]))
    for d in (30, 45, 90, 135):
        assert fs.symmetric_orifice(math.radians(d)).angle_deg == pytest.approx(d, abs=1e-6)


def test_corner_jet_is_the_flat_disc_jet_between_the_cone_angle_and_the_radial_direction():
    corner = fs.corner_orifice()
    assert 45.0 < corner.angle_deg < 90.0
    assert 0.611 < corner.contraction < 1.0  # the corner orifice turns the flow less than a plane slot


def simscape_jet_angle_deg(opening_over_clearance: float) -> float:
    """MathWorks, Spool Orifice Flow Force (IL): 'an approximation of the von Mises formula'."""
    return math.degrees(0.3663 + 0.8373 * (1.0 - math.exp(-opening_over_clearance / 1.848)))


SPOOL_ENDS_TOLERANCE_DEG = 0.5  # the fit's end values, 21.0 and 69.0 deg, against the theory's
SPOOL_CURVE_TOLERANCE_DEG = 5.0  # the 3-parameter fit between them (largest gap 4.0 deg, near x = c)


def spool_violations(fit) -> list[str]:
    out = []
    for r in (0.0, 0.1, 0.3, 0.5, 1.0, 2.0, 3.0, 5.0, 10.0, 1e3):
        theory = fs.spool_port_jet(r, 1.0).angle_deg
        tol = SPOOL_ENDS_TOLERANCE_DEG if r in (0.0, 1e3) else SPOOL_CURVE_TOLERANCE_DEG
        if abs(theory - fit(r)) > tol:
            out.append(f"x/c={r:g}: free streamline {theory:.2f} deg, fit {fit(r):.2f} +- {tol:g}")
    return out


def test_spool_port_jet_follows_the_published_fit_of_von_mises_curve():
    assert spool_violations(simscape_jet_angle_deg) == []
    assert fs.spool_port_jet(1.0, 1.0).angle_deg == pytest.approx(45.0, abs=1e-6)  # symmetric at x = c
    assert fs.spool_port_jet(1.0, 0.0).angle_deg == pytest.approx(fs.corner_orifice().angle_deg)


def test_spool_check_fails_on_a_perturbed_fit():
    assert spool_violations(lambda r: simscape_jet_angle_deg(r) + 1.0)[0].startswith("x/c=0:")
    assert spool_violations(lambda r: math.degrees(0.3663 + 0.8373 * (1 - math.exp(-r / 0.5)))) != []


def test_flat_disc_jet_is_69_deg_without_overhang_and_turns_radial_with_it():
    assert fs.disc_jet(1e-3).angle_deg == pytest.approx(fs.corner_orifice().angle_deg)
    angles = [fs.disc_jet(1e-3, c).angle_deg for c in (0.0, 0.1e-3, 0.3e-3, 1e-3, 3e-3)]
    assert all(a < b for a, b in zip(angles, angles[1:])) and 85.0 < angles[-1] < 90.0
    with pytest.raises(ValveLutError, match="opening"):
        fs.disc_jet(0.0)


def test_flat_disc_with_a_large_overhang_is_half_a_plane_slot():
    for c in (3.0, 0.99 * fs.DISC_GUIDED_OVERHANG, 1.01 * fs.DISC_GUIDED_OVERHANG, 50.0):  # overhang / opening
        jet = fs.disc_jet(1.0, c)
        assert jet.angle_deg == pytest.approx(90.0, abs=0.05)
        assert jet.contraction * math.hypot(1.0, c) == pytest.approx(fs.SLOT_CONTRACTION, rel=1e-6)


def test_ideal_cone_cd_is_the_half_orifice_times_the_gap_ratio():
    beta = math.radians(45.0)
    assert fs.cone_on_sharp_seat_cd(beta) == pytest.approx(fs.symmetric_orifice(beta).contraction * math.sin(beta))
    with pytest.raises(ValveLutError, match="half angle"):
        fs.cone_on_sharp_seat_cd(math.radians(95.0))


# --------------------------------------------------------------------------- the reference cone
def test_reference_lut_is_the_documented_cone(lut_data):
    g = lut_data["geo"]
    assert math.degrees(g.cone_half_angle) == pytest.approx(CONE_HALF_ANGLE_DEG)
    assert g.seat_diameter == pytest.approx(21.3e-3)
    assert lut_data["nu"] == pytest.approx(25e-6)
    assert lut_data["converged"].all()
    re = g.gap_reynolds(lut_data["q"], lut_data["nu"])
    assert np.allclose(re, lut_data["re"], rtol=1e-9)


def test_reference_cd_approaches_the_ideal_fluid_cd_at_high_reynolds_number(lut_data):
    assert cd_violations(lut_data) == []
    # below the plateau Cd rises with Re on every stroke (viscous losses shrink)
    assert np.all(np.diff(lut_data["cd"], axis=1) > 0)


def test_cd_check_fails_on_a_perturbed_table(lut_data):
    assert cd_violations({**lut_data, "cd": lut_data["cd"] * 1.08}) != []
    assert cd_violations({**lut_data, "cd": lut_data["cd"] * 0.92}) != []


def test_flow_force_is_the_momentum_balance_of_the_table(lut_data):
    d = lut_data
    assert np.allclose(d["flow_force"], d["dp_actual"] * d["geo"].seat_area - d["force"], rtol=1e-9, atol=1e-9)
    assert np.allclose(d["dp_actual"], d["dp"], rtol=1e-6)  # the solution holds the nominal pressure drop


def test_implied_jet_angle_is_the_cone_angle(lut_data):
    assert angle_violations(lut_data) == []
    theta = implied_jet_angle_deg(lut_data)
    assert np.all(theta < fs.corner_orifice().angle_deg)  # a guided jet: below the unguided 69 deg


def test_angle_check_fails_on_a_perturbed_table(lut_data):
    assert angle_violations({**lut_data, "force": lut_data["force"] * 0.97}) != []  # flow force too large
    assert angle_violations({**lut_data, "force": lut_data["force"] * 1.03}) != []  # too small
