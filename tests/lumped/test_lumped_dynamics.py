"""Hybrid transients: Coulomb friction vs analytic, stops, energy, hysteresis, pseudo-dynamic (issue B)."""
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from valvelut.lumped import friction, hydraulics, inputs, steady, transient
from valvelut.lumped.forces import AnalyticForceModel, LutForceModel
from valvelut import config
from valvelut.valve import Valve

LPM = steady.LPM


def pressure_only_model(cfg):
    """LUT with cf = 1: the fluid force is exactly dp * A_seat at every stroke."""
    xs = np.linspace(0.1e-3, cfg["poppet"]["stroke_max"], 5)
    ps = np.array([1e3, 1e5, 1e6, 1e7])
    X, P = np.meshgrid(xs, ps, indexing="ij")
    a = Valve.from_config(cfg).seat_area
    return LutForceModel.from_arrays(xs, ps, 0.6 + 0 * X, P * a, cfg)


def coulomb_reference(x0, xeq, fs, fd, k, m, n_max=50):
    """Analytic half-cycles of an undamped mass-spring with Coulomb friction (v0 = 0)."""
    w = math.sqrt(k / m)
    t, x, out = 0.0, x0, []
    for _ in range(n_max):
        h = -k * (x - xeq)
        if abs(h) <= fs:
            break
        s = 1.0 if h > 0 else -1.0
        c = xeq - s * fd / k  # centre of the half-cycle
        x = 2 * c - x
        t += math.pi / w
        out.append((t, x))
    return out, x


@pytest.mark.parametrize("fs,fd", [(0.4, 0.4), (0.6, 0.3)])
def test_coulomb_mass_spring_vs_analytic(fs, fd):
    cfg = config.load(overrides={"damping.viscous": 0.0, "friction.static": fs, "friction.dynamic": fd})
    m = pressure_only_model(cfg)
    a, f0, k, mass = m.seat_area, cfg["spring"]["preload"], cfg["spring"]["stiffness"], cfg["poppet"]["mass"]
    xeq, x0 = 0.5e-3, 0.3e-3
    p = (f0 + k * xeq) / a
    ref, x_final = coulomb_reference(x0, xeq, fs, fd, k, mass)
    tr = transient.simulate(cfg, m, 0.05, p_in=p, x0=x0, rtol=1e-10, atol=[1e-13, 1e-10, 1.0])
    stops = [e for e in tr.events if e["kind"] in ("reverse", "stick")]
    assert tr.events[0]["kind"] == "breakaway" and tr.events[0]["t"] == 0.0
    assert len(stops) == len(ref) and stops[-1]["kind"] == "stick"
    for e, (t_ref, x_ref) in zip(stops, ref):
        assert e["t"] == pytest.approx(t_ref, rel=1e-6)
        assert e["x"] == pytest.approx(x_ref, abs=1e-10)
    assert tr.x[-1] == pytest.approx(x_final, abs=1e-10)
    assert tr.v[-1] == 0.0 and tr.mode[-1] == friction.STICK


def test_breakaway_time_under_ramp():
    """Stuck poppet, pressure ramp: it breaks away exactly when the active force reaches FS."""
    fs = 2.0
    cfg = config.load(overrides={"friction.static": fs, "friction.dynamic": 1.0})
    m = pressure_only_model(cfg)
    a, f0, k = m.seat_area, cfg["spring"]["preload"], cfg["spring"]["stiffness"]
    x0 = 0.4e-3
    p_eq = (f0 + k * x0) / a
    rate = 1e7  # Pa/s
    tr = transient.simulate(cfg, m, 0.02, p_in=inputs.Ramp(0.0, 0.02, p_eq, p_eq + rate * 0.02), x0=x0, rtol=1e-9)
    br = [e for e in tr.events if e["kind"] == "breakaway"][0]
    assert br["t"] == pytest.approx(fs / (a * rate), rel=1e-6)
    assert np.all(tr.x[tr.t <= br["t"]] == x0)


def test_impact_restitution_and_rest_at_seat():
    cfg = config.load(overrides={"poppet.restitution": 0.5, "damping.viscous": 0.0})
    m = pressure_only_model(cfg)
    tr = transient.simulate(cfg, m, 0.05, p_in=0.0, x0=0.5e-3, v0=0.0, rtol=1e-9)
    imp = [e for e in tr.events if e["kind"] == "impact_lo"]
    assert len(imp) >= 3
    for e in imp:
        assert e["v_before"] <= 0
        assert e["v_after"] == pytest.approx(-0.5 * e["v_before"], rel=1e-12) or e["v_after"] == 0.0
    assert tr.events[-1]["kind"] == "rest_lo"
    assert tr.x[-1] == 0.0 and tr.v[-1] == 0.0 and tr.mode[-1] == friction.REST_LO
    # no velocity left over at the stop: every sample at rest has v = 0
    assert np.all(tr.v[tr.mode == friction.REST_LO] == 0.0)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(e=st.floats(0.0, 0.9), v0=st.floats(-3.0, 3.0), x0=st.floats(0.0, 1.0), fs=st.floats(0.0, 3.0),
       ratio=st.floats(0.0, 1.0), peq=st.floats(-0.2, 1.2))
