"""valvelut.pipeline.snappy: the revolved patch surfaces close the fluid domain of the wedge's profile (also with
an eccentric poppet); the snappyHexMesh quarter body builds (a closed gap is a one-line error), and small
3-D cases run through the wedge's set-up and post-processing: the quarter body, and the half body with
the poppet off the axis, which gives the lateral force (real OpenFOAM, marked cfd)."""
from __future__ import annotations

import math

import numpy as np
import pytest

import valvelut.config
from valvelut.pipeline import foam, geometry, snappy

import trimesh  # noqa: E402 - a dependency: a missing one fails, not skips


@pytest.fixture(scope="module")
def cfg():
    return valvelut.config.load()


@pytest.mark.parametrize("x", [0.1e-3, 0.85e-3])
def test_patch_surfaces_close_the_fluid_domain(cfg, tmp_path, x):
    areas = snappy.write_surfaces(cfg, x, tmp_path, sections=96)
    tri = tmp_path / "constant" / "triSurface"
    parts = [trimesh.load(tri / f"{n}.stl") for n in snappy.PATCH_TYPES]
    u = trimesh.util.concatenate(parts)
    u.merge_vertices()
    assert u.is_watertight
    prof = geometry.profile(cfg, x)
    # polygonal revolution: volume low by ~ (1 - sin(2 pi/n)/(2 pi/n))
    n = 96
    factor = math.sin(2 * math.pi / n) / (2 * math.pi / n)
    assert abs(u.volume) == pytest.approx(prof.fluid_volume * factor, rel=2e-3)
    rs = prof.seat_radius
    assert areas["inlet"] == pytest.approx(math.pi * rs ** 2 * factor, rel=1e-3)
    ring = trimesh.load(tri / "gapzone.stl")
    assert ring.is_watertight and ring.volume > 0


def test_eccentric_poppet_surfaces_still_close_the_domain(cfg, tmp_path):
    """The poppet moved 0.2 mm along x, the outlet annulus' inner edge with it: still watertight, the
    same fluid volume (a rigid move inside the chamber), the poppet's surface centred on x = e."""
    e = 0.2e-3
    snappy.write_surfaces(cfg, 0.85e-3, tmp_path, sections=96, eccentricity=e)
    tri = tmp_path / "constant" / "triSurface"
    parts = {n: trimesh.load(tri / f"{n}.stl") for n in snappy.PATCH_TYPES}
    u = trimesh.util.concatenate(list(parts.values()))
    u.merge_vertices()
    assert u.is_watertight
    n = 96
    factor = math.sin(2 * math.pi / n) / (2 * math.pi / n)
    assert abs(u.volume) == pytest.approx(geometry.profile(cfg, 0.85e-3).fluid_volume * factor, rel=2e-3)
    assert parts["poppet"].vertices[:, 0].mean() == pytest.approx(e, abs=1e-9)
    assert abs(parts["seat"].vertices[:, 0].mean()) < 1e-9
    text, n_half = snappy.background_dict(cfg, 0.85e-3, 1e-3, "half")
    n_quarter = snappy.background_dict(cfg, 0.85e-3, 1e-3)[1]
    assert "symy" in text and "symx" not in text and n_half == 2 * n_quarter
    text, n_full = snappy.background_dict(cfg, 0.85e-3, 1e-3, "full")
    assert "symmetryPlane" not in text and n_full == 4 * n_quarter
    x, y, _ = snappy.location_in_mesh(cfg, 0.85e-3, "half", e)
    assert y > 0 and math.hypot(x - e, y) > geometry.profile(cfg, 0.85e-3).poppet_radius


def test_gap_ring_contains_gap_line(cfg):
    x = 0.4e-3
    ring = np.array(snappy.gap_ring(cfg, x))
    P = geometry.profile(cfg, x).points
    for name in ("S", "G"):
        r, z = P[name]
        assert ring[:, 0].min() < r < ring[:, 0].max() and ring[:, 1].min() < z < ring[:, 1].max()


