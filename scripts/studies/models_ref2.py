"""One turbulence model (laminar or kOmegaSST) of the 19 mm valve on the refinement-2 mesh at 0.25 mm,
9 bar: the laminar/SST comparison of docs/cfd_fidelity.md section 3 on the table's mesh, one model
per run so that the two run side by side (``valvelut study models`` runs both, one after the other,
on the valve's own mesh).

    .venv/bin/python scripts/studies/models_ref2.py laminar [--root .]
    .venv/bin/python scripts/studies/models_ref2.py kOmegaSST [--root .]

Cases go under ROOT/results/study/models_ref2, the record to
ROOT/reports/cfd_fidelity/models_ref2_<model>.json (--out to change it); ROOT is the repository
(default: the working directory).
"""
from __future__ import annotations

import argparse
from pathlib import Path

from valvelut import config
from valvelut.pipeline import study

G19 = {"geometry.seat_diameter": 0.019, "geometry.poppet_diameter": 0.026, "geometry.chamber_diameter": 0.038,
       "spring.preload": 227.0}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("model", choices=("laminar", "kOmegaSST"))
    ap.add_argument("--root", default=".", help="the repository (default: the working directory)")
    ap.add_argument("--out", help="default reports/cfd_fidelity/models_ref2_<model>.json (relative to ROOT)")
    a = ap.parse_args(argv)
    root = Path(a.root)
    cfg = config.load(overrides={**G19, "mesh.refinement": 2.0, "solver.max_iterations": 1500})
    out = root / (a.out or f"reports/cfd_fidelity/models_ref2_{a.model}.json")
    study.model_study(cfg, [(0.25e-3, 9e5)], out=out, models=(a.model,), root=root / "results" / "study" / "models_ref2")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
