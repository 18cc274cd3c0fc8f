"""Benchmark: build the default LUT (>= 8 strokes x 5 pressure drops) of the reference valve from
nothing (fresh mesh and case folders) and print the wall time and per-case times against cell count.

    .venv/bin/python bench/bench_sweep.py                       # 8 x 5, 2 jobs, default mesh
    .venv/bin/python bench/bench_sweep.py --jobs 1 --mpi 2      # one case at a time on 2 MPI ranks
    .venv/bin/python bench/bench_sweep.py --strokes 2 --dps 5 --init none   # cold starts, subset

What it runs per case is pipeline.study.run_point: blockMesh wedge (once per stroke), solve.setup,
simpleFoam (SIMPLEC, GAMG) stopped on the running mean of flow, dp and force
(pipeline.study.judge_mean_drift), post.point.  Work is split into chains, one per stroke, run by
``--jobs`` worker processes; along a chain the pressure drops go up and each case starts from the
previous one's solution scaled to its dp (``--init neighbour``; ``none`` = from rest with the
pressure ramp).  The LUT (with per-point uncertainty and cavitation flag) is written to ``--lut``.
"""
from __future__ import annotations

import argparse
import json
import math
import multiprocessing as mp
import os
import shutil
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from pipeline import study  # noqa: E402
from valvelut import config  # noqa: E402


def sweep(args, cfg):
    if args.strokes_list:
        xs = [float(v) * 1e-3 for v in args.strokes_list.split(",")]
    else:
        xs = [round(v, 9) for v in _lin(args.x_min * 1e-3, args.x_max * 1e-3, args.strokes)]
    if args.dps_list:
        dps = [float(v) * 1e5 for v in args.dps_list.split(",")]
    else:
        dps = [round(v, 3) for v in _lin(args.dp_min * 1e5, args.dp_max * 1e5, args.dps)]
    return xs, dps


def _lin(a, b, n):
    return [a] if n == 1 else [a + (b - a) * i / (n - 1) for i in range(n)]


