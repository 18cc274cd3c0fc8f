"""3-D check of the 2-D wedge: the revolved valve surfaces (trimesh) meshed with snappyHexMesh.

The 3-D domain is a quarter of the body (x >= 0, y >= 0; the flow is axisymmetric without swirl, so
the two cut planes are exact ``symmetryPlane`` patches): a blockMesh box around it is castellated and
snapped to one STL per patch, revolved from the same :func:`valvelut.pipeline.geometry.profile` as the wedge:

    inlet    disc z = -inlet_length, r < R_s
    seat     bore wall r = R_s and seat face z = 0 out to R_c
    chamber  wall r = R_c
    outlet   annulus z = chamber_length, R_p < r < R_c
    poppet   cone (T -> B) and cylinder r = R_p up to the outlet

so the patch names are the wedge's and :mod:`valvelut.pipeline.solve` / :mod:`valvelut.pipeline.post` run unchanged
(``mesh.json`` carries ``scale_to_360`` = 4 and ``wedge_angle_deg`` = 90).  The gap is refined by a
closed ring (``gapzone.stl``, a revolved rectangle around the seat edge S and the cone opposite it)
to level ``gap_level``; the seat edge and the cone corners are feature edges (surfaceFeatureExtract).

``build(cfg, stroke, case_dir, background=..., gap_level=..., surface_level=...) -> dict`` writes and
runs blockMesh, surfaceFeatureExtract, snappyHexMesh -overwrite and checkMesh, and returns (and
writes) ``mesh.json`` like :func:`valvelut.pipeline.mesh.build`.

Geometries that are not axisymmetric: ``body`` "half" (y >= 0, one symmetry plane ``symy``,
``scale_to_360`` 2) or "full" (no symmetry, 1) with ``eccentricity`` e [m], the poppet displaced by e
along x in its guide clearance: the gap is h - e cos(alpha) on the +x side and h + e cos(alpha) on the
-x side (h the concentric gap, alpha the cone half angle), and the fluid pushes the poppet sideways
(``force_x`` of the forces function object, which the wedge and the quarter cannot have).  The
outlet annulus follows the displaced poppet, so the surfaces still close the domain.
"""
from __future__ import annotations

import json
import math
import re
import shutil
import time
from pathlib import Path

import numpy as np

from valvelut.errors import CaseFailedError, ConfigError, DataFileError

from . import foam
from .casedir import read_boundary
from .geometry import profile
from .mesh import CONTROL_DICT, FV_SCHEMES, FV_SOLUTION, parse_check_mesh

SECTIONS = 192  # revolution segments (quarter: 48) -- facets 0.3 mm long at the 19 mm seat
PATCH_TYPES = {"inlet": "patch", "outlet": "patch", "poppet": "wall", "seat": "wall", "chamber": "wall"}
# body -> (360-degree factor, symmetry planes kept): x >= 0 (symx) and y >= 0 (symy)
BODIES = {"quarter": (4.0, ("symx", "symy")), "half": (2.0, ("symy",)), "full": (1.0, ())}
MAX_ECCENTRICITY_GAP = 0.5  # the displaced cone keeps at least half of the concentric gap


