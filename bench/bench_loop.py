"""Benchmark of the closed loop: a 50-point static data set through the whole loop (target <= 10 s).

    .venv/bin/python bench/bench_loop.py [--repeat 5]

Each case: synthetic data (model + one effect + 0.2 % noise), then everything `valvelut loop` does
(mode detection, baseline, noise estimate, every candidate fitted with the full lumped model,
selection, final errors, report JSON, plots, fitted valve file). Prints the median wall time of
each case. The force model is the reference LUT when luts/reference_prv.h5 exists, else a small
LUT-type table built from analytic arrays (lumped.synth.reynolds_table_model).
"""
from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from lumped import loop, synth  # noqa: E402
from lumped.measured import read_csv  # noqa: E402
from valvelut import config  # noqa: E402


def model_for(cfg):
    if config.REFERENCE_LUT.is_file():
        from lumped.forces import LutForceModel
        from pipeline import lut

        return LutForceModel(lut.read(config.REFERENCE_LUT)), "reference LUT"
    return synth.reynolds_table_model(cfg), "analytic-array LUT (reference LUT not built yet)"


def whole_loop(data, model, cfg, out: Path):
    res = loop.run_loop(data, model, cfg)
    loop.write_plots(res, out)
    loop.write_report(out / "report.json", res["report"])
    loop.write_valve(out / "fitted.toml", res["cfg_final"], ["bench"])
    return res["report"]


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args(argv)
    cfg = config.load()
    model, what = model_for(cfg)
    print(f"force model: {what}")
    cases = [
        ("50 pts spring, back_pressure", dict(effect="back_pressure", size=3e10, mode="spring")),
        ("50 pts spring, loop (2 branches), dry_friction", dict(effect="dry_friction", size=3.0, mode="spring",
                                                                branches=True)),
        ("50 pts spring, noise only", dict(mode="spring")),
        ("50 pts held-stroke, stroke_offset", dict(effect="stroke_offset", size=0.03e-3, mode="held-stroke")),
    ]
    datasets = []
    for name, kw in cases:
        data, _ = synth.generate(cfg, model, n=50, **kw)
        datasets.append((name, data))
    datasets.append(("seed table 3 (4 pts, held-stroke, leave-one-out)",
                     read_csv("/work/shared/data/prv_static_dalla_vedova.csv")))
    print(f"{'case':50s} {'median s':>9s} {'min s':>7s} {'max s':>7s}  selected")
    with tempfile.TemporaryDirectory() as tmp:
        for name, data in datasets:
            times, sel = [], None
            for _ in range(args.repeat):
                t = time.perf_counter()
                rep = whole_loop(data, model, cfg, Path(tmp))
                times.append(time.perf_counter() - t)
                sel = rep["selected"]
            print(f"{name:50s} {statistics.median(times):9.3f} {min(times):7.3f} {max(times):7.3f}  {sel}")


if __name__ == "__main__":
    main()
