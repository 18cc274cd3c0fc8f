"""Which part of the table's mesh sets Cd at the largest stroke?  At 0.85 mm the table's
refinement-2 mesh gives a Cd 1.3-1.8 % above the 4x finer mesh (docs/cfd_fidelity.md 2a), while a
refinement-2.83 mesh solved from rest is within 0.25 % of it.  Here one family of cell counts at a
time is refined on the refinement-2 mesh, each case solved from rest, to see which one carries the
error.  Run from the repository root:

    .venv/bin/python scripts/studies/mesh_variants.py VARIANT STROKE_MM DP_BAR [--root .]

VARIANT: base | gap (cells across the gap x sqrt 2) | along (along-flow counts of blocks 1-3 x sqrt 2)
| aspect (gap cells half as long along the flow) | chamber (chamber counts x sqrt 2).
Result: ROOT/results/study/mesh_variants/<variant>_<stroke>_<dp>/result.json and a line on stdout.
"""
import argparse
import json
import math
from pathlib import Path

import valvelut.config as vc
from valvelut.pipeline import mesh, study

VARIANTS = ("base", "gap", "along", "aspect", "chamber")
ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
ap.add_argument("variant", choices=VARIANTS)
ap.add_argument("stroke_mm", type=float)
ap.add_argument("dp_bar", type=float)
ap.add_argument("--root", default=".", help="the repository (default: the working directory)")
args = ap.parse_args()
variant, x_mm, dp_bar = args.variant, args.stroke_mm, args.dp_bar
over = {}
s2 = math.sqrt(2.0)
cfg0 = vc.load()
if variant == "gap":
    over["mesh.cells_across_gap"] = int(round(cfg0["mesh"]["cells_across_gap"] * s2))
elif variant == "along":
    for k in ("inlet_axial", "bore_along", "seat_along"):
        mesh.BASE_COUNTS[k] = int(round(mesh.BASE_COUNTS[k] * s2))
elif variant == "aspect":
    mesh.GAP_CELL_ASPECT = mesh.GAP_CELL_ASPECT / 2
elif variant == "chamber":
    over["mesh.chamber_scale"] = s2
elif variant != "base":
    raise SystemExit(f"unknown variant {variant}")
# the variants that patch module constants are not seen by the config hash: tag the key so the cache
# of one variant is never taken for another's
over["solver.initial_fields"] = "rest"
cfg = vc.apply_overrides(cfg0, over)
root = Path(args.root) / "results" / "study" / "mesh_variants" / f"{variant}_{x_mm:g}_{dp_bar:g}"
pt = study.run_point(cfg, x_mm * 1e-3, dp_bar * 1e5, root, reuse=False)
keep = {k: pt.get(k) for k in ("stroke", "pressure_drop", "status", "iterations", "cd", "force_axial", "sem_cd",
                               "sem_force", "cpu_time", "cells")}
keep["variant"] = variant
(root / "summary.json").write_text(json.dumps(keep, indent=1))
print(json.dumps(keep))
