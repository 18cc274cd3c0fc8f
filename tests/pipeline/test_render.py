"""valvelut.pipeline.render and ``valvelut fields``: a tiny real case (coarse reference-valve wedge, ten simpleFoam
iterations) and, when the workflow has produced one, a finished case of results/reference_prv."""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

import valvelut.config
from valvelut.pipeline import foam
from valvelut.errors import ValveLutError

pytestmark = [pytest.mark.cfd, pytest.mark.skipif(not foam.available(), reason="OpenFOAM not installed")]
import pyvista  # noqa: F401,E402 - a dependency: a missing one fails, not skips
from valvelut.pipeline import render  # noqa: E402
from conftest import ROOT as REPO

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
STROKE, DP = 0.55e-3, 12e5
# min_iterations beyond the 10-iteration budget: the case only has to leave fields to draw, and judging it
# mid-run made the monitor stop its imbalanced ramp as diverging whenever it read the rows before the
# solver wrote its last time (a race: sometimes no solution, sometimes one cut off mid-write).
TINY = {"mesh.refinement": 0.3, "solver.max_iterations": 10, "solver.min_iterations": 20, "solver.window": 5,
        "solver.ramp_iterations": 3}


@pytest.fixture(scope="module")
def case(tmp_path_factory):
    """A set-up and briefly run case (~750 cells, 10 iterations: a few seconds)."""
    from valvelut.pipeline import mesh, solve

    root = tmp_path_factory.mktemp("render")
    cfg = valvelut.config.load(overrides=TINY)
    mesh.build(cfg, STROKE, root / "mesh")
    solve.setup(cfg, root / "mesh", DP, root / "case")
    solve.run(cfg, root / "case")
    return root / "case"


def check_png(path: Path, min_w=800, min_h=400):
    import matplotlib.image

    assert path.read_bytes()[:8] == PNG_MAGIC
    assert path.stat().st_size < 300_000
    img = matplotlib.image.imread(path)
    assert img.shape[1] >= min_w and img.shape[0] >= min_h
    assert img[..., :3].std() > 0.05
    return img


def test_render_both_fields(case, tmp_path):
    before = sorted(p.name for p in case.iterdir())
    out = render.render(case, tmp_path / "fields.png")
    img = check_png(out, min_h=750)  # two rows (p, |U|) of two panels
    assert img.shape[0] > img.shape[1] * 0.7
    assert sorted(p.name for p in case.iterdir()) == before  # nothing written into the case
    assert [p.name for p in tmp_path.iterdir()] == ["fields.png"]  # atomic: no temp file left


def test_section_in_mm_mirrored_gauge_bar(case):
    info = render.case_info(case)
    mesh, t = render.read_case(case)
    assert t == 10.0
    poly = render.section(mesh, info["density"])
    g = info["geometry"]
    b = poly.bounds
    assert b[0] == pytest.approx(-g["chamber_diameter"] / 2 * 1e3, rel=1e-3)
    assert b[1] == pytest.approx(g["chamber_diameter"] / 2 * 1e3, rel=1e-3)
    assert b[2] == pytest.approx(-g["inlet_length"] * 1e3, rel=1e-3)
    assert b[3] == pytest.approx(g["chamber_length"] * 1e3, rel=1e-3)
    n = poly.n_points // 2
    pts = np.asarray(poly.points)
    np.testing.assert_allclose(pts[n:, 0], -pts[:n, 0])
    p = np.asarray(poly.point_data["p_bar"])
    np.testing.assert_array_equal(p[:n], p[n:])
    # inlet pressure (kinematic dp/rho after the 3-iteration ramp) in bar, gauge: outlet at 0
    inlet = pts[:n, 1] < -0.999 * g["inlet_length"] * 1e3
    assert np.median(p[:n][inlet]) == pytest.approx(DP / 1e5, rel=0.02)
    outlet = pts[:n, 1] > 0.999 * g["chamber_length"] * 1e3
    assert abs(np.median(p[:n][outlet])) < 0.02 * DP / 1e5
    u = np.asarray(poly.point_data["U_mag"])
    np.testing.assert_array_equal(u[:n], u[n:])  # mirrored like p
    # |U| of the full vector: at least the in-plane speed, and a flow runs (the jet through the gap)
    u_rz = np.linalg.norm(np.asarray(poly.point_data["U_rz"]), axis=1)
    assert np.all(u >= u_rz * (1 - 1e-9)) and u.max() > 1.0


