"""pipeline.snappy: the revolved patch surfaces close the fluid domain of the wedge's profile; the
snappyHexMesh quarter body builds (marked cfd + slow)."""
from __future__ import annotations

import math

import numpy as np
import pytest

import valvelut.config
from pipeline import foam, geometry, snappy

trimesh = pytest.importorskip("trimesh")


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


@pytest.mark.cfd
@pytest.mark.slow
@pytest.mark.skipif(not foam.available(), reason="OpenFOAM not installed")
def test_snappy_quarter_mesh_builds(cfg, tmp_path):
    info = snappy.build(cfg, 0.85e-3, tmp_path / "m", background=2e-3, gap_level=2, surface_level=1)
    assert info["cells"] > 1000
    assert info["volume"] == pytest.approx(info["volume_expected"], rel=0.05)
    from pipeline import solve

    patches = solve.read_boundary(tmp_path / "m")
    for name in ("inlet", "outlet", "poppet", "seat", "chamber", "symx", "symy"):
        assert name in patches and patches[name]["nFaces"] > 0, name
