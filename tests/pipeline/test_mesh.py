"""valvelut.pipeline.mesh: real blockMesh + checkMesh on the reference valve (small meshes, < 1 s each)."""
import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

import valvelut.config as vc
from valvelut.pipeline import foam, geometry, mesh
from valvelut.errors import CaseFailedError, ValveLutError
from conftest import TEST_GEOMETRY

pytestmark = [pytest.mark.skipif(not foam.available(), reason="OpenFOAM not installed"),
              # fixed test geometry (the reference valve's dimensions may change; these tests check formulas)
              pytest.mark.valve("test-geometry", {"mesh.refinement": 1.0})]

CONTRACT_KEYS = {"cells", "cells_across_gap", "max_non_orthogonality", "max_skewness", "max_aspect_ratio",
                 "check_mesh_ok", "wedge_angle_deg", "stroke", "gap"}


# ------------------------------------------------------------ tiny ascii polyMesh reader

def _body(path):
    t = Path(path).read_text()
    t = t[t.index("FoamFile"):]
    t = t[t.index("}") + 1:]
    m = re.search(r"(\d+)\s*\(", t)
    return int(m.group(1)), t[m.end():]


def read_points(case):
    n, b = _body(Path(case) / "constant/polyMesh/points")
    rows = re.findall(r"\(([^()]*)\)", b)[:n]
    return np.array([[float(v) for v in r.split()] for r in rows])


def read_faces(case):
    n, b = _body(Path(case) / "constant/polyMesh/faces")
    return [[int(v) for v in r.split()] for r in re.findall(r"\d+\(([^()]*)\)", b)[:n]]


def read_boundary(case):
    t = (Path(case) / "constant/polyMesh/boundary").read_text()
    t = t[t.index("}") + 1:]
    out = {}
    for m in re.finditer(r"(\w+)\s*\{([^}]*)\}", t):
        d = dict(re.findall(r"(\w+)\s+([^;]+);", m.group(2)))
        out[m.group(1)] = {"type": d["type"].strip(), "nFaces": int(d["nFaces"]), "startFace": int(d["startFace"])}
    return out


def face_area_vector(p):
    c = p.mean(axis=0)
    a = np.zeros(3)
    for i in range(len(p)):
        a += np.cross(p[i] - c, p[(i + 1) % len(p)] - c)
    return a / 2


# ------------------------------------------------------------ fixtures

@pytest.fixture(scope="module")
def built(cfg, tmp_path_factory):
    out = {}
    for x in (0.05e-3, 0.85e-3):
        case = tmp_path_factory.mktemp(f"mesh_{x * 1e6:.0f}um")
        out[x] = (case, mesh.build(cfg, x, case))
    return out


STROKES = (0.05e-3, 0.85e-3)


@pytest.mark.parametrize("x", STROKES)
def test_builds_and_passes_check_mesh(built, x):
    case, res = built[x]
    assert res["check_mesh_ok"] is True
    assert CONTRACT_KEYS <= set(res)
    on_disk = json.loads((case / "mesh.json").read_text())
    assert on_disk == res
    assert 4000 <= res["cells"] <= 6000
    assert res["stroke"] == pytest.approx(x)
    assert res["gap"] == pytest.approx(x * math.sin(math.radians(45)))
    assert res["wedge_angle_deg"] == 5.0
    assert res["max_non_orthogonality"] < 65
    assert res["max_skewness"] < 4
    assert "Mesh OK." in (case / "log.checkMesh").read_text()


@pytest.mark.parametrize("x", STROKES)
def test_patches_and_types(built, x):
    case, _ = built[x]
    b = read_boundary(case)
    assert set(b) == {"inlet", "outlet", "poppet", "seat", "chamber", "front", "back", "axis"}
    want = mesh.PATCHES
    assert want == {"inlet": "patch", "outlet": "patch", "poppet": "wall", "seat": "wall", "chamber": "wall",
            "front": "wedge", "back": "wedge", "axis": "empty"}
    for name, typ in want.items():
        assert b[name]["type"] == typ, name
    assert b["axis"]["nFaces"] == 0
    for name in ("inlet", "outlet", "poppet", "seat", "chamber", "front", "back"):
        assert b[name]["nFaces"] > 0, name
    assert b["front"]["nFaces"] == b["back"]["nFaces"] == built[x][1]["cells"]


@pytest.mark.parametrize("x", STROKES)
def test_cells_across_gap(cfg, built, x):
    case, res = built[x]
    p = geometry.profile(cfg, x)
    pts = read_points(case)
    front = pts[pts[:, 1] < 0]
    r, z = np.hypot(front[:, 0], front[:, 1]), front[:, 2]
    (sr, sz), (gr, gz) = p.points["S"], p.points["G"]
    d = np.array([gr - sr, gz - sz]) / p.gap
    rel = np.stack([r - sr, z - sz], axis=1)
    along = rel @ d
    off = np.abs(rel @ np.array([-d[1], d[0]]))
    on_line = (off < 1e-3 * p.gap) & (along > -1e-3 * p.gap) & (along < p.gap * (1 + 1e-3))
    n_cells = int(on_line.sum()) - 1
    assert n_cells >= cfg["mesh"]["cells_across_gap"] >= 10
    assert res["cells_across_gap"] == n_cells