def check_body(cfg: dict, stroke: float, body: str, eccentricity: float) -> None:
    """CaseFailedError (one line) for an unknown body, or an eccentricity the body or the gap cannot hold."""
    if body not in BODIES:
        raise ConfigError(f"snappy: unknown body {body!r} (one of {', '.join(BODIES)})")
    e = float(eccentricity)
    if not math.isfinite(e) or e < 0:
        raise ConfigError(f"snappy: eccentricity {eccentricity!r} m must be finite and >= 0 (the poppet is moved along +x)")
    if e == 0:
        return
    if body == "quarter":
        raise ConfigError("snappy: an eccentric poppet breaks the quarter body's x = 0 symmetry: use body half or full")
    p = profile(cfg, stroke)
    cos_a = math.cos(math.radians(cfg["geometry"]["cone_half_angle_deg"]))
    if e * cos_a > MAX_ECCENTRICITY_GAP * p.gap:
        raise ConfigError(
            f"snappy: eccentricity {e * 1e3:.3g} mm narrows the {p.gap * 1e3:.3g} mm gap at stroke {stroke * 1e3:.3g} mm "
            f"to {(p.gap - e * cos_a) * 1e3:.3g} mm on one side: at most {MAX_ECCENTRICITY_GAP * p.gap / cos_a * 1e3:.3g} mm "
            f"({MAX_ECCENTRICITY_GAP:g} of the gap)")
    if e >= 0.5 * (p.chamber_radius - p.poppet_radius):
        raise ConfigError(f"snappy: eccentricity {e * 1e3:.3g} mm brings the poppet within half the annulus of "
                              f"the chamber wall ({(p.chamber_radius - p.poppet_radius) * 1e3:.3g} mm wide)")


def patch_profiles(cfg: dict, stroke: float) -> dict[str, list[tuple[float, float]]]:
    """(r, z) polylines of each patch, revolved about z into its surface (the points of the poppet,
    and the outlet's inner edge on it, move with an eccentric poppet: :func:`patch_shifts`)."""
    p = profile(cfg, stroke)
    P = p.points
    if p.stem_radius > 0:
        raise ConfigError("snappy: a stem (balanced poppet) is not supported by the 3-D path yet")
    return {
        "inlet": [(0.0, -p.inlet_length), P["A1"]],
        "seat": [P["A1"], P["S"], P["E"]],
        "chamber": [P["E"], P["Ft"]],
        "outlet": [P["Ft"], P["Bt"]],
        "poppet": [P["Bt"], P["B"], P["T"]],
    }


def patch_shifts(eccentricity: float) -> dict[str, list[float]]:
    """Per patch, the x displacement of each point of :func:`patch_profiles`: the poppet moves as a
    whole, the outlet annulus' inner edge (Bt) with it."""
    e = float(eccentricity)
    return {"inlet": [0.0, 0.0], "seat": [0.0, 0.0, 0.0], "chamber": [0.0, 0.0], "outlet": [0.0, e],
            "poppet": [e, e, e]}


def revolve_open(rz, sections: int = SECTIONS, shift=None):
    """Revolve an open (r, z) polyline about z into a trimesh surface (no caps); ``shift[i]`` moves the
    circle of point i along x (an eccentric part)."""
    import trimesh

    rz = np.asarray(rz, dtype=float)
    dx = np.zeros(len(rz)) if shift is None else np.asarray(shift, dtype=float)
    th = np.linspace(0.0, 2 * math.pi, sections, endpoint=False)
    verts, index = [], {}
    for i, (r, z) in enumerate(rz):
        if r == 0.0:
            index[i] = [len(verts)] * sections
            verts.append((dx[i], 0.0, z))
        else:
            index[i] = list(range(len(verts), len(verts) + sections))
            verts += [(dx[i] + r * math.cos(t), r * math.sin(t), z) for t in th]
    faces = []
    for i in range(len(rz) - 1):
        a, b = index[i], index[i + 1]
        for j in range(sections):
            k = (j + 1) % sections
            for tri in ((a[j], a[k], b[k]), (a[j], b[k], b[j])):
                if len(set(tri)) == 3:
                    faces.append(tri)
    m = trimesh.Trimesh(np.array(verts), np.array(faces), process=True)
    return m


def gap_ring(cfg: dict, stroke: float, margin: float | None = None) -> list[tuple[float, float]]:
    """Closed (r, z) rectangle around the gap line S-G, ``margin`` (default 2 gaps + 0.5 mm) each side."""
    p = profile(cfg, stroke)
    S, G = p.points["S"], p.points["G"]
    m = margin if margin is not None else 2 * p.gap + 0.5e-3
    r0, r1 = min(S[0], G[0]) - m, max(S[0], G[0]) + m
    z0, z1 = min(S[1], G[1]) - m, max(S[1], G[1]) + m
    return [(r0, z0), (r1, z0), (r1, z1), (r0, z1), (r0, z0)]