def chain(task):
    """One stroke: mesh once, the pressure drops in increasing order, each from the previous one."""
    overrides, x, dps, root, init = task
    cfg = config.load(overrides=overrides)
    out = []
    prev, prev_dp = None, None
    for dp in dps:
        d = Path(root) / f"x{x * 1e6:04.0f}um" / f"dp{dp / 1e5:05.2f}"
        t0 = time.time()
        try:
            pt = study.run_point(cfg, x, dp, d, mesh_dir=Path(root) / f"x{x * 1e6:04.0f}um" / "mesh",
                                 init_from=(prev if init == "neighbour" else None),
                                 init_dp=(prev_dp if init == "neighbour" else None), reuse=False)
        except Exception as exc:  # noqa: BLE001 - a failed point is a result
            pt = {"stroke": x, "pressure_drop": dp, "status": "failed", "reason": str(exc)}
        pt["case_time"] = time.time() - t0
        out.append(pt)
        if pt.get("status") != "failed":
            prev, prev_dp = d / "case", dp
        print(f"  x={x * 1e3:.3f} mm dp={dp / 1e5:5.2f} bar {pt.get('status'):9s} cells={pt.get('cells')} "
              f"it={pt.get('iterations')} case={pt['case_time']:.1f}s cd={pt.get('cd', float('nan')):.4f}",
              flush=True)
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--valve", default=None)
    ap.add_argument("--strokes", type=int, default=8)
    ap.add_argument("--dps", type=int, default=5)
    ap.add_argument("--x-min", type=float, default=0.1, help="mm")
    ap.add_argument("--x-max", type=float, default=0.85, help="mm")
    ap.add_argument("--dp-min", type=float, default=6.0, help="bar")
    ap.add_argument("--dp-max", type=float, default=15.0, help="bar")
    ap.add_argument("--strokes-list", help="mm, comma separated (instead of --strokes)")
    ap.add_argument("--dps-list", help="bar, comma separated (instead of --dps)")
    ap.add_argument("--jobs", type=int, default=2, help="worker processes (cases at once)")
    ap.add_argument("--mpi", type=int, default=1, help="MPI ranks per case")
    ap.add_argument("--init", choices=("neighbour", "none"), default="neighbour")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--work", default=str(ROOT / "results" / "bench_sweep"))
    ap.add_argument("--lut", default=str(ROOT / "results" / "bench_sweep" / "bench.h5"))
    ap.add_argument("--json", default=None, help="write the per-case table as JSON")
    args = ap.parse_args(argv)

    base = config.load(args.valve, args.set)
    xs, dps = sweep(args, base)
    overrides = list(args.set) + [f"sweep.strokes={','.join(repr(x) for x in xs)}",
                                  f"sweep.pressure_drops={','.join(repr(d) for d in dps)}",
                                  f"solver.processes={args.mpi}"]
    cfg = config.load(args.valve, overrides)
    work = Path(args.work)
    if work.exists():
        shutil.rmtree(work)  # from nothing: no mesh, no case, no cached point
    work.mkdir(parents=True)
    print(f"bench_sweep: {len(xs)} strokes x {len(dps)} pressure drops = {len(xs) * len(dps)} cases, "
          f"jobs={args.jobs} mpi={args.mpi} init={args.init} refinement={cfg['mesh']['refinement']:g} "
          f"turbulence={cfg['solver']['turbulence']} (re_turbulent={cfg['solver']['re_turbulent']:g})", flush=True)
    # longest chains first (large strokes have more iterations)
    tasks = [(overrides if args.valve is None else overrides, x, dps, str(work), args.init) for x in reversed(xs)]
    t0 = time.time()
    if args.jobs > 1:
        with mp.get_context("fork").Pool(args.jobs) as pool:
            chains = pool.map(chain, tasks, chunksize=1)
    else:
        chains = [chain(t) for t in tasks]
    wall = time.time() - t0
    points = [p for c in chains for p in c]
    ok = [p for p in points if p.get("status") in ("converged", "averaged")]

    from pipeline import lut

    ms = ROOT / "reports" / "cfd_fidelity" / "mesh_study.json"
    if ms.is_file():  # per-point mesh uncertainty (GCI of this mesh) + iterative sem -> LUT uncertainty
        study.attach_uncertainty([p for p in points if "cd" in p], json.loads(ms.read_text()),
                                 cfg["mesh"]["refinement"])
    lut_path = None
    try:
        lut_path = lut.write(args.lut, [p for p in points if "cd" in p], cfg,
                             extra_attrs={"comment": "bench/bench_sweep.py"})
    except Exception as exc:  # noqa: BLE001
        print(f"LUT not written: {exc}")

    print("\n stroke_mm  dp_bar  model      status     cells  iter  case_s  cpu_s  cpu_ms_per_it   cd      F_N    cav")
    for p in sorted(points, key=lambda p: (p["stroke"], p["pressure_drop"])):
        it = p.get("iterations") or 0
        wt = p.get("wall_time") or float("nan")
        print(f" {p['stroke'] * 1e3:8.3f} {p['pressure_drop'] / 1e5:7.2f}  {str(p.get('turbulence')):9s}  "
              f"{p.get('status'):9s} {p.get('cells') or 0:6d} {it:5d} {p['case_time']:7.1f} "
              f"{p.get('cpu_time', float('nan')):6.1f} "
              f"{(1e3 * p.get('cpu_time', float('nan')) / it if it else float('nan')):13.2f} {p.get('cd', float('nan')):7.4f} "
              f"{p.get('force_axial', float('nan')):7.1f}  {'yes' if p.get('cavitation') else 'no'}")
    by_cells = {}
    for p in ok:
        by_cells.setdefault(p["cells"], []).append(p)
    print("\n cells  cases  mean_iter  mean_case_s  mean_cpu_s  cpu_ms_per_it")
    for c, ps in sorted(by_cells.items()):
        its = [p["iterations"] for p in ps]
        cpu = [p.get("cpu_time", float("nan")) for p in ps]
        print(f" {c:6d} {len(ps):5d} {sum(its) / len(its):10.0f} {sum(p['case_time'] for p in ps) / len(ps):12.1f} "
              f"{sum(cpu) / len(cpu):11.1f} {1e3 * sum(cpu) / sum(its):14.2f}")
    cpu = sum(p.get("cpu_time", 0.0) for p in points if math.isfinite(p.get("cpu_time", float("nan"))))
    print(f"\nwall time {wall:.1f} s ({wall / 60:.2f} min) for {len(points)} cases, {len(ok)} ok, "
          f"{len(points) - len(ok)} failed; solver CPU {cpu:.0f} s (= {cpu / 2 / 60:.2f} min on 2 cores); "
          f"load average at the end {os.getloadavg()[0]:.1f}; LUT {lut_path}")
    if args.json:
        study._write_json(args.json, {"wall_time": wall, "jobs": args.jobs, "mpi": args.mpi, "init": args.init,
                                      "strokes": xs, "pressure_drops": dps, "overrides": overrides,
                                      "points": [study._slim(p) | {"case_time": p["case_time"]} for p in points]})
    return 0 if len(ok) == len(points) else 1


if __name__ == "__main__":
    sys.exit(main())
