"""Property-based invariants of the lumped model (hypothesis), complementing tests/lumped/test_lumped_*.py.

Already covered there and not repeated here: stroke limits and energy under an imposed constant
pressure (``test_no_energy_created_and_x_within_limits``), the breakaway time under one pressure
ramp, and one transient settling on one steady point.  Here:

- a stuck poppet stays exactly where it is while the active force stays inside the static
  friction band, for random pressure histories, strokes and friction forces; once the band is left
  it breaks away, and never before |h| reaches FS;
- with a flow input into the capacity (the stiff hydraulic system, the analytic force model),
  random flow histories that slam the poppet onto the seat and the upper stop keep the stroke
  within its stops, and no impact creates kinetic energy (|v_after| <= e |v_before|).  Flows go
  down to 0.2 l/min, not to 0: a drop to exactly zero flow with e = 0 (e.g. 81 -> 0 l/min,
  c = 20.5 N s/m) makes the event-driven integrator chatter on the seat (Zeno: 20,000 seat
  events in 6 ms, ValveLutError "the poppet chatters"), a limitation of lumped/transient.py;
- the steady solve agrees with a long transient for random flows, spring, preload and damping.
"""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, Phase, example, given, settings
from hypothesis import strategies as st

from valvelut.lumped import friction, inputs, steady, transient
from valvelut.lumped.forces import AnalyticForceModel, LutForceModel
from valvelut import config
from valvelut.valve import Valve

LPM = steady.LPM
SETTINGS = dict(deadline=None, suppress_health_check=[HealthCheck.too_slow], derandomize=True,
                phases=[Phase.explicit, Phase.reuse, Phase.generate])  # no shrinking: bounded run time


def pressure_only_model(cfg):
    """LUT with the fluid force exactly dp * A_seat at every stroke (active force known in closed form)."""
    xs = np.linspace(0.1e-3, cfg["poppet"]["stroke_max"], 5)
    ps = np.array([1e3, 1e5, 1e6, 1e7])
    X, P = np.meshgrid(xs, ps, indexing="ij")
    return LutForceModel.from_arrays(xs, ps, 0.6 + 0 * X, P * Valve.from_config(cfg).seat_area, cfg)


@settings(max_examples=40, **SETTINGS)
@given(x0=st.floats(0.15, 0.95), fs=st.floats(0.05, 5.0), ratio=st.floats(0.0, 1.0),
       levels=st.lists(st.floats(-0.95, 0.95), min_size=2, max_size=6), c=st.floats(0.0, 60.0))
def test_stuck_poppet_does_not_move_inside_the_friction_band(x0, fs, ratio, levels, c):
    cfg = config.load(overrides={"friction.static": fs, "friction.dynamic": fs * ratio, "damping.viscous": c})
    m = pressure_only_model(cfg)
    a, f0, k = m.seat_area, cfg["spring"]["preload"], cfg["spring"]["stiffness"]
    x = x0 * cfg["poppet"]["stroke_max"]
    p_eq = (f0 + k * x) / a  # active force h = p a - f0 - k x = 0 here
    times = np.linspace(0.0, 0.01, len(levels))
    p_in = inputs.PiecewiseLinear(times, [p_eq + lv * fs / a for lv in levels])  # |h| <= 0.95 FS
    tr = transient.simulate(cfg, m, 0.01, p_in=p_in, x0=x, v0=0.0, rtol=1e-9)
    assert np.all(tr.x == x) and np.all(tr.v == 0.0)
    assert np.all(tr.mode == friction.STICK)
    assert not [e for e in tr.events if e["kind"] in ("breakaway", "release_lo", "release_hi")]


@settings(max_examples=25, **SETTINGS)
@given(x0=st.floats(0.2, 0.8), fs=st.floats(0.2, 5.0), over=st.floats(1.05, 3.0), t_cross=st.floats(0.002, 0.008),
       sign=st.sampled_from([1.0, -1.0]))
