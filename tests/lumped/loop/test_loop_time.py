"""Closed loop on a step response (time series): hydraulic capacity (entrained air) and damping.

Synthetic bench: 0.2 l of oil upstream of the valve, flow step 20 -> 40 l/min at 2 ms, 401 samples
over 10 ms, 0.2 % noise on every reading; the transient simulator of valvelut.lumped.transient produces both
the data (with the undeclared effect) and the model predictions.
"""
import numpy as np
import pytest

from valvelut.lumped import synth
from valvelut.lumped.loop import run_loop
from valvelut.lumped.timeseries import flow_input
from valvelut.lumped.measured import parse_csv
from valvelut import config

pytestmark = pytest.mark.valve("test-valve", {"hydraulics.volume": 2e-4})





@pytest.fixture(scope="module")
def model(cfg):
    return synth.reynolds_table_model(cfg, clamp=True)


@pytest.mark.parametrize("effect,size,key", [
    ("entrained_air", 3e8, "fluid.bulk_modulus"),  # air: effective bulk modulus 1.5 -> 0.3 GPa
    ("damping", 30.0, "damping.viscous"),  # 50 -> 30 N s/m
])
def test_step_response_identifies_capacity_and_damping(cfg, model, effect, size, key):
    data, _ = synth.generate(cfg, model, effect, size, mode="time")
    assert data.is_time_series
    res = run_loop(data, model, cfg)
    rep = res.report
    assert rep["mode"] == "time"
    assert rep["selected"] == effect and rep["unexplained"] is False, rep["selected_reason"]
    assert rep["final_params"][key] == pytest.approx(size, rel=0.2)
    assert rep["final_norm_rms"] < 1.3 and rep["baseline_norm_rms"] > 3
    # both dynamic parameters are identified from the step response, whichever was missing
    dyn = rep["dynamics_identified"]
    truth = {"fluid.bulk_modulus": 1.5e9, "damping.viscous": 50.0, key: size}
    assert dyn["fluid.bulk_modulus"] == pytest.approx(truth["fluid.bulk_modulus"], rel=0.2)
    assert dyn["damping.viscous"] == pytest.approx(truth["damping.viscous"], rel=0.2)
    assert dyn["within_noise"]
    # static effects are not candidates for a step response
    assert {"preload_error", "back_pressure"} <= {e["effect"] for e in rep["excluded"]}


@pytest.mark.slow  # about a minute: pairs of the five time-series candidates
def test_step_response_with_air_and_other_damping_finds_both(cfg, model):
    """Both dynamic effects at once (0.3 GPa effective bulk modulus and 30 N s/m): both selected,
    both recovered within 20 %, the residual brought to the noise."""
    data, _ = synth.generate(cfg, model, "entrained_air", 3e8, truth_set={"damping.viscous": 30.0}, mode="time")
    rep = run_loop(data, model, cfg).report
    assert sorted(rep["selected_effects"]) == ["damping", "entrained_air"], rep["selected_reason"]
    assert rep["unexplained"] is False and rep["final_norm_rms"] < 1.3
    assert rep["final_params"]["fluid.bulk_modulus"] == pytest.approx(3e8, rel=0.2)
    assert rep["final_params"]["damping.viscous"] == pytest.approx(30.0, rel=0.2)


def test_reference_valve_step_response_noise_only_and_damping():
    """The reference valve with its CFD table (frictionless, 10 g poppet: it rings at ~7 kHz after a
    15 -> 30 l/min step): noise-only data select nothing, and a damping of 20 N s/m instead of 50 is
    found.  Both failed before the simulator kept a frictionless poppet's velocity across input
    breakpoints (tests/lumped/test_lumped_dynamics.py)."""
    from pathlib import Path

    from valvelut.lumped import commands

    ref = config.load()
    lut = Path(config.REFERENCE_LUT)
    assert lut.is_file(), f"{lut}: the committed reference LUT is missing"

    from types import SimpleNamespace

    m = commands.load_model(SimpleNamespace(model="lut", lut=str(lut), clamp=False), ref)
    opts = {"q0_lpm": 15.0, "q1_lpm": 30.0}
    data, _ = synth.generate(ref, m, None, None, mode="time", time_opts=opts)
    rep = run_loop(data, m, ref).report
    assert rep["selected"] is None and rep["unexplained"] is False, rep["selected_reason"]
    data, _ = synth.generate(ref, m, "damping", 20.0, mode="time", time_opts=opts)
    rep = run_loop(data, m, ref).report
    assert rep["selected"] == "damping" and rep["unexplained"] is False, rep["selected_reason"]
    assert rep["final_params"]["damping.viscous"] == pytest.approx(20.0, rel=0.1)


def test_flow_input_is_simplified_and_denoised():
    t = np.linspace(0, 0.01, 401)
    q = np.where(t < 0.002, 20.0, 40.0) / 6e4
    rng = np.random.default_rng(0)
    d = parse_csv("t_s,q_lpm,p_bar,x_mm\n" + "".join(
        f"{ti},{qi * 6e4 * (1 + 0.002 * rng.standard_normal())},9,0.3\n" for ti, qi in zip(t, q)), "ts.csv")
    sig, n = flow_input(d)
    assert n <= 6  # a step: a handful of knots, not 401 breakpoints
    assert sig(0.001) == pytest.approx(20 / 6e4, rel=5e-4) and sig(0.008) == pytest.approx(40 / 6e4, rel=5e-4)


@pytest.mark.slow  # about a minute: pairs of the five time-series candidates
def test_a_static_effect_in_a_step_response_is_unexplained_and_traced_to_the_static_levels(cfg, model):
    """A step response of a valve whose preload is 10 % high: capacity and damping cannot make it, so
    the loop says unexplained, and its reason traces the residual to the steady levels before and
    after the step (p higher than the model in both), i.e. to the static characteristic."""
    data, _ = synth.generate(cfg, model, "preload_error", 165.0, mode="time")
    rep = run_loop(data, model, cfg).report
    assert rep["selected"] is None and rep["unexplained"] is True
    lv = rep["static_levels"]
    assert lv["significant"] and lv["p_before_pct"] < -3 and lv["p_after_pct"] < -3  # model below measured
    assert "static characteristic" in rep["selected_reason"]
    # a dynamic effect leaves the steady levels alone
    data, _ = synth.generate(cfg, model, "entrained_air", 3e8, mode="time")
    rep = run_loop(data, model, cfg).report
    assert rep["selected"] == "entrained_air" and not rep["static_levels"]["significant"]
