"""Seed b's regulator studies that take minutes (``bash scripts/test.sh -m slow``): the hysteresis test as a
transient sweep, the oscillation threshold by three nonlinear methods, the friction x damping map and the 1 s
input-pressure transient."""
from __future__ import annotations

import numpy as np
import pytest

from valvelut import paths

pytestmark = pytest.mark.slow

VALVE = paths.cases_dir() / "thrust_regulator.toml"  # the ``reg`` fixture (conftest.py) studies it


@pytest.fixture(scope="module")
def thresholds(reg):
    # the bracket 12-24 N: 12 N oscillates and 24 N does not (both methods check it); 18.0 and 18.3 N measured
    return {m: reg.threshold(m, 12.0, 24.0, 0.3) for m in ("orbits", "transients")}


def test_hysteresis_sweep_width_is_2_fs_over_a_eff_within_1_percent(reg):
    lo, hi = reg.command_range(0.7 * 15e5, 1.3 * 15e5)
    assert 14.0e5 < lo < 15e5 < hi < 16.5e5  # both ends saturate
    h = reg.hysteresis(0.25e5, lo, hi)  # 0.25 bar/s
    assert h.expected == pytest.approx(2 * 30.0 / 8.4430e-4, rel=1e-4)
    assert abs(h.width / h.expected - 1) < 0.01


def test_faster_sweeps_widen_the_loop_by_the_pilot_lag(reg):
    lo, hi = reg.command_range(0.7 * 15e5, 1.3 * 15e5)
    slow, fast = reg.hysteresis(0.5e5, lo, hi), reg.hysteresis(1.0e5, lo, hi)
    excess_slow, excess_fast = slow.width / slow.expected - 1, fast.width / fast.expected - 1
    assert 0 < excess_slow < excess_fast
    assert excess_fast / excess_slow == pytest.approx(2.0, rel=0.2)  # the excess grows with the rate


def test_orbits_and_transients_agree_within_10_percent(thresholds):
    fo, ft = thresholds["orbits"].friction, thresholds["transients"].friction
    assert 12.0 < fo < 24.0 and 12.0 < ft < 24.0  # below the nominal 30 N: the nominal valve is stable
    assert abs(fo - ft) / ft < 0.10
    lo, hi = thresholds["orbits"].bracket
    assert (hi - lo) / lo <= 0.021


def test_below_the_threshold_a_limit_cycle_persists(reg, thresholds):
    f = 0.8 * thresholds["transients"].friction
    osc, amp = reg.oscillates(f, 0.4)
    assert osc and amp > 1e-5  # a cycle of more than 10 um that no longer decays
    osc, _ = reg.oscillates(1.2 * thresholds["transients"].friction, 0.4)
    assert not osc


def test_describing_function_is_the_lower_first_harmonic_estimate(reg, thresholds):
    res = reg.threshold("harmonic", 5.0, 40.0, 0.3, amplitudes=np.array([0.02, 0.04, 0.06, 0.08]) * 1e-3)
    ft = thresholds["transients"].friction
    assert 0.5 * ft < res.threshold <= 1.05 * ft
    assert np.all(np.isfinite(res.omegas[np.isfinite(res.frictions)]))
    e, w = reg.linear()
    # the frequency of a neutral cycle (399 rad/s measured), below that of the growing linear mode (475 rad/s)
    assert 0.7 * w < res.omegas[np.isfinite(res.omegas)][0] < w


def test_tradeoff_friction_against_error_and_oscillation(reg, thresholds):
    ft = thresholds["transients"].friction
    rows = reg.tradeoff([0.5 * ft, 1.5 * ft], np.linspace(0.8, 1.5, 4) * reg.p_nominal, 0.3)
    assert rows[0].oscillates and not rows[1].oscillates
    assert rows[0].band < rows[1].band


def test_stability_map_more_damping_is_more_stable(reg):
    osc = reg.stability_map([8.0, 25.0], [20.0, 320.0], 0.3)
    assert osc[0, 0]  # little friction, little damping: oscillates
    assert not osc[1, 0] and not osc[1, 1]  # enough friction: stable at any damping


def test_input_transient_fig6_to_8_within_a_second_of_wall(reg):
    tr, cols = reg.input_transient(1.0)
    assert tr.status == "complete" and cols["t_s"][-1] == pytest.approx(1.0)
    assert {"p_in_bar", "p_out_bar", "q_out_lpm", "q_leak_lpm"} <= set(cols)
    # settled at the nominal input, stuck inside the friction band: between the steady down and up branches at 40 bar
    from valvelut.lumped.network import steady

    net = reg.net()
    ends = [steady.solve(net, branch=["none", b]).out["p_out1"] / 1e5 for b in ("down", "up")]
    assert min(ends) - 1e-3 <= cols["p_out_bar"][-1] <= max(ends) + 1e-3
    assert max(ends) - min(ends) > 0.5  # the band is wide at 30 N (0.93 bar over the inlet range)
    assert np.ptp(cols["p_out_bar"][cols["t_s"] > 0.6]) < 1e-3  # at rest: no oscillation at the nominal friction
    assert np.max(cols["p_in_bar"]) == pytest.approx(48.0, rel=1e-6)