def test_background_and_dict(cfg):
    text, n = snappy.background_dict(cfg, 0.85e-3, 1e-3)
    assert "symmetryPlane" in text and n > 1000
    d = snappy.snappy_dict(cfg, 0.85e-3, gap_level=3, surface_level=2, feature_level=3)
    loc = [float(v) for v in d["castellatedMeshControls"]["locationInMesh"].strip("()").split()]
    r = math.hypot(loc[0], loc[1])
    prof = geometry.profile(cfg, 0.85e-3)
    assert prof.poppet_radius < r < prof.chamber_radius and loc[0] > 0 and loc[1] > 0
    assert set(d["castellatedMeshControls"]["refinementSurfaces"]) == set(snappy.PATCH_TYPES)


def test_prism_layers_are_asked_for_on_seat_and_poppet_and_their_coverage_is_read(cfg, tmp_path):
    d0 = snappy.snappy_dict(cfg, 0.85e-3, gap_level=4, surface_level=2, feature_level=3)
    assert d0["addLayers"] == "false" and d0["addLayersControls"]["layers"] == {}
    d3 = snappy.snappy_dict(cfg, 0.85e-3, gap_level=4, surface_level=2, feature_level=3, layers=3)
    assert d3["addLayers"] == "true"
    assert d3["addLayersControls"]["layers"] == {"seat": {"nSurfaceLayers": 3}, "poppet": {"nSurfaceLayers": 3}}
    # the layer summary table as snappyHexMesh v1912 prints it (two tables: the last one counts)
    table = """patch  faces    layers   overall thickness
                         [m]       [%]
-----  -----    ------   ---       ---
{rows}
"""
    log = tmp_path / "log.snappyHexMesh"
    log.write_text("Doing initial layer pass\n" + table.format(rows="poppet 16914    1.5      5e-05     40\n")
                   + "Layer addition iteration 1\n"
                   + table.format(rows="poppet 16914    2.98     0.000139  98.2    \nseat   17029    2.9      0.000132  95      ")
                   + "\nLayer mesh : cells:355299  faces:1115405  points:409767\n")
    cov = snappy._layer_coverage(log)
    assert cov == {"poppet": {"faces": 16914, "layers": 2.98, "thickness_m": 0.000139, "thickness_fraction": 98.2},
                   "seat": {"faces": 17029, "layers": 2.9, "thickness_m": 0.000132, "thickness_fraction": 95.0}}
    assert snappy._layer_coverage(tmp_path / "missing.log") == {}


@pytest.mark.slow  # 11-29 s: moved from the default run (issue 23 keeps it within 15 minutes)
@pytest.mark.cfd
@pytest.mark.skipif(not foam.available(), reason="OpenFOAM not installed")
def test_snappy_quarter_mesh_builds_and_a_closed_gap_is_a_one_line_error(cfg, tmp_path):
    """At 0.85 mm the gap is 0.6 mm wide: level 3 on a 2 mm background (0.25 mm cells) keeps it open and
    the whole fluid volume; level 2 (0.5 mm cells) closes it, snappyHexMesh cuts the inlet bore away,
    and build says so in one line instead of leaving a mesh without an inlet."""
    from valvelut.errors import CaseFailedError

    info = snappy.build(cfg, 0.85e-3, tmp_path / "m", background=2e-3, gap_level=3, surface_level=1, feature_level=2)
    assert info["cells"] > 1000 and info["check_mesh_ok"]
    assert info["volume"] == pytest.approx(info["volume_expected"], rel=0.01)
    from valvelut.pipeline import solve

    patches = solve.read_boundary(tmp_path / "m")
    for name in ("inlet", "outlet", "poppet", "seat", "chamber", "symx", "symy"):
        assert name in patches and patches[name]["nFaces"] > 0, name
    assert (tmp_path / "m" / "mesh.json").is_file()
    with pytest.raises(CaseFailedError, match=r"lost the inlet patch.*raise the gap level") as exc:
        snappy.build(cfg, 0.85e-3, tmp_path / "c", background=2e-3, gap_level=2, surface_level=1, feature_level=2)
    assert "\n" not in str(exc.value)
    assert not (tmp_path / "c" / "mesh.json").exists()


