"""Benchmarks of the lumped model (run: .venv/bin/python bench/bench_lumped.py).

Everything is measured side by side in one run and printed as medians and ratios; nothing here
is a timed unit test.

1. Steady point: direct solve (``steady.solve``, Newton/Brent) vs the seed paper's
   pseudo-dynamic integration (fixed 1e-6 s steps for 0.1 s, run to the end) - goal: direct
   >= 1000x faster and within 0.1 % in p and x.  Analytic model and a LUT model (tensor spline
   of a 6 x 4 table, as the reference LUT).
2. Transient: 0.1 s with stick/slip (friction 3/2 N), a closing onto the seat with restitution
   0.3 and a re-opening - goal: <= 0.1 s wall, within 0.5 % of a reference with 10x tighter
   tolerances (errors: max |p - p_ref| / max p_ref and max |x - x_ref| / stroke_max on a 5 us
   grid, event times).
"""
from __future__ import annotations

import statistics
import time

import numpy as np

from valvelut import config
from valvelut.lumped import forces, inputs, steady, transient

LPM = steady.LPM


def timed(fn, n):
    out, ts = None, []
    for _ in range(n):
        t = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t)
    return statistics.median(ts), out


def lut_like(cfg, am):
    xs = np.asarray(cfg["sweep"]["strokes"])
    ps = np.asarray(cfg["sweep"]["pressure_drops"])
    X, P = np.meshgrid(xs, ps, indexing="ij")
    cd = 0.61 * (1 + 0.05 * X / xs[-1]) * (1 + 0.01 * P / ps[-1])  # mild variation in x and dp
    f = am.force(X, P) * (1 + 0.02 * P / ps[-1])
    return forces.LutForceModel.from_arrays(xs, ps, cd, f, cfg)


def bench_steady():
    cfg = config.load()
    am = forces.AnalyticForceModel(cfg)
    lm = lut_like(cfg, am)
    print("1. steady point: direct vs pseudo-dynamic (dt 1e-6 s, 0.1 s = 1e5 steps)")
    print(f"   {'model':9s} {'Q l/min':>8s} {'direct ms':>10s} {'pseudo s':>9s} {'ratio':>8s} {'dp %':>9s} {'dx %':>9s}")
    for name, m in (("analytic", am), ("LUT", lm)):
        for q in (9.96, 64.97):
            td, a = timed(lambda: steady.solve(cfg, m, q * LPM), 200)
            tp, b = timed(lambda: steady.solve(cfg, m, q * LPM, method="pseudo-dynamic", dt=1e-6, t_end=0.1,
                                               tol=0.0), 3)
            print(f"   {name:9s} {q:8.2f} {td * 1e3:10.4f} {tp:9.3f} {tp / td:8.0f} "
                  f"{100 * abs(b.p - a.p) / a.p:9.2e} {100 * abs(b.x - a.x) / a.x:9.2e}")


def bench_transient():
    cfg = config.load(overrides={"friction.static": 3.0, "friction.dynamic": 2.0, "poppet.restitution": 0.3})
    m = forces.AnalyticForceModel(cfg)
    cmd = inputs.PiecewiseLinear([0.01, 0.01, 0.04, 0.045, 0.07, 0.07],
                                 [30 * LPM, 60 * LPM, 60 * LPM, 0.0, 0.0, 20 * LPM])
    grid = np.arange(0.0, 0.1 + 1e-12, 5e-6)

    def run(rtol, **kw):
        atol = [1e-9 * rtol / 1e-6 * 1e-3, 1e-7 * rtol / 1e-6, 1.0 * rtol / 1e-6]
        return transient.simulate(cfg, m, 0.1, q_in=cmd, rtol=rtol, atol=atol, **kw)

    print("2. transient 0.1 s: steps 30->60 l/min, ramp to 0 (closes on the seat, e = 0.3), step to 20 l/min;"
          " FS 3 N, FD 2 N")
    for rtol in (1e-4, 1e-6):
        wall, tr = timed(lambda: run(rtol), 7)
        best = min(timed(lambda: run(rtol), 1)[0] for _ in range(5))
        kinds = {}
        for e in tr.events:
            kinds[e["kind"]] = kinds.get(e["kind"], 0) + 1
        print(f"   rtol {rtol:g}: median wall {wall:.4f} s, best {best:.4f} s (goal <= 0.1 s), {tr.segments} segments, "
              f"{tr.nfev} rhs calls, events {kinds}")
        fine = run(rtol, dt_out=5e-6)
        for factor in (10, 100):
            ref = run(rtol / factor, dt_out=5e-6)
            ex = np.max(np.abs(np.interp(grid, fine.t, fine.x) - np.interp(grid, ref.t, ref.x))) / cfg["poppet"]["stroke_max"]
            ep = np.max(np.abs(np.interp(grid, fine.t, fine.p) - np.interp(grid, ref.t, ref.p))) / np.max(ref.p)
            ef = max(abs(fine.x[-1] - ref.x[-1]) / ref.x[-1], abs(fine.p[-1] - ref.p[-1]) / ref.p[-1])
            # breakaway / release / first impact times are well conditioned (a stop reached by an
            # overdamped creep, v -> 0 exponentially, is not: its time is left out, its x is compared above)
            keep = ("breakaway", "release_lo")
            main_ev = [e for e in fine.events if e["kind"] in keep]
            main_ref = [e for e in ref.events if e["kind"] in keep]
            n = min(len(main_ev), len(main_ref))
            dt_ev = max((abs(a["t"] - b["t"]) for a, b in zip(main_ev[:n], main_ref[:n])), default=float("nan"))
            print(f"     vs {factor:3d}x tighter tolerances: max error p {100 * ep:.2e} % of p_max, x {100 * ex:.2e} % "
                  f"of stroke, final state {100 * ef:.1e} %, breakaway/release events {len(main_ev)}/{len(main_ref)} "
                  f"max time shift {dt_ev:.1e} s, impacts {fine.count('impact_lo')}/{ref.count('impact_lo')} "
                  f"(goal within 0.5 %)")


if __name__ == "__main__":
    bench_steady()
    bench_transient()
