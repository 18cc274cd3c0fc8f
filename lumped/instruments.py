"""The bench around the valve: what its pressure transducer and flow meter read of the true values
(their gain and zero errors: ``sensor.pressure_gain``, ``pressure_zero``, ``flow_gain``, ``flow_zero``;
the stroke sensor's are ``valvelut.lumped.balance.Poppet.sensor``), and an oil temperature that drifts
during a test (``fluid.viscosity_drift``).  The model computes true values; the closed loop compares
what the instruments would report with what they reported.

    reported = gain x true + zero,   true = (reported - zero) / gain
    viscosity at a row = fluid.viscosity x exp(viscosity_drift x s),  s = 0 at the first row in the file, 1 at the last
"""
from __future__ import annotations

import numpy as np


def reported_pressure(cfg: dict, p):
    """What the pressure transducer reports [Pa] of the true inlet pressure ``p`` [Pa]."""
    se = cfg["sensor"]
    if se["pressure_gain"] == 1.0 and se["pressure_zero"] == 0.0:
        return p
    return se["pressure_gain"] * np.asarray(p, float) + se["pressure_zero"]


def true_pressure(cfg: dict, p_read):
    """The true inlet pressure [Pa] behind a transducer reading ``p_read`` [Pa]."""
    se = cfg["sensor"]
    if se["pressure_gain"] == 1.0 and se["pressure_zero"] == 0.0:
        return p_read
    return (np.asarray(p_read, float) - se["pressure_zero"]) / se["pressure_gain"]


def reported_flow(cfg: dict, q):
    """What the flow meter reports [m3/s] of the true inlet flow ``q`` [m3/s]."""
    se = cfg["sensor"]
    if se["flow_gain"] == 1.0 and se["flow_zero"] == 0.0:
        return q
    return se["flow_gain"] * np.asarray(q, float) + se["flow_zero"]


def true_flow(cfg: dict, q_read):
    """The true inlet flow [m3/s] behind a flow meter reading ``q_read`` [m3/s]."""
    se = cfg["sensor"]
    if se["flow_gain"] == 1.0 and se["flow_zero"] == 0.0:
        return q_read
    return (np.asarray(q_read, float) - se["flow_zero"]) / se["flow_gain"]


def test_order(rows) -> np.ndarray:
    """Each row's place in the test, 0 at the first line of the file to 1 at the last (``Measured.rows``)."""
    r = np.asarray(rows, float)
    span = float(r.max() - r.min()) if r.size else 0.0
    return (r - r.min()) / span if span > 0 else np.zeros(r.size)


def at_test_point(cfg: dict, s: float) -> dict:
    """The config at a place ``s`` in the test (:func:`test_order`): the oil's viscosity drifted by
    exp(fluid.viscosity_drift s), no drift left (a shallow copy: only the fluid section is new)."""
    fl = cfg["fluid"]
    out = dict(cfg)
    out["fluid"] = dict(fl, viscosity=fl["viscosity"] * float(np.exp(fl["viscosity_drift"] * s)), viscosity_drift=0.0)
    return out
