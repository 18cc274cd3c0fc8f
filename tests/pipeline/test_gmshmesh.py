"""valvelut.pipeline.gmshmesh: real gmsh + gmshToFoam + checkMesh on the cone's FlowDomain and on
hand-made domains (flat disc over a seat face, a ball-like arc, a nose in the bore), a simpleFoam run
against the blockMesh mesh of the same cone, and bad domains.

The polyMesh is read back here with a small parser of its own (points, faces, boundary)."""
from __future__ import annotations

import json
import math
import re
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest

import valvelut.config
from valvelut.domain import ARC_SEGMENTS, FlowDomain
from valvelut.errors import CaseFailedError, ConfigError
from valvelut.pipeline import foam, gmshmesh, mesh, post, solve
from valvelut.pipeline.geometry import cone_domain

pytestmark = [pytest.mark.skipif(not foam.available(), reason="OpenFOAM not installed"),
              pytest.mark.valve("test-geometry", {"mesh.refinement": 1.0, "mesh.cells_across_gap": 8})]

CONTRACT_KEYS = {"cells", "cells_across_gap", "max_non_orthogonality", "max_skewness", "max_aspect_ratio",
                 "check_mesh_ok", "wedge_angle_deg", "stroke", "gap", "refinement", "wedge_volume", "scale_to_360",
                 "counts", "failed_checks", "mesher", "cells_across_gap_measured"}


# ------------------------------------------------------------ polyMesh reader

def _list_body(path: Path) -> tuple[int, str]:
    t = path.read_text()
    t = t[t.index("}", t.index("FoamFile")) + 1:]
    t = re.sub(r"//[^\n]*", "", t)
    m = re.search(r"(\d+)\s*\(", t)
    return int(m.group(1)), t[m.end():]


def read_poly(case: Path) -> tuple[np.ndarray, list[list[int]], dict]:
    poly = Path(case) / "constant" / "polyMesh"
    n, b = _list_body(poly / "points")
    pts = np.array([[float(v) for v in r.split()] for r in re.findall(r"\(([^()]*)\)", b)[:n]])
    n, b = _list_body(poly / "faces")
    faces = [[int(v) for v in r.split()] for r in re.findall(r"\d+\(([^()]*)\)", b)[:n]]
    _, b = _list_body(poly / "boundary")
    patches = {}
    for m in re.finditer(r"(\w+)\s*\{([^}]*)\}", b):
        d = dict(re.findall(r"(\w+)\s+([^;]+);", m.group(2)))
        patches[m.group(1)] = {"type": d["type"].strip(), "nFaces": int(d["nFaces"]), "startFace": int(d["startFace"])}
    return pts, faces, patches


def patch_faces(faces, patches, name):
    p = patches[name]
    return faces[p["startFace"]:p["startFace"] + p["nFaces"]]


def face_area(p: np.ndarray) -> float:
    c = p.mean(axis=0)
    a = sum(np.cross(p[i] - c, p[(i + 1) % len(p)] - c) for i in range(len(p)))
    return float(np.linalg.norm(a)) / 2


def revolved_area(polylines, wedge_deg: float | None = None) -> float:
    """360 deg area of the surfaces of revolution of (r, z) polylines (frustum lateral areas); with
    ``wedge_deg`` the area a wedge of flat faces gives times scale_to_360: each face is a trapezoid of
    chords 2 r sin(a/2) a distance sqrt((dr cos(a/2))^2 + dz^2) apart, so the lateral part is
    1/cos(a/2) high (0.095 % at 5 deg) and planes z = const are exact."""
    c = 1.0 if wedge_deg is None else math.cos(math.radians(wedge_deg) / 2)
    return sum(math.pi * (a[0] + b[0]) * math.hypot((b[0] - a[0]) * c, b[1] - a[1]) / c
               for pts in polylines for a, b in zip(pts[:-1], pts[1:]))


def front_cells_across(case: Path, wedge_deg: float, a, b, h: float) -> int:
    """Cells the segment a-b crosses, counted on the front wedge faces of the written polyMesh."""
    pts, faces, patches = read_poly(case)
    half = math.radians(wedge_deg) / 2
    rz = np.c_[np.hypot(pts[:, 0], pts[:, 1]), pts[:, 2]]
    assert np.allclose(pts[:, 0] * math.tan(half), np.abs(pts[:, 1]), atol=1e-12)
    return gmshmesh.cells_across(rz, patch_faces(faces, patches, "front"), a, b, h)


