"""The instruments' own dynamics in a step response (issue 25, item 1): a pressure transducer's lag, a
stroke sensor's lag, a skew between the channels.  Each is a nuisance effect with a stated prior
(``valvelut.lumped.effects``: 0.2 ms standard deviation), fitted like the valve's effects.

Known answers for the sensor model (``valvelut.lumped.timeseries.sensor_response``), then round trips:
data made by the model with the instrument effect are explained by it, at its size within 20 %.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from valvelut import config
from valvelut.lumped import synth
from valvelut.lumped.loop import run_loop
from valvelut.lumped.timeseries import first_order_lag, sensor_response

pytestmark = pytest.mark.valve("test-valve", {"hydraulics.volume": 2e-4})


@pytest.fixture(scope="module")
def model(cfg):
    return synth.reynolds_table_model(cfg, clamp=True)


def test_first_order_lag_of_a_ramp_and_of_a_step_is_exact():
    tau = 2e-4
    t = np.sort(np.concatenate([np.linspace(0, 2e-3, 37), [1e-3 + 1e-7]]))  # uneven samples
    y = first_order_lag(t, t.copy(), tau)  # u = t: y = t - tau (1 - exp(-t / tau))
    assert np.allclose(y, t - tau * (1 - np.exp(-t / tau)), rtol=0, atol=1e-15)
    u = np.where(t >= 1e-3 + 1e-7, 1.0, 0.0)  # a step (linear over the 0.1 us before it)
    y = first_order_lag(t, u, tau)
    after = t > 1.01e-3
    assert np.allclose(y[after], 1 - np.exp(-(t[after] - 1e-3) / tau), atol=2e-3)
    assert first_order_lag(t, u, 0.0) is not None and np.array_equal(first_order_lag(t, u, 0.0), u)


def test_the_sensor_model_lags_and_skews_only_its_own_channel(cfg):
    t = np.linspace(0, 1e-3, 101)
    p, x = np.sin(5e3 * t), np.cos(5e3 * t)
    c = config.apply_overrides(cfg, {"sensor.stroke_skew": 1e-4})
    pr, xr = sensor_response(c, t, p, x)
    assert np.array_equal(pr, p)
    assert xr[50] == pytest.approx(math.cos(5e3 * (t[50] - 1e-4)), abs=1e-3)
    c = config.apply_overrides(cfg, {"sensor.pressure_lag": 1e-4})
    pr, xr = sensor_response(c, t, p, x)
    assert np.array_equal(xr, x) and not np.allclose(pr, p)


@pytest.mark.parametrize("effect,size,key", [
    ("pressure_lag", 1.5e-4, "sensor.pressure_lag"),  # a 0.15 ms transducer and filter
    pytest.param("channel_skew", 1e-4, "sensor.stroke_skew", marks=pytest.mark.slow),  # the stroke 0.1 ms late
])
def test_an_instrument_s_dynamics_is_found_at_its_size(cfg, model, effect, size, key):
    data, _ = synth.generate(cfg, model, effect, size, mode="time", time_opts={"t_step": 0.002 + 0.3 * 2.5e-5})
    rep = run_loop(data, model, cfg).report
    assert rep["selected"] == effect and rep["unexplained"] is False, rep["selected_reason"]
    assert rep["final_params"][key] == pytest.approx(size, rel=0.2)
    assert rep["final_norm_rms"] < 1.3
