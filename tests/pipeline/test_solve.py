"""Tests of valvelut.pipeline.solve: case set-up, the convergence monitor (synthetic .dat series) and
real simpleFoam runs on a small flat-disc wedge valve written here (no valvelut.pipeline.mesh needed).

``make_disc_mesh`` is also used by tests/pipeline/test_post.py and tests/pipeline/test_cfd_integration.py.
"""
from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

import valvelut.config
from valvelut.pipeline import foam, solve
from valvelut.errors import ValveLutError

needs_foam = pytest.mark.skipif(not foam.available(), reason="OpenFOAM not installed")


# ------------------------------------------------------------------ a small flat-disc wedge valve

def disc_cfg(**overrides) -> dict:
    """Reference valve with fixed dimensions (independent of cases/reference_prv.toml) and a nearly flat
    poppet (the disc mesh below is a flat disc; 85 deg is the schema's largest cone angle and puts
    post's gap line inside the gap), and a short iteration budget."""
    base = {"geometry.cone_half_angle_deg": 85.0, "geometry.seat_diameter": 16e-3, "geometry.poppet_diameter": 22e-3,
            "geometry.chamber_diameter": 32e-3, "geometry.inlet_length": 16e-3, "geometry.chamber_length": 20e-3,
            "solver.max_iterations": 1500,
            "solver.min_iterations": 60, "solver.window": 60, "solver.tolerance": 1e-3,
            "solver.non_orthogonal_correctors": 0,  # the disc mesh is orthogonal
            "solver.p_relative_tolerance": 0.05,  # the template's (0.2 leaves ~0.6 % imbalance here)
            "solver.initial_fields": "previous_dp",
            "solver.turbulence": "auto", "solver.stop_rule": "window", "solver.max_spread": 0.05}
    base.update(overrides)
    return valvelut.config.load(overrides=base)


def make_disc_mesh(cfg: dict, stroke: float, case_dir: Path, n_gap: int = 6, scale: float = 1.0,
                   closed_outlet: bool = False) -> dict:
    """blockMesh wedge about z of a flat-disc poppet valve, patches as valvelut.pipeline.mesh makes them.

    (r, z) blocks: A bore r<Rs, -Li<z<0; B r<Rs, 0<z<x; C Rs<r<Rp, 0<z<x; D Rp<r<Rc, 0<z<x;
    E Rp<r<Rc, x<z<Lc.  Poppet = disc face z=x (r<Rp) + cylinder r=Rp (z>x); seat = bore wall +
    seat face z=0; outlet = top annulus of E (no faces when ``closed_outlet``).
    """
    g = cfg["geometry"]
    Rs, Rp, Rc = g["seat_diameter"] / 2, g["poppet_diameter"] / 2, g["chamber_diameter"] / 2
    Li, Lc, x = g["inlet_length"], g["chamber_length"], stroke
    wedge = cfg["mesh"]["wedge_angle_deg"]
    a = math.radians(wedge / 2)
    rs, zs = [0.0, Rs, Rp, Rc], [-Li, 0.0, x, Lc]
    verts, index = [], {}

    def v(i, j, side):
        r, z = rs[i], zs[j]
        key = (i, j, 0 if r == 0 else side)
        if key not in index:
            index[key] = len(verts)
            sgn = 1 if side > 0 else -1
            verts.append((r * math.cos(a), sgn * r * math.sin(a), z))
        return index[key]

    def n(k):
        return max(1, int(round(k * scale)))

    nr = [n(14), n(6), n(8)]
    nz = [n(14), max(2, int(round(n_gap * scale))), n(18)]
    blocks = [(0, 0), (0, 1), (1, 1), (2, 1), (2, 2)]  # (radial band, axial band): A B C D E
    lines = []
    for (i, j) in blocks:
        h = [v(i, j, 1), v(i + 1, j, 1), v(i + 1, j + 1, 1), v(i, j + 1, 1),
             v(i, j, -1), v(i + 1, j, -1), v(i + 1, j + 1, -1), v(i, j + 1, -1)]
        lines.append(f"hex ({' '.join(map(str, h))}) ({nr[i]} {nz[j]} 1) simpleGrading (1 1 1)")

    def face(p, q):  # edge of the (r, z) outline between nodes p, q
        return f"({v(*p, 1)} {v(*q, 1)} {v(*q, -1)} {v(*p, -1)})"

    patches = {
        "inlet": ("patch", [face((0, 0), (1, 0))]),
        "outlet": ("patch", [] if closed_outlet else [face((2, 3), (3, 3))]),
        "poppet": ("wall", [face((0, 2), (1, 2)), face((1, 2), (2, 2)), face((2, 2), (2, 3))]),
        "seat": ("wall", [face((1, 0), (1, 1)), face((1, 1), (2, 1)), face((2, 1), (3, 1))]),
        "chamber": ("wall", [face((3, 1), (3, 2)), face((3, 2), (3, 3))]),
        "axis": ("empty", [face((0, 0), (0, 1)), face((0, 1), (0, 2))]),
    }
    front = [f"({' '.join(str(v(ii, jj, s)) for ii, jj in [(i, j), (i + 1, j), (i + 1, j + 1), (i, j + 1)])})"
             for (i, j) in blocks for s in [1]]
    back = [f"({' '.join(str(v(ii, jj, s)) for ii, jj in [(i, j), (i + 1, j), (i + 1, j + 1), (i, j + 1)])})"
            for (i, j) in blocks for s in [-1]]
    patches["front"] = ("wedge", front)
    patches["back"] = ("wedge", back)
    case_dir = Path(case_dir)
    (case_dir / "system").mkdir(parents=True, exist_ok=True)
    body = ["convertToMeters 1;", "vertices", "("]
    body += [f"    ({p[0]:.10g} {p[1]:.10g} {p[2]:.10g})" for p in verts]
    body += [");", "blocks", "("] + ["    " + s for s in lines] + [");", "edges ();", "boundary", "("]
    for name, (typ, faces) in patches.items():
        body += [f"    {name}", "    {", f"        type {typ};", "        faces", "        ("]
        body += ["            " + f for f in faces] + ["        );", "    }"]
    body += [");", "mergePatchPairs ();"]
    hdr = foam.FOAM_HEADER.format(cls="dictionary", location="system", obj="blockMeshDict")
    (case_dir / "system" / "blockMeshDict").write_text(hdr + "\n".join(body) + "\n")
    foam.write_dict(case_dir / "system" / "controlDict",
                    {"application": "simpleFoam", "startFrom": "startTime", "startTime": 0, "stopAt": "endTime",
                     "endTime": 1, "deltaT": 1, "writeControl": "timeStep", "writeInterval": 1})
    foam.write_dict(case_dir / "system" / "fvSchemes", {k: {} for k in
                    ("ddtSchemes", "gradSchemes", "divSchemes", "laplacianSchemes", "interpolationSchemes",
                     "snGradSchemes")})
    foam.write_dict(case_dir / "system" / "fvSolution", {})
    foam.run("blockMesh", case_dir)
    cells = sum(nr[i] * nz[j] for (i, j) in blocks)
    info = {"cells": cells, "cells_across_gap": nz[1], "max_non_orthogonality": 0.0, "max_skewness": 0.0,
            "max_aspect_ratio": 0.0, "check_mesh_ok": True, "wedge_angle_deg": wedge, "stroke": stroke,
            "gap": stroke}
    (case_dir / "mesh.json").write_text(json.dumps(info, indent=1))
    return info


