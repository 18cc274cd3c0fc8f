"""Steady friction branches are breakaway curves (issue 22, item 7).

The steady up/down branches use friction.static (``valvelut.lumped.balance.branch_friction``): the
pressure at which a poppet at rest at stroke x starts to move.  Checked against a slow flow sweep of
the hybrid transient (the quasi-static limit) on the reference valve and LUT, and pinned by the known
law of seed (b): the branch shift is F / A_eff, the loop width 2 F / A_eff.

Tolerance of the sweep comparison: on a branch the force balance holds with the valve's own outflow
q_out, while the sweep is plotted over the inlet flow q_in; they differ by the capacity and
displacement flows C p' + A v (and the viscous force c v shifts the balance).  So the distance of the
transient's p from the branch at q_in is bounded by slope * max|q_in - q_out| + c |v| / A_eff, taken
from the run itself (a factor 2 margin), and the test also asserts that this bound is below 1 % of
the friction's pressure F_s / A_eff, so a branch built with the wrong friction cannot pass.
"""
import numpy as np
import pytest

from valvelut import config, lutfile
from valvelut.lumped import balance, friction, inputs, steady, transient
from valvelut.lumped.forces import LutForceModel
from valvelut.valve import Valve

LPM = steady.LPM
Q1, Q2, T = 15 * LPM, 30 * LPM, 1.0  # the slow sweep: 15 -> 30 -> 15 l/min, 1 s each way
FS = 20.0  # N


@pytest.fixture(scope="module")
def ref():
    cfg = config.load()
    return cfg, LutForceModel(lutfile.read(config.REFERENCE_LUT))


def _a_eff(cfg, m, q):
    """Effective area 1 / (dp/dF0) [m2] of the frictionless model at flow q (central difference in preload)."""
    f0 = cfg["spring"]["preload"]
    pp = steady.solve(config.apply_overrides(cfg, {"spring.preload": f0 + 1.0}), m, q).p
    pm = steady.solve(config.apply_overrides(cfg, {"spring.preload": f0 - 1.0}), m, q).p
    return 2.0 / (pp - pm)


def test_branch_friction_is_the_static_friction():
    cfg = config.load(overrides={"friction.static": 20.0, "friction.dynamic": 8.0})
    assert balance.branch_friction(cfg, "up") == 20.0
    assert balance.branch_friction(cfg, "down") == -20.0
    assert balance.branch_friction(cfg, "up", kind="sliding") == 8.0
    assert balance.branch_friction(cfg, "down", kind="sliding") == -8.0
    with pytest.raises(ValueError, match="breakaway or sliding"):
        balance.branch_friction(cfg, "up", kind="coulomb")


def test_up_branch_is_the_frictionless_point_with_preload_plus_fs(ref):
    """friction.static = 20 N, friction.dynamic = 0: the up branch at 20 l/min is the frictionless
    point with preload + 20 N, so p rises by 20 N / A_eff (A_eff from the frictionless model); the
    loop width is 2 F / A_eff (seed b)."""
    cfg, m = ref
    q = 20 * LPM
    f0 = cfg["spring"]["preload"]
    cf = config.apply_overrides(cfg, {"friction.static": FS, "friction.dynamic": 0.0})
    up, dn = steady.solve(cf, m, q, "up"), steady.solve(cf, m, q, "down")
    same = steady.solve(config.apply_overrides(cfg, {"spring.preload": f0 + FS}), m, q)
    assert up.status == "open" and up.p == pytest.approx(same.p, rel=1e-12) and up.x == pytest.approx(same.x, rel=1e-12)
    p0 = steady.solve(cfg, m, q).p
    a_eff = _a_eff(cfg, m, q)
    a_seat = Valve.from_config(cfg).seat_area
    assert 0.95 * a_seat < a_eff < a_seat  # the flow force takes ~1.3 % off the seat area here
    # first-order law: the neglected second-order term is 0.14 % of the shift here
    assert up.p - p0 == pytest.approx(FS / a_eff, rel=3e-3)
    assert p0 - dn.p == pytest.approx(FS / a_eff, rel=3e-3)
    # the width is odd in F: the second-order terms cancel (the rest is 1.4e-4 relative)
    assert up.p - dn.p == pytest.approx(2 * FS / a_eff, rel=5e-4)
    assert (up.p - p0) / 1e5 == pytest.approx(0.5675, abs=5e-4)  # bar: 20 N on ~3.52 cm2


def _sweep(fs, fd, damping=5.0):
    cfg = config.apply_overrides(config.load(), {"friction.static": fs, "friction.dynamic": fd,
                                                 "damping.viscous": damping})
    m = LutForceModel(lutfile.read(config.REFERENCE_LUT))
    sig = inputs.PiecewiseLinear([0.0, T, 2 * T], [Q1, Q2, Q1])
    tr = transient.simulate(cfg, m, 2 * T, q_in=sig, rtol=1e-8)
    up, dn = tr.t < T, tr.t > T
    b_up = steady.characteristic(cfg, m, tr.q_in[up], "up").p
    b_dn = steady.characteristic(cfg, m, tr.q_in[dn], "down").p
    return cfg, m, tr, up, dn, b_up, b_dn


def _tolerance(cfg, m, tr):
    """The quasi-static bound of the module doc per output sample [Pa], and A_eff at mid sweep."""
    qg = np.linspace(Q1, Q2, 31)
    slope = max(np.max(np.abs(np.diff(steady.characteristic(cfg, m, qg, d).p))) / (qg[1] - qg[0])
                for d in ("up", "down"))
    a_eff = _a_eff(cfg, m, 0.5 * (Q1 + Q2))
    tol = 2.0 * (slope * np.abs(tr.q_in - tr.q_out) + cfg["damping"]["viscous"] * np.abs(tr.v) / a_eff)
    return tol + 1e-6 * np.abs(tr.p), a_eff  # + the run's own accuracy (rtol 1e-8, event location)