# ------------------------------------------------------------ hand-made domains

def disc_domain(x: float) -> FlowDomain:
    """A flat disc (r = 11 mm) at height x over the seat face z = 0 of an 8 mm bore, 16 mm chamber."""
    rs, rp, rc, li, lc = 8e-3, 11e-3, 16e-3, 12e-3, 15e-3
    return FlowDomain(segments=(("inlet", ((0.0, -li), (rs, -li))), ("seat", ((rs, -li), (rs, 0.0), (rc, 0.0))),
                                ("chamber", ((rc, 0.0), (rc, lc))), ("outlet", ((rc, lc), (rp, lc))),
                                ("poppet", ((rp, lc), (rp, x), (0.0, x))), ("axis", ((0.0, x), (0.0, -li)))),
                      throat=((rs, 0.0), (rs, x)), stroke=x)


def ball_domain(x: float) -> FlowDomain:
    """A ball (radius 10 mm, with a guide cylinder up to the outlet) on the sharp edge of an 8 mm bore;
    the ball arc is a polyline of ARC_SEGMENTS edges per quarter circle."""
    rs, rb, rc, li, lc = 8e-3, 10e-3, 16e-3, 12e-3, 20e-3
    zc = math.sqrt(rb ** 2 - rs ** 2) + x
    arc = tuple((rb * math.cos(t), zc - rb * math.sin(t)) for t in np.linspace(0, math.pi / 2, ARC_SEGMENTS + 1))
    arc = arc[:-1] + ((0.0, zc - rb),)
    # throat: seat edge -> nearest point of the ball polyline
    edge = np.array([rs, 0.0])
    best = min(((np.clip(np.dot(edge - p, q - p) / np.dot(q - p, q - p), 0, 1), p, q) for p, q in
                zip(map(np.array, arc[:-1]), map(np.array, arc[1:]))),
               key=lambda t: np.linalg.norm(t[1] + t[0] * (t[2] - t[1]) - edge))
    near = tuple(best[1] + best[0] * (best[2] - best[1]))
    return FlowDomain(segments=(("inlet", ((0.0, -li), (rs, -li))), ("seat", ((rs, -li), (rs, 0.0), (rc, 0.0))),
                                ("chamber", ((rc, 0.0), (rc, lc))), ("outlet", ((rc, lc), (rb, lc))),
                                ("poppet", ((rb, lc),) + arc), ("axis", ((0.0, zc - rb), (0.0, -li)))),
                      throat=((rs, 0.0), near), stroke=x)


def nose_domain(x: float, clearance: float = 50e-6, nose: float = 1e-3) -> FlowDomain:
    """A flat disc with a cylindrical nose (radius 8 mm - clearance, length ``nose``) inside the 8 mm bore:
    at stroke x < nose the narrowest passage is the annular clearance, nose - x long."""
    rs, rp, rc, li, lc = 8e-3, 11e-3, 16e-3, 12e-3, 15e-3
    rn, zb = rs - clearance, x - nose
    zt = 0.5 * zb
    return FlowDomain(segments=(("inlet", ((0.0, -li), (rs, -li))),
                                ("seat", ((rs, -li), (rs, zt), (rs, 0.0), (rc, 0.0))),
                                ("chamber", ((rc, 0.0), (rc, lc))), ("outlet", ((rc, lc), (rp, lc))),
                                ("poppet", ((rp, lc), (rp, x), (rn, x), (rn, zb), (0.0, zb))),
                                ("axis", ((0.0, zb), (0.0, -li)))),
                      throat=((rs, zt), (rn, zt)), stroke=x)


# ------------------------------------------------------------ fixtures

@pytest.fixture(scope="module")
def cone(cfg, tmp_path_factory):
    out = {}
    for x in (0.05e-3, 0.85e-3):
        case = tmp_path_factory.mktemp(f"gmsh_cone_{x * 1e6:.0f}um")
        dom = cone_domain(cfg, x)
        out[x] = (case, dom, gmshmesh.build_domain(cfg, dom, case))
    return out


# ------------------------------------------------------------ the cone