@pytest.fixture(scope="module")
def disc_mesh(tmp_path_factory):
    if not foam.available():
        pytest.skip("OpenFOAM not installed")
    cfg = disc_cfg()
    d = tmp_path_factory.mktemp("disc_mesh")
    make_disc_mesh(cfg, 0.4e-3, d)
    return cfg, d


# ------------------------------------------------------------------ .dat reading (v1912 formats)

FORCE_DAT = """# Force
# CofR            : (0.0000000000e+00 0.0000000000e+00 0.0000000000e+00)
#
# Time            \t(total_x total_y total_z)\t(pressure_x pressure_y pressure_z)\t(viscous_x viscous_y viscous_z)
1                 \t(-9.77e-04 -8.89e-18 3.3796811546e+00)\t(-3.70e-02 0.0 3.3673333144e+00)\t(3.61e-02 -8.89e-18 1.2347840246e-02)
2                 \t(-9.77e-04 -8.89e-18 3.5e+00)\t(-3.70e-02 0.0 3.4e+00)\t(3.61e-02 -8.89e-18 0.1)
"""
SFV_DAT = """# Region type :   patch inlet
# Faces           : 14
# Area            : 2.7889837679e-06
# Scale factor    : 1.0000000000e+00
# Time            \tsum(phi)
1                 \t-6.7281851530e-04
2                 \t-1.05813"""  # last line incomplete (being written)


def test_datfile_reads_v1912_columns_by_header(tmp_path):
    f = tmp_path / "force.dat"
    f.write_text(FORCE_DAT)
    d = solve.DatFile(f)
    assert d.update() == 2
    assert d.columns[:4] == ["Time", "total_x", "total_y", "total_z"]
    np.testing.assert_allclose(d.column("total_z"), [3.3796811546, 3.5])
    np.testing.assert_allclose(d.column("viscous_z"), [1.2347840246e-02, 0.1])
    np.testing.assert_allclose(d.times(), [1, 2])


def test_datfile_incremental_and_partial_lines(tmp_path):
    f = tmp_path / "surfaceFieldValue.dat"
    f.write_text(SFV_DAT)
    d = solve.DatFile(f)
    assert d.update() == 1  # the unterminated row is not read yet
    assert d.columns == ["Time", "sum(phi)"]
    with open(f, "a") as fh:
        fh.write("e-03\n3 -9.5e-04\n")
    assert d.update() == 2
    np.testing.assert_allclose(d.column("sum(phi)"), [-6.7281851530e-04, -1.05813e-03, -9.5e-04])
    with pytest.raises(KeyError):
        d.column("areaAverage(p)")


# ------------------------------------------------------------------ monitor on synthetic series

