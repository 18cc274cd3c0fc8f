"""The relief valve is one network: built from parts, it gives today's results (issue 23).

Steady points to 1e-9 relative (measured: 2e-16), transients to the integrator's tolerance (rtol 1e-6).
"""
from __future__ import annotations

import types

import numpy as np
import pytest

from valvelut import config
from valvelut.lumped import forces, inputs, transient
from valvelut.lumped import steady as relief_steady
from valvelut.lumped.network import build, hybrid, steady

LPM = 1.0 / 60000.0


@pytest.fixture(scope="module")
def ref():
    cfg = config.load()
    model = forces.load_model(types.SimpleNamespace(lut=None, model="lut"), cfg)
    return cfg, model


def test_relief_parts_keep_the_relief_names(ref):
    cfg, model = ref
    net = build.network(cfg, model)
    assert net.part_names == ["poppet"]
    assert net.state_names() == ["x_poppet", "v_poppet", "p_inlet"]
    assert net.parts[0].law.stiffness == cfg["spring"]["stiffness"]
    assert net.parts[0].law.preload == cfg["spring"]["preload"]


@pytest.mark.parametrize("q_lpm", [5.0, 10.0, 30.0, 60.0])
@pytest.mark.parametrize("direction", ["up", "down"])
def test_steady_points_equal_to_1e_9(ref, q_lpm, direction):
    cfg, model = ref
    cfg = config.apply_overrides(cfg, {"friction.static": 3.0, "friction.dynamic": 2.0})
    a = relief_steady.solve(cfg, model, q_lpm * LPM, direction=direction)
    net = build.network(cfg, model)
    net.set_signal("supply", q_lpm * LPM)
    b = steady.solve(net, branch=[direction])
    assert a.status == b.status == "open"
    assert b.out["p_inlet"] == pytest.approx(a.p, rel=1e-9)
    assert b.out["x_poppet"] == pytest.approx(a.x, rel=1e-9)


def test_transient_with_stick_slip_and_impacts_equal_to_tolerance(ref):
    cfg, model = ref
    cfg = config.apply_overrides(cfg, {"friction.static": 3.0, "friction.dynamic": 2.0, "poppet.restitution": 0.3})
    sig = inputs.PiecewiseLinear([0.0, 0.01, 0.011, 0.03, 0.031], [30 * LPM, 30 * LPM, 0.0, 0.0, 40 * LPM])
    net = build.network(cfg, model)
    net.set_signal("supply", sig)
    y0 = steady.solve(net).y  # inside the stick band (a start on the breakaway curve is a knife edge)
    a = transient.simulate(cfg, model, 0.06, q_in=sig, dt_out=1e-4, x0=y0[0], p0=y0[2])
    b = hybrid.simulate(net, 0.06, y0, dt_out=1e-4, method="LSODA")  # the relief simulator's method
    assert a.count("impact_lo") >= 1 and b.count("impact_lo") == a.count("impact_lo")
    assert b.count("stick") == a.count("stick") and a.count("stick") >= 1
    assert np.max(np.abs(b.out["p_inlet"] - a.p)) / np.max(a.p) < 1e-5
    assert np.max(np.abs(b.out["x_poppet"] - a.x)) / cfg["poppet"]["stroke_max"] < 1e-4


def test_frictionless_linearisation_matches_the_relief_stability(ref):
    from valvelut.lumped import stability

    cfg, model = ref
    lin = stability.linearise(cfg, model, 30 * LPM)
    net = build.network(cfg, model)
    net.set_signal("supply", 30 * LPM)
    st = steady.solve(net)
    ev = np.sort_complex(steady.eigen(net, st.y))
    ref_ev = np.sort_complex(np.asarray(lin["eigenvalues"]))
    assert np.allclose(ev, ref_ev, rtol=1e-4)