def test_slow_sweep_stick_slip_touches_the_breakaway_branches():
    """static 20 N > dynamic 10 N: the slow sweep sticks and slips (a sawtooth); its peaks touch the up
    branch and it never exceeds it; on the way down it breaks away at the down branch and never falls
    below it."""
    fd = 10.0
    cfg, m, tr, up, dn, b_up, b_dn = _sweep(FS, fd)
    tol, a_eff = _tolerance(cfg, m, tr)
    brk = [e for e in tr.events if e["kind"] == "breakaway"]
    n_up, n_dn = sum(e["t"] < T for e in brk), sum(e["t"] > T for e in brk)
    # opening: a sawtooth (stick, breakaway at the branch, slip, stick, ...); closing: stuck after the
    # reversal until the down branch, one breakaway, then it slides on (the inlet capacity keeps v > 0)
    assert n_up >= 8 and n_dn == 1
    assert sum(e["kind"] == "stick" for e in tr.events) >= n_up
    # never above the up branch, never below the down branch (by more than the quasi-static bound)
    assert np.all(tr.p[up] - b_up <= tol[up])
    assert np.all(tr.p[dn] - b_dn >= -tol[dn])
    # the peaks touch: at every breakaway p is on the branch at the inlet flow, within a bound that is
    # far below the 28,000 Pa between the breakaway and the sliding branch, (F_s - F_d) / A_eff
    idx = [int(np.argmin(np.abs(tr.t - e["t"]))) for e in brk[1:]]
    assert max(tol[i] for i in idx) < 0.01 * (FS - fd) / a_eff
    for e, i in zip(brk[1:], idx):
        assert tr.t[i] == pytest.approx(e["t"], abs=1e-9)
        d = "up" if e["t"] < T else "down"
        assert abs(tr.p[i] - steady.solve(cfg, m, float(tr.q_in[i]), d).p) <= tol[i]
        on = steady.solve(cfg, m, float(tr.q_out[i]), d)  # at the valve's own outflow: on it exactly
        assert tr.p[i] == pytest.approx(on.p, abs=1e-6 * on.p)
        assert tr.x[i] == pytest.approx(on.x, abs=1e-4 * on.x)
    # and between the peaks the sliding friction lets it fall well below the breakaway curve
    assert np.min(tr.p[up] - b_up) < -0.3 * FS / a_eff
    # and after the closing breakaway it slides on the sliding curve (friction.dynamic), above the down branch
    slide = dn & (tr.t > brk[n_up]["t"] + 0.01)
    sliding = steady.characteristic(config.apply_overrides(cfg, {"friction.static": fd}), m, tr.q_in[slide], "down").p
    assert np.count_nonzero(slide) > 50 and np.all(tr.mode[slide] == friction.SLIDE)
    assert np.all(np.abs(tr.p[slide] - sliding) <= tol[slide])
    assert np.min(tr.p[slide] - b_dn[slide[dn]]) > 0.9 * (FS - fd) / a_eff


def test_slow_sweep_without_static_excess_follows_the_branches():
    """static = dynamic = 20 N: after the first breakaway the slow sweep follows the up branch, and after
    the reversal (stuck, between the branches) the down branch."""
    cfg, m, tr, up, dn, b_up, b_dn = _sweep(FS, FS)
    tol, a_eff = _tolerance(cfg, m, tr)
    brk = [e["t"] for e in tr.events if e["kind"] == "breakaway"]
    assert len(brk) == 2  # one breakaway up at the start, one down after the reversal: no stick-slip
    t_dn = brk[1]
    settle = 0.01  # s: the start from rest and the breakaway at the reversal accelerate the poppet to its
    # creep speed (inertia, ~20 c/k = 11 ms); quasi-static after that
    slide_up = up & (tr.t > settle)
    slide_dn = dn & (tr.t > t_dn + settle)
    assert np.count_nonzero(slide_up) > 50 and np.count_nonzero(slide_dn) > 50
    assert np.all(tr.mode[slide_up] == friction.SLIDE) and np.all(tr.mode[slide_dn] == friction.SLIDE)
    assert max(np.max(tol[slide_up]), np.max(tol[slide_dn])) < 0.01 * FS / a_eff
    assert np.all(np.abs(tr.p[slide_up] - b_up[slide_up[up]]) <= tol[slide_up])
    assert np.all(np.abs(tr.p[slide_dn] - b_dn[slide_dn[dn]]) <= tol[slide_dn])
    rev = dn & (tr.t < t_dn)  # the reversal: stuck between the branches while p falls by 2 F / A_eff
    assert np.count_nonzero(tr.mode[rev] == friction.STICK) > 0.5 * np.count_nonzero(rev)
    assert np.all(tr.p[rev] <= steady.characteristic(cfg, m, tr.q_in[rev], "up").p + tol[rev])
    assert np.all(tr.p[rev] >= b_dn[rev[dn]] - tol[rev])
    i = int(np.argmin(np.abs(tr.t - t_dn)))
    drop = steady.solve(cfg, m, float(tr.q_in[i]), "up").p - tr.p[i]
    assert drop == pytest.approx(2 * FS / a_eff, rel=0.05)  # at a lower flow than a_eff's