def test_gap_window_holds_the_gap(case):
    info = render.case_info(case)
    r0, r1, z0, z1 = render.gap_window(info)
    beta = math.radians(info["geometry"]["cone_half_angle_deg"])
    rs = info["geometry"]["seat_diameter"] / 2 * 1e3
    h = STROKE * math.sin(beta) * 1e3
    for r, z in ((rs, 0.0), (rs - h * math.cos(beta), h * math.sin(beta))):  # S and G
        assert r0 < r < r1 and z0 < z < z1
    assert r1 - r0 == pytest.approx(2 * max(5 * h, 1.0))
    assert render.gap_window(info, zoom_mm=0.5)[1] - render.gap_window(info, zoom_mm=0.5)[0] == pytest.approx(1.0)


def test_errors(case, tmp_path):
    with pytest.raises(ValveLutError, match="expected p, U or wall"):
        render.render(case, tmp_path / "x.png", field="T")
    with pytest.raises(ValveLutError, match=r"\.png"):
        render.render(case, tmp_path / "x.jpg")
    with pytest.raises(ValveLutError, match="case folder not found"):
        render.render(tmp_path / "nope", tmp_path / "x.png")
    (tmp_path / "bare").mkdir()
    with pytest.raises(ValveLutError, match="case.json"):
        render.render(tmp_path / "bare", tmp_path / "x.png")
    with pytest.raises(ValveLutError, match="folder .* does not exist"):
        render.render(case, tmp_path / "no" / "x.png")
    assert not (tmp_path / "x.png").exists()


def test_cli_fields_initial_pressure(case, tmp_path, capsys):
    """``valvelut fields`` with one field at time 0 (the set-up's initial fields) and a given zoom."""
    from valvelut import cli
    out = tmp_path / "p0.png"
    assert cli.main(["fields", str(case), "--out", str(out), "--field", "p", "--time", "0", "--zoom", "0.8"]) == 0
    img = check_png(out)
    assert img.shape[0] < img.shape[1] * 0.7  # one row
    assert "wrote" in capsys.readouterr().err
    assert cli.main(["fields", str(tmp_path / "none"), "--out", str(out)]) == 2
    assert capsys.readouterr().err.count("\n") == 1


def test_wall_pressure(case, tmp_path):
    """Pressure along the poppet wall: from the tip (inlet pressure) past the gap to the outlet side."""
    w = render.wall_profile(case)
    assert w["time"] == 10.0 and np.all(np.diff(w["s"]) > 0)
    assert w["r"][0] < 2.0 and w["z"][0] == pytest.approx(w["z"].min())  # first face at the tip (coarse)
    assert w["p"][0] > 0.5 * DP / 1e5 and abs(w["p"][-1]) < 0.2 * DP / 1e5
    out = render.render(case, tmp_path / "wall.png", field="wall")
    check_png(out, min_h=400)


def _finished_reference_case() -> Path | None:
    for sj in sorted(REPO.glob("results/reference_prv/cfd-*/x*/dp*/solve.json")):
        try:
            if json.loads(sj.read_text()).get("status") in ("converged", "averaged"):
                return sj.parent
        except (OSError, json.JSONDecodeError):
            continue
    return None


@pytest.mark.skipif(_finished_reference_case() is None, reason="no finished reference_prv case yet")
def test_render_finished_reference_case(tmp_path):
    case = _finished_reference_case()
    check_png(render.render(case, tmp_path / "ref.png", field="U"))
