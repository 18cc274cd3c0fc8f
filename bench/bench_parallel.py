"""Benchmark: how to use the two cores for a sweep, measured side by side in one run.

    .venv/bin/python bench/bench_parallel.py [--cases 2] [--repeats 2] [--iterations 300] [--json F]

The same ``--cases`` steady cases of the reference valve (its table mesh, strokes taken from its
sweep, the largest pressure drop, a fixed number of iterations so every variant does the same work)
are run three ways, and the ways are interleaved within each repeat so that a change of machine
load hits all of them:

- ``serial``: one case after the other, one process each (the reference: 1 core busy);
- ``jobs``: the cases as independent single-process jobs, two at a time (what Snakemake
  ``--cores 2`` does with the sweep);
- ``mpi``: one case after the other, each decomposed over 2 MPI ranks (``solver.processes = 2``:
  decomposePar, ``mpirun -np 2 simpleFoam -parallel``, reconstructPar).

It prints, per way, the median wall time of the whole set over the repeats, the speed-up against
``serial``, the parallel efficiency (speed-up / 2) and the solver CPU seconds per rank, and the
share of CPU the host stole during the run (``/proc/stat``), which makes wall times incomparable
between runs but not within one.
"""
from __future__ import annotations

import argparse
import concurrent.futures as cf
import statistics
import time
from pathlib import Path

from valvelut import config, paths
from valvelut.io import write_json
from valvelut.pipeline import study
from valvelut.pipeline.plan import plan


def _steal() -> tuple[int, int]:
    with open("/proc/stat") as fh:
        f = [int(v) for v in fh.readline().split()[1:]]
    return f[7] if len(f) > 7 else 0, sum(f)


def _one(args: tuple) -> dict:
    cfg, stroke, dp, root = args
    pt = study.run_point(cfg, stroke, dp, root, reuse=False, rule="window")
    return {"cells": pt.get("cells"), "wall": pt["total_time"], "cpu": pt["cpu_time"], "iterations": pt["iterations"]}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--config", default=str(paths.reference_valve()))
    ap.add_argument("--cases", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--iterations", type=int, default=300)
    ap.add_argument("--root", default=str((paths.checkout_root() or Path.cwd()) / "results" / "bench_parallel"))
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)
    sweep = plan(config.load(a.config))  # the valve's sweep: its strokes, its largest pressure drop
    strokes = sweep.strokes
    dp = max(sweep.pressure_drops)
    picks = [strokes[round(k * (len(strokes) - 1) / max(a.cases - 1, 1))] for k in range(a.cases)]
    fixed = {"solver.max_iterations": a.iterations, "solver.min_iterations": a.iterations,
             "solver.coarse_start": 0, "solver.stop_rule": "window"}
    cfg1 = config.load(a.config, overrides={**fixed, "solver.processes": 1})
    cfg2 = config.load(a.config, overrides={**fixed, "solver.processes": 2})
    root = Path(a.root)
    ways = {"serial": [], "jobs": [], "mpi": []}
    cpu = {w: [] for w in ways}
    s0, t0 = _steal()
    for rep in range(a.repeats):
        for way in ways:
            jobs = [((cfg2 if way == "mpi" else cfg1), x, dp, root / way / f"c{k}") for k, x in enumerate(picks)]
            t = time.perf_counter()
            if way == "jobs":
                with cf.ProcessPoolExecutor(max_workers=2) as ex:
                    res = list(ex.map(_one, jobs))
            else:
                res = [_one(j) for j in jobs]
            wall = time.perf_counter() - t
            ways[way].append(wall)
            cpu[way].append(sum(r["cpu"] for r in res) / (2 if way == "mpi" else 1))
            cells = res[0]["cells"]
            print(f"repeat {rep + 1} {way:6s} {wall:7.1f} s wall for {len(picks)} cases "
                  f"({', '.join(f'{1e3 * x:g} mm' for x in picks)} at {dp / 1e5:g} bar, {a.iterations} iterations)",
                  flush=True)
    s1, t1 = _steal()
    steal = (s1 - s0) / max(t1 - t0, 1)
    ref = statistics.median(ways["serial"])
    out = {"cases": len(picks), "strokes": picks, "pressure_drop": dp, "iterations": a.iterations,
           "repeats": a.repeats, "cells": cells, "steal_fraction": steal, "ways": {}}
    print(f"\n{'way':8s} {'wall s (median)':>16s} {'speed-up':>9s} {'efficiency':>10s} {'solver CPU s/rank':>18s}")
    for way, walls in ways.items():
        med = statistics.median(walls)
        out["ways"][way] = {"wall": walls, "wall_median": med, "speedup": ref / med,
                            "efficiency": ref / med / (1 if way == "serial" else 2),
                            "cpu_per_rank": statistics.median(cpu[way])}
        print(f"{way:8s} {med:16.1f} {ref / med:9.2f} {out['ways'][way]['efficiency']:10.2f} "
              f"{statistics.median(cpu[way]):18.1f}")
    print(f"\njobs / mpi wall ratio {statistics.median(ways['mpi']) / statistics.median(ways['jobs']):.2f} "
          f"(> 1: independent jobs are faster); CPU stolen by the host {100 * steal:.1f} %\n"
          f"(a fixed number of iterations from rest: the same work for every way, not a converged solution, "
          f"so Cd is not compared)")
    if a.json:
        write_json(a.json, out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
