"""Every geometry family through real gmsh + OpenFOAM (default run, small meshes): its example valve
meshes at a sweep stroke, passes checkMesh, has the flow area its formulas say when measured on the
meshed geometry, and solves; a contour the tests have never seen (drawn at random for each run) meshes
and solves as well. The flat disc's free-streamline jet angle is checked in test_disc_jet_*."""
from __future__ import annotations

import math
import os

import numpy as np
import pytest

from valvelut import config, paths
from valvelut.errors import ConfigError
from valvelut.pipeline import foam, meshing, post, solve
from valvelut.valve import Valve

from test_gmshmesh import patch_faces, read_poly

pytestmark = [pytest.mark.cfd, pytest.mark.skipif(not foam.available(), reason="OpenFOAM not installed")]

CASES = paths.checkout_root() / "cases"
EXAMPLES = ("multislope_regulator", "ball_check", "disc_nozzle_flapper", "contour_poppet")
SHORT = {"solver.max_iterations": 500, "solver.coarse_start": 0.0}


def measured_flow_area(case) -> float:
    """Smallest frustum area pi (r_a + r_b) |a - b| between a vertex of the meshed body (seat patch) and
    one of the meshed poppet (poppet patch), on the front of the wedge."""
    pts, faces, patches = read_poly(case)
    rz = np.c_[np.hypot(pts[:, 0], pts[:, 1]), pts[:, 2]]

    def verts(name):
        ids = sorted({i for f in patch_faces(faces, patches, name) for i in f})
        return rz[[i for i in ids if pts[i, 1] <= 0]]  # one side of the wedge

    a, b = verts("seat"), verts("poppet")
    d = math.pi * (a[:, None, 0] + b[None, :, 0]) * np.hypot(a[:, None, 0] - b[None, :, 0], a[:, None, 1] - b[None, :, 1])
    return float(d.min())


def mesh_and_solve(cfg, tmp_path, ix=1, idp=1):
    x, dp = cfg["sweep"]["strokes"][ix], cfg["sweep"]["pressure_drops"][idp]
    info = meshing.build(cfg, x, tmp_path / "mesh")
    solve.setup(cfg, tmp_path / "mesh", dp, tmp_path / "case")
    res = solve.run(cfg, tmp_path / "case")
    return x, dp, info, res, post.point(cfg, tmp_path / "case")


def check_point(cfg, x, dp, pt):
    v = Valve.from_config(cfg)
    assert np.isfinite(pt["flow_rate"]) and pt["flow_rate"] > 0
    assert abs(pt["flow_imbalance"]) < 1e-2
    assert 0.1 < pt["cd"] < 1.2  # referred to the family's reference area
    assert pt["cd"] == pytest.approx(v.cd(pt["flow_rate"], x, pt["pressure_drop_actual"], cfg["fluid"]["density"]))
    # the opening force lies between a fully recovered and a closed-valve pressure field
    assert 0.1 * dp * v.seat_area < pt["force_axial"] < 1.5 * dp * v.seat_area


@pytest.mark.parametrize("name", EXAMPLES)
def test_family_example_meshes_has_its_flow_area_and_solves(name, tmp_path):
    cfg = config.load(CASES / f"{name}.toml", overrides=SHORT)
    x, dp, info, res, pt = mesh_and_solve(cfg, tmp_path)
    assert info["mesher"] == "gmsh" and info["check_mesh_ok"]
    assert info["cells_across_gap_measured"] >= cfg["mesh"]["cells_across_gap"]
    # the analytic flow area against the one measured on the meshed geometry (vertices every
    # gap / n_gap or closer: the vertex-to-vertex minimum is high by (spacing / 2 gap)^2 at most)
    assert measured_flow_area(tmp_path / "mesh") == pytest.approx(Valve.from_config(cfg).flow_area(x), rel=0.02)
    assert res["status"] in ("converged", "unsettled"), res.get("reason")
    check_point(cfg, x, dp, pt)


