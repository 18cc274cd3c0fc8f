"""Tests of valvelut.pipeline.post and of the force integration (known answers with real OpenFOAM)."""
from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

import valvelut.config
from valvelut.pipeline import foam, post, solve
from test_solve import disc_cfg, make_disc_mesh
from conftest import ROOT

needs_foam = pytest.mark.skipif(not foam.available(), reason="OpenFOAM not installed")


def uniform_pressure_forces(cfg: dict, case_dir: Path, p_gauge: float) -> dict:
    """Forces of solve's function object on a case whose pressure is ``p_gauge`` [Pa] everywhere
    (no flow), evaluated at time 0 with ``simpleFoam -postProcess``: {'total_z', 'pressure_z', 'viscous_z'}."""
    rho = cfg["fluid"]["density"]
    value = f"uniform {p_gauge / rho:.12g}"
    bf = {}
    for name, p in solve.read_boundary(case_dir).items():
        bf[name] = {"type": p["type"]} if p["type"] in ("wedge", "empty") else {"type": "fixedValue", "value": value}
    foam.write_dict(case_dir / "0" / "p", {"dimensions": "[0 2 -2 0 0 0 0]", "internalField": value,
                                           "boundaryField": bf}, cls="volScalarField")
    foam.run("simpleFoam", case_dir, ["-postProcess", "-time", "0"], log=case_dir / "log.uniform")
    d = solve.DatFile(solve._fo_file(case_dir, "forces", "force.dat"))
    d.update()
    return {k: float(d.column(k)[-1]) for k in ("total_z", "pressure_z", "viscous_z")}


@needs_foam
@pytest.mark.cfd
def test_known_answer_uniform_pressure_on_flat_disc(tmp_path):
    """Uniform p on the flat-disc poppet: the axial force is (p - p_out) * pi R_p^2 (the cylinder adds 0)."""
    cfg = disc_cfg(**{"outlet.pressure": 1e5})
    make_disc_mesh(cfg, 0.4e-3, tmp_path / "m")
    case = solve.setup(cfg, tmp_path / "m", 12e5, tmp_path / "c")
    p = 13e5
    f = uniform_pressure_forces(cfg, tmp_path / "c", p)
    expect = (p - 1e5) * math.pi * (cfg["geometry"]["poppet_diameter"] / 2) ** 2
    got = f["total_z"] * case["wedge_scale"]
    assert got == pytest.approx(expect, rel=5e-3)
    assert abs(got / expect - 1) < 1e-3  # measured: ~1e-5 with the exact wedge factor
    assert f["viscous_z"] == pytest.approx(0.0, abs=1e-9)
    assert f["pressure_z"] == pytest.approx(f["total_z"])


@needs_foam
@pytest.mark.cfd
def test_known_answer_uniform_pressure_on_cone_poppet(tmp_path):
    """Same on the real valve mesh (valvelut.pipeline.mesh): the cone projects to pi R_p^2."""
    from valvelut.pipeline import mesh
    cfg = valvelut.config.load(overrides={"mesh.refinement": 0.4})
    mesh.build(cfg, 0.4e-3, tmp_path / "m")
    case = solve.setup(cfg, tmp_path / "m", 12e5, tmp_path / "c")
    p = 12e5
    f = uniform_pressure_forces(cfg, tmp_path / "c", p)
    expect = p * math.pi * (cfg["geometry"]["poppet_diameter"] / 2) ** 2
    assert f["total_z"] * case["wedge_scale"] == pytest.approx(expect, rel=5e-3)


def test_point_keys_are_exactly_the_architecture_table():
    text = (ROOT / "docs" / "architecture.md").read_text()
    table = text.split("**the point dict**", 1)[1].split("## LUT", 1)[0]
    keys = set()
    for row in table.splitlines():
        cells = [c.strip() for c in row.strip().strip("|").split("|")]
        if len(cells) < 3 or cells[0] in ("key", "") or set(cells[0]) <= set("-"):
            continue
        keys.update(k.strip() for k in cells[0].split(","))
    keys.update(re.findall(r"`(\w+)` = \(in-out\)/in", table))  # flow_imbalance, named in the flow_rate row
    assert keys == set(post.POINT_KEYS)


def _fake_case(tmp_path: Path, status: str = "converged") -> tuple[dict, Path]:
    cfg = valvelut.config.load()
    c = tmp_path / "fake"
    c.mkdir()
    scale = 2 * math.pi / math.sin(math.radians(5.0))
    (c / "case.json").write_text(json.dumps({"stroke": 0.4e-3, "pressure_drop": 12e5, "turbulence": "laminar",
                                             "wedge_scale": scale, "cells": 1000}))
    (c / "mesh.json").write_text(json.dumps({"cells": 1000, "stroke": 0.4e-3}))
    rho = cfg["fluid"]["density"]
    means = {"flow_in": 1e-5, "flow_out": 0.999e-5, "p_in": 12e5 / rho, "p_out": 0.0, "force_z": 3.0,
             "force_pressure_z": 2.95, "force_viscous_z": 0.05, "p_min": -300.0, "p_min_window": -310.0}
    (c / "solve.json").write_text(json.dumps({"status": status, "iterations": 500, "wall_time": 3.0, "means": means,
                                              "residual_p": 1e-5, "residual_U": 1e-4, "spread_flow": 2e-4,
                                              "spread_force": 3e-4, "spread_cd": 2e-4}))
    return cfg, c


