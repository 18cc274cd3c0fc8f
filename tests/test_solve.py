"""Tests of pipeline.solve: case set-up, the convergence monitor (synthetic .dat series) and
real simpleFoam runs on a small flat-disc wedge valve written here (no pipeline.mesh needed).

``make_disc_mesh`` is also used by tests/test_post.py and tests/test_cfd_integration.py.
"""
from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

import valvelut.config
from pipeline import foam, solve
from valvelut.errors import ValveLutError

needs_foam = pytest.mark.skipif(not foam.available(), reason="OpenFOAM not installed")


# ------------------------------------------------------------------ a small flat-disc wedge valve

def disc_cfg(**overrides) -> dict:
    """Reference valve with a nearly flat poppet (the disc mesh below is a flat disc; 85 deg is the
    schema's largest cone angle and puts post's gap line inside the gap) and a short iteration budget."""
    base = {"geometry.cone_half_angle_deg": 85.0, "solver.max_iterations": 1500,
            "solver.min_iterations": 60, "solver.window": 60, "solver.tolerance": 1e-3}
    base.update(overrides)
    return valvelut.config.load(overrides=base)


def make_disc_mesh(cfg: dict, stroke: float, case_dir: Path, n_gap: int = 6, scale: float = 1.0,
                   closed_outlet: bool = False) -> dict:
    """blockMesh wedge about z of a flat-disc poppet valve, patches as pipeline.mesh makes them.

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
