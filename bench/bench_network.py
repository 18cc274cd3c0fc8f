"""Benchmark of network transients: the reference evaluation vs the compiled fast path, side by side.

    .venv/bin/python bench/bench_network.py [--repeat 3] [--frictions 0 10 40] [--regulator-t 0.3] [--thrust-t 1]

Both paths run in the same process on the same network (``Network.fast = False``: the straightforward
``evaluate_reference`` / ``rhs_reference`` and no memo; ``True``: ``valvelut.lumped.network.fast``).
Printed per case: median wall [s] of each path and their ratio, right-hand-side evaluations (nfev; the
Jacobians LSODA builds by finite differences cost one evaluation per state: njev x states of them),
us per evaluation (wall / nfev) and the largest difference of every named output between the two paths
(relative to that output's largest magnitude) on the output grid.

(a) the relief valve as a network (``build.network(config.load(), model)``, the committed reference
    LUT): 0.1 s, friction 3 / 2 N, restitution 0.3; supply 30 -> 60 l/min, ramp to 0 (closes on the
    seat, impacts), step to 20 l/min: stick/slip and stop impacts (issue 23 item 5: <= 0.1 s wall);
    again with an outlet line (outlet.line_resistance: a junction port of volume 0, solved by Newton).
(b) the draft thrust regulator (bench/regulator_draft.toml over cases/multislope_regulator.toml,
    water): supply step 40 -> 45 bar at 10 ms, 0.3 s, at the given diaphragm frictions
    (static = dynamic); issue 23 item 5: the 1 s transient in <= 1 s.
(c) the thrust regulator of cases/thrust_regulator.toml (its control element's CFD table,
    luts/thrust_regulator.h5): supply step 40 -> 45 bar at 10 ms, 1 s (one run of each path).
(d) the thrust regulator's 1 s input-pressure transient (seed b's Fig. 6 profile, ``valvelut regulator
    --input-transient``: studies.Regulator.input_transient, rtol 1e-4, the fast path) against a 10x finer
    (rtol 1e-5) run: median wall of --repeat runs, the largest difference of the output pressure in % of its
    maximum; issue 23 item 5: <= 1 s, within 0.5 % of the finer run.
"""
from __future__ import annotations

import argparse
import statistics
import time
import tomllib
import types
from pathlib import Path

import numpy as np

from valvelut import config, paths
from valvelut.lumped import forces, inputs
from valvelut.lumped.network import build, hybrid, steady

LPM = 1.0 / 60000.0
HERE = Path(__file__).resolve().parent


def relief_case(line_resistance: float = 0.0):
    cfg = config.load(overrides={"friction.static": 3.0, "friction.dynamic": 2.0, "poppet.restitution": 0.3,
                                 "outlet.line_resistance": line_resistance})
    model = forces.load_model(types.SimpleNamespace(lut=None, model="lut"), cfg)
    net = build.network(cfg, model)
    net.set_signal("supply", 30 * LPM)
    y0 = steady.solve(net).y
    net.set_signal("supply", inputs.PiecewiseLinear([0.01, 0.01, 0.04, 0.045, 0.07, 0.07],
                                                    [30 * LPM, 60 * LPM, 60 * LPM, 0.0, 0.0, 20 * LPM]))
    return net, y0, 0.1, 1e-4


def regulator_case(friction: float, t_end: float):
    with open(paths.cases_dir() / "multislope_regulator.toml", "rb") as fh:
        raw = tomllib.load(fh)
    with open(HERE / "regulator_draft.toml", "rb") as fh:
        raw.update(tomllib.load(fh))
    raw["fluid"] = {"density": 998.0, "viscosity": 1e-6, "bulk_modulus": 2.2e9, "vapour_pressure": 2.3e3}
    raw["diaphragm"]["friction"] = {"static": friction, "dynamic": friction}
    net = build.network(config.resolve(raw))
    net.set_signal("supply", 40e5)
    y0 = steady.solve(net).y
    net.set_signal("supply", inputs.Step(0.01, 40e5, 45e5))
    return net, y0, t_end, 2e-4


def thrust_case(t_end: float):
    cfg = config.load(paths.cases_dir() / "thrust_regulator.toml")
    net = build.network(cfg, forces.load_model(types.SimpleNamespace(lut=None, model="lut"), cfg))
    net.set_signal("supply", 40e5)
    y0 = steady.solve(net).y
    net.set_signal("supply", inputs.Step(0.01, 40e5, 45e5))
    return net, y0, t_end, 2e-4


