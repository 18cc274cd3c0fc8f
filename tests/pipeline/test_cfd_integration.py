"""End to end on the reference valve with real OpenFOAM: valvelut.pipeline.mesh.build -> solve.setup ->
solve.run -> post.point at one (stroke, dp).

The default test uses a coarse wedge (mesh.refinement 0.4, ~1,100 cells; measured: converged in
~350 iterations, ~7 s, Cd 0.525, force 0.93 dp A_seat).  The full-refinement and turbulent points
are marked slow.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

import valvelut.config
from valvelut.pipeline import foam, post, solve

pytestmark = [pytest.mark.cfd, pytest.mark.skipif(not foam.available(), reason="OpenFOAM not installed")]
from valvelut.pipeline import mesh  # noqa: E402


# monitor and mesh settings pinned here (the reference valve file may change its own; the sizes and
# times quoted are for 10 cells across the gap at refinement 1)
SOLVER = {"solver.max_iterations": 3000, "solver.min_iterations": 100, "solver.window": 100,
          "solver.tolerance": 1e-3, "solver.max_spread": 0.05, "solver.turbulence": "auto",
          "solver.stop_rule": "window", "mesh.refinement": 1.0, "mesh.cells_across_gap": 10}


def _one_point(tmp_path, overrides, stroke, dp):
    cfg = valvelut.config.load(overrides={**SOLVER, **overrides})
    info = mesh.build(cfg, stroke, tmp_path / "mesh")
    case = solve.setup(cfg, tmp_path / "mesh", dp, tmp_path / "case")
    res = solve.run(cfg, tmp_path / "case")
    pt = post.point(cfg, tmp_path / "case")
    return cfg, info, case, res, pt


def _check_physics(cfg, pt, dp, max_imbalance=5e-3):
    d = cfg["geometry"]["seat_diameter"]
    a_seat = math.pi * d ** 2 / 4
    assert abs(pt["flow_imbalance"]) < max_imbalance
    assert 0.4 < pt["cd"] < 1.0  # referred to pi d x, 45 deg cone
    assert 0.3 * dp * a_seat < pt["force_axial"] < 1.2 * dp * a_seat
    assert pt["flow_force"] == pytest.approx(pt["pressure_drop_actual"] * a_seat - pt["force_axial"])
    assert abs(pt["force_viscous"]) < 0.1 * abs(pt["force_pressure"])
    assert np.isfinite(pt["p_min"]) and pt["p_min"] < 0.5 * dp
    assert pt["pressure_drop_actual"] == pytest.approx(dp, rel=1e-6)
    assert 20.0 < pt["jet_angle"] < 90.0
    assert pt["re_gap"] == pytest.approx(2 * pt["flow_rate"] / (math.pi * d * cfg["fluid"]["viscosity"]))


def test_reference_valve_point_coarse(tmp_path):
    dp, x = 12e5, 0.4e-3
    # the reference valve's flow model (kOmegaSST: laminar runs of this jet do not settle)
    cfg, info, case, res, pt = _one_point(tmp_path, {"mesh.refinement": 0.4, "solver.turbulence": "kOmegaSST"}, x, dp)
    assert case["turbulence"] == "kOmegaSST"
    assert res["status"] == "converged", res["reason"]
    assert pt["status"] == "converged" and pt["converged"] is True
    assert pt["iterations"] < cfg["solver"]["max_iterations"]
    assert pt["cells"] == info["cells"]
    _check_physics(cfg, pt, dp)
    assert pt["uncertainty_cd"] < cfg["solver"]["tolerance"]


@pytest.mark.slow
def test_reference_valve_point_full_mesh(tmp_path):
    """Refinement 1 (~4,500 cells) with the workflow's own flow model and stop rule (kOmegaSST, running
    mean): the laminar iteration of this unsteady separated jet does not settle on a window spread
    (section 3 of docs/cfd_fidelity.md), the running mean of the SST iteration does."""
    dp, x = 12e5, 0.4e-3
    cfg, info, case, res, pt = _one_point(tmp_path, {"solver.turbulence": "kOmegaSST", "solver.stop_rule": "mean",
                                                     "solver.max_iterations": 1500}, x, dp)
    assert res["status"] in ("converged", "averaged"), res["reason"]
    # an iteration stopped on its running means keeps an inlet-outlet imbalance of 1-2 % here (measured
    # 1.9 %); the LUT carries it as a term of the Cd uncertainty (|imbalance| / sqrt 3, valvelut.pipeline.lut)
    _check_physics(cfg, pt, dp, max_imbalance=3e-2)


@pytest.mark.slow
def test_reference_valve_point_turbulent(tmp_path):
    """Large stroke and dp: Re_gap estimate ~2750 > 2000 -> kOmegaSST by the auto rule."""
    dp, x = 15e5, 0.85e-3
    cfg, info, case, res, pt = _one_point(tmp_path, {"mesh.refinement": 0.4}, x, dp)
    assert case["turbulence"] == "kOmegaSST" and pt["turbulence"] == "kOmegaSST"
    assert res["status"] in ("converged", "averaged"), res["reason"]
    _check_physics(cfg, pt, dp)