def write_surfaces(cfg: dict, stroke: float, case_dir: Path, sections: int = SECTIONS,
                   ring_margin: float | None = None, eccentricity: float = 0.0) -> dict[str, float]:
    """constant/triSurface/<patch>.stl and gapzone.stl; returns each surface's area [m2]."""
    tri = case_dir / "constant" / "triSurface"
    tri.mkdir(parents=True, exist_ok=True)
    areas = {}
    shifts = patch_shifts(eccentricity)
    for name, rz in patch_profiles(cfg, stroke).items():
        m = revolve_open(rz, sections, shifts[name])
        m.export(tri / f"{name}.stl", file_type="stl_ascii")
        areas[name] = float(m.area)
    write_gap_ring(cfg, stroke, tri, sections, ring_margin)
    return areas


def write_gap_ring(cfg: dict, stroke: float, tri: Path, sections: int = SECTIONS,
                   ring_margin: float | None = None) -> None:
    """tri/gapzone.stl: the closed ring around the gap (:func:`gap_ring` revolved), outward normals."""
    ring = revolve_open(gap_ring(cfg, stroke, ring_margin), sections)  # closed loop -> closed ring
    ring.merge_vertices()
    if ring.volume < 0:
        ring.invert()
    ring.export(tri / "gapzone.stl", file_type="stl_ascii")


def import_surfaces(src_dir: str | Path, case_dir: Path, scale: float = 1.0) -> dict:
    """Surfaces of a valve from CAD instead of the revolved profile: ``src_dir`` holds one STL per
    patch (inlet, seat, chamber, outlet, poppet: the wedge's patch names, so set-up and
    post-processing run unchanged) and optionally ``gapzone.stl`` (a closed body around the gap to
    refine in), in units of ``scale`` m (1e-3: mm).  Written to constant/triSurface in metres.
    Returns {"areas", "volume" (m3, None when the surfaces are not one closed body edge to edge, as
    CAD exports per face often are: snappyHexMesh does not need that, the leak check after meshing
    does the rest), "bounds" (2 x 3, m), "open_edges", "gapzone" (bool), "mesh" (the union)}."""
    import trimesh

    src = Path(src_dir)
    if not src.is_dir():
        raise DataFileError(f"{src}: surface folder not found")
    if not (math.isfinite(scale) and scale > 0):
        raise ConfigError(f"surface scale {scale!r} must be finite and > 0 (m per STL unit)")
    missing = [f"{n}.stl" for n in PATCH_TYPES if not (src / f"{n}.stl").is_file()]
    if missing:
        raise DataFileError(f"{src}: {', '.join(missing)} missing (one STL per patch: {', '.join(PATCH_TYPES)})")
    tri = case_dir / "constant" / "triSurface"
    parts, areas = {}, {}
    names = [*PATCH_TYPES, *(["gapzone"] if (src / "gapzone.stl").is_file() else [])]
    for n in names:
        f = src / f"{n}.stl"
        try:
            m = trimesh.load(f, file_type="stl", force="mesh")
        except Exception as e:  # noqa: BLE001 - any parse failure is the file's fault
            raise DataFileError(f"{f}: not a readable STL ({type(e).__name__}: {e})") from None
        if not len(m.faces) or not np.isfinite(m.vertices).all():
            raise DataFileError(f"{f}: no triangles, or a coordinate that is not a finite number")
        m.apply_scale(scale)
        parts[n] = m
        areas[n] = float(m.area)
    tri.mkdir(parents=True, exist_ok=True)
    for n, m in parts.items():  # written only once every file has been read
        m.export(tri / f"{n}.stl", file_type="stl_ascii")
    union = trimesh.util.concatenate([parts[n] for n in PATCH_TYPES])
    union.merge_vertices()
    open_edges = len(trimesh.grouping.group_rows(union.edges_sorted, require_count=1))
    closed = union.is_watertight
    return {"areas": {n: areas[n] for n in PATCH_TYPES}, "volume": abs(float(union.volume)) if closed else None,
            "bounds": union.bounds, "open_edges": open_edges, "gapzone": "gapzone" in parts, "mesh": union}


