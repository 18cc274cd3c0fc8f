"""Linear stability and the friction x damping map (issue B, use 4)."""
import numpy as np
import pytest

from valvelut.lumped import stability, steady
from valvelut.lumped.forces import AnalyticForceModel
from valvelut import config

LPM = steady.LPM


# The valve these tests were written on (the reference valve's dimensions may change).
PINNED = {"geometry.seat_diameter": 19e-3, "geometry.poppet_diameter": 26e-3, "geometry.chamber_diameter": 38e-3,
          "spring.preload": 227.0}


def routh_critical_damping(cfg, m, q):
    """Independent check: Routh-Hurwitz on the 3rd-order linear model (x, v, p)."""
    pt = steady.solve(cfg, m, q)
    q_, f_, qx, qp, fx, fp = m.partials(pt.x, pt.dp)
    h = cfg["hydraulics"]
    qp += h["leak_coefficient"]
    mass, k = cfg["poppet"]["mass"], cfg["spring"]["stiffness"]
    cap = h["volume"] / cfg["fluid"]["bulk_modulus"]
    a = m.seat_area
    ke = k - fx
    # (m s^2 + c s + ke)(C s + Qp) + Fp (Qx + A s): a2 a1 = a3 a0 is quadratic in c
    c2 = cap * qp
    c1 = cap * (ke * cap + fp * a) + mass * qp ** 2
    c0 = mass * fp * (qp * a - cap * qx)
    roots = np.roots([c2, c1, c0])
    pos = [r.real for r in roots if abs(r.imag) < 1e-12 and r.real > 0]
    return max(pos) if pos else 0.0


def test_linearised_eigenvalues_and_critical_damping():
    cfg = config.load(overrides={**PINNED, "damping.viscous": 0.0})
    m = AnalyticForceModel(cfg)
    q = 2 * LPM
    lin = stability.linearise(cfg, m, q)
    assert not lin["stable"] and lin["frequency_hz"] > 1000
    cc = stability.critical_damping(cfg, m, q)
    assert cc == pytest.approx(routh_critical_damping(cfg, m, q), rel=2e-3)
    assert stability.linearise(config.apply_overrides(cfg, {"damping.viscous": 1.1 * cc}), m, q)["stable"]
    assert not stability.linearise(config.apply_overrides(cfg, {"damping.viscous": 0.9 * cc}), m, q)["stable"]
    # the seed paper's c = 50 N s/m is stable everywhere on the characteristic
    seed = config.load(overrides=PINNED)
    for qq in (1, 10, 30, 65):
        assert stability.linearise(seed, m, qq * LPM)["stable"]
    # more flow (larger opening) is more stable
    assert stability.critical_damping(cfg, m, 10 * LPM) == 0.0


def test_map_friction_stabilises_low_damping():
    cfg = config.load(overrides=PINNED)
    m = AnalyticForceModel(cfg)
    res = stability.stability_map(cfg, m, 1 * LPM, frictions=[0.0, 1.0], dampings=[0.0, 50.0], t_end=0.02)
    assert res["classes"][0][0] == "chattering"  # no friction, no damping: hits the seat
    assert res["classes"][1][0] == "stable"  # friction holds it
    assert res["classes"][0][1] == "stable"  # damping above critical
    assert res["linear_stable"] == [False, True]


def test_less_friction_narrower_loop_until_oscillation():
    cfg = config.load(overrides=PINNED)
    m = AnalyticForceModel(cfg)
    res = stability.loop_widths(cfg, m, 20 * LPM, [3.0, 1.0], damping=5.0, q_hi=70 * LPM, q_lo=5 * LPM,
                                t_ramp=0.5)
    w = res["width_pa"]
    assert w[0] > w[1] > 0
    np.testing.assert_allclose(w, res["predicted_pa"], rtol=0.02)
    assert res["classes"] == ["stable", "stable"]
    # too little friction and damping: the sweep down to a low flow oscillates
    osc = stability.loop_widths(cfg, m, 20 * LPM, [0.0], damping=0.0, q_hi=70 * LPM, q_lo=0.5 * LPM, t_ramp=0.2)
    assert osc["classes"][0] in ("oscillating", "chattering")