@pytest.mark.cfd
@pytest.mark.slow  # over a minute: the default run stays within 15 minutes (README)
@pytest.mark.skipif(not foam.available(), reason="OpenFOAM not installed")
def test_3d_quarter_and_wedge_through_the_same_set_up_and_post_processing(tmp_path):
    """The 3-D path end to end on a small mesh (`valvelut study snappy` without the CLI): snappyHexMesh
    quarter body, simpleFoam, the wedge's post-processing with the quarter's 360-degree factor (4).  On this
    coarse mesh (2 mm background, level 3 at the gap: 2.4 cells across it) Cd and force are only checked to
    agree with the coarse wedge within 10 % / 3 % (measured: −3.6 % / −0.25 %): what would be wrong is a factor (the 360-degree scaling,
    a patch left out of the force), not the last percent; the 2 % comparison is the study of
    docs/cfd_fidelity.md section 5."""
    from valvelut.pipeline import study

    cfg = valvelut.config.apply_overrides(valvelut.config.load(), {
        "mesh.refinement": 1.0, "solver.max_iterations": 300, "solver.coarse_start": 0.0,
        "uncertainty.mesh_study": "", "uncertainty.path_study": "", "uncertainty.fine_mesh_study": "",
        "uncertainty.model_study": ""})
    rec = study.compare_3d(cfg, 0.85e-3, 15e5, background=2e-3, gap_level=3, feature_level=2, root=tmp_path,
                           out=tmp_path / "snappy.json", log=lambda *a: None)
    m3 = rec["mesh_3d"]
    assert m3["check_mesh_ok"] and m3["scale_to_360"] == 4
    w, s = rec["wedge"], rec["snappy"]
    assert s["cells"] > w["cells"] and s["iterations"] > 0 and rec["cpu_3d"] > 0 and rec["cpu_wedge"] > 0
    assert abs(rec["d_cd"]) < 0.10, rec["d_cd"]
    assert abs(rec["d_force"]) < 0.03, rec["d_force"]
    # the force is mostly dp times the seat area: a wrong 360-degree factor or a lost patch shows at once
    a_seat = math.pi * cfg["geometry"]["seat_diameter"] ** 2 / 4
    assert 0.7 < s["force_axial"] / (15e5 * a_seat) < 1.1
    assert (tmp_path / "snappy.json").is_file()


@pytest.mark.cfd
@pytest.mark.slow  # 3-D snappyHexMesh runs of 1-3 min: the default run keeps the quarter/wedge one (issue 21's budget)
@pytest.mark.skipif(not foam.available(), reason="OpenFOAM not installed")
def test_eccentric_poppet_on_the_half_body_feels_a_centring_lateral_force(tmp_path):
    """A geometry the wedge cannot represent: the poppet 0.2 mm off the axis at 0.85 mm stroke (gap
    0.46 mm on the +x side, 0.74 mm opposite), half body with the y = 0 symmetry plane, 15 bar.  The
    fluid pushes the poppet back toward the axis: the converging gap's classic centring force
    (measured -3.5 N, 0.74 % of the axial force, on this 49,200-cell mesh, -4.4 N at gap level 4; the
    concentric half body gives +0.33 N, the mesh's own asymmetry, so the threshold is 1 N), the axial
    force as the wedge's within 3 % (docs/cfd_fidelity.md 5b)."""
    from valvelut.pipeline import study

    cfg = valvelut.config.apply_overrides(valvelut.config.load(), {
        "mesh.refinement": 1.0, "solver.max_iterations": 300, "solver.coarse_start": 0.0,
        "uncertainty.mesh_study": "", "uncertainty.path_study": "", "uncertainty.fine_mesh_study": "",
        "uncertainty.model_study": ""})
    rec = study.compare_3d(cfg, 0.85e-3, 15e5, background=2e-3, gap_level=3, feature_level=2, root=tmp_path,
                           body="half", eccentricity=0.2e-3, log=lambda *a: None)
    m3 = rec["mesh_3d"]
    assert m3["check_mesh_ok"] and m3["scale_to_360"] == 2 and m3["body"] == "half"
    assert m3["volume"] == pytest.approx(m3["volume_expected"], rel=0.01)
    assert m3["gap_min"] == pytest.approx(m3["gap"] - 0.2e-3 * math.cos(math.radians(45.0)))
    lat = rec["force_lateral"]
    assert lat["y"] == 0.0 and lat["x"] < -1.0, lat  # toward -x: back to the axis
    assert lat["per_axial"] < 0.05
    assert abs(rec["d_force"]) < 0.03 and abs(rec["d_cd"]) < 0.10, (rec["d_force"], rec["d_cd"])


