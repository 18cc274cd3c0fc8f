"""Benchmark of the closed loop: a 50-point static data set through the whole loop (target <= 2 s), and with
``--time-series`` step responses of 401 and 2,001 samples (target <= 30 s for the 2,001).

    .venv/bin/python bench/bench_loop.py [--repeat 5] [--time-series]

Each case: synthetic data (model + one effect + 0.2 % noise), then everything `valvelut loop` does
(mode detection, baseline, noise estimate, every candidate fitted with the full lumped model,
selection, final errors, report JSON, plots, fitted valve file). Prints the median wall time of
each case. The force model is the reference LUT when luts/reference_prv.h5 exists, else a small
LUT-type table built from analytic arrays (valvelut.lumped.synth.reynolds_table_model).
"""
from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

from valvelut import config, lutfile, paths
from valvelut.lumped import synth
from valvelut.lumped.loop import run_loop
from valvelut.lumped.loop.plots import write_plots
from valvelut.lumped.loop.report import write_report
from valvelut.lumped.measured import read_csv

SEED_CSV = (paths.checkout_root() or Path.cwd()) / "data" / "prv_static_dalla_vedova.csv"


def model_for(cfg):
    if config.REFERENCE_LUT.is_file():
        from valvelut.lumped.forces import LutForceModel

        table = lutfile.read(config.REFERENCE_LUT, fill="linear")
        if table.valve["geometry"] == cfg["geometry"]:
            return LutForceModel(table), "reference LUT (failed points filled)"
    return synth.reynolds_table_model(cfg), "analytic-array LUT (reference LUT not built yet)"


def whole_loop(data, model, cfg, out: Path, synthetic: bool = True, mode: str = "auto"):
    # synthetic data come from the same table, so the table's own uncertainty does not apply to them
    res = run_loop(data, model, cfg, model_uncertainty=not synthetic, mode=mode)
    write_plots(res, out)
    write_report(out / "report.json", res.report)
    config.write_valve(out / "fitted.toml", res.cfg_final, ["bench"])
    return res.report


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--time-series", action="store_true", help="also a step response (one run)")
    args = ap.parse_args(argv)
    cfg = config.load()
    model, what = model_for(cfg)
    print(f"force model: {what}")
    cases = [
        ("50 pts spring, back_pressure", dict(effect="back_pressure", size=3e10, mode="spring")),
        ("50 pts spring, loop (2 branches), dry_friction", dict(effect="dry_friction", size=3.0, mode="spring",
                                                                branches=True)),
        ("50 pts spring, noise only", dict(mode="spring")),
        ("50 pts held-stroke, stroke_offset", dict(effect="stroke_offset", size=0.03e-3, mode="held-stroke",
                                                   x_lo=0.12e-3, x_hi=0.69e-3)),
    ]
    datasets = []
    model.clamp = True  # synthetic points just outside a CFD table are clamped (and counted), not refused
    for name, kw in cases:
        data, _ = synth.generate(cfg, model, n=50, **kw)
        datasets.append((name, data))
    datasets.append(("seed table 3 (4 pts, held-stroke, leave-one-out)",
                     read_csv(SEED_CSV)))
    # a step response (401 samples over 10 ms, 0.2 l upstream): transient fits, not part of the 10 s target
    cfg_t = config.apply_overrides(cfg, {"hydraulics.volume": 2e-4})
    data_t, _ = synth.generate(cfg_t, model, "entrained_air", 3e8, mode="time")
    time_cases = [("step response 401 samples, entrained_air", data_t, cfg_t)]
    # issue 25's case: 2,000 samples (target <= 30 s), the step between two readings
    dt = 2.5e-5
    data_2k, _ = synth.generate(cfg_t, model, "damping", 30.0, mode="time",
                                time_opts={"n": 2001, "t_end": 2000 * dt, "t_step": 0.002 + 0.3 * dt})
    time_cases.append(("step response 2001 samples, damping (target 30 s)", data_2k, cfg_t))
    print(f"{'case':50s} {'median s':>9s} {'min s':>7s} {'max s':>7s}  selected")
    with tempfile.TemporaryDirectory() as tmp:
        for name, data, c in [(n, d, cfg) for n, d in datasets] + (time_cases if args.time_series else []):
            times, sel = [], None
            for _ in range(args.repeat if c is cfg else 1):
                t = time.perf_counter()
                rep = whole_loop(data, model, c, Path(tmp), synthetic=not name.startswith("seed"),
                                 mode="held-stroke" if "held-stroke" in name else "auto")
                times.append(time.perf_counter() - t)
                sel = rep["selected"]
            print(f"{name:50s} {statistics.median(times):9.3f} {min(times):7.3f} {max(times):7.3f}  {sel}")


if __name__ == "__main__":
    main()