def _series(n, flow, force, dp=1333.0, flow_out=None):
    it = np.arange(1, n + 1, dtype=float)
    flow = np.broadcast_to(np.asarray(flow, float), it.shape).copy()
    force = np.broadcast_to(np.asarray(force, float), it.shape).copy()
    return {"iteration": it, "flow_in": flow, "flow_out": flow.copy() if flow_out is None else flow_out,
            "p_in": np.full(n, dp), "p_out": np.zeros(n), "force_z": force,
            "force_pressure_z": force, "force_viscous_z": 0.01 * force,
            "p_min": np.full(n, -300.0), "p_max": np.full(n, dp)}


LIM = solve.Limits(min_iterations=100, window=50, tolerance=1e-3, max_spread=0.05, max_imbalance=0.5, ramp=20,
                   force_limit=1e3, pressure_limit=1e6)


def test_monitor_settled_series_stops_converged():
    it = np.arange(1, 301)
    s = _series(300, 1e-5 * (1 + 0.5 * np.exp(-it / 20)), 3.0 * (1 - 0.3 * np.exp(-it / 25)))
    # not judged before min_iterations, even though the tail is flat
    early = {k: v[:90] for k, v in s.items()}
    assert solve.judge(early, LIM).action == "continue"
    v = solve.judge(s, LIM)
    assert v.action == "stop" and v.status == "converged"
    assert v.spreads["flow"] < 1e-3 and v.spreads["force"] < 1e-3 and v.spreads["dp"] == 0.0
    # nothing is judged settled during the inlet-pressure ramp + one window
    lim = solve.Limits(**{**LIM.__dict__, "ramp": 280})
    assert solve.judge(s, lim).action == "continue"


def test_monitor_oscillating_series_is_averaged_or_failed():
    it = np.arange(1, 1001)
    small = _series(1000, 1e-5 * (1 + 0.01 * np.sin(it / 3)), 3.0 * (1 + 0.004 * np.cos(it / 3)))
    assert solve.judge(small, LIM).action == "continue"  # never settles within tolerance
    v = solve.final_verdict(small, LIM)
    assert v.status == "averaged" and 0.019 < v.spreads["flow"] < 0.021
    big = _series(1000, 1e-5 * (1 + 0.2 * np.sin(it / 3)), 3.0)
    v = solve.final_verdict(big, LIM)
    assert v.status == "failed" and "did not settle" in v.reason
    means = solve.window_means(small, 50)
    assert means["flow_in"] == pytest.approx(1e-5, rel=2e-3)


def test_monitor_diverging_series_fail():
    it = np.arange(1, 201, dtype=float)
    grow = _series(200, 1e-5 * np.exp(it / 10), 3.0 * np.exp(it / 10))
    grow["force_z"][-1] = np.nan
    v = solve.judge(grow, LIM)
    assert v.action == "fail" and "non-finite" in v.reason
    absurd = _series(200, 1e-5, 3.0)
    absurd["force_z"][150] = 5e3
    v = solve.judge(absurd, LIM)
    assert v.action == "fail" and "absurd poppet force" in v.reason
    press = _series(200, 1e-5, 3.0)
    press["p_min"][120] = -2e6
    assert "absurd pressure" in solve.judge(press, LIM).reason
    imb = _series(200, 1e-5, 3.0, flow_out=1e-5 * (1.6 + 0.01 * it))
    v = solve.judge(imb, LIM)
    assert v.action == "fail" and "imbalance" in v.reason


def test_spread_edge_cases():
    assert solve.spread(np.zeros(5)) == 0.0
    assert solve.spread(np.array([0.0, 1.0, -1.0])) == float("inf")
    assert solve.spread(np.array([1.0, np.nan])) == float("inf")
    assert solve.spread(np.array([2.0, 2.2])) == pytest.approx(0.2 / 2.1)


# ------------------------------------------------------------------ turbulence rule

def test_turbulence_rule_by_gap_reynolds_number():
    cfg = valvelut.config.load(overrides={"solver.turbulence": "auto"})  # the reference valve fixes kOmegaSST
    rho, nu = cfg["fluid"]["density"], cfg["fluid"]["viscosity"]
    x, dp = 0.4e-3, 12e5
    q, re = solve.gap_reynolds_estimate(cfg, x, dp)
    d = cfg["geometry"]["seat_diameter"]
    assert q == pytest.approx(0.7 * math.pi * d * x * math.sqrt(2 * dp / rho))
    assert re == pytest.approx(2 * q / (math.pi * d * nu))
    assert re == pytest.approx(1.4 * x * math.sqrt(2 * dp / rho) / nu)  # independent of d
    assert solve.choose_turbulence(cfg, x, dp)[0] == "laminar"  # Re ~ 1160 < 2000
    assert solve.choose_turbulence(cfg, 0.85e-3, 15e5)[0] == "kOmegaSST"  # Re ~ 2750
    lam = valvelut.config.apply_overrides(cfg, {"solver.turbulence": "laminar"})
    assert solve.choose_turbulence(lam, 0.85e-3, 15e5)[0] == "laminar"
    low = valvelut.config.apply_overrides(cfg, {"solver.re_turbulent": 500.0})
    assert solve.choose_turbulence(low, x, dp)[0] == "kOmegaSST"