def _cad_folder(cfg, tmp_path, eccentricity=0.2e-3):
    """The valve's surfaces as a CAD export would give them: one STL per patch, in millimetres."""
    snappy.write_surfaces(cfg, 0.85e-3, tmp_path / "gen", sections=96, eccentricity=eccentricity)
    cad = tmp_path / "cad"
    cad.mkdir()
    for n in snappy.PATCH_TYPES:
        m = trimesh.load(tmp_path / "gen" / "constant" / "triSurface" / f"{n}.stl")
        m.apply_scale(1e3)
        m.export(cad / f"{n}.stl")
    return cad


def test_cad_surfaces_are_imported_in_metres_and_a_point_inside_them_is_found(cfg, tmp_path):
    cad = _cad_folder(cfg, tmp_path)
    imp = snappy.import_surfaces(cad, tmp_path / "case", scale=1e-3)
    n = 96
    factor = math.sin(2 * math.pi / n) / (2 * math.pi / n)
    assert imp["open_edges"] == 0 and not imp["gapzone"]
    assert imp["volume"] == pytest.approx(geometry.profile(cfg, 0.85e-3).fluid_volume * factor, rel=2e-3)
    rs = geometry.profile(cfg, 0.85e-3).seat_radius
    assert imp["areas"]["inlet"] == pytest.approx(math.pi * rs ** 2 * factor, rel=1e-3)
    written = trimesh.load(tmp_path / "case" / "constant" / "triSurface" / "poppet.stl")
    assert written.bounds[1][2] == pytest.approx(cfg["geometry"]["chamber_length"], rel=1e-6)  # metres
    u = imp["mesh"]
    w = snappy.winding_number(u.vertices, u.faces, np.array([[0, 0, -0.01], [0.01, 0, 0.01], [0, 0, 0.05]]))
    np.testing.assert_allclose(np.abs(w), [1, 0, 0], atol=1e-6)  # inlet bore: fluid; inside the poppet; outside
    x, y, z = snappy.interior_point(u, "half")
    assert y > 0 and abs(snappy.winding_number(u.vertices, u.faces, np.array([[x, y, z]]))[0]) > 0.99