def test_no_energy_created_and_x_within_limits(e, v0, x0, fs, ratio, peq):
    cfg = config.load(overrides={"poppet.restitution": e, "damping.viscous": 0.0, "friction.static": fs,
                                 "friction.dynamic": fs * ratio})
    m = pressure_only_model(cfg)
    a, f0, k, mass = m.seat_area, cfg["spring"]["preload"], cfg["spring"]["stiffness"], cfg["poppet"]["mass"]
    xmax = cfg["poppet"]["stroke_max"]
    xeq = peq * xmax  # equilibrium may lie beyond a stop
    p = (f0 + k * xeq) / a
    tr = transient.simulate(cfg, m, 0.01, p_in=p, x0=x0 * xmax, v0=v0, rtol=1e-9, max_events=2000)
    assert np.all(tr.x >= 0.0) and np.all(tr.x <= xmax)
    energy = 0.5 * mass * tr.v ** 2 + 0.5 * k * (tr.x - xeq) ** 2
    e0 = energy[0]
    assert np.all(energy <= e0 * (1 + 1e-6) + 1e-12)
    for ev in tr.events:
        assert 0.0 <= ev["x"] <= xmax
        if ev["kind"].startswith("impact"):
            assert abs(ev["v_after"]) <= e * abs(ev["v_before"]) * (1 + 1e-12)


def test_pseudo_dynamic_matches_direct():
    cfg = config.load(overrides={"friction.static": 4.0, "friction.dynamic": 4.0})
    m = AnalyticForceModel(cfg)
    for q in (10 * LPM, 30 * LPM, 65 * LPM):
        for d in ("up", "down"):
            a = steady.solve(cfg, m, q, d)
            b = steady.solve(cfg, m, q, d, method="pseudo-dynamic")
            assert b.status == a.status == "open"
            assert b.p == pytest.approx(a.p, rel=1e-3) and b.x == pytest.approx(a.x, rel=1e-3)
            assert b.p == pytest.approx(a.p, rel=1e-9)  # in fact converged to round-off


@pytest.mark.parametrize("v0", [0.0, -1e-9, 1e-9])
def test_frictionless_poppet_keeps_its_velocity_across_input_breakpoints(v0):
    """Without friction no v = 0 events are tracked, so the sliding direction from the start means
    nothing later: at an input breakpoint (the end of a flow ramp, while the poppet opens fast) the
    velocity must carry on.  It used to be zeroed whenever it pointed against the starting direction,
    which a tiny negative start velocity (or the sign of round-off at equilibrium) decided: the
    pressure peak after the step was then 7 % off.  Every start and integrator agrees now."""
    cfg = config.load()
    m = AnalyticForceModel(cfg)
    q = inputs.Ramp(0.002, 0.002025, 15 * LPM, 30 * LPM)
    ref = transient.simulate(cfg, m, 0.004, q_in=q, dt_out=5e-6, method="DOP853", rtol=1e-10, max_step=2e-6)
    tr = transient.simulate(cfg, m, 0.004, q_in=q, v0=v0, dt_out=5e-6, rtol=1e-6, max_step=2.5e-4)
    assert np.max(np.abs(tr.p / ref.p - 1)) < 1e-3
    assert np.max(np.abs(tr.x - ref.x)) < 1e-3 * cfg["poppet"]["stroke_max"]
    i = int(np.searchsorted(tr.t, 0.002025))
    assert tr.v[i] > 0.01  # opening fast right at the breakpoint, not stopped there


def test_transient_settles_on_steady_point():
    cfg = config.load()
    m = AnalyticForceModel(cfg)
    tr = transient.simulate(cfg, m, 0.03, q_in=inputs.Step(0.005, 20 * LPM, 40 * LPM), dt_out=2e-6)
    st_ = steady.solve(cfg, m, 40 * LPM)
    assert tr.x[-1] == pytest.approx(st_.x, rel=1e-4) and tr.p[-1] == pytest.approx(st_.p, rel=1e-4)
    # flow conservation in the capacity: integral of (Q_in - Q_out - A v) = C (p_end - p_0)
    c = cfg["hydraulics"]["volume"] / cfg["fluid"]["bulk_modulus"]
    w = tr.t >= 0.0052  # after the stiff pressure spike that follows the input jump
    bal = np.trapezoid((tr.q_in - tr.q_out - m.seat_area * tr.v)[w], tr.t[w])
    assert bal == pytest.approx(c * (tr.p[-1] - tr.p[w][0]), rel=2e-2)


