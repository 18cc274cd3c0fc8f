"""2-D axisymmetric wedge mesh of the valve with blockMesh, checked with checkMesh.

Block topology in the (r, z) plane (point names from :mod:`valvelut.pipeline.geometry`)::

    block 1  A0 A1 W  T    inlet bore below the cone tip (axis edge A0-T collapses; a stem wall with a stem)
    block 2  T  W  S  G    between cone and bore wall, converging to the gap line S-G
    block 3  S  H  B  G    between seat face and cone, from the gap to r = R_p
    block 4  H  E  F  B    above the seat face, under the cone base height
    block 5  B  F  Ft Bt   annulus between poppet cylinder and chamber wall, up to the outlet

The gap S-G has ``n_gap`` cells across (blocks 1-4 share that count); along the flow the
cells are graded toward the gap so the cells at the gap are ``GAP_CELL_ASPECT`` gap-cell sizes
long. ``mesh.refinement`` scales every count. The wedge is ``mesh.wedge_angle_deg`` about the
z axis, symmetric about the x-z plane (front at -y, back at +y), one cell thick; on-axis
vertices are shared by front and back, so the ``axis`` patch ends with no faces.

Wedge vertices sit at (r cos(a/2), -+r sin(a/2), z): volumes, face areas and so flows and forces of
the wedge are sin(a)/(2 pi) of the 360 deg values, i.e. 360/a scaling is low by 1 - sin(a)/a
(0.13 % at 5 deg); ``mesh.json`` carries the exact factor as ``scale_to_360`` = 2 pi / sin(a).
"""
from __future__ import annotations

import json
import math
import re
from pathlib import Path

from valvelut.errors import CaseFailedError

from . import foam
from .geometry import profile

# Cell counts at refinement 1 (besides the count across the gap, mesh.cells_across_gap).
BASE_COUNTS = {
    "inlet_axial": 16,  # block 1, z
    "bore_along": 60,  # block 2, along the flow (W->S, T->G)
    "seat_along": 50,  # block 3, along the flow (S->H, G->B)
    "chamber_radial": 40,  # blocks 4, 5, r from R_p to R_c
    "chamber_axial": 70,  # block 5, z from the cone base to the outlet
}
# Patch name -> type in every mesh (docs/architecture.md).
PATCHES = {"inlet": "patch", "outlet": "patch", "poppet": "wall", "seat": "wall", "chamber": "wall",
           "front": "wedge", "back": "wedge", "axis": "empty"}
GAP_CELL_ASPECT = 3.0  # along-flow length of the cells at the gap, in gap-cell sizes (h / n_gap)


def counts(cfg: dict) -> dict:
    f = cfg["mesh"]["refinement"]
    n = {k: max(2, int(round(v * f))) for k, v in BASE_COUNTS.items()}
    cs = cfg["mesh"]["chamber_scale"]
    for k in ("chamber_radial", "chamber_axial"):
        n[k] = max(2, int(round(BASE_COUNTS[k] * f * cs)))
    n["gap"] = max(int(cfg["mesh"]["cells_across_gap"]), int(math.ceil(cfg["mesh"]["cells_across_gap"] * f)))
    return n


def _ratio(length: float, n: int, first: float) -> float:
    """blockMesh expansion ratio (last/first cell) for ``n`` geometric cells over ``length`` whose
    first cell is ``first`` long (< 1 when ``first`` exceeds the uniform size length/n)."""
    if n <= 1:
        return 1.0
    target = first / length
    if abs(target * n - 1.0) < 1e-9:
        return 1.0

    def frac(r):  # first cell / length for growth factor r
        if abs(r - 1.0) <= 1e-12:
            return 1.0 / n
        if n * math.log(r) > 700.0:  # r**n would overflow (fine meshes: many cells): the first cell is ~0
            return math.exp(math.log(r - 1.0) - n * math.log(r))
        return (r - 1.0) / (r ** n - 1.0)

    lo, hi = 1e-3, 1e3  # frac decreases with r
    for _ in range(200):
        mid = math.sqrt(lo * hi)
        if frac(mid) > target:
            lo = mid
        else:
            hi = mid
    r = math.sqrt(lo * hi)
    return r ** (n - 1)


