"""Replay the mean rule on the recorded histories of a finished sweep with another sem tolerance for
the started cases (docs/cfd_fidelity.md section 6): where each case would have stopped, and how far
its means of flow and force would be from those it reported.

    .venv/bin/python scripts/studies/replay_started_tolerance.py SWEEP_DIR 1.5e-3 [2e-3 ...]

SWEEP_DIR: a cfd-<hash> folder of the workflow (x*/dp*/ cases with postProcessing/).
"""
import argparse
import glob
import json

from valvelut.pipeline import solve, study
from valvelut import config


def main(sweep: str, tolerances: list[float]) -> None:
    cfg = config.load()
    for tol in tolerances:
        c = config.apply_overrides(cfg, {"solver.sem_tolerance_started": tol})
        n_rec = n_new = 0
        worst = {"flow": 0.0, "force": 0.0}
        for case_dir in sorted(glob.glob(f"{sweep}/x*/dp*")):
            case = json.load(open(f"{case_dir}/case.json"))
            pt = json.load(open(f"{case_dir}/point.json"))
            reader = solve.CaseReader(case_dir)
            reader.update()
            rep = study.replay(reader.series(), study.mean_limits(c, case))
            stop = min(rep["stop"] or pt["iterations"], pt["iterations"])
            n_rec += pt["iterations"]
            n_new += stop
            err = rep.get("error", {})
            for k in worst:
                worst[k] = max(worst[k], abs(err.get(k, 0.0)))
            print(f"tol {tol:g} {case_dir.split('/', 3)[-1]}: {case['initial_fields']['kind']}, recorded {pt['iterations']}, "
                  f"replayed {stop}, flow {100 * err.get('flow', 0):+.3f} %, force {100 * err.get('force', 0):+.3f} %")
        print(f"tol {tol:g}: {n_new} iterations of {n_rec} recorded ({100 * (1 - n_new / n_rec):.0f} % fewer); "
              f"largest change of a mean: flow {100 * worst['flow']:.2f} %, force {100 * worst['force']:.2f} %")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("sweep", help="a cfd-<hash> folder of the workflow")
    ap.add_argument("tolerances", nargs="+", type=float, help="sem tolerances of the started cases")
    args = ap.parse_args()
    main(args.sweep, args.tolerances)
