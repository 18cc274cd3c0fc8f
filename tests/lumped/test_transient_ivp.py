"""Issue 23 item 5: ``valvelut.lumped.ivp.solve_ivp`` (scipy's loop with the event checks on floats) gives
what ``scipy.integrate.solve_ivp`` gives, to the last bit: on ODEs with known event times, and on the
relief valve's hybrid transient (stick/slip, seat impacts, breakpoints; solver samples and uniform
output, LSODA and BDF).  No timing here (bench/bench_lumped.py measures)."""
import math

import numpy as np
import pytest
import scipy.integrate

from valvelut import config, lutfile
from valvelut.lumped import inputs, ivp, steady, transient
from valvelut.lumped.forces import AnalyticForceModel, LutForceModel
from valvelut.lumped.network import hybrid

LPM = steady.LPM


def _terminal(fn, direction):
    fn.terminal = True
    fn.direction = direction
    return fn


def both(*args, **kw):
    return ivp.solve_ivp(*args, **kw), scipy.integrate.solve_ivp(*args, **kw)


def same_result(a, b):
    assert a.status == b.status and a.message == b.message and a.nfev == b.nfev
    assert np.array_equal(a.t, b.t) and np.array_equal(a.y, b.y)
    for ta, tb, ya, yb in zip(a.t_events, b.t_events, a.y_events, b.y_events):
        assert np.array_equal(ta, tb) and np.array_equal(ya, yb)


@pytest.mark.parametrize("method", ["LSODA", "RK45", "BDF"])
def test_harmonic_oscillator_events(method):
    """y'' = -y from y = 1: y = cos t crosses 0 downwards at pi/2; v = -sin t reaches -0.5 at pi/6."""
    def f(t, y):
        return [y[1], -y[0]]

    down = _terminal(lambda t, y: y[0], -1)
    half = _terminal(lambda t, y: y[1] + 0.5, -1)
    up = _terminal(lambda t, y: y[0] - 2.0, 1)  # never
    a, b = both(f, (0.0, 3.0), np.array([1.0, 0.0]), method=method, events=[up, down], rtol=1e-10, atol=1e-12)
    same_result(a, b)
    assert a.status == 1 and a.t_events[0].size == 0 and a.t_events[1][0] == pytest.approx(math.pi / 2, abs=1e-8)
    a, b = both(f, (0.0, 3.0), np.array([1.0, 0.0]), method=method, events=[down, half], rtol=1e-10, atol=1e-12)
    same_result(a, b)
    assert a.t_events[1][0] == pytest.approx(math.pi / 6, abs=1e-8) and a.t_events[0].size == 0
    assert a.t[-1] == a.t_events[1][0]
    t_eval = np.linspace(0.0, 3.0, 31)
    a, b = both(f, (0.0, 3.0), np.array([1.0, 0.0]), method=method, events=[down], t_eval=t_eval, rtol=1e-8)
    same_result(a, b)
    assert np.array_equal(a.t, t_eval[t_eval <= math.pi / 2])
    a, b = both(f, (0.0, 1.0), np.array([1.0, 0.0]), method=method, events=[down], t_eval=t_eval[:11])
    same_result(a, b)
    assert a.status == 0 and a.t[-1] == 1.0 and a.y[0, -1] == pytest.approx(math.cos(1.0), rel=1e-3)


def test_refusals():
    f = lambda t, y: [-y[0]]  # noqa: E731
    counted = lambda t, y: y[0] - 0.5  # noqa: E731  (no terminal attribute: scipy counts it)
    with pytest.raises(ValueError, match="terminal events only"):
        ivp.solve_ivp(f, (0.0, 1.0), [1.0], events=[counted])
    with pytest.raises(ValueError, match="forward only"):
        ivp.solve_ivp(f, (1.0, 0.0), [1.0])
    with pytest.raises(ValueError, match="not within"):
        ivp.solve_ivp(f, (0.0, 1.0), [1.0], t_eval=[0.5, 2.0])


@pytest.fixture(scope="module")
def models():
    c = config.load(overrides={"friction.static": 3.0, "friction.dynamic": 2.0, "poppet.restitution": 0.3})
    return c, {"analytic": AnalyticForceModel(c), "reference LUT": LutForceModel(lutfile.read(config.REFERENCE_LUT),
                                                                                   clamp=True)}


@pytest.mark.parametrize("name,kw", [("analytic", {}), ("analytic", {"dt_out": 1e-4}), ("analytic", {"method": "BDF"}),
                                     ("reference LUT", {}), ("reference LUT", {"dt_out": 2e-5, "rtol": 1e-4})])
def test_relief_valve_transient_is_scipys(models, monkeypatch, name, kw):
    c, ms = models
    cmd = inputs.PiecewiseLinear([0.01, 0.01, 0.04, 0.045, 0.07, 0.07],
                                 [30 * LPM, 60 * LPM, 60 * LPM, 0.0, 0.0, 20 * LPM])
    a = transient.simulate(c, ms[name], 0.1, q_in=cmd, **kw)
    monkeypatch.setattr(hybrid, "solve_ivp", scipy.integrate.solve_ivp)  # the one hybrid integrator's
    b = transient.simulate(c, ms[name], 0.1, q_in=cmd, **kw)
    assert np.array_equal(a.t, b.t) and np.array_equal(a.x, b.x) and np.array_equal(a.v, b.v)
    assert np.array_equal(a.p, b.p) and np.array_equal(a.mode, b.mode)
    assert a.events == b.events and a.nfev == b.nfev and a.segments == b.segments and a.clamped == b.clamped
    assert a.count("impact_lo") >= 2 and a.count("stick") >= 2 and a.count("rest_lo") == 1
    if "dt_out" in kw:
        assert np.allclose(np.diff(a.t), kw["dt_out"], rtol=1e-6)