def _geometric_sizes(length: float, n: int, ratio: float) -> tuple[float, float]:
    """(first, last) cell size of a blockMesh graded edge."""
    if n <= 1 or abs(ratio - 1.0) < 1e-12:
        return length / n, length / n
    r = ratio ** (1.0 / (n - 1))
    first = length * (r - 1.0) / (r ** n - 1.0)
    return first, first * ratio


def _dist(a, b) -> float:
    return math.hypot(a[0] - b[0], a[1] - b[1])


def block_mesh_dict(cfg: dict, stroke: float) -> tuple[str, dict]:
    """Text of system/blockMeshDict and a summary (counts, gap) for ``stroke``."""
    prof = profile(cfg, stroke)
    P = prof.points
    n = counts(cfg)
    ng = n["gap"]
    half = math.radians(cfg["mesh"]["wedge_angle_deg"]) / 2
    c, s = math.cos(half), math.sin(half)

    # vertices: front (-y) and back (+y); points on the axis are shared
    names = ["A0", "A1", "W", "T", "S", "G", "H", "B", "E", "F", "Bt", "Ft"]
    verts: list[tuple[float, float, float]] = []
    front, back = {}, {}
    for nm in names:
        r, z = P[nm]
        front[nm] = len(verts)
        verts.append((r * c, -r * s, z))
    for nm in names:
        r, z = P[nm]
        if r == 0.0:
            back[nm] = front[nm]
        else:
            back[nm] = len(verts)
            verts.append((r * c, r * s, z))

    # along-flow grading: cells at the gap are GAP_CELL_ASPECT * h/ng long
    a_gap = GAP_CELL_ASPECT * prof.gap / ng
    nb, ns = n["bore_along"], n["seat_along"]
    # block 2, direction 2 runs from the T-W line to the gap: last cell = a_gap
    L_wall, L_cone2 = _dist(P["W"], P["S"]), _dist(P["T"], P["G"])
    g_wall = 1.0 / _ratio(L_wall, nb, min(a_gap, L_wall / nb))
    g_cone2 = 1.0 / _ratio(L_cone2, nb, min(a_gap, L_cone2 / nb))
    # block 3, direction 1 runs from the gap to r = R_p: first cell = a_gap
    L_seat, L_cone3 = _dist(P["S"], P["H"]), _dist(P["G"], P["B"])
    g_seat = _ratio(L_seat, ns, min(a_gap, L_seat / ns))
    g_cone3 = _ratio(L_cone3, ns, min(a_gap, L_cone3 / ns))
    # block 1 axial: last cell matches block 2's first cell on the bore wall
    first_b2, _ = _geometric_sizes(L_wall, nb, g_wall)
    L_in = P["W"][1] - P["A1"][1]
    g_in = 1.0 / _ratio(L_in, n["inlet_axial"], min(first_b2, L_in / n["inlet_axial"]))
    # block 5 axial: first cell matches block 4's vertical cells
    dz4 = P["B"][1] / ng
    L5 = P["Bt"][1] - P["B"][1]
    g_ch = _ratio(L5, n["chamber_axial"], min(dz4, L5 / n["chamber_axial"]))

    def hexv(a, b, cc, d):  # quad a b c d counter-clockwise in (r, z); extruded front -> back
        # front (-y) to back (+y): local x3 = +y. (r, z, y) right-handed needs x1 x x2 along -y for
        # CCW (r,z) => put the back face first, front second.
        ids = [back[a], back[b], back[cc], back[d], front[a], front[b], front[cc], front[d]]
        return "(" + " ".join(str(i) for i in ids) + ")"

    def eg(x1, x2):  # edgeGrading with per-edge ratios: x1 = (e01, e32), x2 = (e03, e12)
        e1 = f"{x1[0]:.8g} {x1[1]:.8g} {x1[1]:.8g} {x1[0]:.8g}"
        e2 = f"{x2[0]:.8g} {x2[1]:.8g} {x2[1]:.8g} {x2[0]:.8g}"
        return f"edgeGrading ({e1} {e2} 1 1 1 1)"

    blocks = [
        # block 1: A0 A1 W T; x1 radial (ng), x2 axial
        f"hex {hexv('A0', 'A1', 'W', 'T')} ({ng} {n['inlet_axial']} 1) {eg((1, 1), (g_in, g_in))}",
        # block 2: T W S G; x1 across (ng), x2 along to the gap (e03 = T->G cone, e12 = W->S wall)
        f"hex {hexv('T', 'W', 'S', 'G')} ({ng} {nb} 1) {eg((1, 1), (g_cone2, g_wall))}",
        # block 3: S H B G; x1 along from the gap (e01 = S->H seat, e32 = G->B cone), x2 across (ng)
        f"hex {hexv('S', 'H', 'B', 'G')} ({ns} {ng} 1) {eg((g_seat, g_cone3), (1, 1))}",
        # block 4: H E F B
        f"hex {hexv('H', 'E', 'F', 'B')} ({n['chamber_radial']} {ng} 1) {eg((1, 1), (1, 1))}",
        # block 5: B F Ft Bt
        f"hex {hexv('B', 'F', 'Ft', 'Bt')} ({n['chamber_radial']} {n['chamber_axial']} 1) "
        f"{eg((1, 1), (g_ch, g_ch))}",
    ]

    def face(a, b):  # boundary face on the (r, z) edge a-b
        return f"({front[a]} {front[b]} {back[b]} {back[a]})"

    def fb(quad, side):
        ids = [front[q] for q in quad] if side == "front" else [back[q] for q in quad]
        return "(" + " ".join(str(i) for i in ids) + ")"

    quads = [("A0", "A1", "W", "T"), ("T", "W", "S", "G"), ("S", "H", "B", "G"), ("H", "E", "F", "B"),
             ("B", "F", "Ft", "Bt")]
    stem = prof.stem_radius > 0
    poppet_faces = [face("T", "G"), face("G", "B"), face("B", "Bt")] + ([face("A0", "T")] if stem else [])
    axis_faces = [] if stem else [face("A0", "T")]
    patches = [
        ("inlet", PATCHES["inlet"], [face("A0", "A1")]),
        ("outlet", PATCHES["outlet"], [face("Bt", "Ft")]),
        ("poppet", PATCHES["poppet"], poppet_faces),
        ("seat", PATCHES["seat"], [face("A1", "W"), face("W", "S"), face("S", "H"), face("H", "E")]),
        ("chamber", PATCHES["chamber"], [face("E", "F"), face("F", "Ft")]),
        ("front", PATCHES["front"], [fb(q, "front") for q in quads]),
        ("back", PATCHES["back"], [fb(q, "back") for q in quads]),
        ("axis", PATCHES["axis"], axis_faces),
    ]

    lines = [foam.FOAM_HEADER.format(cls="dictionary", location="system", obj="blockMeshDict"),
             "scale 1;\n", "vertices\n("]
    lines += [f"    ({x:.12g} {y:.12g} {z:.12g})" for x, y, z in verts]
    lines += [");\n", "blocks\n("] + [f"    {b}" for b in blocks] + [");\n", "edges\n(\n);\n", "boundary\n("]
    for name, typ, faces in patches:
        lines += [f"    {name}", "    {", f"        type {typ};", "        faces", "        ("]
        lines += [f"            {fc}" for fc in faces]
        lines += ["        );", "    }"]
    lines += [");\n", "mergePatchPairs\n(\n);\n",
              "// ************************************************************************* //"]
    total = ng * (n["inlet_axial"] + nb + ns + n["chamber_radial"]) + n["chamber_radial"] * n["chamber_axial"]
    summary = {"counts": n, "cells_expected": total, "gap": prof.gap, "gap_cell_along": a_gap,
               "gradings": {"wall": g_wall, "cone2": g_cone2, "seat": g_seat, "cone3": g_cone3,
                            "inlet": g_in, "chamber": g_ch}}
    return "\n".join(lines) + "\n", summary


