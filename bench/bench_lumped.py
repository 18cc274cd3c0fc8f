"""Benchmarks of the lumped model (run: .venv/bin/python bench/bench_lumped.py).

Everything is measured side by side in one run and printed as medians and ratios; nothing here
is a timed unit test.

1. Steady point: direct solve (``steady.solve``, Newton/Brent) vs the seed paper's
   pseudo-dynamic integration (fixed 1e-6 s steps for 0.1 s, run to the end) - goal: direct
   >= 1000x faster and within 0.1 % in p and x.  Analytic model and a LUT model (tensor spline
   of a 6 x 4 table, as the reference LUT).
2. Transient: 0.1 s with stick/slip (friction 3/2 N), a closing onto the seat with restitution
   0.3 and a re-opening - goal: <= 0.1 s wall (issue 23: goal 0.05 s), within 0.5 % of a reference
   with 10x tighter tolerances (errors: max |p - p_ref| / max p_ref and max |x - x_ref| / stroke_max
   on a 5 us grid, event times).  Force models: the analytic seed model, the committed reference
   LUT (luts/reference_prv.h5, clamped: the closing drop leaves its dp range) and the LUT-type
   table ``lut_like``.  Today's simulator and the new one run side by side, interleaved, with
   medians, their ratio and a check that both give the same trajectory to the last bit: today =
   the per-point loop over the spline's nested cell lists (``query_path = "loop"``) and
   ``scipy.integrate.solve_ivp``; new = one flat bicubic coefficient tuple per cell (``"cells"``)
   and ``valvelut.lumped.ivp.solve_ivp`` (scipy's loop with the event checks on floats).  Both
   share the rest (the right-hand side on floats since issue 23), so the ratio is a lower bound.
   The array path (``"vector"``, one point through ``coefficients``) is timed on the reference LUT.
3. The single-point query ``qf1`` alone on the reference LUT, each path (open and near-closed).
"""
from __future__ import annotations

import argparse
import statistics
import time
import timeit

import numpy as np

from valvelut import config
from scipy.integrate import solve_ivp as scipy_solve_ivp

from valvelut.lumped import forces, inputs, ivp, steady, transient
from valvelut.lumped.network import hybrid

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


KEEP_EVENTS = ("breakaway", "release_lo")


def transient_case():
    cfg = config.load(overrides={"friction.static": 3.0, "friction.dynamic": 2.0, "poppet.restitution": 0.3})
    cmd = inputs.PiecewiseLinear([0.01, 0.01, 0.04, 0.045, 0.07, 0.07],
                                 [30 * LPM, 60 * LPM, 60 * LPM, 0.0, 0.0, 20 * LPM])
    return cfg, cmd


def transient_models(cfg):
    am = forces.AnalyticForceModel(cfg)
    ref = forces.load_model(argparse.Namespace(model="lut", lut=None, clamp=True), cfg)  # luts/reference_prv.h5
    ll = lut_like(cfg, am)
    ll.clamp = True
    return (("analytic", am), ("reference LUT", ref), ("lut_like", ll))


def run_transient(cfg, cmd, m, rtol, **kw):
    atol = [1e-9 * rtol / 1e-6 * 1e-3, 1e-7 * rtol / 1e-6, 1.0 * rtol / 1e-6]
    return transient.simulate(cfg, m, 0.1, q_in=cmd, rtol=rtol, atol=atol, **kw)


def interleaved(fns: dict, n: int):
    """(median wall, best wall, median CPU) [s] of each function, run in turns (a load change hits all
    alike; the CPU time of this process is what the run costs when other jobs share the cores)."""
    ts = {k: [] for k in fns}
    cpu = {k: [] for k in fns}
    out = {}
    for _ in range(n):
        for k, fn in fns.items():
            t, c = time.perf_counter(), time.process_time()
            out[k] = fn()
            ts[k].append(time.perf_counter() - t)
            cpu[k].append(time.process_time() - c)
    return {k: (statistics.median(v), min(v), statistics.median(cpu[k])) for k, v in ts.items()}, out


def variant(m, path, solver, fn):
    """fn() with the LUT model's scalar query path set to ``path`` (models without one: as they are) and the
    transient's segments integrated by ``solver`` (scipy's solve_ivp: today's; valvelut.lumped.ivp's: new)."""
    def run():
        saved = getattr(m, "query_path", None), hybrid.solve_ivp
        if saved[0] is not None:
            m.query_path = path
        hybrid.solve_ivp = solver
        try:
            return fn()
        finally:
            if saved[0] is not None:
                m.query_path = saved[0]
            hybrid.solve_ivp = saved[1]
    return run