# ------------------------------------------------------------------ set-up and errors

def test_setup_missing_mesh_is_user_error(tmp_path):
    cfg = disc_cfg()
    with pytest.raises(ValveLutError, match="mesh"):
        solve.setup(cfg, tmp_path / "nothing", 12e5, tmp_path / "case")
    with pytest.raises(ValveLutError, match="not a case"):
        solve.run(cfg, tmp_path / "nothing")


@pytest.mark.cfd
def test_setup_writes_case(disc_mesh, tmp_path):
    cfg, mesh_dir = disc_mesh
    cfg = valvelut.config.apply_overrides(cfg, {"outlet.pressure": 2e5})
    case = solve.setup(cfg, mesh_dir, 12e5, tmp_path / "c")
    c = tmp_path / "c"
    for f in ("0/U", "0/p", "constant/polyMesh/boundary", "constant/transportProperties",
              "constant/turbulenceProperties", "system/controlDict", "system/fvSchemes", "system/fvSolution",
              "mesh.json", "case.json"):
        assert (c / f).is_file(), f
    assert case["turbulence"] == "laminar" and not (c / "0" / "k").exists()
    assert case["p_inlet_kinematic"] == pytest.approx((2e5 + 12e5) / cfg["fluid"]["density"])
    assert case["wedge_scale"] == pytest.approx(2 * math.pi / math.sin(math.radians(5.0)))
    cd = foam.read_dict(c / "system" / "controlDict")
    fo = cd["functions"]["forces"]
    assert fo["rhoInf"] == cfg["fluid"]["density"] and fo["pRef"] == 2e5 and fo["rho"] == "rhoInf"
    assert cd["endTime"] == cfg["solver"]["max_iterations"]
    sol = foam.read_dict(c / "system" / "fvSolution")
    assert sol["SIMPLE"]["consistent"] in (True, "yes", "on")
    assert sol["relaxationFactors"]["fields"]["p"] == 1.0 and sol["relaxationFactors"]["equations"]["U"] == 0.9
    assert "GAMG" in str(sol["solvers"]["p"]["solver"])
    nu = foam.read_dict(c / "constant" / "transportProperties")["nu"]
    assert "2.5e-05" in str(nu)
    turb = valvelut.config.apply_overrides(cfg, {"solver.turbulence": "kOmegaSST"})
    case = solve.setup(turb, mesh_dir, 12e5, tmp_path / "t")
    assert case["turbulence"] == "kOmegaSST" and case["k_inlet"] > 0 and case["omega_inlet"] > 0
    for f in ("k", "omega", "nut"):
        assert (tmp_path / "t" / "0" / f).is_file()
    tp = foam.read_dict(tmp_path / "t" / "constant" / "turbulenceProperties")
    assert tp["RAS"]["RASModel"] == "kOmegaSST"
    assert json.loads((tmp_path / "t" / "case.json").read_text())["turbulence"] == "kOmegaSST"


# ------------------------------------------------------------------ real runs on the disc valve

@pytest.mark.cfd
def test_run_disc_valve_converges(disc_mesh, tmp_path):
    cfg, mesh_dir = disc_mesh
    solve.setup(cfg, mesh_dir, 12e5, tmp_path / "c")
    r = solve.run(cfg, tmp_path / "c")
    assert r["status"] == "converged", r["reason"]
    assert r["stopped_by_monitor"] and r["iterations"] < cfg["solver"]["max_iterations"]
    assert r["spread_flow"] < 1e-3 and r["spread_force"] < 1e-3
    assert r["latest_time"] == pytest.approx(r["iterations"], abs=2)  # fields written by writeNow
    m = r["means"]
    assert abs(m["flow_in"] - m["flow_out"]) / m["flow_in"] < 5e-3
    assert m["p_in"] * cfg["fluid"]["density"] == pytest.approx(12e5, rel=1e-6)
    saved = json.loads((tmp_path / "c" / "solve.json").read_text())
    assert saved["status"] == "converged" and saved["iterations"] == r["iterations"]
    assert 0 < r["residual_p"] < 1e-2


@pytest.mark.cfd
def test_run_turbulent_disc_valve(disc_mesh, tmp_path):
    cfg, mesh_dir = disc_mesh
    cfg = valvelut.config.apply_overrides(cfg, {"solver.turbulence": "kOmegaSST", "solver.max_iterations": 600})
    solve.setup(cfg, mesh_dir, 12e5, tmp_path / "t")
    r = solve.run(cfg, tmp_path / "t")
    assert r["status"] in ("converged", "averaged"), r["reason"]
    assert r["turbulence"] == "kOmegaSST"


def _diverging(cfg: dict, max_iterations: int) -> dict:
    """Settings that blow SIMPLEC up: no ramp, over-relaxed U and p."""
    return valvelut.config.apply_overrides(cfg, {"solver.ramp_iterations": 0, "solver.relax_U": 1.5,
                                                 "solver.relax_p": 2.0, "solver.max_iterations": max_iterations})