def random_contour_valve(tmp_path, rng) -> tuple[dict, str]:
    """A valve of a shape no test has seen: a random poppet face (nose or not, 3-6 facets) over a random
    bore with a chamfer, written as CSV files in mm, loaded through the valve file."""
    for _ in range(50):
        rb = rng.uniform(3e-3, 6e-3)
        face = [(0.0, 0.0)]
        if rng.random() < 0.5:  # a nose
            rn = rb - rng.uniform(0.1e-3, 0.3e-3)
            face += [(rn, 0.0), (rn, rng.uniform(0.5e-3, 1.5e-3))]
        r, z = face[-1]
        for _k in range(int(rng.integers(3, 7))):
            dr = rng.uniform(0.3e-3, 2e-3)
            r += dr
            z += dr / math.tan(math.radians(rng.uniform(25.0, 75.0)))
            face.append((r, z))
        if r < rb * 1.2:
            continue
        cw = rng.uniform(0.1e-3, 0.6e-3)
        seat = [(rb, -1e-3), (rb, 0.0), (rb + cw, cw * rng.uniform(0.4, 1.5)), (r + 2e-3, cw)]
        (tmp_path / "p.csv").write_text("r_mm,z_mm\n" + "\n".join(f"{a * 1e3:.5f},{b * 1e3:.5f}" for a, b in face))
        (tmp_path / "s.csv").write_text("r_mm,z_mm\n" + "\n".join(f"{a * 1e3:.5f},{b * 1e3:.5f}" for a, b in seat))
        (tmp_path / "v.toml").write_text(
            '[valve]\nname = "unseen"\n[geometry]\nkind = "contour"\npoppet_contour_file = "p.csv"\n'
            f'seat_contour_file = "s.csv"\nchamber_diameter = {2 * (r + 3e-3):.6g}\ninlet_length = 8e-3\n'
            f'chamber_length = {z + 6e-3:.6g}\n[poppet]\nstroke_max = 1e-3\n[sweep]\nstrokes = [0.4e-3]\n'
            'pressure_drops = [5e5]\n[mesh]\ncells_across_gap = 8\n[solver]\nturbulence = "kOmegaSST"\n'
            'max_iterations = 400\n')
        try:
            return config.load(tmp_path / "v.toml"), f"face {face}, seat {seat}"
        except ConfigError:
            continue
    raise AssertionError("no valid random contour in 50 draws")


def test_a_contour_never_seen_meshes_and_solves(tmp_path):
    seed = int.from_bytes(os.urandom(4), "little")
    cfg, shape = random_contour_valve(tmp_path, np.random.default_rng(seed))
    x, dp, info, res, pt = mesh_and_solve(cfg, tmp_path, ix=0, idp=0)
    msg = f"seed {seed}: {shape}"
    assert info["check_mesh_ok"], msg
    assert measured_flow_area(tmp_path / "mesh") == pytest.approx(Valve.from_config(cfg).flow_area(x), rel=0.03), msg
    check_point(cfg, x, dp, pt)


DISC_JET = """
[valve]
name = "disc_jet"
[fluid]
density = 870.0
viscosity = 2e-6
[geometry]
kind = "disc"
seat_diameter = 10e-3
poppet_diameter = 10.1e-3
chamber_diameter = 30e-3
inlet_length = 10e-3
chamber_length = 12e-3
[poppet]
stroke_max = 2e-3
[sweep]
strokes = [1.5e-3]
pressure_drops = [2e5]
[mesh]
cells_across_gap = 10
[solver]
turbulence = "kOmegaSST"
max_iterations = 1500
"""


@pytest.mark.slow  # 11-29 s: moved from the default run (issue 23 keeps it within 15 minutes)
def test_disc_jet_at_large_opening_against_the_free_streamline_result(tmp_path):
    """A flat disc over a sharp bore, 1.5 mm open with a 0.05 mm overhang, Re_gap 21,000: the jet
    separates from both edges. Free-streamline theory (valvelut.freestreamline.disc_jet, von Mises):
    contraction 0.668 and 69.8 deg from the axis (69 deg without overhang). Measured (kOmegaSST, 2,070
    cells): Cd 0.666 on the curtain area; the jet 62 deg (flux-weighted across the line one gap
    downstream) and 65 deg from the momentum balance with the inlet's momentum. The steady RANS jet
    bends 5-8 deg further toward the seat face than the ideal one: the test allows 69 +- 10 deg for the
    angle and 3 % for the contraction (docs/reference_values.md)."""
    from valvelut import freestreamline

    (tmp_path / "v.toml").write_text(DISC_JET)
    cfg = config.load(tmp_path / "v.toml")
    x, dp, info, res, pt = mesh_and_solve(cfg, tmp_path, ix=0, idp=0)
    assert res["status"] == "converged", res.get("reason")
    ideal = freestreamline.disc_jet(1.5e-3, 0.05e-3)
    assert math.degrees(ideal.angle) == pytest.approx(69.8, abs=0.2)
    assert pt["cd"] == pytest.approx(ideal.contraction, rel=0.03)
    rho, q = cfg["fluid"]["density"], pt["flow_rate"]
    v = Valve.from_config(cfg)
    implied = math.degrees(math.acos((pt["flow_force"] + rho * q * q / v.inlet_area) * pt["cd"]
                                     * v.reference_area(x) / (rho * q * q)))
    for angle in (pt["jet_angle"], implied):
        assert 59.0 < angle < 79.0, (pt["jet_angle"], implied)