def interior_point(union, body: str = "full", samples: int = 4000, seed: int = 0) -> tuple[float, float, float]:
    """A point well inside a closed surface (the deepest of ``samples`` random points of its box), in
    the part of space ``body`` keeps (y >= 0 for half, x, y >= 0 for quarter): snappyHexMesh's
    locationInMesh for imported surfaces."""
    from scipy.spatial import cKDTree

    lo, hi = union.bounds
    rng = np.random.default_rng(seed)
    pts = lo + (hi - lo) * rng.random((samples, 3))
    sym = BODIES[body][1]
    keep = np.ones(len(pts), bool)
    if "symx" in sym:
        keep &= pts[:, 0] > 0
    if "symy" in sym:
        keep &= pts[:, 1] > 0
    pts = pts[keep]
    inside = pts[np.abs(winding_number(union.vertices, union.faces, pts)) > 0.5]
    if not len(inside):
        raise DataFileError("imported surfaces: no point found inside them (give the location in the fluid)")
    # depth: distance to a dense, even sampling of the surface
    area = float(union.area)
    n = 20000
    tri = union.triangles
    pick = rng.choice(len(tri), n, p=union.area_faces / area)
    u, v = rng.random((2, n))
    flip = u + v > 1
    u[flip], v[flip] = 1 - u[flip], 1 - v[flip]
    surf = tri[pick, 0] + u[:, None] * (tri[pick, 1] - tri[pick, 0]) + v[:, None] * (tri[pick, 2] - tri[pick, 0])
    depth, _ = cKDTree(surf).query(inside)
    return tuple(float(v) for v in inside[int(np.argmax(depth))])


def winding_number(vertices, faces, points, chunk: int = 256) -> np.ndarray:
    """Generalised winding number of a closed triangle surface at ``points`` (1 inside, 0 outside for
    outward normals; the sign flips with the orientation): the solid angles of the triangles seen from
    each point (Van Oosterom and Strackee 1983) over 4 pi."""
    tri = np.asarray(vertices, dtype=float)[np.asarray(faces)]
    out = np.empty(len(points))
    for i in range(0, len(points), chunk):
        p = np.asarray(points[i:i + chunk], dtype=float)[:, None, None, :]
        a, b, c = (tri[None, :, k, :] - p[:, :, 0, :] for k in range(3))
        la, lb, lc = (np.linalg.norm(x, axis=-1) for x in (a, b, c))
        num = np.einsum("ijk,ijk->ij", a, np.cross(b, c))
        den = (la * lb * lc + np.einsum("ijk,ijk->ij", a, b) * lc + np.einsum("ijk,ijk->ij", b, c) * la
               + np.einsum("ijk,ijk->ij", c, a) * lb)
        out[i:i + chunk] = 2.0 * np.arctan2(num, den).sum(axis=1) / (4 * math.pi)
    return out


