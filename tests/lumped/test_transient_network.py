"""The relief valve's transients run on the one network engine (issue 23): ``transient.simulate`` is the
valve's network (``network.build``) on ``network.hybrid``; the inputs it supports map onto the network."""
from __future__ import annotations

import math

import numpy as np
import pytest

from valvelut import config
from valvelut.errors import ConfigError
from valvelut.lumped import inputs, stability, transient
from valvelut.lumped.forces import AnalyticForceModel
from valvelut.lumped.network import build, hybrid

LPM = 1.0 / 60000.0


@pytest.fixture(scope="module")
def valve():
    cfg = config.load(overrides={"friction.static": 3.0, "friction.dynamic": 2.0, "poppet.restitution": 0.3})
    return cfg, AnalyticForceModel(cfg)


def test_the_relief_transient_is_the_network_run_to_the_last_bit(valve):
    cfg, m = valve
    sig = inputs.PiecewiseLinear([0.0, 0.01, 0.011, 0.03, 0.031], [30 * LPM, 30 * LPM, 0.0, 0.0, 40 * LPM])
    tr = transient.simulate(cfg, m, 0.05, q_in=sig, dt_out=1e-4)
    net = build.network(cfg, m)
    net.set_signal("supply", sig)
    y0 = [tr.x[0], 0.0, tr.p[0]]
    po = cfg["poppet"]
    atol = [1e-9 * (po["stroke_max"] - po["stroke_min"]), 1e-7, 1.0]  # the relief valve's default
    nt = hybrid.simulate(net, 0.05, y0, dt_out=1e-4, method="LSODA", atol=atol)
    assert np.array_equal(tr.t, nt.t) and np.array_equal(tr.p, nt.y[2])
    assert np.array_equal(tr.x, np.clip(nt.y[0], po["stroke_min"], po["stroke_max"]))
    assert [e["kind"] for e in tr.events] == [e["kind"] for e in nt.events]
    assert all(e["part"] == "poppet" for e in tr.events)
    assert tr.count("impact_lo") >= 1 and tr.count("stick") >= 1
    assert tr.nfev == nt.nfev and tr.segments == nt.segments


def test_an_imposed_inlet_pressure_is_a_pressure_part(valve):
    cfg, m = valve
    parts = build.relief_parts(cfg, inlet="pressure")
    assert "supply" not in parts and parts["inlet"]["kind"] == "pressure"
    with pytest.raises(ConfigError, match="inlet must be flow or pressure"):
        build.relief_parts(cfg, inlet="volume")
    pin = inputs.PiecewiseLinear([0.0, 0.02, 0.05], [5e5, 8.5e5, 8e5])
    tr = transient.simulate(cfg, m, 0.05, p_in=pin, dt_out=1e-3)
    assert tr.input == "p_in"
    assert np.array_equal(tr.p, np.array([pin(t) for t in tr.t]))
    area = m.seat_area
    assert np.allclose(tr.q_in, tr.q_seat + tr.q_leak + area * tr.v, rtol=0, atol=1e-15)
    # 5 bar holds it shut (it cracks near 285 N / A_seat = 8 bar), 8.5 bar lifts it part way
    assert tr.x[0] == 0.0 and 1e-4 < np.max(tr.x) < cfg["poppet"]["stroke_max"] and tr.count("release_lo") == 1


def test_the_line_resistance_is_a_junction_and_a_quadratic_line(valve):
    cfg, m = valve
    cfg = config.apply_overrides(cfg, {"outlet.line_resistance": 1e12, "outlet.pressure": 2e5})
    tr = transient.simulate(cfg, m, 0.02, q_in=30 * LPM, dt_out=1e-3)
    back = tr.p_out - 2e5
    # the line's regularised orifice law: R q|q| to (10 Pa / dp)^2 relative
    assert np.allclose(back, 1e12 * tr.q_out * np.abs(tr.q_out), rtol=1e-6)
    assert back[-1] == pytest.approx(1e12 * (30 * LPM) ** 2, rel=1e-4)  # at rest: all the inflow leaves


def test_the_linearisation_is_the_networks(valve):
    cfg, m = valve
    lin = stability.linearise(cfg, m, 30 * LPM)
    jac = lin["jacobian"]
    assert jac.shape == (3, 3)
    assert jac[0, 1] == pytest.approx(1.0, rel=1e-12)  # x' = v
    k_eff = -jac[1, 0] * cfg["poppet"]["mass"]
    assert k_eff > cfg["spring"]["stiffness"]  # the spring plus the fluid force's stiffness
    assert jac[1, 1] == pytest.approx(-cfg["damping"]["viscous"] / cfg["poppet"]["mass"], rel=1e-6)
    ev = np.sort_complex(np.linalg.eigvals(jac))
    assert np.array_equal(ev, np.sort_complex(lin["eigenvalues"]))
    assert all(math.isfinite(abs(e)) for e in ev)