def test_stuck_poppet_breaks_away_only_when_the_band_is_left(x0, fs, over, t_cross, sign):
    cfg = config.load(overrides={"friction.static": fs, "friction.dynamic": 0.5 * fs})
    m = pressure_only_model(cfg)
    a, f0, k = m.seat_area, cfg["spring"]["preload"], cfg["spring"]["stiffness"]
    x = x0 * cfg["poppet"]["stroke_max"]
    p_eq = (f0 + k * x) / a
    t_end = 0.01
    # h rises linearly from 0 and reaches FS (sign +-) at t_cross, over * FS at t_end
    p_in = inputs.Ramp(0.0, t_end, p_eq, p_eq + sign * over * fs / a * 1.0)
    t_fs = t_end / over  # time where |h| = FS
    tr = transient.simulate(cfg, m, t_end, p_in=p_in, x0=x, v0=0.0, rtol=1e-9)
    br = [e for e in tr.events if e["kind"] == "breakaway"]
    assert br, tr.events[:5]
    assert br[0]["t"] == pytest.approx(t_fs, rel=1e-5)
    before = tr.t < br[0]["t"]
    assert np.all(tr.x[before] == x) and np.all(tr.v[before] == 0.0)
    assert np.sign(tr.x[-1] - x) == sign  # it slides the way the active force pushes


@settings(max_examples=25, **SETTINGS)
@given(flows=st.lists(st.floats(0.2, 150.0), min_size=2, max_size=5), e=st.floats(0.0, 0.9),
       c=st.floats(0.0, 60.0), fs=st.floats(0.0, 3.0), ratio=st.floats(0.0, 1.0))
@example(flows=[150.0, 0.2], e=0.5, c=5.0, fs=0.0, ratio=0.0)  # bounces on the seat ~20 times
@example(flows=[3.0, 150.0, 3.0], e=0.0, c=5.0, fs=1.0, ratio=0.5)  # hits the upper stop
def test_flow_driven_stroke_within_stops_and_impacts_lose_energy(flows, e, c, fs, ratio):
    cfg = config.load(overrides={"poppet.restitution": e, "damping.viscous": c, "friction.static": fs,
                                 "friction.dynamic": fs * ratio})
    m = AnalyticForceModel(cfg)
    xlo, xhi = cfg["poppet"]["stroke_min"], cfg["poppet"]["stroke_max"]
    # a step sequence: each level held 4 ms, switched over 0.2 ms (slams the poppet on its stops)
    times, values = [0.0], [flows[0] * LPM]
    for q in flows[1:]:
        times += [times[-1] + 4e-3, times[-1] + 4.2e-3]
        values += [values[-1], q * LPM]
    q_in = inputs.PiecewiseLinear(times, values)
    tr = transient.simulate(cfg, m, times[-1] + 4e-3, q_in=q_in, max_events=5000)
    assert np.all(tr.x >= xlo) and np.all(tr.x <= xhi)
    assert np.all(np.isfinite(tr.p)) and np.all(np.isfinite(tr.v))
    mass = cfg["poppet"]["mass"]
    for ev in tr.events:
        assert xlo <= ev["x"] <= xhi
        if ev["kind"].startswith("impact"):
            assert abs(ev["v_after"]) <= e * abs(ev["v_before"]) * (1 + 1e-12) + 1e-15
            assert 0.5 * mass * ev["v_after"] ** 2 <= 0.5 * mass * ev["v_before"] ** 2
            assert ev["x"] in (xlo, xhi)
    # at rest on a stop the poppet does not move
    for mode, stop in ((friction.REST_LO, xlo), (friction.REST_HI, xhi)):
        assert np.all(tr.x[tr.mode == mode] == stop) and np.all(tr.v[tr.mode == mode] == 0.0)


@settings(max_examples=25, **SETTINGS)
@given(q0=st.floats(5.0, 65.0), q1=st.floats(5.0, 65.0), k=st.floats(0.5, 2.0), f0=st.floats(0.7, 1.3),
       c=st.floats(10.0, 80.0))
def test_steady_solve_agrees_with_a_long_transient(q0, q1, k, f0, c):
    base = config.load()
    cfg = config.load(overrides={"spring.stiffness": k * base["spring"]["stiffness"],
                                 "spring.preload": f0 * base["spring"]["preload"], "damping.viscous": c})
    m = AnalyticForceModel(cfg)
    target = steady.solve(cfg, m, q1 * LPM)
    # slowest mode of the spring-damper (the capacity is far faster): settle for 25 time constants
    kk, mass = cfg["spring"]["stiffness"], cfg["poppet"]["mass"]
    tau = max(c / kk, 2 * mass / c)
    t_end = 1e-3 + 25 * tau
    tr = transient.simulate(cfg, m, t_end, q_in=inputs.Step(1e-3, q0 * LPM, q1 * LPM), rtol=1e-8)
    assert target.status == "open"
    assert tr.x[-1] == pytest.approx(target.x, rel=1e-4, abs=1e-9)
    assert tr.p[-1] == pytest.approx(target.p, rel=1e-4)