def background_dict(cfg: dict, stroke: float, cell: float, body: str = "quarter", bounds=None) -> tuple[str, int]:
    """blockMeshDict of the box around the body (quarter: x, y in [0, R_c + cell]; half: x from -(R_c +
    cell); full: y too), z beyond inlet and outlet; the cut planes of the body are symmetry planes.
    ``bounds`` (2 x 3, m): the box around imported surfaces instead (centred on the z axis)."""
    g = cfg["geometry"]
    if bounds is None:
        rc = g["chamber_diameter"] / 2
        lo_z, hi_z = -g["inlet_length"] - 0.5 * cell, g["chamber_length"] + 0.5 * cell
    else:
        (x0, y0, z0), (x1, y1, z1) = np.asarray(bounds, dtype=float)
        rc = max(abs(x0), abs(x1), abs(y0), abs(y1))
        lo_z, hi_z = z0 - 0.5 * cell, z1 + 0.5 * cell
    # the box must not end exactly on the inlet/outlet planes: half a cell beyond
    xy = rc + 1.3 * cell
    n1 = int(math.ceil(xy / cell))
    nz = int(math.ceil((hi_z - lo_z) / cell))
    xy = n1 * cell
    sym = BODIES[body][1]
    x0, nx = (0.0, n1) if "symx" in sym else (-xy, 2 * n1)
    y0, ny = (0.0, n1) if "symy" in sym else (-xy, 2 * n1)
    v = [(x0, y0, lo_z), (xy, y0, lo_z), (xy, xy, lo_z), (x0, xy, lo_z),
         (x0, y0, hi_z), (xy, y0, hi_z), (xy, xy, hi_z), (x0, xy, hi_z)]
    text = foam.FOAM_HEADER.format(cls="dictionary", location="system", obj="blockMeshDict")
    text += "scale 1;\nvertices\n(\n" + "\n".join(f"    ({a:.9g} {b:.9g} {c:.9g})" for a, b, c in v) + "\n);\n"
    text += f"blocks\n(\n    hex (0 1 2 3 4 5 6 7) ({nx} {ny} {nz}) simpleGrading (1 1 1)\n);\nedges\n(\n);\n"
    box = ["(1 2 6 5)", "(3 7 6 2)", "(0 3 2 1)", "(4 5 6 7)"]
    text += "boundary\n(\n"
    for name, face in (("symx", "(0 4 7 3)"), ("symy", "(0 1 5 4)")):
        if name in sym:
            text += f"    {name} {{ type symmetryPlane; faces ({face}); }}\n"
        else:
            box.append(face)
    text += f"    box  {{ type patch; faces ({' '.join(box)}); }}\n);\nmergePatchPairs\n(\n);\n"
    return text, nx * ny * nz


def location_in_mesh(cfg: dict, stroke: float, body: str = "quarter", eccentricity: float = 0.0):
    """A point inside the fluid: in the chamber, halfway between poppet and chamber wall, at 45 deg
    (quarter) or 60 deg (half, full: inside y >= 0 and clear of a poppet moved along +x)."""
    p = profile(cfg, stroke)
    r_in = 0.5 * (p.poppet_radius + p.chamber_radius)
    z_in = 0.5 * (p.z_base + p.chamber_length)
    a = math.pi / 4 if body == "quarter" else math.pi / 3
    x, y = r_in * math.cos(a), r_in * math.sin(a)
    if not math.hypot(x - eccentricity, y) > p.poppet_radius:
        raise ConfigError(f"snappy: no point of the chamber found clear of the poppet moved by {eccentricity * 1e3:.3g} mm")
    return x, y, z_in


