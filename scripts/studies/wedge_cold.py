"""CPU cost of one wedge point from nothing, the way the workflow makes it (for the 3-D/2-D ratio).

The same three CLI steps the Snakefile runs for the first pressure drop of a stroke (nothing to
start from): ``valvelut cfd mesh`` (blockMesh + checkMesh), ``valvelut cfd solve`` (the coarse start
on the half-refined mesh, then the table's mesh started from it, stopped by the table's rule) and
``valvelut cfd post``. CPU seconds are the solvers' own ``ExecutionTime`` (coarse + fine) plus the
wall time of the mesh step (blockMesh + checkMesh, whose logs give no CPU time; an upper bound); the
result is written as JSON beside the 3-D records.

    .venv/bin/python scripts/studies/wedge_cold.py --stroke-index 7 --dp-index 4 \
        --root results/study/wedge_cold --out reports/cfd_fidelity/wedge_cold_0.85_15.json
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

from valvelut import config
from valvelut.pipeline.study import cpu_time


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--valve", default=str(config.REFERENCE_VALVE))
    ap.add_argument("--stroke-index", type=int, required=True)
    ap.add_argument("--dp-index", type=int, required=True)
    ap.add_argument("--root", default="results/study/wedge_cold", help="case folder (relative to the working directory)")
    ap.add_argument("--out", required=True)
    a = ap.parse_args()
    root = Path(a.root)
    if root.exists():
        shutil.rmtree(root)
    root.mkdir(parents=True)
    exe = str(Path(sys.executable).parent / "valvelut")
    env = dict(os.environ, PATH=f"{Path(sys.executable).parent}:{os.environ.get('PATH', '')}")
    mesh, case, point = root / "mesh", root / "case", root / "point.json"
    t0 = time.perf_counter()
    walls = []
    for cmd in ([exe, "cfd", "mesh", "--valve", a.valve, "--stroke-index", str(a.stroke_index), "--out", str(mesh)],
                [exe, "cfd", "solve", "--valve", a.valve, "--mesh", str(mesh), "--dp-index", str(a.dp_index),
                 "--out", str(case)],
                [exe, "cfd", "post", "--valve", a.valve, "--case", str(case), "--out", str(point)]):
        t1 = time.perf_counter()
        subprocess.run(cmd, check=True, env=env)
        walls.append(time.perf_counter() - t1)
    wall = time.perf_counter() - t0
    p = json.loads(point.read_text())
    s = json.loads((case / "solve.json").read_text())
    coarse = s.get("start", {}).get("coarse") or {}
    cpu_fine = cpu_time(case)
    cpu_coarse = cpu_time(case / "coarse" / "case") if (case / "coarse" / "case").is_dir() else 0.0
    rec = {"stroke": p["stroke"], "pressure_drop": p["pressure_drop"], "cd": p["cd"], "force_axial": p["force_axial"],
           "cells": p["cells"], "iterations": s["iterations"], "status": s["status"],
           "start": s.get("start", {}).get("kind"), "coarse_cells": coarse.get("cells"),
           "coarse_iterations": coarse.get("iterations"),
           "cpu_fine": cpu_fine, "cpu_coarse": cpu_coarse, "wall_mesh_step": walls[0],
           "cpu_total": cpu_fine + cpu_coarse + walls[0], "wall_total": wall,
           "command": " ".join(sys.argv)}
    Path(a.out).write_text(json.dumps(rec, indent=1) + "\n")
    print(json.dumps(rec, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
