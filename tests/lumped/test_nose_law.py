"""The nose's clearance leakage below the first CFD stroke (issue 21, item 4: "clearance or seat leakage").

While a cylindrical nose is in the bore (x < nose_length), the valve leaks through the annular clearance:
a laminar resistance 12 mu l / (pi d_m c^3) over the engaged length l = nose_length - x, in series with
the passage's orifice (``valvelut.lumped.nearclosed``, module doc).  Known answers: the laminar annulus
(Poiseuille between plates, l >> c, low Reynolds number), continuity where the nose clears, and the CFD
table's law meeting the table (a table made by the analytic model comes back through the law).
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from valvelut import config
from valvelut.lumped.forces import AnalyticForceModel, LutForceModel
from valvelut.valve import Valve

BASE = {"kind": "cone", "seat_diameter": 16e-3, "poppet_diameter": 22e-3, "chamber_diameter": 32e-3,
        "inlet_length": 16e-3, "chamber_length": 20e-3}


def nosed(nose_length: float, clearance: float) -> dict:
    return config.resolve({"geometry": {**BASE, "nose_length": nose_length, "nose_clearance": clearance}}, "nosed")


def table_of(cfg: dict, strokes, drops) -> LutForceModel:
    """A CFD-like table made by the analytic model of the same valve (Cd on the family's reference area)."""
    m = AnalyticForceModel(cfg)
    cd = np.array([[m.coefficients(x, p)[0] for p in drops] for x in strokes])
    force = np.array([[float(m.force(x, p)) for p in drops] for x in strokes])
    return LutForceModel.from_arrays(strokes, drops, cd, force, cfg)


def test_a_long_engaged_nose_leaks_as_the_laminar_annulus():
    cfg = nosed(1.0e-3, 20e-6)
    m = AnalyticForceModel(cfg)
    rho, nu = cfg["fluid"]["density"], cfg["fluid"]["viscosity"]
    d, c, x = 16e-3, 20e-6, 0.3e-3  # the seat gap is 10x the annulus here: the clearance is the passage
    assert Valve.from_config(cfg).reference_area(x) == pytest.approx(math.pi * (8e-3 ** 2 - (8e-3 - c) ** 2), rel=1e-6)
    for dp in (0.5e5, 1e5, 3e5):
        q_poiseuille = math.pi * (d - c) * c ** 3 * dp / (12 * rho * nu * (1.0e-3 - x))
        q = float(m.flow(x, dp))
        assert q == pytest.approx(q_poiseuille, rel=2e-3)  # the orifice term takes < 0.2 % of dp here
        assert 2 * q / (math.pi * d * nu) < 10  # laminar: Re of the clearance far below transition
    # an order of magnitude below an orifice of the same area: the law is not the orifice's
    assert float(m.flow(x, 1e5)) < 0.1 * m.cd * Valve.from_config(cfg).reference_area(x) * math.sqrt(2e5 / rho)


def test_the_analytic_model_is_continuous_where_the_nose_clears():
    cfg = nosed(0.5e-3, 50e-6)
    m = AnalyticForceModel(cfg)
    eps = 1e-12
    for dp in (1e5, 10e5):
        below, above = float(m.flow(0.5e-3 - eps, dp)), float(m.flow(0.5e-3 + eps, dp))
        assert below == pytest.approx(above, rel=1e-6)
        fb, fa = float(m.force(0.5e-3 - eps, dp)), float(m.force(0.5e-3 + eps, dp))
        assert fb == pytest.approx(fa, rel=1e-6)
        assert float(m.flow(0.4e-3, dp)) < float(m.flow(0.5e-3 + eps, dp))  # more engaged: less flow
    assert m.coeffs1(0.3e-3, 5e5) == pytest.approx(m.coefficients(0.3e-3, 5e5), rel=1e-12)  # scalar = vector path


def test_a_table_starting_inside_the_overlap_comes_back_through_the_law():
    """x1 = 0.3 mm < nose_length = 1 mm: the law is anchored on the table's first row and, the table
    being made by the same series physics, gives the analytic model's answers below x1."""
    cfg = nosed(1.0e-3, 30e-6)
    strokes = np.array([0.3e-3, 0.45e-3, 0.6e-3, 0.8e-3, 1.0e-3, 1.2e-3])
    drops = np.array([1e5, 3e5, 6e5, 10e5])
    lut, ana = table_of(cfg, strokes, drops), AnalyticForceModel(cfg)
    assert lut.source(0.1e-3) == "law"
    for dp in drops:  # at the drop nodes the table's first row is exact
        for x in (0.02e-3, 0.1e-3, 0.2e-3, 0.29e-3):
            assert lut.coeffs1(x, dp)[0] == pytest.approx(ana.coefficients(x, dp)[0], rel=1e-9)
        assert lut.coeffs1(0.3e-3 - 1e-12, dp) == pytest.approx(lut.coeffs1(0.3e-3, dp), rel=1e-7)  # joined
    assert lut.coeffs1(0.0, 5e5) == (0.0, 1.0)  # closed: no flow, the seat's force p A_seat
    assert lut.coefficients(np.array([0.1e-3, 0.5e-3]), 5e5)[0][0] == pytest.approx(lut.coeffs1(0.1e-3, 5e5)[0])


def test_a_nose_clearing_below_the_table_joins_the_orifice_law_there():
    """x1 = 0.1 mm > nose_length = 0.08 mm: the clearance law below 0.08 mm meets the orifice law above,
    at every drop (inside the table and below it)."""
    cfg = nosed(0.08e-3, 40e-6)
    strokes = np.array([0.1e-3, 0.2e-3, 0.35e-3, 0.5e-3, 0.7e-3])
    drops = np.array([2e5, 5e5, 10e5, 15e5])
    lut = table_of(cfg, strokes, drops)
    eps = 1e-13
    for dp in (0.3e5, 2e5, 7e5, 15e5):
        below, above = lut.coeffs1(0.08e-3 - eps, dp), lut.coeffs1(0.08e-3 + eps, dp)
        assert below[0] == pytest.approx(above[0], rel=1e-6) and below[1] == pytest.approx(above[1], rel=1e-6)
        q = [float(lut.flow(x, dp)) for x in (0.01e-3, 0.04e-3, 0.07e-3)]
        assert q[0] < q[1] < q[2]  # the leakage falls as the nose goes deeper
    # the law's band perturbs it (the characteristic's band), zero at the table's first stroke
    lut.law_perturbation = (1.0, 0.0)
    hi = lut.coeffs1(0.04e-3, 5e5)[0]
    lut.law_perturbation = (0.0, 0.0)
    assert hi > lut.coeffs1(0.04e-3, 5e5)[0]
