"""Synthetic LUT points made by the analytic force model, on the reference valve's grid before issue 21."""
import math

# the grid of these synthetic tables: the reference valve's sweep before issue 21 (0.1-0.85 mm x 4-15 bar);
# the reference valve now derives a wider one from its envelope (tests/lumped/test_envelope*.py)
OLD_SWEEP = {"sweep.strokes": [0.1e-3, 0.175e-3, 0.25e-3, 0.35e-3, 0.45e-3, 0.55e-3, 0.7e-3, 0.85e-3],
             "sweep.pressure_drops": [4e5, 6.75e5, 9.5e5, 12.25e5, 15e5]}


def analytic_points(cfg, m):
    pts = []
    for x in cfg["sweep"]["strokes"]:
        for dp in cfg["sweep"]["pressure_drops"]:
            q = float(m.flow(x, dp))
            f = float(m.force(x, dp))
            pts.append({"stroke": x, "pressure_drop": dp, "pressure_drop_actual": dp, "flow_rate": q,
                        "cd": q / (math.pi * m.seat_diameter * x * math.sqrt(2 * dp / m.density)),
                        "force_axial": f, "force_pressure": f, "force_viscous": 0.0,
                        "flow_force": dp * m.seat_area - f, "jet_angle": 69.0, "p_min": 0.0,
                        "re_gap": 2 * q / (math.pi * m.seat_diameter * cfg["fluid"]["viscosity"]),
                        "flow_imbalance": 0.0, "status": "converged", "converged": True, "turbulence": "laminar",
                        "iterations": 100, "wall_time": 1.0, "cells": 1000, "residual_p": 1e-5, "residual_U": 1e-5,
                        "spread_flow": 1e-4, "spread_force": 1e-4, "spread_cd": 1e-4, "uncertainty_cd": 0.01,
                        "uncertainty_force": 0.01})
    return pts