@pytest.mark.cfd
def test_diverged_case_is_reported_failed_not_raised(disc_mesh, tmp_path):
    cfg, mesh_dir = disc_mesh
    bad = _diverging(cfg, 400)
    solve.setup(bad, mesh_dir, 12e5, tmp_path / "bad")
    r = solve.run(bad, tmp_path / "bad")
    assert r["status"] == "failed" and not r["converged"]
    assert r["reason"]
    assert json.loads((tmp_path / "bad" / "solve.json").read_text())["status"] == "failed"
    from valvelut.pipeline import post

    pt = post.point(bad, tmp_path / "bad")  # a failed case is still a recorded point
    assert pt["status"] == "failed" and pt["converged"] is False and tuple(pt) == post.POINT_KEYS


def _write_dat_case(case_dir: Path, s: dict) -> None:
    """Write monitor series as v1912 function-object .dat files under case_dir/postProcessing."""
    pp = case_dir / "postProcessing"
    it = s["iteration"]

    def write(fo, fname, header, rows):
        d = pp / fo / "0"
        d.mkdir(parents=True, exist_ok=True)
        (d / fname).write_text(header + "".join(rows))

    sfv = "# Region type : patch x\n# Faces : 4\n# Time \t{col}\n"
    write("flowInlet", "surfaceFieldValue.dat", sfv.format(col="sum(phi)"),
          [f"{t:g}\t{-q:.10e}\n" for t, q in zip(it, s["flow_in"])])
    write("flowOutlet", "surfaceFieldValue.dat", sfv.format(col="sum(phi)"),
          [f"{t:g}\t{q:.10e}\n" for t, q in zip(it, s["flow_out"])])
    write("pInlet", "surfaceFieldValue.dat", sfv.format(col="areaAverage(p)"),
          [f"{t:g}\t{p:.10e}\n" for t, p in zip(it, s["p_in"])])
    write("pOutlet", "surfaceFieldValue.dat", sfv.format(col="areaAverage(p)"),
          [f"{t:g}\t{p:.10e}\n" for t, p in zip(it, s["p_out"])])
    write("forces", "force.dat", "# Force\n# CofR : (0 0 0)\n#\n# Time\t(total_x total_y total_z)\t"
          "(pressure_x pressure_y pressure_z)\t(viscous_x viscous_y viscous_z)\n",
          [f"{t:g}\t(0 0 {f:.10e})\t(0 0 {0.99 * f:.10e})\t(0 0 {0.01 * f:.10e})\n"
           for t, f in zip(it, s["force_z"])])
    write("pMinMax", "fieldMinMax.dat", "# Field minima and maxima\n# Time\tmin(p)\tmax(p)\n",
          [f"{t:g}\t{a:.10e}\t{b:.10e}\n" for t, a, b in zip(it, s["p_min"], s["p_max"])])


@pytest.mark.parametrize("kind, action, status", [
    ("settled", "stop", "converged"), ("oscillating", "continue", "averaged"), ("diverging", "fail", "failed")])
def test_monitor_on_synthetic_dat_files(tmp_path, kind, action, status):
    it = np.arange(1, 401, dtype=float)
    if kind == "settled":
        s = _series(400, 1e-5 * (1 + 0.5 * np.exp(-it / 20)), 3.0 * (1 - 0.3 * np.exp(-it / 25)))
    elif kind == "oscillating":
        s = _series(400, 1e-5 * (1 + 0.01 * np.sin(it / 3)), 3.0 * (1 + 0.004 * np.cos(it / 3)))
    else:
        s = _series(400, 1e-5 * np.exp(it / 40), 3.0 * np.exp(it / 40))
        s["flow_in"][-1] = np.inf
    _write_dat_case(tmp_path, s)
    reader = solve.CaseReader(tmp_path)
    reader.update()
    got = reader.series()
    np.testing.assert_allclose(got["flow_in"], s["flow_in"], rtol=1e-9)
    np.testing.assert_allclose(got["force_z"], s["force_z"], rtol=1e-9)
    v = solve.judge(got, LIM)
    assert v.action == action
    if action == "continue":
        v = solve.final_verdict(got, LIM)
    assert v.status == status


def _field(path: Path, complete: bool = True) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    body = "FoamFile { version 2.0; format ascii; class volScalarField; object " + path.name + "; }\n" \
           "internalField uniform 1;\nboundaryField { }\n"
    path.write_text(body + ("\n// " + "*" * 73 + " //\n" if complete else "internalField nonuniform List<scalar> 9 (1 2"))


def _time_folders(root: Path, fields=("p", "U")) -> None:
    """0 and 10 complete, 20 without U (stopped between two fields), 30 with U cut off mid-write."""
    for f in fields:
        _field(root / "0" / f)
        _field(root / "10" / f)
        _field(root / "30" / f, complete=f != "U")
    _field(root / "20" / "p")
    (root / "10" / "uniform").mkdir()
    (root / "10" / "uniform" / "time").write_text("value 10;\n")


def test_incomplete_time_folders_are_removed_complete_ones_kept(tmp_path):
    _time_folders(tmp_path)
    _time_folders(tmp_path / "processor0")
    removed = solve.drop_incomplete_times(tmp_path)
    assert sorted(str(p.relative_to(tmp_path)) for p in removed) == \
        ["20", "30", "processor0/20", "processor0/30"]
    for root in (tmp_path, tmp_path / "processor0"):
        assert sorted(p.name for p in root.iterdir() if p.name != "processor0") == ["0", "10"]
        assert (root / "10" / "uniform" / "time").is_file()
    assert solve.drop_incomplete_times(tmp_path) == []  # nothing else to remove