def accuracy(cfg, cmd, m, rtol, grid):
    """Errors of the run at rtol against runs with 10x and 100x tighter tolerances (new query path)."""
    fine = run_transient(cfg, cmd, m, rtol, dt_out=5e-6)
    lines = []
    for factor in (10, 100):
        ref = run_transient(cfg, cmd, m, rtol / factor, dt_out=5e-6)
        ex = np.max(np.abs(np.interp(grid, fine.t, fine.x) - np.interp(grid, ref.t, ref.x))) / cfg["poppet"]["stroke_max"]
        ep = np.max(np.abs(np.interp(grid, fine.t, fine.p) - np.interp(grid, ref.t, ref.p))) / np.max(ref.p)
        ef = max(abs(fine.x[-1] - ref.x[-1]) / max(ref.x[-1], 1e-12), abs(fine.p[-1] - ref.p[-1]) / ref.p[-1])
        # breakaway / release / first impact times are well conditioned (a stop reached by an
        # overdamped creep, v -> 0 exponentially, is not: its time is left out, its x is compared above)
        main_ev = [e for e in fine.events if e["kind"] in KEEP_EVENTS]
        main_ref = [e for e in ref.events if e["kind"] in KEEP_EVENTS]
        n = min(len(main_ev), len(main_ref))
        dt_ev = max((abs(a["t"] - b["t"]) for a, b in zip(main_ev[:n], main_ref[:n])), default=float("nan"))
        ok = "within" if max(ep, ex) <= 0.005 else "NOT within"
        lines.append(f"     vs {factor:3d}x tighter tolerances: max error p {100 * ep:.2e} % of p_max, x {100 * ex:.2e} % "
                     f"of stroke, final state {100 * ef:.1e} %, breakaway/release events {len(main_ev)}/{len(main_ref)} "
                     f"max time shift {dt_ev:.1e} s, impacts {fine.count('impact_lo')}/{ref.count('impact_lo')} "
                     f"({ok} 0.5 %)")
    return lines


def same_run(a, b) -> bool:
    return (np.array_equal(a.t, b.t) and np.array_equal(a.x, b.x) and np.array_equal(a.p, b.p)
            and np.array_equal(a.v, b.v) and a.events == b.events and a.clamped == b.clamped)


def bench_transient(n: int = 9):
    cfg, cmd = transient_case()
    grid = np.arange(0.0, 0.1 + 1e-12, 5e-6)
    print("2. transient 0.1 s: steps 30->60 l/min, ramp to 0 (closes on the seat, e = 0.3), step to 20 l/min;"
          f" FS 3 N, FD 2 N; per run: wall median (best), CPU median of {n} interleaved runs")
    for name, m in transient_models(cfg):
        for rtol in (1e-4, 1e-6):
            def go(m=m, rtol=rtol):
                return run_transient(cfg, cmd, m, rtol)

            lut = hasattr(m, "query_path")
            fns = {"today": variant(m, "loop", scipy_solve_ivp, go), "new": variant(m, "cells", ivp.solve_ivp, go)}
            if lut and name == "reference LUT" and rtol == 1e-6:
                fns["vector"] = variant(m, "vector", scipy_solve_ivp, go)
            walls, runs = interleaved(fns, n if "vector" not in fns else 3)
            tr = runs["new"]
            kinds = {}
            for e in tr.events:
                kinds[e["kind"]] = kinds.get(e["kind"], 0) + 1
            med, best, cnew = walls["new"]
            told, bold, cold = walls["today"]
            print(f"   {name}, rtol {rtol:g}: wall today {told:.4f} s ({bold:.4f}), new {med:.4f} s ({best:.4f}), ratio "
                  f"{told / med:.2f}; CPU today {cold:.4f} s, new {cnew:.4f} s, ratio {cold / cnew:.2f}; same trajectory "
                  f"{same_run(runs['today'], tr)}; goal <= 0.1 s: {'met' if med <= 0.1 else 'NOT met'}, 0.05 s: "
                  f"{'met' if med <= 0.05 else 'not met'}")
            if "vector" in walls:
                print(f"     array path (vector) wall {walls['vector'][0]:.3f} s, CPU {walls['vector'][2]:.3f} s, ratio to new "
                      f"{walls['vector'][2] / cnew:.0f}, "
                      f"same trajectory {same_run(runs['vector'], tr)}")
            print(f"     {tr.segments} segments, {tr.nfev} rhs calls, {tr.clamped} clamped queries, events {kinds}")
            for line in accuracy(cfg, cmd, m, rtol, grid):
                print(line)


def bench_query():
    """Single-point LUT query (Q and F, ``qf1``) on the reference LUT: each path, open and near-closed."""
    cfg, _ = transient_case()
    m = transient_models(cfg)[1][1]
    x0 = m.x_range[0]
    print("3. single-point LUT query qf1 (reference LUT), us per call (median of 5 repeats)")
    for path in ("vector", "loop", "cells"):
        m.query_path = path
        row = []
        for x in (0.5 * x0, 3 * x0):
            reps = 200 if path == "vector" else 2000
            t = timeit.repeat(lambda x=x: m.qf1(x, 2.0e6, "quiet"), number=reps, repeat=5)
            row.append(statistics.median(t) / reps * 1e6)
        print(f"   {path:7s} open {row[1]:8.2f}   near-closed law {row[0]:8.2f}")
    m.query_path = "cells"


if __name__ == "__main__":
    bench_steady()
    bench_transient()
    bench_query()