@pytest.mark.parametrize("x", (0.05e-3, 0.85e-3))
def test_cone_mesh_passes_check_mesh_and_keeps_the_contract(cone, cfg, x):
    case, dom, res = cone[x]
    assert res["check_mesh_ok"] is True and res["failed_checks"] == []
    assert CONTRACT_KEYS <= set(res) and res["mesher"] == "gmsh"
    assert json.loads((case / "mesh.json").read_text()) == res
    assert res["stroke"] == x and res["gap"] == pytest.approx(dom.gap)
    assert res["scale_to_360"] == pytest.approx(2 * math.pi / math.sin(math.radians(cfg["mesh"]["wedge_angle_deg"])))
    assert 1000 < res["cells"] < 20000
    assert not list(case.glob(".gmsh.*"))  # the work folder is gone
    # one cell thick: as many cells as front faces
    _, faces, patches = read_poly(case)
    assert patches["front"]["nFaces"] == res["cells"] == patches["back"]["nFaces"]
    assert {k: v["type"] for k, v in patches.items()} == mesh.PATCHES
    assert patches["axis"]["nFaces"] == 0


@pytest.mark.parametrize("x", (0.05e-3, 0.85e-3))
def test_cone_volume_and_patch_areas(cone, cfg, x):
    case, dom, res = cone[x]
    assert res["wedge_volume"] * res["scale_to_360"] == pytest.approx(dom.volume, rel=5e-3)
    pts, faces, patches = read_poly(case)
    s = res["scale_to_360"]
    g = cfg["geometry"]
    rs, rp, rc = g["seat_diameter"] / 2, g["poppet_diameter"] / 2, g["chamber_diameter"] / 2
    wedge = cfg["mesh"]["wedge_angle_deg"]
    lateral = 1 / math.cos(math.radians(wedge) / 2)  # flat wedge faces on a cylinder r = const
    area = {name: s * sum(face_area(pts[f]) for f in patch_faces(faces, patches, name)) for name in patches}
    assert area["inlet"] == pytest.approx(math.pi * rs ** 2, rel=1e-9)
    assert area["outlet"] == pytest.approx(math.pi * (rc ** 2 - rp ** 2), rel=1e-9)
    assert area["chamber"] == pytest.approx(2 * math.pi * rc * g["chamber_length"] * lateral, rel=1e-9)
    assert area["seat"] == pytest.approx(2 * math.pi * rs * g["inlet_length"] * lateral + math.pi * (rc ** 2 - rs ** 2),
                                         rel=1e-9)
    for name in ("seat", "poppet", "chamber"):
        assert area[name] == pytest.approx(revolved_area(dom.patch_points(name), wedge), rel=1e-9)
        assert area[name] == pytest.approx(revolved_area(dom.patch_points(name)), rel=1e-3)
    # the front face is the (r, z) section itself
    assert sum(face_area(pts[f]) for f in patch_faces(faces, patches, "front")) == pytest.approx(dom.area, rel=1e-9)


@pytest.mark.parametrize("x", (0.05e-3, 0.85e-3))
def test_cone_cells_across_the_throat(cone, cfg, x):
    case, dom, res = cone[x]
    n = mesh.counts(cfg)["gap"]
    assert res["cells_across_gap"] == n == 8
    assert res["cells_across_gap_measured"] >= n
    # counted again on the written mesh's front faces
    assert front_cells_across(case, cfg["mesh"]["wedge_angle_deg"], *dom.throat, res["sizes"]["h_gap"]) >= n
    assert res["sizes"]["h_gap"] == pytest.approx(dom.gap / (n * res["sizes"]["width_safety"]))


def test_refinement_scales_the_count_across(cfg, tmp_path):
    fine = valvelut.config.apply_overrides(cfg, {"mesh.refinement": 1.5})
    dom = cone_domain(fine, 0.4e-3)
    res = gmshmesh.build_domain(fine, dom, tmp_path)
    assert res["cells_across_gap"] == 12 and res["cells_across_gap_measured"] >= 12
    assert res["check_mesh_ok"] and res["refinement"] == 1.5


def test_cone_with_a_stem_through_the_inlet(cfg, tmp_path):
    stem = valvelut.config.apply_overrides(cfg, {"geometry.stem_diameter": 6e-3})
    dom = cone_domain(stem, 0.3e-3)
    assert "axis" not in [n for n, _ in dom.segments]
    res = gmshmesh.build_domain(stem, dom, tmp_path)
    assert res["check_mesh_ok"] and res["cells_across_gap_measured"] >= res["cells_across_gap"]
    pts, faces, patches = read_poly(tmp_path)
    assert patches["axis"] == {"type": "empty", "nFaces": 0, "startFace": patches["axis"]["startFace"]}
    inlet = res["scale_to_360"] * sum(face_area(pts[f]) for f in patch_faces(faces, patches, "inlet"))
    assert inlet == pytest.approx(math.pi * ((stem["geometry"]["seat_diameter"] / 2) ** 2 - 3e-3 ** 2), rel=1e-9)
    assert res["wedge_volume"] * res["scale_to_360"] == pytest.approx(dom.volume, rel=5e-3)