def test_monitor_removes_the_half_written_time_of_a_solver_it_terminates(tmp_path):
    """A failing verdict terminates the solver; a folder it was writing when killed must not be left
    for post-processing or a later start to read (the render fixture's race: 'time 10 has no field p')."""
    import subprocess
    import sys

    s = _series(300, 1e-5 * np.exp(np.arange(1, 301) / 40), 3.0 * np.ones(300))
    _write_dat_case(tmp_path, s)
    _time_folders(tmp_path)
    proc = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    reader = solve.CaseReader(tmp_path)
    end = solve.monitor(proc, tmp_path, reader, lambda series: solve.Verdict("fail", "failed", "diverging"))
    assert end.killed and end.failure.reason == "diverging" and proc.returncode != 0
    assert not (tmp_path / "20").exists() and not (tmp_path / "30").exists()
    assert (tmp_path / "10" / "p").is_file() and (tmp_path / "0" / "U").is_file()


def test_monitor_keeps_every_time_of_a_solver_that_ends_normally(tmp_path):
    import subprocess
    import sys

    _write_dat_case(tmp_path, _series(300, 1e-5 * np.ones(300), 3.0 * np.ones(300)))
    _field(tmp_path / "0" / "p")
    _field(tmp_path / "10" / "p", complete=False)  # not the monitor's business when the solver exits 0
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    end = solve.monitor(proc, tmp_path, solve.CaseReader(tmp_path), lambda series: None)
    assert not end.killed and proc.returncode == 0 and (tmp_path / "10" / "p").is_file()


@pytest.mark.cfd
def test_wall_clock_limit_stops_and_judges(disc_mesh, tmp_path):
    cfg, mesh_dir = disc_mesh
    cfg = valvelut.config.apply_overrides(cfg, {"solver.timeout": 1.0, "solver.max_iterations": 100000,
                                                "solver.tolerance": 1e-12, "solver.window": 20,
                                                "solver.min_iterations": 20, "solver.ramp_iterations": 10})
    solve.setup(cfg, mesh_dir, 12e5, tmp_path / "c")
    r = solve.run(cfg, tmp_path / "c")
    assert "solver.timeout" in r["reason"] and r["stopped_by_monitor"]
    assert r["status"] in ("averaged", "failed") and r["iterations"] < 100000
    assert r["wall_time"] < 30


@pytest.mark.cfd
def test_wall_clock_limit_stops_the_mean_rule_too(disc_mesh, tmp_path):
    """Both stop rules run under one monitor loop (valvelut.pipeline.solve.monitor): solver.timeout ends a
    mean-rule case that cannot meet its tolerance, which is then judged like one at max_iterations."""
    cfg, mesh_dir = disc_mesh
    cfg = valvelut.config.apply_overrides(cfg, {"solver.timeout": 2.0, "solver.max_iterations": 100000,
                                                "solver.stop_rule": "mean", "solver.sem_tolerance": 1e-12,
                                                "solver.min_iterations": 20, "solver.ramp_iterations": 10})
    solve.setup(cfg, mesh_dir, 12e5, tmp_path / "c")
    r = solve.run(cfg, tmp_path / "c")
    assert r["stop_rule"] == "mean" and r["stopped_by_monitor"]
    assert "solver.timeout" in r["reason"] and r["iterations"] < 100000
    assert r["status"] in ("averaged", "failed") and r["wall_time"] < 60


# ------------------------------------------------------------------ initial fields from the previous dp

def _internal(path: Path) -> np.ndarray:
    m = solve._INTERNAL.search(path.read_text())
    assert m and m.group(1).startswith("nonuniform"), path
    return np.array([float(v) for v in re.findall(r"[-+0-9.eE]+", m.group(4))])


