"""Jet angle of the 19 mm valve at large strokes (2 and 4 mm, 6 bar, kOmegaSST, coarse wedge):
does it approach the seat-face angle? (docs/cfd_fidelity.md, jet angle).

    .venv/bin/python scripts/studies/jet_angle.py [--root .] [--out reports/cfd_fidelity/jet_angle.json]

Cases go under ROOT/results/study/jet, the record (the points, as the studies keep them) to --out
(relative to ROOT); ROOT is the repository (default: the working directory).
"""
from __future__ import annotations

import argparse
from pathlib import Path

from valvelut import config
from valvelut.io import write_json
from valvelut.pipeline import study

G19_LARGE = {"geometry.seat_diameter": 0.019, "geometry.poppet_diameter": 0.026, "geometry.chamber_diameter": 0.038,
             "poppet.stroke_max": 6e-3, "solver.turbulence": "kOmegaSST", "mesh.refinement": 1.0,
             "solver.max_iterations": 1500}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--root", default=".", help="the repository (default: the working directory)")
    ap.add_argument("--strokes", default="2,4", help="strokes, mm")
    ap.add_argument("--dp", type=float, default=6.0, help="pressure drop, bar")
    ap.add_argument("--out", default="reports/cfd_fidelity/jet_angle.json")
    a = ap.parse_args(argv)
    root = Path(a.root)
    dp = a.dp * 1e5
    out = []
    for x in (float(v) * 1e-3 for v in a.strokes.split(",")):
        cfg = config.load(overrides={**G19_LARGE, "sweep.strokes": [x]})
        pt = study.run_point(cfg, x, dp, root / "results" / "study" / "jet" / f"x{x * 1e6:04.0f}um_dp{dp / 1e5:04.1f}bar")
        out.append({k: pt.get(k) for k in study.KEEP})  # what the studies keep of a point
        print(x, pt["status"], pt["iterations"], pt["cd"], pt["jet_angle"], flush=True)
        write_json(root / a.out, {"points": out})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