def test_point_formulas_on_a_synthetic_case(tmp_path):
    cfg, c = _fake_case(tmp_path)
    pt = post.point(cfg, c)
    scale = 2 * math.pi / math.sin(math.radians(5.0))
    q = 1e-5 * scale
    assert tuple(pt) == post.POINT_KEYS
    assert pt["flow_rate"] == pytest.approx(q)
    assert pt["flow_imbalance"] == pytest.approx(1e-3)
    assert pt["pressure_drop_actual"] == pytest.approx(12e5)
    d = cfg["geometry"]["seat_diameter"]
    assert pt["cd"] == pytest.approx(q / (math.pi * d * 0.4e-3 * math.sqrt(2 * 12e5 / cfg["fluid"]["density"])))
    assert pt["force_axial"] == pytest.approx(3.0 * scale)
    assert pt["force_pressure"] + pt["force_viscous"] == pytest.approx(pt["force_axial"])
    assert pt["flow_force"] == pytest.approx(12e5 * math.pi * (d / 2) ** 2 - 3.0 * scale)
    assert pt["p_min"] == pytest.approx(-310.0 * cfg["fluid"]["density"])
    assert pt["re_gap"] == pytest.approx(2 * q / (math.pi * d * cfg["fluid"]["viscosity"]))
    assert pt["uncertainty_cd"] == 2e-4 and pt["uncertainty_force"] == 3e-4
    assert pt["converged"] and pt["status"] == "converged"
    assert math.isnan(pt["jet_angle"])  # no fields written
    assert json.loads((c / "point.json").read_text())["cd"] == pytest.approx(pt["cd"])


def test_point_of_failed_case_is_recorded(tmp_path):
    cfg, c = _fake_case(tmp_path, status="failed")
    pt = post.point(cfg, c)
    assert pt["status"] == "failed" and pt["converged"] is False


def test_point_without_solve_is_user_error(tmp_path):
    from valvelut.errors import ValveLutError

    with pytest.raises(ValveLutError, match="case.json"):
        post.point(valvelut.config.load(), tmp_path)


def test_jet_line_is_the_gap_line_shifted_downstream():
    cfg = valvelut.config.load()
    x = 0.4e-3
    (ra, za), (rb, zb), (tr, tz) = post.jet_line(cfg, x)
    h = x * math.sin(math.radians(45))
    assert math.hypot(rb - ra, zb - za) == pytest.approx(h)
    assert (rb - ra) * tr + (zb - za) * tz == pytest.approx(0.0, abs=1e-12)  # across the flow
    # the end point lies on the cone z = x + (r - R_s)/tan(beta)
    assert zb == pytest.approx(x + (rb - cfg["geometry"]["seat_diameter"] / 2) / math.tan(math.radians(45)))
    assert za > 0  # above the seat face


@needs_foam
@pytest.mark.cfd
def test_point_on_a_real_disc_case(tmp_path):
    # the template's pressure solve (relTol 0.05): the looser 0.2 leaves ~0.6 % imbalance here
    cfg = disc_cfg(**{"solver.p_relative_tolerance": 0.05})
    make_disc_mesh(cfg, 0.4e-3, tmp_path / "m")
    solve.setup(cfg, tmp_path / "m", 12e5, tmp_path / "c")
    r = solve.run(cfg, tmp_path / "c")
    assert r["status"] == "converged", r["reason"]
    pt = post.point(cfg, tmp_path / "c")
    assert abs(pt["flow_imbalance"]) < 5e-3
    assert 0.3 < pt["cd"] < 1.0
    assert 60.0 < pt["jet_angle"] < 100.0  # a flat disc turns the jet radial
    assert pt["p_min"] < 12e5 and np.isfinite(pt["p_min"])
    assert pt["iterations"] == r["iterations"] and pt["cells"] == 508


def test_point_refuses_a_case_of_another_valve(tmp_path):
    from valvelut.errors import ValveLutError

    cfg, c = _fake_case(tmp_path)
    case = json.loads((c / "case.json").read_text())
    case["geometry"] = dict(cfg["geometry"], seat_diameter=cfg["geometry"]["seat_diameter"] * 1.1)
    (c / "case.json").write_text(json.dumps(case))
    with pytest.raises(ValveLutError, match="geometry.seat_diameter"):
        post.point(cfg, c)