@pytest.mark.cfd
@pytest.mark.slow  # 25-40 s: the default run stays within 15 minutes (README)
def test_case_initialised_from_previous_dp_is_scaled_and_reaches_the_settled_state(disc_mesh, tmp_path):
    """solver.initial_fields = previous_dp: the 12 bar case starts from the 8 bar solution with p - p_out
    scaled by 12/8 and U by sqrt(12/8) exactly, no ramp.  It stops (mean rule) within 0.2 % of the state a
    cold start reaches only after ~4,500 iterations (run here for 6,000), after ~200 iterations.
    (A cold start under the mean rule stops after ~350 iterations 2 % away from it: the disc valve's
    laminar start-up wanders for thousands of iterations.)"""
    cfg, mesh_dir = disc_mesh
    cfg = valvelut.config.apply_overrides(cfg, {"solver.stop_rule": "mean", "solver.min_iterations": 200})
    solve.setup(cfg, mesh_dir, 8e5, tmp_path / "a")
    ra = solve.run(cfg, tmp_path / "a")
    assert ra["status"] in ("converged", "averaged"), ra["reason"]
    case = solve.setup(cfg, mesh_dir, 12e5, tmp_path / "b", init_from=tmp_path / "a")
    init = case["initial_fields"]
    assert init["kind"] == "scaled" and init["source_pressure_drop"] == 8e5 and {"p", "U"} <= set(init["fields"])
    last = solve._solution_times(tmp_path / "a")[-1]
    # the mean rule's checkpoints are written in binary (cheaper); the one kept is converted to ASCII
    assert (tmp_path / "a" / "log.foamFormatConvert").is_file()
    assert not solve._BINARY.search((last / "p").read_bytes()[:2000]) and b"ascii" in (last / "p").read_bytes()[:2000]
    p_out = case["p_outlet_kinematic"]
    np.testing.assert_allclose(_internal(tmp_path / "b" / "0" / "p") - p_out,
                               (_internal(last / "p") - p_out) * 1.5, rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(_internal(tmp_path / "b" / "0" / "U"), _internal(last / "U") * math.sqrt(1.5),
                               rtol=1e-7, atol=1e-12)
    assert "uniformFixedValue" not in (tmp_path / "b" / "0" / "p").read_text()  # no ramp
    rb = solve.run(cfg, tmp_path / "b")
    assert rb["status"] == "converged"
    # from rest: 6,000 iterations, the mean of the last 1,000 (the start-up has died out by ~4,500)
    settled = valvelut.config.apply_overrides(cfg, {"solver.stop_rule": "window", "solver.window": 1000,
                                                    "solver.tolerance": 1e-9, "solver.min_iterations": 6000,
                                                    "solver.max_iterations": 6000, "solver.max_spread": 1.0})
    solve.setup(settled, mesh_dir, 12e5, tmp_path / "c")
    rc = solve.run(settled, tmp_path / "c")
    assert rc["status"] == "averaged", rc["reason"]
    print("iterations from the 8 bar solution", rb["iterations"], "from rest", rc["iterations"])
    for k in ("flow_in", "force_z"):  # within twice the rule's sem_tolerance (1e-3): measured 0.13 %
        assert rb["means"][k] == pytest.approx(rc["means"][k], rel=2e-3), k


@pytest.mark.cfd
def test_initialising_from_a_failed_or_missing_case_is_a_cold_start(disc_mesh, tmp_path):
    cfg, mesh_dir = disc_mesh
    bad = _diverging(cfg, 200)
    solve.setup(bad, mesh_dir, 12e5, tmp_path / "bad")
    assert solve.run(bad, tmp_path / "bad")["status"] == "failed"
    for src in (tmp_path / "bad", tmp_path / "missing"):
        case = solve.setup(cfg, mesh_dir, 9e5, tmp_path / "new", init_from=src)
        assert case["initial_fields"]["kind"] == "rest" and "cold start" in case["initial_fields"]["note"]
        assert "uniformFixedValue" in (tmp_path / "new" / "0" / "p").read_text()  # ramped from rest


@pytest.mark.cfd
def test_case_of_another_stroke_starts_from_the_neighbouring_stroke_cell_by_cell(tmp_path):
    """solver.initial_fields = neighbours: the first pressure drop of a stroke starts from the previous
    stroke's solution copied cell by cell (same blockMesh counts: the same logical cell) and scaled to its
    dp; a mesh of another refinement is not a source (cold start with a note)."""
    from valvelut.pipeline import mesh

    cfg = valvelut.config.load(overrides={"mesh.refinement": 0.5, "mesh.cells_across_gap": 10,
                                          "solver.turbulence": "laminar",
                                          "solver.max_iterations": 300, "solver.min_iterations": 100})
    mesh.build(cfg, 0.3e-3, tmp_path / "m03")
    mesh.build(cfg, 0.4e-3, tmp_path / "m04")
    solve.setup(cfg, tmp_path / "m03", 6e5, tmp_path / "a")
    ra = solve.run(cfg, tmp_path / "a")
    assert ra["status"] != "failed", ra["reason"]
    case = solve.setup(cfg, tmp_path / "m04", 8e5, tmp_path / "b", init_from=tmp_path / "a")
    assert case["initial_fields"]["kind"] == "morphed"
    last = solve._solution_times(tmp_path / "a")[-1]
    np.testing.assert_allclose(_internal(tmp_path / "b" / "0" / "U"), _internal(last / "U") * math.sqrt(8 / 6),
                               rtol=1e-7, atol=1e-12)
    rb = solve.run(cfg, tmp_path / "b")
    assert rb["status"] != "failed", rb["reason"]
    finer = valvelut.config.apply_overrides(cfg, {"mesh.refinement": 0.6})
    mesh.build(finer, 0.4e-3, tmp_path / "m04f")
    case = solve.setup(finer, tmp_path / "m04f", 6e5, tmp_path / "c", init_from=tmp_path / "a")
    assert case["initial_fields"]["kind"] == "rest" and "cold start" in case["initial_fields"]["note"]


# ------------------------------------------------------------------ coarse-mesh start of a cold case

def test_cell_map_interpolates_a_linear_field_exactly_and_takes_the_nearest_cell_outside():
    rng = np.random.default_rng(3)
    src = rng.uniform(0.0, 1.0, (400, 2)) * [2e-3, 1e-2]
    dst = np.vstack([rng.uniform(0.2, 0.8, (300, 2)) * [2e-3, 1e-2], [[3e-3, 2e-2]]])  # the last one outside
    index, weights = solve.cell_map(src, dst)
    f = lambda p: 3.0 + 2e3 * p[:, 0] - 5e2 * p[:, 1]
    got = (f(src)[index] * weights).sum(1)
    np.testing.assert_allclose(got[:-1], f(dst[:-1]), rtol=1e-10)
    nearest = np.argmin(np.hypot(*((src - dst[-1]) / [2e-3, 1e-2]).T))
    assert index[-1, 0] == nearest and weights[-1].tolist() == [1.0, 0.0, 0.0]
    assert np.allclose(weights.sum(1), 1.0) and (weights >= -1e-12).all()


@pytest.mark.slow  # 11-29 s: moved from the default run (issue 23 keeps it within 15 minutes)
@pytest.mark.cfd
def test_cold_case_starts_from_the_coarse_mesh_solution_and_reaches_the_cold_start_state(tmp_path):
    """solver.coarse_start: the first case of a stroke runs first on the same stroke at a coarser
    refinement, then starts from that solution interpolated to its own cells (kind ``mapped``); it
    ends in the state a start from rest reaches (within the mean rule's tolerance), in fewer
    iterations."""
    from valvelut.pipeline import mesh, start

    cfg = valvelut.config.load(overrides={"mesh.refinement": 0.7, "solver.turbulence": "kOmegaSST",
                                          "solver.max_iterations": 2000, "solver.min_iterations": 100,
                                          "solver.coarse_start": 0.0})
    mesh.build(cfg, 0.3e-3, tmp_path / "m")
    cold = start.solve_case(cfg, tmp_path / "m", 6e5, tmp_path / "cold")
    assert cold["start"] == {"kind": "rest"} and cold["status"] == "converged", cold.get("reason")
    # the case ends on the solution of the checkpoint the rule stopped at, the only one kept
    assert cold["solution_time"] == cold["iterations"]
    assert [float(t.name) for t in solve._solution_times(tmp_path / "cold")] == [cold["iterations"]]
    warm_cfg = valvelut.config.apply_overrides(cfg, {"solver.coarse_start": 0.7})
    warm = start.solve_case(warm_cfg, tmp_path / "m", 6e5, tmp_path / "warm")
    st = warm["start"]
    assert st["kind"] == "mapped" and {"p", "U"} <= set(st["fields"]) and st["coarse"]["status"] == "converged"
    coarse_cells = json.loads((tmp_path / "warm" / "coarse" / "mesh" / "mesh.json").read_text())["cells"]
    fine_cells = json.loads((tmp_path / "m" / "mesh.json").read_text())["cells"]
    assert st["coarse"]["cells"] == coarse_cells < 0.7 * fine_cells
    # the mapped initial pressure spans the coarse solution's range (not the uniform rest field)
    p0 = _internal(tmp_path / "warm" / "0" / "p")
    pc = _internal(solve._solution_times(tmp_path / "warm" / "coarse" / "case")[-1] / "p")
    tol = 1e-7 * np.ptp(pc)  # values written to 9 digits
    assert len(p0) == fine_cells and p0.min() >= pc.min() - tol and p0.max() <= pc.max() + tol
    assert np.ptp(p0) > 0.5 * np.ptp(pc)
    assert "uniformFixedValue" not in (tmp_path / "warm" / "0" / "p").read_text()  # no ramp
    assert warm["status"] == "converged"
    print("iterations: cold", cold["iterations"], "coarse start", st["coarse"]["iterations"], "+", warm["iterations"])
    assert warm["iterations"] < cold["iterations"]
    for k in ("flow_in", "force_z"):
        assert warm["means"][k] == pytest.approx(cold["means"][k], rel=2e-3), k
    on_disk = json.loads((tmp_path / "warm" / "solve.json").read_text())
    assert on_disk["start"]["kind"] == "mapped"


@pytest.mark.cfd
def test_a_coarse_mesh_that_cannot_be_built_leaves_a_start_from_rest(tmp_path, monkeypatch):
    from valvelut.pipeline import mesh, start
    from valvelut.errors import CaseFailedError

    cfg = valvelut.config.load(overrides={"mesh.refinement": 0.7, "solver.turbulence": "kOmegaSST",
                                          "solver.max_iterations": 300, "solver.min_iterations": 100,
                                          "solver.coarse_start": 0.5})
    mesh.build(cfg, 0.3e-3, tmp_path / "m")

    def no_mesh(*_a, **_k):
        raise CaseFailedError("checkMesh failed (test)")

    monkeypatch.setattr(mesh, "build", no_mesh)
    info = start.solve_case(cfg, tmp_path / "m", 6e5, tmp_path / "c")
    assert info["start"]["kind"] == "rest" and info["start"]["coarse"]["status"] == "failed"
    assert "checkMesh failed (test)" in info["start"]["coarse"]["reason"]
    assert info["status"] in ("converged", "averaged"), info.get("reason")