def snappy_dict(cfg: dict, stroke: float, gap_level: int, surface_level: int, feature_level: int,
                layers: int = 0, body: str = "quarter", eccentricity: float = 0.0, location=None) -> dict:
    """snappyHexMeshDict.  ``layers`` > 0: that many prism layers on the seat and the poppet (the
    walls whose shear and pressure recovery set Cd and the force), relative sizes, expansion 1.2,
    the outermost layer 0.4 of the wall cell.  ``location``: the point in the fluid (default: in the
    chamber of the valve's profile)."""
    loc = "({:.9g} {:.9g} {:.9g})".format(*(location if location is not None
                                            else location_in_mesh(cfg, stroke, body, eccentricity)))
    geom = {f"{n}.stl": {"type": "triSurfaceMesh", "name": n} for n in PATCH_TYPES}
    geom["gapzone.stl"] = {"type": "triSurfaceMesh", "name": "gapzone"}
    lv = {"inlet": (1, 1), "outlet": (1, 1), "chamber": (1, 1), "seat": (surface_level, surface_level),
          "poppet": (surface_level, surface_level)}
    surfaces = {n: {"level": f"({a} {b})", "patchInfo": {"type": PATCH_TYPES[n]}} for n, (a, b) in lv.items()}
    return {
        "castellatedMesh": "true", "snap": "true", "addLayers": "true" if layers > 0 else "false",
        "geometry": geom,
        "castellatedMeshControls": {
            "maxLocalCells": 2000000, "maxGlobalCells": 4000000, "minRefinementCells": 0,
            "maxLoadUnbalance": 0.1, "nCellsBetweenLevels": 3,
            "features": [{"file": f'"{n}.eMesh"', "level": feature_level} for n in ("seat", "poppet")],
            "refinementSurfaces": surfaces, "resolveFeatureAngle": 30,
            "refinementRegions": {"gapzone": {"mode": "inside", "levels": f"((1e15 {gap_level}))"}},
            "locationInMesh": loc, "allowFreeStandingZoneFaces": "true",
        },
        "snapControls": {"nSmoothPatch": 3, "tolerance": 2.0, "nSolveIter": 50, "nRelaxIter": 5,
                         "nFeatureSnapIter": 10, "implicitFeatureSnap": "false", "explicitFeatureSnap": "true",
                         "multiRegionFeatureSnap": "true"},
        "addLayersControls": {"relativeSizes": "true",
                              "layers": {n: {"nSurfaceLayers": layers} for n in ("seat", "poppet")} if layers > 0 else {},
                              "expansionRatio": 1.2 if layers > 0 else 1.0,
                              "finalLayerThickness": 0.4 if layers > 0 else 0.3, "minThickness": 0.1, "nGrow": 0,
                              "featureAngle": 60, "nRelaxIter": 3, "nSmoothSurfaceNormals": 1,
                              "nSmoothNormals": 3, "nSmoothThickness": 10, "maxFaceThicknessRatio": 0.5,
                              "maxThicknessToMedialRatio": 0.3, "minMedialAxisAngle": 90,
                              "nBufferCellsNoExtrude": 0, "nLayerIter": 50},
        "meshQualityControls": {"maxNonOrtho": 65, "maxBoundarySkewness": 20, "maxInternalSkewness": 4,
                                "maxConcave": 80, "minVol": 1e-18, "minTetQuality": 1e-15, "minArea": -1,
                                "minTwist": 0.02, "minDeterminant": 0.001, "minFaceWeight": 0.05,
                                "minVolRatio": 0.01, "minTriangleTwist": -1, "nSmoothScale": 4,
                                "errorReduction": 0.75, "relaxed": {"maxNonOrtho": 75}},
        "mergeTolerance": 1e-6,
    }


def feature_dict() -> dict:
    return {f"{n}.stl": {"extractionMethod": "extractFromSurface",
                         "extractFromSurfaceCoeffs": {"includedAngle": 150},
                         "subsetFeatures": {"nonManifoldEdges": "no", "openEdges": "yes"},
                         "writeObj": "no"} for n in ("seat", "poppet")}


