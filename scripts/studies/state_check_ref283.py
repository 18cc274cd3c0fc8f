"""Is the refinement-2.83 mesh's force at 0.85 mm (the outlier of the mesh study, section 2a) a
second flow state?  The same mesh, other starts: 4 bar from its 15 bar solution (scaled, the reverse
chain), 15 bar from rest (not chained).  Run from the repository root after the mesh study:

    .venv/bin/python scripts/studies/state_check_ref283.py a &   # 4 bar from 15 bar
    .venv/bin/python scripts/studies/state_check_ref283.py b     # 15 bar from rest

(valvelut.pipeline.study.state_check; the runs of 2026-12-13 07:23 were made before that helper was factored out
of this script, with the mesh copies named mesh_a/b: the results are the same cases.)
"""
import argparse
import json
from pathlib import Path

import valvelut.config as vc
from valvelut.pipeline import study

ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
ap.add_argument("which", choices=("a", "b"))
ap.add_argument("--root", default=".", help="the repository (default: the working directory)")
args = ap.parse_args()
results = Path(args.root) / "results" / "study"
cfg = vc.apply_overrides(vc.load(), {"mesh.refinement": 2 ** 1.5})
base = results / "mesh_study_ref2" / "ref2.828"
root = results / "state_check_ref283"
if args.which == "a":
    keep = study.state_check(cfg, 0.85e-3, 4e5, root / "x0850um_dp04.0bar_from15", base / "mesh" / "x0850um",
                             root / "a.json", init_from=base / "x0850um_dp15.0bar" / "case", init_dp=15e5)
else:
    keep = study.state_check(cfg, 0.85e-3, 15e5, root / "x0850um_dp15.0bar_rest", base / "mesh" / "x0850um",
                             root / "b.json")
print(json.dumps(keep))
