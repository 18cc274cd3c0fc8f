"""Is the refinement-2.83 mesh's force at 0.85 mm (the outlier of the mesh study, section 2a) a
second flow state?  The same mesh, other starts: 4 bar from its 15 bar solution (scaled, the reverse
chain), 15 bar from rest (not chained).  Run from the repository root after the mesh study:

    .venv/bin/python reports/cfd_fidelity/scripts/state_check_ref283.py a &   # 4 bar from 15 bar
    .venv/bin/python reports/cfd_fidelity/scripts/state_check_ref283.py b     # 15 bar from rest
"""
import json
import shutil
import sys
from pathlib import Path

import valvelut.config as vc
from pipeline import study

cfg = vc.apply_overrides(vc.load(), {"mesh.refinement": 2 ** 1.5})
base = Path("results/study/mesh_study_ref2/ref2.828")
root = Path("results/study/state_check_ref283")
which = sys.argv[1]
mesh = root / f"mesh_{which}"
if not mesh.exists():
    shutil.copytree(base / "mesh" / "x0850um", mesh)
if which == "a":
    pt = study.run_point(cfg, 0.85e-3, 4e5, root / "x0850um_dp04.0bar_from15", mesh_dir=mesh,
                         init_from=base / "x0850um_dp15.0bar" / "case", init_dp=15e5)
else:
    pt = study.run_point(cfg, 0.85e-3, 15e5, root / "x0850um_dp15.0bar_rest", mesh_dir=mesh)
keep = {k: pt.get(k) for k in ("stroke", "pressure_drop", "status", "iterations", "cd", "force_axial", "sem_cd",
                               "sem_force", "cpu_time", "cells")}
out = root / f"{which}.json"
out.write_text(json.dumps(keep, indent=1))
print(json.dumps(keep))
