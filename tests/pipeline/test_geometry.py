"""valvelut.pipeline.geometry: profile formulas, checks, trimesh surfaces."""
import copy
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import valvelut.config as vc
from valvelut.pipeline import geometry
from valvelut.errors import ValveLutError
from conftest import TEST_GEOMETRY

# Fixed test geometry (the reference valve's dimensions may change; these tests check formulas).
pytestmark = pytest.mark.valve("test-geometry")


def _analytic_fluid_volume(cfg, x):
    g = cfg["geometry"]
    rs, rp, rc = g["seat_diameter"] / 2, g["poppet_diameter"] / 2, g["chamber_diameter"] / 2
    lin, lch = g["inlet_length"], g["chamber_length"]
    tb = math.tan(math.radians(g["cone_half_angle_deg"]))
    z_base = x + (rp - rs) / tb
    cone = math.pi * rp ** 2 * (rp / tb) / 3
    cyl = math.pi * rp ** 2 * (lch - z_base)
    return math.pi * rs ** 2 * lin + math.pi * rc ** 2 * lch - cone - cyl, cone + cyl


def test_reference_profile_formulas(cfg):
    x = 0.4e-3
    p = geometry.profile(cfg, x)
    beta = math.radians(45.0)
    assert p.cone_half_angle == pytest.approx(beta)
    assert p.gap == pytest.approx(x * math.sin(beta))
    assert p.seat_radius == pytest.approx(8e-3)
    assert p.poppet_radius == pytest.approx(11e-3)
    assert p.chamber_radius == pytest.approx(16e-3)
    assert p.seat_area == pytest.approx(math.pi * 8e-3 ** 2)
    assert p.reference_area == pytest.approx(math.pi * 16e-3 * x)
    # gap line S-G: normal to the cone, length h, G on the cone
    (sr, sz), (gr, gz) = p.points["S"], p.points["G"]
    assert math.hypot(sr - gr, sz - gz) == pytest.approx(p.gap, rel=1e-12)
    tr, tz = p.points["T"]
    t = (math.sin(beta), math.cos(beta))  # cone direction (r, z)
    assert (gr - tr) * t[1] - (gz - tz) * t[0] == pytest.approx(0.0, abs=1e-15)  # G on the cone
    assert (sr - gr) * t[0] + (sz - gz) * t[1] == pytest.approx(0.0, abs=1e-15)  # S-G normal to it
    # frustum area of the gap line, and close to pi d h for a thin gap
    assert p.gap_area == pytest.approx(math.pi * (sr + gr) * p.gap)
    assert p.gap_area == pytest.approx(math.pi * 16e-3 * p.gap, rel=0.02)
    # cone touches S at zero stroke: the cone surface at r = R_s is at z = x
    assert tz + (8e-3 - tr) / math.tan(beta) == pytest.approx(x)
    assert p.z_base == pytest.approx(x + 3e-3)


def test_fluid_volume_analytic(cfg):
    for x in (0.05e-3, 0.4e-3, 1e-3):
        p = geometry.profile(cfg, x)
        assert p.fluid_volume == pytest.approx(_analytic_fluid_volume(cfg, x)[0], rel=1e-12)


@settings(max_examples=40, deadline=None)
@given(x=st.floats(min_value=1e-6, max_value=1e-3),
       beta=st.floats(min_value=30.0, max_value=75.0))
def test_gap_formula_property(x, beta):
    cfg = vc.load(overrides={**TEST_GEOMETRY, "geometry.cone_half_angle_deg": beta})
    p = geometry.profile(cfg, x)
    b = math.radians(beta)
    assert p.gap == pytest.approx(x * math.sin(b))
    (sr, sz), (gr, gz) = p.points["S"], p.points["G"]
    assert math.hypot(sr - gr, sz - gz) == pytest.approx(p.gap)
    assert p.points["T"][1] < 0 < p.points["G"][1] < p.z_base < p.chamber_length
    assert p.points["W"][1] <= p.points["T"][1]


def test_poppet_surface_watertight_volume_projected_area(cfg):
    x = 0.4e-3
    m = geometry.poppet_surface(cfg, x)
    assert m.is_watertight
    assert m.is_volume
    p = geometry.profile(cfg, x)
    assert m.volume == pytest.approx(_analytic_fluid_volume(cfg, x)[1], rel=1e-3)
    assert geometry.projected_area(m) == pytest.approx(math.pi * 11e-3 ** 2, rel=1e-3)
    # the top cap faces +z: projected along -z it is the same disc
    assert geometry.projected_area(m, axis=(0, 0, -1)) == pytest.approx(math.pi * 11e-3 ** 2, rel=1e-3)
    assert geometry.poppet_wetted_area(cfg, x) == pytest.approx(p.poppet_wetted_area, rel=1e-3)
    assert p.poppet_projected_area == pytest.approx(math.pi * 11e-3 ** 2)