def run(net, y0, t_end, dt_out, fast: bool, repeat: int):
    net.fast = fast
    walls, tr = [], None
    for _ in range(repeat):
        t = time.perf_counter()
        tr = hybrid.simulate(net, t_end, np.array(y0), dt_out=dt_out, keep_partial=True)
        walls.append(time.perf_counter() - t)
    net.fast = True
    return statistics.median(walls), tr


def difference(a, b) -> tuple[float, str]:
    """Largest |a - b| / max |a| over the named outputs (inf if the sample times differ)."""
    if a.t.shape != b.t.shape or np.max(np.abs(a.t - b.t), initial=0.0) > 0:
        return np.inf, "t"
    worst, name = 0.0, ""
    for k, va in a.out.items():
        d = float(np.max(np.abs(va - b.out[k]), initial=0.0)) / max(float(np.max(np.abs(va), initial=0.0)), 1e-300)
        if d > worst:
            worst, name = d, k
    return worst, name


def report(label, case, repeat):
    net, y0, t_end, dt_out = case
    w_old, old = run(net, y0, t_end, dt_out, False, repeat)
    w_new, new = run(net, y0, t_end, dt_out, True, repeat)
    d, name = difference(old, new)
    ev = len(new.events)
    print(f"   {label:28s} {t_end:5.2f} {ev:6d} {w_old:9.3f} {w_new:9.3f} {w_old / w_new:6.2f} "
          f"{old.nfev:7d} {new.nfev:7d} {new.njev:5d} x{net.size:<3d}"
          f"{1e6 * w_old / old.nfev:8.1f} {1e6 * w_new / new.nfev:8.1f}   {d:8.1e} {name}")
    return new


def input_transient(repeat: int) -> None:
    from valvelut.lumped.network import studies

    cfg = config.load(paths.cases_dir() / "thrust_regulator.toml")
    model = forces.load_model(types.SimpleNamespace(lut=None, model="lut"), cfg)
    reg = studies.Regulator(cfg, model)
    walls, cols = [], None
    for _ in range(repeat):
        tr, cols = reg.input_transient(1.0)
        walls.append(tr.wall)
    fine_tr, fine = reg.input_transient(1.0, rtol=1e-5)
    err = float(np.max(np.abs(cols["p_out_bar"] - fine["p_out_bar"])) / np.max(fine["p_out_bar"]))
    w = statistics.median(walls)
    print(f"(d) thrust regulator input transient 1 s (Fig. 6), rtol 1e-4: wall median {w:.3f} s (best {min(walls):.3f}), "
          f"{tr.nfev} evaluations, {len(tr.events)} events; rtol 1e-5: {fine_tr.wall:.3f} s, ratio {fine_tr.wall / w:.2f}; "
          f"output pressure within {100 * err:.4f} % of the finer run; goal <= 1 s: {'met' if w <= 1.0 else 'NOT met'}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--frictions", type=float, nargs="*", default=[0.0, 10.0, 40.0])
    ap.add_argument("--regulator-t", type=float, default=0.3)
    ap.add_argument("--thrust-t", type=float, default=1.0, help="0: skip the thrust regulator (c)")
    args = ap.parse_args(argv)
    print("network transients: reference evaluation (old) vs compiled fast path (new); medians of "
          f"{args.repeat} runs")
    print(f"   {'case':28s} {'t s':>5s} {'events':>6s} {'old s':>9s} {'new s':>9s} {'ratio':>6s} "
          f"{'nfev old':>7s} {'new':>7s} {'njev':>5s} {'':4s}{'us/ev old':>8s} {'new':>8s}   {'max diff':>8s} output")
    report("(a) relief 0.1 s", relief_case(), args.repeat)
    report("(a) + outlet line (junction)", relief_case(2e11), args.repeat)
    for f in args.frictions:
        report(f"(b) regulator F={f:g} N", regulator_case(f, args.regulator_t), args.repeat)
    if args.thrust_t > 0:
        report("(c) thrust regulator", thrust_case(args.thrust_t), 1)
    input_transient(args.repeat)


if __name__ == "__main__":
    main()