def build(cfg: dict, stroke: float, case_dir: str | Path, background: float = 1.0e-3, gap_level: int = 3,
          surface_level: int = 2, feature_level: int | None = None, sections: int = SECTIONS,
          ring_margin: float | None = None, layers: int = 0, body: str = "quarter",
          eccentricity: float = 0.0, surfaces: str | Path | None = None, surface_scale: float = 1.0,
          location=None) -> dict:
    """3-D mesh of the valve at ``stroke`` in ``case_dir`` (module docstring): the quarter body, or the
    half or full body with the poppet ``eccentricity`` m off the axis; ``layers`` prism layers on the
    seat and poppet (0: none).  ``surfaces``: a folder of CAD surfaces instead of the revolved
    profile (:func:`import_surfaces`; ``surface_scale`` m per STL unit), meshed around the point
    ``location`` (m; default: found inside them); the valve file still gives the fluid, the stroke and
    the seat diameter Cd is referred to, and its gap ring refines the gap unless a gapzone.stl comes with them."""
    check_body(cfg, stroke, body, eccentricity)
    if surfaces is not None and eccentricity:
        raise ConfigError("snappy: an eccentricity applies to the valve's revolved profile, not to imported surfaces")
    case = Path(case_dir)
    for sub in ("constant/polyMesh", "constant/extendedFeatureEdgeMesh"):
        if (case / sub).exists():
            shutil.rmtree(case / sub)
    (case / "system").mkdir(parents=True, exist_ok=True)
    imported = None
    if surfaces is None:
        areas = write_surfaces(cfg, stroke, case, sections, ring_margin, eccentricity)
    else:
        imported, location = _imported(cfg, stroke, case, surfaces, surface_scale, sections, ring_margin, body,
                                       location)
        areas = imported["areas"]
    text, n_bg = background_dict(cfg, stroke, background, body, None if imported is None else imported["bounds"])
    (case / "system" / "blockMeshDict").write_text(text)
    foam.write_dict(case / "system" / "controlDict", CONTROL_DICT)
    foam.write_dict(case / "system" / "fvSchemes", FV_SCHEMES)
    foam.write_dict(case / "system" / "fvSolution", FV_SOLUTION)
    foam.write_dict(case / "system" / "surfaceFeatureExtractDict", feature_dict())
    foam.write_dict(case / "system" / "snappyHexMeshDict",
                    snappy_dict(cfg, stroke, gap_level, surface_level,
                                feature_level if feature_level is not None else gap_level, layers=layers,
                                body=body, eccentricity=eccentricity, location=location))
    t0 = time.time()
    foam.run("blockMesh", case)
    foam.run("surfaceFeatureExtract", case)
    foam.run("snappyHexMesh", case, ["-overwrite"])
    t_mesh = time.time() - t0
    leak = _drop_patch(case, "box")
    foam.run("checkMesh", case, check=False)
    res = parse_check_mesh((case / "log.checkMesh").read_text(errors="replace"))
    prof = profile(cfg, stroke)
    scale = BODIES[body][0]
    out = {
        "cells": res["cells"], "background_cells": n_bg, "background": background, "gap_level": gap_level,
        "layers": layers, "layer_coverage": _layer_coverage(case / "log.snappyHexMesh") if layers else None,
        "surface_level": surface_level, "ring_margin": ring_margin, "gap_cell": background / 2 ** gap_level,
        "cells_across_gap": prof.gap / (background / 2 ** gap_level),
        "max_non_orthogonality": res["max_non_orthogonality"], "max_skewness": res["max_skewness"],
        "max_aspect_ratio": res["max_aspect_ratio"], "check_mesh_ok": res["check_mesh_ok"],
        "failed_checks": res["failed_checks"], "wedge_angle_deg": 360.0 / scale, "scale_to_360": scale,
        "stroke": float(stroke), "gap": prof.gap, "volume": res["total_volume"],
        "volume_expected": (prof.fluid_volume if imported is None else imported["volume"] or 0.0) / scale,
        "surface_areas": areas, "mesh_time": t_mesh,
        "kind": f"snappy-{body}", "body": body, "eccentricity": float(eccentricity),
        "gap_min": prof.gap - float(eccentricity) * math.cos(math.radians(cfg["geometry"]["cone_half_angle_deg"])),
        "surfaces": None if imported is None else {
            "source": str(Path(surfaces).resolve()), "scale": surface_scale, "open_edges": imported["open_edges"],
            "gapzone": "imported" if imported["gapzone"] else "the valve's gap ring",
            "location": [float(v) for v in location]},
    }
    if leak:
        raise CaseFailedError(
            f"{case}: the 3-D mesh reaches the background box ({leak} faces): the surfaces leave a hole and "
            "snappyHexMesh meshed the space outside the valve too; close the surfaces")
    _check_domain(case, out)
    (case / "mesh.json").write_text(json.dumps(out, indent=2) + "\n")
    return out