def test_fluid_and_seat_surfaces(cfg):
    x = 0.25e-3
    f = geometry.fluid_surface(cfg, x)
    assert f.is_watertight and f.is_volume
    assert f.volume == pytest.approx(geometry.profile(cfg, x).fluid_volume, rel=1e-3)
    s = geometry.seat_surface(cfg)
    assert s.is_watertight and s.is_volume
    # fluid + poppet fill the bore and chamber cylinders
    pop = geometry.poppet_surface(cfg, x)
    full = math.pi * 8e-3 ** 2 * 16e-3 + math.pi * 16e-3 ** 2 * 20e-3
    assert f.volume + pop.volume == pytest.approx(full, rel=1e-3)


def test_stem_variant():
    cfg = vc.load(overrides={**TEST_GEOMETRY, "geometry.stem_diameter": 6e-3})
    x = 0.5e-3
    p = geometry.profile(cfg, x)
    assert p.stem_radius == pytest.approx(3e-3)
    assert p.seat_area == pytest.approx(math.pi * (8e-3 ** 2 - 3e-3 ** 2))
    assert p.points["A0"] == pytest.approx((3e-3, -16e-3))
    assert p.poppet_projected_area == pytest.approx(math.pi * (11e-3 ** 2 - 3e-3 ** 2))
    m = geometry.poppet_surface(cfg, x)
    assert m.is_watertight
    f = geometry.fluid_surface(cfg, x)
    assert f.is_watertight
    assert f.volume == pytest.approx(p.fluid_volume, rel=1e-3)
    assert geometry.poppet_wetted_area(cfg, x) == pytest.approx(p.poppet_wetted_area, rel=1e-3)


def _raw(cfg, **changes):
    c = copy.deepcopy(cfg)
    for key, v in changes.items():
        s, k = key.split("__")
        c[s][k] = v
    return c


@pytest.mark.parametrize("changes, stroke, key", [
    ({}, 1.2e-3, "poppet.stroke_max"),
    ({"poppet__stroke_min": 0.1e-3}, 0.05e-3, "poppet.stroke_min"),
    ({}, 0.0, "stroke"),
    ({}, -1e-4, "poppet.stroke_min"),
    ({}, float("nan"), "stroke"),
    ({"geometry__chamber_length": 3.0e-3}, 0.2e-3, "geometry.chamber_length"),
    ({"geometry__inlet_length": 7.0e-3}, 0.2e-3, "geometry.inlet_length"),
    ({"geometry__cone_half_angle_deg": 25.0}, 0.2e-3, "geometry.inlet_length"),
    ({"geometry__chamber_diameter": 22e-3}, 0.2e-3, "geometry.chamber_diameter"),
    ({"geometry__chamber_diameter": 20e-3}, 0.2e-3, "geometry.chamber_diameter"),
    ({"geometry__poppet_diameter": 16e-3}, 0.2e-3, "geometry.poppet_diameter"),
    ({"geometry__stem_diameter": 16e-3}, 0.2e-3, "geometry.stem_diameter"),
    ({"geometry__stem_diameter": 15.9e-3}, 1.0e-3, "geometry.stem_diameter"),
    ({"geometry__cone_half_angle_deg": 0.0}, 0.2e-3, "geometry.cone_half_angle_deg"),
    ({"geometry__cone_half_angle_deg": 90.0}, 0.2e-3, "geometry.cone_half_angle_deg"),
    ({"geometry__seat_diameter": 0.0}, 0.2e-3, "geometry.seat_diameter"),
])
def test_checks_raise_with_key(cfg, changes, stroke, key):
    c = _raw(cfg, **changes)
    with pytest.raises(ValveLutError) as exc:
        geometry.profile(c, stroke)
    msg = str(exc.value)
    assert key in msg
    assert "\n" not in msg


def test_closed_stroke_allowed_without_cfd(cfg):
    p = geometry.profile(cfg, 0.0, cfd=False)
    assert p.gap == 0.0 and p.reference_area == 0.0
    m = geometry.poppet_surface(cfg, 0.0)
    assert m.is_watertight


def test_sweep_strokes_valid(cfg):
    for x in cfg["sweep"]["strokes"] + [0.05e-3, cfg["poppet"]["stroke_max"]]:
        geometry.profile(cfg, x)
