"""False-alarm rate of the suspect-row screen (docs/closed_loop.md, "Suspect rows") on clean data.

    .venv/bin/python bench/bench_suspect_rows.py [--sets 40] [--first-seed 100]

Synthetic data made by the model with nothing changed and 0.2 % noise on Q, p and x (the test valve of
tests/lumped/loop, the LUT-type table of valvelut.lumped.synth.reynolds_table_model), each set through the
whole loop (``run_loop``).  Prints, per kind of data set: the sets in which a row was named (a false
alarm: there is no bad row), the sets in which the data-only pre-screen flagged a row, those in which
that row moved the detected mode (then the first run leaves it out: a run more, the screen after the
fit puts it back), the largest off-measure of any row (noise
units: the smaller of the residual and the departure from the rest's trend, the quantity compared with
the threshold) and the wall time.
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from valvelut import config
from valvelut.lumped import synth
from valvelut.lumped.loop import run_loop
from valvelut.lumped.loop.suspect import SUSPECT_T, pre_screen, screen

TEST_VALVE = {"geometry": {"seat_diameter": 16e-3, "poppet_diameter": 22e-3, "chamber_diameter": 32e-3},
              "spring": {"stiffness": 9150.0, "preload": 150.0}}  # tests/conftest.py's test valve

KINDS = [("spring", 14, False), ("spring", 40, False), ("spring", 20, True), ("held-stroke", 14, False),
         ("held-stroke", 40, False)]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sets", type=int, default=40)
    ap.add_argument("--first-seed", type=int, default=100)
    args = ap.parse_args()
    cfg = config.resolve(TEST_VALVE, "test valve")
    model = synth.reynolds_table_model(cfg)
    print(f"threshold {SUSPECT_T:g} noise units; {args.sets} clean sets per kind, seeds from {args.first_seed}")
    print(f"{'data':24s} {'named':>6s} {'pre-screen':>10s} {'mode moved':>10s} {'max off':>8s} {'rows':>6s} "
          f"{'s/set':>6s}")
    tot_sets = tot_named = tot_rows = 0
    for mode, n, branches in KINDS:
        named = pre = pre_used = rows = 0
        worst = 0.0
        t0 = time.perf_counter()
        for k in range(args.sets):
            data, _ = synth.generate(cfg, model, mode=mode, n=n, branches=branches, noise=0.002,
                                     seed=args.first_seed + k)
            res = run_loop(data, model, cfg)
            sr = res.report["suspect_rows"]
            named += bool(sr["rows"])
            pre += bool(pre_screen(data, 0.002))
            pre_used += bool(sr["mode_pre_screen"])
            rows += data.n
            if not sr["rows"]:  # the reported run is on all rows: the off-measure of each
                with_units = screen(data, res)[1]["units"]
                worst = max(worst, float(np.max(np.vstack(list(with_units.values())))))
        dt = (time.perf_counter() - t0) / args.sets
        label = f"{mode} {n}{' 2 branches' if branches else ''}"
        print(f"{label:24s} {named:>3d}/{args.sets:<2d} {pre:>7d}/{args.sets:<2d} {pre_used:>7d}/{args.sets:<2d} "
              f"{worst:8.2f} {rows:6d} {dt:6.2f}")
        tot_sets += args.sets
        tot_named += named
        tot_rows += rows
    print(f"all: {tot_named} of {tot_sets} clean sets ({tot_rows} rows) with a row named")


if __name__ == "__main__":
    main()