# ------------------------------------------------------------ other shapes

@pytest.mark.parametrize("make,x", [(disc_domain, 0.1e-3), (ball_domain, 0.3e-3), (nose_domain, 0.3e-3)],
                         ids=["disc", "ball", "nose_in_bore"])
def test_other_shapes_mesh_and_pass_check_mesh(cfg, tmp_path, make, x):
    dom = make(x)
    res = gmshmesh.build_domain(cfg, dom, tmp_path)
    assert res["check_mesh_ok"] is True
    assert res["cells"] < 20000
    assert res["wedge_volume"] * res["scale_to_360"] == pytest.approx(dom.volume, rel=5e-3)
    assert res["cells_across_gap_measured"] >= res["cells_across_gap"]
    pts, faces, patches = read_poly(tmp_path)
    s = res["scale_to_360"]
    for name in ("seat", "poppet", "chamber"):
        a = s * sum(face_area(pts[f]) for f in patch_faces(faces, patches, name))
        assert a == pytest.approx(revolved_area(dom.patch_points(name), cfg["mesh"]["wedge_angle_deg"]), rel=1e-9)
    if make is nose_domain:  # the whole clearance is resolved, not only the throat line
        (rs, _), (rn, _) = dom.throat
        for z in (x - 1e-3 + 0.05e-3, -0.05e-3):  # near the nose end and near the bore's edge
            assert front_cells_across(tmp_path, cfg["mesh"]["wedge_angle_deg"], (rs, z), (rn, z),
                                      res["sizes"]["h_gap"]) >= res["cells_across_gap"]


# ------------------------------------------------------------ bad domains, the gate

def test_self_intersecting_domain_is_a_one_line_error(tmp_path, cfg):
    good = disc_domain(0.2e-3)
    segs = list(good.segments)
    # the poppet face dips below the seat face: the boundary crosses itself
    segs[4] = ("poppet", ((11e-3, 15e-3), (11e-3, 0.2e-3), (9e-3, -1e-3), (0.0, 0.2e-3)))
    bad = FlowDomain(segments=tuple(segs), throat=good.throat, stroke=good.stroke)
    with pytest.raises(ConfigError, match="not a simple polygon") as e:
        gmshmesh.build_domain(cfg, bad, tmp_path / "m")
    assert "\n" not in str(e.value) and "intersection" in str(e.value).lower()
    assert not (tmp_path / "m" / "constant" / "polyMesh").exists()


def test_clockwise_and_negative_radius_domains_refused(tmp_path, cfg):
    good = disc_domain(0.2e-3)
    rev = tuple((n, tuple(reversed(p))) for n, p in reversed(good.segments))
    with pytest.raises(ConfigError, match="clockwise"):
        gmshmesh.build_domain(cfg, FlowDomain(segments=rev, throat=good.throat, stroke=good.stroke), tmp_path)
    segs = list(good.segments)
    segs[0] = ("inlet", ((-1e-3, -12e-3), (8e-3, -12e-3)))
    segs[5] = ("axis", ((0.0, 0.2e-3), (-1e-3, -12e-3)))
    with pytest.raises(ConfigError, match="r < 0"):
        gmshmesh.build_domain(cfg, FlowDomain(segments=tuple(segs), throat=good.throat, stroke=good.stroke), tmp_path)


def test_unresolvable_gap_is_refused_before_meshing(tmp_path, cfg):
    # a 0.5 um film under the 3 mm land of the disc: ~70k boundary edges, ~10^6 cells
    with pytest.raises(ConfigError, match=r"gap of 5e-07 m with 8 cells across needs ~[\d,]+ cells \(limit 250,000\)"):
        gmshmesh.build_domain(cfg, disc_domain(0.5e-6), tmp_path)
    assert not (tmp_path / "constant" / "polyMesh").exists()


def test_repeated_points_are_dropped(tmp_path, cfg):
    good = disc_domain(0.2e-3)
    segs = list(good.segments)
    segs[2] = ("chamber", ((16e-3, 0.0), (16e-3, 0.0), (16e-3, 5e-3), (16e-3, 15e-3)))
    res = gmshmesh.build_domain(cfg, FlowDomain(segments=tuple(segs), throat=good.throat, stroke=good.stroke), tmp_path)
    assert res["check_mesh_ok"]


