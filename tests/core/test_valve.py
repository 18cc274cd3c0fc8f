"""valvelut.valve.Valve: the one home of the flow-path quantities, against known answers."""
import math

import numpy as np
import pytest

from valvelut import config
from valvelut.pipeline.geometry import profile
from valvelut.valve import Valve, wedge_scale


def test_reference_valve_areas(cfg):
    """d = 21.3 mm, no stem: A_seat = pi/4 d^2 = 3.5633e-4 m2; A(1 mm) = pi d x = 6.6916e-5 m2."""
    v = Valve.from_config(cfg)
    assert v.seat_area == pytest.approx(3.5632729e-4, rel=1e-7)
    assert v.reference_area(1e-3) == pytest.approx(6.6915924e-5, rel=1e-7)


def test_a_stem_takes_its_area_off_the_seat(cfg):
    c = config.apply_overrides(cfg, {"geometry.stem_diameter": 6e-3})
    assert Valve.from_config(c).seat_area == pytest.approx(math.pi / 4 * (21.3e-3 ** 2 - 6e-3 ** 2), rel=1e-15)


def test_gap_area_is_the_frustum_of_the_profile_gap_line(cfg):
    """The frustum between the seat edge S and the foot G of its normal on the cone, from the profile's
    own points: pi (r_S + r_G) |SG|."""
    v = Valve.from_config(cfg)
    for x in (0.1e-3, 0.45e-3, 0.85e-3):
        p = profile(cfg, x)
        (rs, zs), (rg, zg) = p.points["S"], p.points["G"]
        assert v.gap_area(x) == pytest.approx(math.pi * (rs + rg) * math.hypot(rs - rg, zs - zg), rel=1e-12)
        assert v.gap(x) == pytest.approx(x * math.sin(math.radians(45.0)), rel=1e-15)


def test_cd_and_orifice_flow_invert_each_other_and_match_the_orifice_law(cfg):
    v = Valve.from_config(cfg)
    x, dp, rho = np.array([0.2e-3, 0.6e-3]), np.array([5e5, 12e5]), 900.0
    q = v.orifice_flow(0.7, x, dp, rho)
    np.testing.assert_allclose(q, 0.7 * math.pi * 21.3e-3 * x * np.sqrt(2 * dp / rho), rtol=1e-14)
    np.testing.assert_allclose(v.cd(q, x, dp, rho), 0.7, rtol=1e-14)


def test_gap_reynolds_number(cfg):
    """Re = 2 Q / (pi d nu): 30 l/min of 25 cSt oil through d = 21.3 mm is Re = 597.8."""
    v = Valve.from_config(cfg)
    assert v.gap_reynolds(30 / 60000, 25e-6) == pytest.approx(597.76504, rel=1e-7)


def test_wedge_scale_is_exact_for_the_wedge_vertices():
    """2 pi / sin(a): 360/a is low by 0.127 % at 5 deg."""
    assert wedge_scale(5.0) == pytest.approx(2 * math.pi / math.sin(math.radians(5.0)), rel=1e-15)
    assert wedge_scale(5.0) / (360 / 5.0) - 1 == pytest.approx(1.27e-3, rel=1e-2)