def test_hysteresis_width_is_2F_over_Aeff():
    """Slow up-down sweep with friction F: at equal stroke the branches differ by 2F/A_eff (seed b, eq. 22)."""
    from valvelut.lumped import stability

    F = 3.0
    cfg = config.load(overrides={"friction.static": F, "friction.dynamic": F, "damping.viscous": 5.0})
    m = AnalyticForceModel(cfg)
    cmd = inputs.updown(30 * LPM, 70 * LPM, 5 * LPM, t_ramp=2.0)
    tr = transient.simulate(cfg, m, cmd.times[-1], q_in=cmd, rtol=1e-8)
    for xq in (0.1e-3, 0.3e-3, 0.6e-3):
        w, _ = stability.loop_width(tr, cmd, xq)
        pm = np.interp(xq, np.sort(tr.x), tr.p[np.argsort(tr.x)])
        a_eff = float(m.area_effective(xq, pm))  # slope of the fluid force in dp at this stroke
        assert w == pytest.approx(2 * F / a_eff, rel=1e-2)
    # and the branches are the direct solver's up/down characteristics
    q_mid = 40 * LPM
    up, dn = steady.solve(cfg, m, q_mid, "up"), steady.solve(cfg, m, q_mid, "down")
    t0, t1, t2 = cmd.times[:3]
    t_up = t0 + (q_mid - 30 * LPM) / (40 * LPM) * (t1 - t0)  # the command passes q_mid going up ...
    t_dn = t1 + (70 * LPM - q_mid) / (65 * LPM) * (t2 - t1)  # ... and going down
    assert np.interp(t_up, tr.t, tr.p) == pytest.approx(up.p, rel=1e-3)
    assert np.interp(t_dn, tr.t, tr.p) == pytest.approx(dn.p, rel=1e-3)


def test_bulk_modulus_with_air():
    cfg = config.load(overrides={"fluid.air_fraction": 0.01})
    b_lo = float(hydraulics.bulk_modulus(cfg, 0.0))
    b_hi = float(hydraulics.bulk_modulus(cfg, 100e5))
    assert b_lo < 0.01 * cfg["fluid"]["bulk_modulus"] < b_hi < cfg["fluid"]["bulk_modulus"]
    assert float(hydraulics.bulk_modulus(config.load(), 5e5)) == cfg["fluid"]["bulk_modulus"]


def test_outlet_back_pressure_in_transient():
    cfg = config.load(overrides={"outlet.line_resistance": 2e11})
    m = AnalyticForceModel(cfg)
    tr = transient.simulate(cfg, m, 0.02, q_in=30 * LPM)
    st_ = steady.solve(cfg, m, 30 * LPM)
    assert tr.p_out[-1] == pytest.approx(st_.p_out, rel=1e-6)
    assert tr.p[-1] == pytest.approx(st_.p, rel=1e-6)


def test_air_lowers_stiffness_slower_pressure_rise():
    """Entrained air: the capacity C = V/B_eff grows, the closed valve's pressure rises more slowly."""
    base = config.load()
    airy = config.apply_overrides(base, {"fluid.air_fraction": 0.02})
    m = AnalyticForceModel(base)
    q = 20 * LPM
    for cfg in (base, airy):
        c = hydraulics.Hydraulics(cfg).cap(2e5)
        t_end = 0.2 * c * 1e5 / q  # well below the cracking pressure
        tr = transient.simulate(cfg, m, t_end, q_in=q, x0=0.0, p0=2e5, dt_out=t_end / 50)
        assert tr.x[-1] == 0.0 and tr.mode[-1] == friction.REST_LO
        rate = (tr.p[1] - tr.p[0]) / (tr.t[1] - tr.t[0])
        assert rate == pytest.approx(q / c, rel=0.02)  # dp/dt = Q / C(p), leak negligible
    assert hydraulics.Hydraulics(airy).cap(2e5) > 20 * hydraulics.Hydraulics(base).cap(2e5)


def test_outlet_pressure_signal():
    """A step of the outlet (tank) pressure raises the inlet pressure by the same amount in steady state."""
    cfg = config.load()
    m = AnalyticForceModel(cfg)
    tr = transient.simulate(cfg, m, 0.03, q_in=30 * LPM, p_out=inputs.Step(0.005, 0.0, 2e5))
    st0 = steady.solve(cfg, m, 30 * LPM)
    st1 = steady.solve(config.apply_overrides(cfg, {"outlet.pressure": 2e5}), m, 30 * LPM)
    assert tr.p_out[-1] == pytest.approx(2e5) and tr.p_out[0] == 0.0
    assert tr.p[-1] == pytest.approx(st1.p, rel=1e-5) and st1.p - st0.p == pytest.approx(2e5, rel=1e-6)
    assert tr.x[-1] == pytest.approx(st0.x, rel=1e-5)