CONTROL_DICT = {
    "application": "simpleFoam", "startFrom": "startTime", "startTime": 0, "stopAt": "endTime",
    "endTime": 1, "deltaT": 1, "writeControl": "timeStep", "writeInterval": 1, "purgeWrite": 0,
    "writeFormat": "ascii", "writePrecision": 8, "writeCompression": "off", "timeFormat": "general",
    "timePrecision": 6, "runTimeModifiable": "true",
}
FV_SCHEMES = {
    "ddtSchemes": {"default": "steadyState"},
    "gradSchemes": {"default": "Gauss linear"},
    "divSchemes": {"default": "none"},
    "laplacianSchemes": {"default": "Gauss linear corrected"},
    "interpolationSchemes": {"default": "linear"},
    "snGradSchemes": {"default": "corrected"},
}
FV_SOLUTION = {"solvers": {}, "SIMPLE": {"nNonOrthogonalCorrectors": 0}}


def _write_text(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(text)
    tmp.replace(path)


def parse_check_mesh(text: str) -> dict:
    """Cells, max non-orthogonality, max skewness, max aspect ratio and OK flag from a checkMesh log."""
    def num(pattern):
        m = re.search(pattern, text)
        return float(m.group(1)) if m else None

    m = re.search(r"^\s*cells:\s+(\d+)", text, re.M)
    cells = int(m.group(1)) if m else None
    return {
        "cells": cells,
        "max_non_orthogonality": num(r"Mesh non-orthogonality Max:\s*([-+]?[0-9]*\.?[0-9]+(?:[eE][-+]?[0-9]+)?)"),
        "max_skewness": num(r"Max skewness\s*=\s*([-+]?[0-9]*\.?[0-9]+(?:[eE][-+]?[0-9]+)?)"),
        "max_aspect_ratio": num(r"Max aspect ratio\s*=\s*([-+]?[0-9]*\.?[0-9]+(?:[eE][-+]?[0-9]+)?)"),
        "total_volume": num(r"Total volume\s*=\s*([-+]?[0-9]*\.?[0-9]+(?:[eE][-+]?[0-9]+)?)"),
        "check_mesh_ok": bool(re.search(r"^\s*Mesh OK\.", text, re.M)),
        "failed_checks": [ln.strip() for ln in text.splitlines() if ln.strip().startswith("***")],
    }


def build(cfg: dict, stroke: float, case_dir: str | Path) -> dict:
    """Write and run blockMesh + checkMesh for ``stroke`` in ``case_dir``; returns (and writes
    case_dir/mesh.json) cells, cells_across_gap, checkMesh figures, wedge angle, stroke and gap.
    Raises ConfigError on bad geometry and CaseFailedError (exit 3) if the mesh fails checkMesh."""
    case = Path(case_dir)
    text, summary = block_mesh_dict(cfg, stroke)
    (case / "system").mkdir(parents=True, exist_ok=True)
    (case / "constant").mkdir(parents=True, exist_ok=True)
    _write_text(case / "system" / "blockMeshDict", text)
    foam.write_dict(case / "system" / "controlDict", CONTROL_DICT)
    foam.write_dict(case / "system" / "fvSchemes", FV_SCHEMES)
    foam.write_dict(case / "system" / "fvSolution", FV_SOLUTION)
    foam.run("blockMesh", case)
    foam.run("checkMesh", case, check=False)
    res = parse_check_mesh((case / "log.checkMesh").read_text(errors="replace"))
    out = {
        "cells": res["cells"],
        "cells_across_gap": summary["counts"]["gap"],
        "max_non_orthogonality": res["max_non_orthogonality"],
        "max_skewness": res["max_skewness"],
        "max_aspect_ratio": res["max_aspect_ratio"],
        "check_mesh_ok": res["check_mesh_ok"],
        "wedge_angle_deg": cfg["mesh"]["wedge_angle_deg"],
        "stroke": float(stroke),
        "gap": summary["gap"],
        "refinement": cfg["mesh"]["refinement"],
        "wedge_volume": res["total_volume"],
        "scale_to_360": 2 * math.pi / math.sin(math.radians(cfg["mesh"]["wedge_angle_deg"])),
        "counts": summary["counts"],
        "failed_checks": res["failed_checks"],
    }
    _write_text(case / "mesh.json", json.dumps(out, indent=2) + "\n")
    if not res["check_mesh_ok"]:
        why = "; ".join(res["failed_checks"]) or "no 'Mesh OK' in log"
        raise CaseFailedError(f"checkMesh failed for stroke {stroke:g} m in {case}: {why}; see {case / 'log.checkMesh'}")
    return out
