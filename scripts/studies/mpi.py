"""One case on 1 and on 2 MPI ranks (decomposePar, mpirun -np 2 simpleFoam -parallel): wall time and
solver CPU per rank at a fixed number of iterations (docs/cfd_fidelity.md, parallel runs; the
side-by-side benchmark is bench/bench_parallel.py).

    .venv/bin/python scripts/studies/mpi.py [--root .] [--iterations 300] [--out reports/cfd_fidelity/mpi.json]

Cases go under ROOT/results/study/mpi, the record to --out (relative to ROOT); ROOT is the
repository (default: the working directory).
"""
from __future__ import annotations

import argparse
from pathlib import Path

from valvelut import config
from valvelut.io import write_json
from valvelut.pipeline import study

G19 = {"geometry.seat_diameter": 0.019, "geometry.poppet_diameter": 0.026, "geometry.chamber_diameter": 0.038,
       "spring.preload": 227.0}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--root", default=".", help="the repository (default: the working directory)")
    ap.add_argument("--stroke", type=float, default=0.85, help="mm")
    ap.add_argument("--dp", type=float, default=15.0, help="bar")
    ap.add_argument("--iterations", type=int, default=300)
    ap.add_argument("--out", default="reports/cfd_fidelity/mpi.json")
    a = ap.parse_args(argv)
    root = Path(a.root)
    out = {}
    for n in (1, 2):
        cfg = config.load(overrides={**G19, "solver.turbulence": "kOmegaSST", "mesh.refinement": 2.0,
                                     "solver.processes": n, "solver.max_iterations": a.iterations,
                                     "solver.min_iterations": a.iterations})
        pt = study.run_point(cfg, a.stroke * 1e-3, a.dp * 1e5, root / "results" / "study" / "mpi" / f"np{n}", reuse=False)
        out[n] = {"wall": pt["wall_time"], "cpu_per_rank": pt["cpu_time"] / n, "iterations": pt["iterations"],
                  "cd": pt["cd"], "force": pt["force_axial"]}
        print(n, out[n], flush=True)
    write_json(root / a.out, out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