def test_failed_check_mesh_raises_and_leaves_no_mesh(tmp_path, cfg, monkeypatch):
    dom = disc_domain(0.2e-3)
    gmshmesh.build_domain(cfg, dom, tmp_path)
    assert (tmp_path / "constant" / "polyMesh" / "faces").is_file()
    real = gmshmesh.parse_check_mesh

    def failing(text):
        return {**real(text), "check_mesh_ok": False, "failed_checks": ["***High aspect ratio cells found"]}
    monkeypatch.setattr(gmshmesh, "parse_check_mesh", failing)
    with pytest.raises(CaseFailedError, match="High aspect ratio.*log.checkMesh"):
        gmshmesh.build_domain(cfg, dom, tmp_path)
    assert not (tmp_path / "constant" / "polyMesh").exists()
    assert json.loads((tmp_path / "mesh.json").read_text())["check_mesh_ok"] is False
    assert not list(tmp_path.glob(".gmsh.*"))


def test_gmsh_failure_is_one_line_and_finalises(tmp_path, cfg, monkeypatch):
    import gmsh

    def boom(*args):
        raise Exception("Some curve loop is wrong\nsecond line")
    monkeypatch.setattr(gmshmesh, "_mesh_2d_model", boom)
    with pytest.raises(CaseFailedError, match="gmsh could not mesh .*curve loop is wrong.*log.gmsh") as e:
        gmshmesh.build_domain(cfg, disc_domain(0.2e-3), tmp_path)
    assert "\n" not in str(e.value)
    assert not gmsh.isInitialized()
    assert not (tmp_path / "constant" / "polyMesh").exists() and not list(tmp_path.glob(".gmsh.*"))


def test_two_meshes_at_once_from_threads(tmp_path, cfg):
    with ThreadPoolExecutor(2) as pool:
        res = list(pool.map(lambda x: gmshmesh.build_domain(cfg, disc_domain(x), tmp_path / f"{x:g}"), (0.2e-3, 0.6e-3)))
    assert all(r["check_mesh_ok"] for r in res) and res[0]["cells"] != res[1]["cells"]


def test_two_strokes_never_share_a_topology(cone):
    (_, _, a), (_, _, b) = cone[0.05e-3], cone[0.85e-3]
    assert a["counts"]["topology"] != b["counts"]["topology"]


# ------------------------------------------------------------ a real solve against blockMesh

SOLVER = {"solver.max_iterations": 1500, "solver.min_iterations": 100, "solver.window": 100,
          "solver.tolerance": 1e-3, "solver.max_spread": 0.05, "solver.turbulence": "kOmegaSST",
          "solver.stop_rule": "window", "mesh.refinement": 0.4, "mesh.cells_across_gap": 10}


@pytest.mark.cfd
def test_simplefoam_on_gmsh_mesh_matches_blockmesh(tmp_path):
    """The reference cone at 0.4 mm, 12 bar on the gmsh and on the blockMesh wedge (both coarse,
    refinement 0.4; solved side by side): the same flow and poppet force within 3 %
    (measured: flow -1.6 %, force -0.05 %, both converged in ~200 iterations)."""
    cfg = valvelut.config.load(overrides=SOLVER)
    x, dp = 0.4e-3, 12e5

    def point(which):
        root = tmp_path / which
        if which == "gmsh":
            gmshmesh.build_domain(cfg, cone_domain(cfg, x), root / "mesh")
        else:
            mesh.build(cfg, x, root / "mesh")
        solve.setup(cfg, root / "mesh", dp, root / "case")
        return solve.run(cfg, root / "case"), post.point(cfg, root / "case")

    with ThreadPoolExecutor(2) as pool:
        (rg, pg), (rb, pb) = pool.map(point, ("gmsh", "block"))
    assert rg["status"] == "converged", rg["reason"]
    assert rg["iterations"] < cfg["solver"]["max_iterations"]
    assert math.isfinite(pg["flow_rate"]) and pg["flow_rate"] > 0 and abs(pg["flow_imbalance"]) < 5e-3
    assert pg["flow_rate"] == pytest.approx(pb["flow_rate"], rel=0.03)
    assert pg["force_axial"] == pytest.approx(pb["force_axial"], rel=0.03)