def test_cad_surfaces_bad_input_is_a_one_line_error(cfg, tmp_path):
    # a user's mistake (a missing or unreadable file, a wrong scale): exit 2, not a failed computation
    from valvelut.errors import ConfigError, DataFileError

    cad = _cad_folder(cfg, tmp_path)
    (cad / "seat.stl").rename(tmp_path / "seat.stl")
    with pytest.raises(DataFileError, match=r"seat\.stl missing \(one STL per patch"):
        snappy.import_surfaces(cad, tmp_path / "c1")
    (cad / "seat.stl").write_text("solid broken\n facet normal 0 0 1\n  outer loop\n   vertex 0 0 nan\n")
    with pytest.raises(DataFileError, match=r"seat\.stl: (not a readable STL|no triangles)"):
        snappy.import_surfaces(cad, tmp_path / "c2")
    assert not (tmp_path / "c2" / "constant" / "triSurface").exists()  # nothing written from a bad set
    with pytest.raises(ConfigError, match="surface scale"):
        snappy.import_surfaces(cad, tmp_path / "c3", scale=float("nan"))
    with pytest.raises(DataFileError, match="folder not found"):
        snappy.import_surfaces(tmp_path / "nowhere", tmp_path / "c4")
    # a surface with a hole: no inside to find without a location, said before anything is meshed
    (tmp_path / "seat.stl").replace(cad / "seat.stl")
    # surfaces in mm read as metres: a thousand times the valve, said before anything is meshed
    with pytest.raises(ConfigError, match=r"wrong scale \(STL in mm: 1e-3, in m: 1\)"):
        snappy.build(cfg, 0.85e-3, tmp_path / "big", background=2e-3, body="half", surfaces=cad, surface_scale=1.0)
    assert not (tmp_path / "big" / "constant" / "triSurface").exists()
    m = trimesh.load(cad / "outlet.stl")
    m.update_faces(np.arange(len(m.faces)) % 2 == 0)
    m.export(cad / "outlet.stl")
    with pytest.raises(DataFileError, match=r"not closed edge to edge \(\d+ open edges\).*give the location") as e:
        snappy.build(cfg, 0.85e-3, tmp_path / "m", background=2e-3, body="half", surfaces=cad, surface_scale=1e-3)
    assert "\n" not in str(e.value) and not (tmp_path / "m" / "constant" / "polyMesh").exists()


@pytest.mark.cfd
@pytest.mark.slow  # 3-D snappyHexMesh runs of 1-3 min: the default run keeps the quarter/wedge one (issue 21's budget)
@pytest.mark.skipif(not foam.available(), reason="OpenFOAM not installed")
def test_cad_surfaces_mesh_like_the_revolved_profile_and_a_leak_is_caught(cfg, tmp_path):
    """The eccentric poppet's surfaces exported in mm and imported (no gapzone.stl: the valve file's gap
    ring refines the gap) mesh to the fluid volume they enclose, with every patch; with a quarter of the
    outlet's triangles gone, snappyHexMesh meshes the space outside the valve through the holes, and
    build says so in one line."""
    from valvelut.errors import CaseFailedError

    cad = _cad_folder(cfg, tmp_path)
    info = snappy.build(cfg, 0.85e-3, tmp_path / "m", background=2e-3, gap_level=3, surface_level=1, feature_level=2,
                        body="half", surfaces=cad, surface_scale=1e-3)
    assert info["check_mesh_ok"] and info["surfaces"]["open_edges"] == 0
    assert info["surfaces"]["gapzone"] == "the valve's gap ring"
    assert info["volume"] == pytest.approx(info["volume_expected"], rel=0.01)
    from valvelut.pipeline import solve

    patches = solve.read_boundary(tmp_path / "m")
    assert set(patches) == {*snappy.PATCH_TYPES, "symy"} and all(p["nFaces"] > 0 for p in patches.values())
    m = trimesh.load(cad / "outlet.stl")
    m.update_faces(np.arange(len(m.faces)) % 4 != 0)
    m.export(cad / "outlet.stl")
    loc = tuple(info["surfaces"]["location"])
    with pytest.raises(CaseFailedError, match=r"reaches the background box \(\d+ faces\).*close the surfaces") as e:
        snappy.build(cfg, 0.85e-3, tmp_path / "leak", background=2e-3, gap_level=3, surface_level=1, feature_level=2,
                     body="half", surfaces=cad, surface_scale=1e-3, location=loc)
    assert "\n" not in str(e.value) and not (tmp_path / "leak" / "mesh.json").exists()
