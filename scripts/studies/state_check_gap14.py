"""The candidate family's (mesh.cells_across_gap = 14) refinement-2.83 mesh at 0.85 mm: is its low force
at 4 bar (122.75 N against 125.3 N on every other mesh, docs/cfd_fidelity.md 2a) a second flow state, as
on the table family's 2.83 mesh (state_check_ref283.py)?  The same mesh, other starts: 15 bar from rest
(not chained from its 4 bar solution), then 4 bar from that 15 bar solution (the reverse chain).  Run
from the repository root after the family's mesh study:

    .venv/bin/python scripts/studies/state_check_gap14.py b   # 15 bar from rest
    .venv/bin/python scripts/studies/state_check_gap14.py a   # 4 bar from b's 15 bar solution
    .venv/bin/python scripts/studies/state_check_gap14.py c   # the 1.41 mesh at 15 bar from rest

(valvelut.pipeline.study.state_check; the runs of 2026-12-13 were made with this script before that helper was
factored out of it, with the mesh copies named mesh_a/b/c: the results are the same cases.)
"""
import argparse
import json
from pathlib import Path

import valvelut.config as vc
from valvelut.pipeline import study

ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
ap.add_argument("which", choices=("a", "b", "c"))
ap.add_argument("--root", default=".", help="the repository (default: the working directory)")
a = ap.parse_args()
results = Path(a.root) / "results" / "study"
cfg = vc.apply_overrides(vc.load(), {"mesh.refinement": 2 ** 1.5, "mesh.cells_across_gap": 14})
base = results / "mesh_study_gap14" / "ref2.828"
root = results / "state_check_gap14"
which = a.which
if which == "c":
    cfg = vc.apply_overrides(cfg, {"mesh.refinement": 2 ** 0.5})
    base = results / "mesh_study_gap14" / "ref1.414"
name = {"a": "x0850um_dp04.0bar_from15rest", "b": "x0850um_dp15.0bar_rest", "c": "x0850um_dp15.0bar_rest_ref1.414"}
start = dict(init_from=root / name["b"] / "case", init_dp=15e5) if which == "a" else {}
keep = study.state_check(cfg, 0.85e-3, 4e5 if which == "a" else 15e5, root / name[which], base / "mesh" / "x0850um",
                         root / f"{which}.json", **start)
print(json.dumps(keep))
