"""What the bench's pressure transducer and flow meter read of the true values: their gain and zero
errors (``sensor.pressure_gain``, ``pressure_zero``, ``flow_gain``, ``flow_zero``; the stroke sensor's
are ``valvelut.lumped.balance.Poppet.sensor``).  The model computes true values; the closed loop
compares what the instruments would report with what they reported.

    reported = gain x true + zero,   true = (reported - zero) / gain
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


def true_flow(cfg: dict, q_read):
    """The true inlet flow [m3/s] behind a flow meter reading ``q_read`` [m3/s]."""
    se = cfg["sensor"]
    if se["flow_gain"] == 1.0 and se["flow_zero"] == 0.0:
        return q_read
    return (np.asarray(q_read, float) - se["flow_zero"]) / se["flow_gain"]
