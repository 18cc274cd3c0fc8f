"""Benchmark: build the default LUT of the reference valve (>= 8 strokes x 5 pressure drops) from
nothing with the workflow itself, and print the wall time and the per-case times against cell count.

    .venv/bin/python bench/bench_sweep.py                                  # reference valve, 2 cores
    .venv/bin/python bench/bench_sweep.py --set solver.initial_fields=rest # every case from rest
    .venv/bin/python bench/bench_sweep.py --set mesh.refinement=1.4142135623730951 --lut b.h5

It writes the valve (with the ``--set`` overrides) into a fresh work folder (default
``results/bench_sweep``, removed first: no mesh, no case, nothing cached), runs ``valvelut run
--directory WORK --lut LUT`` (Snakemake: geometry -> mesh -> solve -> post -> lut -> plots and
characteristic, ``--cores``), and reads back what each case recorded: cells (``case.json``),
initial fields (rest or scaled from the previous pressure drop), status and iterations
(``solve.json``), solver CPU time (``ExecutionTime`` of ``log.simpleFoam``, plus the coarse case's for a coarse-mesh start), the rule's wall time
(Snakemake's ``benchmark:`` file), Cd and force (``point.json``).  Medians per cell count and per
kind of start, the total wall time and the machine's load average are printed; ``--json`` keeps it.
The goal of issue 5 is <= 20 min for 8 x 5 on this 2-core machine at the default mesh (GCI <= 2 %).
"""
from __future__ import annotations

import argparse
import csv
import json
import os
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

from valvelut import config, paths
from valvelut.io import write_json
from valvelut.pipeline import foam, study
from valvelut.pipeline.plan import plan, tag


def _rule_seconds(tsv: Path) -> float:
    try:
        with open(tsv) as fh:
            row = next(csv.DictReader(fh, delimiter="\t"))
        return float(row["s"])
    except (OSError, StopIteration, KeyError, ValueError):
        return float("nan")


def collect(work: Path, cfg: dict) -> list[dict]:
    """One row per case of the finished workflow folder (the cases and folders of the sweep plan)."""
    sweep = plan(cfg)
    cfd = work / sweep.cfd
    rows = []
    for c in sweep.cases:
        i, j, x, dp = c.ix, c.jp, c.stroke, c.pressure_drop
        d = work / sweep.case_dir(i, j)
        row = {"stroke": x, "pressure_drop": dp, "case": str(d.relative_to(work))}
        try:
            case = json.loads((d / "case.json").read_text())
            solved = json.loads((d / "solve.json").read_text())
            pt = json.loads((d / "point.json").read_text())
        except (OSError, ValueError) as exc:
            row.update(status="missing", reason=str(exc))
            rows.append(row)
            continue
        # a coarse-mesh start (solver.coarse_start) ran its own solver in CASE/coarse/case
        coarse_cpu = study.cpu_time(d / "coarse" / "case") if (d / "coarse" / "case").is_dir() else 0.0
        row.update(cells=case.get("cells"), turbulence=case.get("turbulence"),
                   start=case.get("initial_fields", {}).get("kind", "rest"),
                   status=solved.get("status"), iterations=solved.get("iterations"),
                   attempts=len(solved.get("attempts", [])) or 1,
                   cpu_time=study.cpu_time(d) + coarse_cpu, coarse_cpu_time=coarse_cpu,
                   coarse_iterations=(solved.get("start", {}).get("coarse") or {}).get("iterations"),
                   solve_rule_s=_rule_seconds(cfd / "benchmarks" / f"solve_x{tag(i)}_dp{tag(j)}.tsv"),
                   cd=pt.get("cd"), force_axial=pt.get("force_axial"),
                   cavitation=study.cavitation(cfg, pt["p_min"])[1] if pt.get("p_min") is not None else None)
        rows.append(row)
    return rows


def _med(vals):
    vals = [v for v in vals if v is not None and v == v]
    return statistics.median(vals) if vals else float("nan")


def cpu_ticks() -> dict[str, int]:
    """The machine's CPU time counters (/proc/stat, all cores): busy, idle and steal ticks."""
    try:
        f = [int(v) for v in Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:]]
    except (OSError, ValueError):
        return {}
    user, nice, system, idle, iowait, irq, softirq, steal = (f + [0] * 8)[:8]
    return {"busy": user + nice + system + irq + softirq, "idle": idle + iowait, "steal": steal}