def _imported(cfg: dict, stroke: float, case: Path, surfaces, surface_scale: float, sections: int,
              ring_margin: float | None, body: str, location):
    """CAD surfaces for :func:`build`: imported (:func:`import_surfaces`), their scale checked against
    the valve file's body, the valve's gap ring added unless a gapzone.stl comes with them, and the
    point ``location`` found inside them when not given.  Returns (imported, location)."""
    imported = import_surfaces(surfaces, case, surface_scale)
    g = cfg["geometry"]
    size = float(np.max(imported["bounds"][1] - imported["bounds"][0]))
    ref = max(g["chamber_diameter"], g["inlet_length"] + g["chamber_length"])
    if not 0.1 < size / ref < 10.0:
        shutil.rmtree(case / "constant" / "triSurface", ignore_errors=True)
        raise ConfigError(
            f"{surfaces}: the surfaces span {size * 1e3:.4g} mm at --surface-scale {surface_scale:g} m per unit, "
            f"the valve file's body {ref * 1e3:.4g} mm: wrong scale (STL in mm: 1e-3, in m: 1)?")
    if not imported["gapzone"]:
        write_gap_ring(cfg, stroke, case / "constant" / "triSurface", sections, ring_margin)
    if location is None:
        if imported["volume"] is None:
            raise DataFileError(
                f"{surfaces}: the surfaces are not closed edge to edge ({imported['open_edges']} open edges), so no point "
                "inside them can be found: give the location of a point in the fluid")
        location = interior_point(imported["mesh"], body)
    return imported, location


def _check_domain(case: Path, info: dict) -> None:
    """CaseFailedError (one line) when snappyHexMesh kept only part of the fluid: a gap resolved by too few
    cells closes, and the region on the far side of it (the inlet bore) is cut away with its patch."""
    patches = read_boundary(case)
    lost = [n for n in PATCH_TYPES if patches.get(n, {}).get("nFaces", 0) == 0]
    if not info["volume_expected"] and not lost:  # imported surfaces that are not closed: no volume to hold it to
        return
    share = info["volume"] / info["volume_expected"] if info["volume_expected"] else float("nan")
    if lost or not share > 0.9:
        raise CaseFailedError(
            f"{case}: the 3-D mesh kept {100 * share:.0f} % of the fluid volume"
            + (f" and lost the {', '.join(lost)} patch{'es' if len(lost) > 1 else ''}" if lost else "")
            + f": the {info['gap'] * 1e3:.3g} mm gap has {info['cells_across_gap']:.1f} cells of the gap level across "
              f"and closes; raise the gap level (or refine the background)")


def _layer_coverage(log: Path) -> dict:
    """Per patch, the fraction of the requested layers snappyHexMesh added (its layer summary table:
    patch, faces, layers, overall thickness)."""
    try:
        text = log.read_text(errors="replace")
    except OSError:
        return {}
    out = {}
    head = text.rfind("overall thickness")  # the last layer summary table
    if head < 0:
        return {}
    block = text[head:]
    for m in re.finditer(r"^(\w+)\s+(\d+)\s+([0-9.eE+-]+)\s+([0-9.eE+-]+)\s+([0-9.eE+-]+)\s*$", block, re.M):
        if m.group(1) in PATCH_TYPES:
            out[m.group(1)] = {"faces": int(m.group(2)), "layers": float(m.group(3)),
                               "thickness_m": float(m.group(4)), "thickness_fraction": float(m.group(5))}
    return out


def _drop_patch(case: Path, name: str) -> int:
    """Remove an empty leftover patch (the background box's outer faces are all cut away); returns the
    number of faces it has when it is not empty (0 when removed or absent)."""
    path = case / "constant" / "polyMesh" / "boundary"
    text = path.read_text()
    m = re.search(rf"\n\s*{name}\s*\{{[^}}]*nFaces\s+(\d+);[^}}]*\}}", text)
    if not m:
        return 0
    if int(m.group(1)) != 0:
        return int(m.group(1))
    text = text.replace(m.group(0), "")
    n = re.search(r"\n(\d+)\n\(", text)
    if n:
        text = text[: n.start(1)] + str(int(n.group(1)) - 1) + text[n.end(1):]
    path.write_text(text)
    return 0
