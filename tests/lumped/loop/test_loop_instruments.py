"""Bench instruments as effects (issue 25, item 3): gain and zero errors of the pressure transducer and of
the flow meter, the stroke sensor's gain (``valvelut.lumped.instruments``, ``Poppet.sensor``), and an oil
temperature that drifts during the test (``fluid.viscosity_drift``, along the rows' order).

Data made by the model with one instrument error (40 points, 0.2 % noise) come back with that error
found at its size within 20 % (of its deviation from a perfect instrument), on the spring and with
the stroke held; with perfect instruments nothing is found.  Known answers of the instrument model.
"""
from __future__ import annotations

import numpy as np
import pytest

from valvelut import config
from valvelut.lumped import synth
from valvelut.lumped.balance import Poppet
from valvelut.lumped.instruments import reported_pressure, true_flow, true_pressure
from valvelut.lumped.loop import run_loop

pytestmark = pytest.mark.valve("test-valve")

PERFECT = {"sensor.pressure_gain": 1.0, "sensor.pressure_zero": 0.0, "sensor.flow_gain": 1.0,
           "sensor.flow_zero": 0.0, "sensor.stroke_gain": 1.0, "fluid.viscosity_drift": 0.0}
CASES = [("pressure_gain", 1.03), ("pressure_zero", 0.3e5), ("flow_gain", 1.05), ("flow_zero", 1.0 / 6e4),
         ("stroke_gain", 1.05), ("viscosity_drift", 0.5)]  # drift: the oil 1.65 times as viscous at the end


@pytest.fixture(scope="module")
def model(cfg):
    return synth.reynolds_table_model(cfg)


def test_the_instrument_model_reads_gain_times_true_plus_zero(cfg):
    c = config.apply_overrides(cfg, {"sensor.pressure_gain": 1.02, "sensor.pressure_zero": 3e4,
                                     "sensor.flow_gain": 0.97, "sensor.flow_zero": 1e-5, "sensor.stroke_gain": 1.1,
                                     "sensor.stroke_offset": 2e-5})
    assert reported_pressure(c, 10e5) == pytest.approx(1.02 * 10e5 + 3e4, rel=1e-15)
    assert true_pressure(c, reported_pressure(c, 7.3e5)) == pytest.approx(7.3e5, rel=1e-15)
    assert true_flow(c, 0.97 * 5e-4 + 1e-5) == pytest.approx(5e-4, rel=1e-15)
    pop = Poppet.from_config(c)
    assert pop.sensor(3e-4) == pytest.approx(1.1 * 3e-4 + 2e-5, rel=1e-15)
    assert pop.true_stroke(pop.sensor(3e-4)) == pytest.approx(3e-4, rel=1e-15)
    p = np.array([1e5, 2e5])
    assert reported_pressure(cfg, p) is p and true_flow(cfg, p) is p  # perfect instruments: the values themselves


@pytest.mark.parametrize("mode", ["spring", "held-stroke"])
@pytest.mark.parametrize("effect,size", CASES)
def test_an_instrument_error_is_found_at_its_size(cfg, model, mode, effect, size):
    data, truth = synth.generate(cfg, model, effect, size, mode=mode, n=40, noise=0.002, seed=1)
    rep = run_loop(data, model, cfg, mode=mode, instruments=True).report
    assert rep["selected"] == effect and rep["unexplained"] is False, rep["selected_reason"]
    key = truth["key"]
    perfect = PERFECT[key]
    assert rep["final_params"][key] - perfect == pytest.approx(size - perfect, rel=0.2)
    assert rep["final_norm_rms"] < 1.3


@pytest.mark.parametrize("mode", ["spring", "held-stroke"])
def test_perfect_instruments_find_nothing(cfg, model, mode):
    for seed in (1, 2):
        data, _ = synth.generate(cfg, model, None, None, mode=mode, n=40, noise=0.002, seed=seed)
        rep = run_loop(data, model, cfg, mode=mode, instruments=True).report
        assert rep["selected"] is None and rep["unexplained"] is False, rep["selected_reason"]


def test_instrument_errors_are_candidates_only_when_asked(cfg, model):
    """By default a flow meter reading 5 % high stays unexplained (tests/lumped/loop/test_loop.py), and the
    report says why the instrument errors were not tried; with --instruments it is found."""
    data, _ = synth.generate(cfg, model, "flow_gain", 1.05, mode="spring", n=40, noise=0.002, seed=1)
    rep = run_loop(data, model, cfg, mode="spring").report
    assert rep["selected"] is None and rep["unexplained"] is True
    why = {e["effect"]: e["reason"] for e in rep["excluded"]}
    assert "--instruments" in why["flow_gain"] and "--instruments" in why["pressure_zero"]
    rep = run_loop(data, model, cfg, mode="spring", instruments=True).report
    assert rep["selected"] == "flow_gain" and "discharge coefficient of the table" in rep["selected_reason"]


def test_a_drift_is_told_by_the_order_of_the_rows(cfg, model):
    """Up then down at the same flows: with the oil warming through the test the two branches differ,
    which no constant viscosity makes: the drift is found, and a constant viscosity error is not
    called a drift."""
    data, _ = synth.generate(cfg, model, "viscosity_drift", -0.4, mode="spring", branches=True, n=40, noise=0.002)
    rep = run_loop(data, model, cfg, mode="spring", instruments=True).report
    assert rep["selected"] == "viscosity_drift" and rep["final_params"]["fluid.viscosity_drift"] == pytest.approx(-0.4, rel=0.2)
    assert "viscosity x 0.67" in rep["candidates"][0]["size"]
    data, _ = synth.generate(cfg, model, "viscosity", 40e-6, mode="spring", branches=True, n=40, noise=0.002)
    rep = run_loop(data, model, cfg, mode="spring", instruments=True).report
    assert rep["selected"] == "viscosity", rep["selected_reason"]