def steal_fraction(a: dict, b: dict) -> float:
    """Share of the machine's CPU time taken by the hypervisor between two :func:`cpu_ticks` (on a
    shared host the wall time of the run is stretched by about 1 / (1 - steal))."""
    if not a or not b:
        return float("nan")
    d = {k: b[k] - a[k] for k in a}
    tot = sum(d.values())
    return d["steal"] / tot if tot else float("nan")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--valve", default=str(config.REFERENCE_VALVE))
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--cores", type=int, default=2)
    ap.add_argument("--work", default=str((paths.checkout_root() or Path.cwd()) / "results" / "bench_sweep"))
    ap.add_argument("--lut", default=None, help="LUT path (default WORK/<name>.h5)")
    ap.add_argument("--json", default=None, help="write the per-case table and totals as JSON")
    args = ap.parse_args(argv)

    cfg = config.load(args.valve, args.set)
    work = Path(args.work).resolve()
    if work.exists():
        shutil.rmtree(work)  # from nothing
    work.mkdir(parents=True)
    valve = work / "valve.toml"
    config.write_valve(valve, cfg, [f"bench/bench_sweep.py: {args.valve} with {args.set or 'no overrides'}"])
    lut = Path(args.lut).resolve() if args.lut else work / f"{cfg['valve']['name']}.h5"
    sweep = plan(cfg)
    nx, nd = sweep.nx, sweep.np
    print(f"bench_sweep: {nx} strokes x {nd} pressure drops = {nx * nd} cases, refinement "
          f"{cfg['mesh']['refinement']:.4g}, chamber_scale {cfg['mesh']['chamber_scale']:g}, "
          f"{cfg['solver']['turbulence']}, initial fields {cfg['solver']['initial_fields']}, "
          f"--cores {args.cores}; load average at the start {os.getloadavg()[0]:.1f}", flush=True)
    cmd = [sys.executable, "-m", "valvelut.cli", "run", "--valve", str(valve), "--lut", str(lut),
           "--directory", str(work), "--cores", str(args.cores), "--", "--quiet", "rules"]
    env = foam.foam_env()
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env['PATH']}"  # the rules call `valvelut`
    t0, ticks0 = time.time(), cpu_ticks()
    rc = subprocess.call(cmd, cwd=work, env=env)
    wall, steal = time.time() - t0, steal_fraction(ticks0, cpu_ticks())
    rows = collect(work, cfg)
    print("\n stroke_mm  dp_bar  start   status     cells  iter  rule_s  cpu_s  cpu_ms/it    cd      F_N    cav")
    for r in rows:
        if r["status"] == "missing":
            print(f" {r['stroke'] * 1e3:8.3f} {r['pressure_drop'] / 1e5:7.2f}  missing ({r['reason']})")
            continue
        it = r["iterations"] or 0
        print(f" {r['stroke'] * 1e3:8.3f} {r['pressure_drop'] / 1e5:7.2f}  {r['start']:6s}  {r['status']:9s} "
              f"{r['cells']:6d} {it:5d} {r['solve_rule_s']:7.1f} {r['cpu_time']:6.1f} "
              f"{(1e3 * r['cpu_time'] / it if it else float('nan')):9.1f}  {r['cd']:.4f} {r['force_axial']:7.1f}  "
              f"{'yes' if r['cavitation'] else 'no'}")
    done = [r for r in rows if r["status"] != "missing"]
    print("\n cells  start  cases  median_iter  median_rule_s  median_cpu_s  cpu_us_per_cell_it")
    groups = {}
    for r in done:
        groups.setdefault((r["cells"], r["start"]), []).append(r)
    for (cells, start), rs in sorted(groups.items()):
        its = sum(r["iterations"] for r in rs)
        cpu = sum(r["cpu_time"] for r in rs)
        print(f" {cells:6d} {start:6s} {len(rs):5d} {_med([r['iterations'] for r in rs]):12.0f} "
              f"{_med([r['solve_rule_s'] for r in rs]):14.1f} {_med([r['cpu_time'] for r in rs]):13.1f} "
              f"{1e6 * cpu / its / cells:19.2f}")
    ok = [r for r in done if r["status"] in ("converged", "averaged")]
    cpu = sum(r["cpu_time"] for r in done if r["cpu_time"] == r["cpu_time"])
    print(f"\nworkflow wall time {wall:.1f} s ({wall / 60:.2f} min) for {len(rows)} cases: {len(ok)} ok, "
          f"{len(rows) - len(ok)} not; solver CPU {cpu:.0f} s; exit code {rc}; load average at the end "
          f"{os.getloadavg()[0]:.1f}; CPU stolen by the host {100 * steal:.0f} %; "
          f"LUT {lut if lut.is_file() else '(not written)'}")
    if args.json:
        write_json(args.json, {"wall_time": wall, "cores": args.cores, "overrides": args.set, "exit_code": rc,
                               "solver_cpu_time": cpu, "steal_fraction": steal, "strokes": cfg["sweep"]["strokes"],
                               "pressure_drops": cfg["sweep"]["pressure_drops"], "cases": rows})
    return 0 if rc == 0 and len(ok) == len(rows) else 1


if __name__ == "__main__":
    sys.exit(main())