@pytest.mark.parametrize("x", STROKES)
def test_wedge_volume_matches_analytic(cfg, built, x):
    _, res = built[x]
    v360 = res["wedge_volume"] * 360.0 / res["wedge_angle_deg"]
    assert v360 == pytest.approx(geometry.profile(cfg, x).fluid_volume, rel=0.01)


@pytest.mark.parametrize("x", STROKES)
def test_poppet_projected_area(cfg, built, x):
    case, res = built[x]
    pts, faces, b = read_points(case), read_faces(case), read_boundary(case)
    pp = b["poppet"]
    az = sum(face_area_vector(pts[faces[i]])[2] for i in range(pp["startFace"], pp["startFace"] + pp["nFaces"]))
    # boundary faces point out of the fluid, i.e. into the poppet: +z on the cone
    assert az > 0
    assert az * 360 / res["wedge_angle_deg"] == pytest.approx(math.pi * 11e-3 ** 2, rel=0.01)
    # the front wedge plane is at -wedge/2 about the x-z plane, the back at +wedge/2
    half = math.radians(res["wedge_angle_deg"]) / 2
    off_axis = pts[np.hypot(pts[:, 0], pts[:, 1]) > 1e-9]
    ang = np.degrees(np.arctan2(off_axis[:, 1], off_axis[:, 0]))
    assert np.allclose(np.abs(ang), math.degrees(half), atol=1e-6)


def test_stem_variant_and_refinement(tmp_path):
    cfg = vc.load(overrides={**TEST_GEOMETRY, "geometry.stem_diameter": 4e-3, "mesh.refinement": 1.5,
                              "mesh.cells_across_gap": 10})
    res = mesh.build(cfg, 0.25e-3, tmp_path)
    assert res["check_mesh_ok"]
    assert res["cells_across_gap"] == 15
    b = read_boundary(tmp_path)
    assert b["axis"]["nFaces"] == 0 and b["inlet"]["nFaces"] > 0
    pts, faces = read_points(tmp_path), read_faces(tmp_path)
    pp = b["poppet"]
    az = sum(face_area_vector(pts[faces[i]])[2] for i in range(pp["startFace"], pp["startFace"] + pp["nFaces"]))
    assert az * 72 == pytest.approx(math.pi * (11e-3 ** 2 - 2e-3 ** 2), rel=0.01)
    v360 = res["wedge_volume"] * 72
    assert v360 == pytest.approx(geometry.profile(cfg, 0.25e-3).fluid_volume, rel=0.01)


def test_bad_stroke_raises_before_meshing(cfg, tmp_path):
    with pytest.raises(ValveLutError, match="stroke"):
        mesh.build(cfg, 0.0, tmp_path)
    assert not (tmp_path / "constant" / "polyMesh").exists()


def test_check_mesh_failure_is_case_failed(cfg, tmp_path, monkeypatch):
    bad = "    cells:            10\n ***Max skewness = 9.1, 11 highly skew faces detected\nFailed 1 mesh checks.\n"
    assert mesh.parse_check_mesh(bad)["check_mesh_ok"] is False

    def fake_run(app, case, args=None, log=None, check=True, **kw):
        if app == "checkMesh":
            (Path(case) / "log.checkMesh").write_text(bad)
            return None
        return real_run(app, case, args, log=log, check=check, **kw)

    real_run = foam.run
    monkeypatch.setattr(foam, "run", fake_run)
    with pytest.raises(CaseFailedError, match="skewness"):
        mesh.build(cfg, 0.1e-3, tmp_path)


@pytest.mark.parametrize("x", STROKES)
def test_exact_full_circle_scale(cfg, built, x):
    _, res = built[x]
    v360 = res["wedge_volume"] * res["scale_to_360"]
    assert v360 == pytest.approx(geometry.profile(cfg, x).fluid_volume, rel=1e-4)


def test_grading_of_fine_meshes_does_not_overflow():
    """Many cells along an edge with a small first cell (refinement 4, the fourth mesh of the study)
    used to overflow r**n in the grading solve; the first cell must still come out as asked."""
    from valvelut.pipeline import mesh

    for n, first in ((400, 1e-5), (120, 1e-3), (10, 0.05), (10, 0.2)):
        ratio = mesh._ratio(1.0, n, first)
        got, _ = mesh._geometric_sizes(1.0, n, ratio)
        assert got == pytest.approx(first, rel=1e-6), (n, first)
    cfg = vc.load(overrides={"mesh.refinement": 4.0})
    text, summary = mesh.block_mesh_dict(cfg, 0.85e-3)
    assert "blocks" in text and summary
