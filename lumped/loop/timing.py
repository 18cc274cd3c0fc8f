"""Time series: when each logged flow step happened inside its sampling interval (a nuisance of the data).

A step logged between readings k and k + 1 (``valvelut.lumped.timeseries.input_jumps``) happened at
t_k + phase (t_k+1 - t_k), phase in [0, 1] unknown: the data logger saw one reading before it and one
after.  The loop fits each phase as a nuisance parameter (a uniform prior on [0, 1]; it moves no
physical parameter of the valve):

1. with the declared model, before the baseline (:func:`fit_input_timing`), one step after the other,
   on the readings that step decides (from it to the next step): a grid of :data:`PHASE_GRID` phases,
   then a bounded Brent search around the best one (to :data:`PHASE_TOL`);
2. jointly with the effects of every candidate and trial (``valvelut.lumped.loop.fit.fit_with_phases``:
   bounded least squares on the effects and the phases, from the candidate's own fit), each model
   scored with its own phases: with a wrong capacity the declared model's best phase is biased (a
   slower pressure rise looks like a later step), but the shape of the first readings after the step
   tells the two apart; the selected model's phases are the final ones (:func:`use_final_phases`).

The report's ``input_timing`` lists each step: its rows, the interval, the fitted phase and time.
"""
from __future__ import annotations

import time

import numpy as np

from ..timeseries import DEFAULT_PHASE, input_jumps
from .problem import Problem

PHASE_GRID = 11  # phases 0, 0.1, ..., 1 tried first (the objective can have several minima: ringing)
PHASE_TOL = 2e-3  # the fitted phase's resolution (of a sampling interval)


def fit_input_timing(prob: Problem, cfg: dict, log=None) -> dict:
    """Fit the phase of every logged flow step with the model ``cfg`` (module doc); sets
    ``prob.input_phases`` and returns the report's ``input_timing`` ({} when there is none)."""
    from scipy.optimize import minimize_scalar  # heavy: only for time series with steps

    if prob.mode != "time":
        return {}
    data = prob.data
    jumps = input_jumps(data)
    if not jumps:
        return {}
    t0, evals0 = time.perf_counter(), prob.evals
    for j, k in enumerate(jumps):
        last = (jumps[j + 1] if j + 1 < len(jumps) else data.n - 1)
        idx = np.arange(k + 1, last + 1)

        def chi2(phase, k=k, idx=idx):
            prob.input_phases[k] = float(phase)
            r = prob.residuals(cfg, idx)
            return float(r @ r)

        grid = np.linspace(0.0, 1.0, PHASE_GRID)
        vals = [chi2(g) for g in grid]
        b = int(np.argmin(vals))
        h = 1.0 / (PHASE_GRID - 1)
        lo, hi = max(grid[b] - h, 0.0), min(grid[b] + h, 1.0)
        res = minimize_scalar(chi2, bounds=(lo, hi), method="bounded", options={"xatol": PHASE_TOL})
        best = float(res.x) if res.fun <= vals[b] else float(grid[b])
        prob.input_phases[k] = best
    prob.clear_cache()
    out = timing_report(prob, jumps)
    out.update(evaluations=prob.evals - evals0, seconds=time.perf_counter() - t0)
    if log:
        log("input timing: " + ", ".join(f"step at rows {s['rows'][0]}-{s['rows'][1]}: phase {s['phase']:.3f}"
                                         for s in out["steps"]))
    return out


def timing_report(prob: Problem, jumps: list) -> dict:
    d = prob.data
    steps = []
    for k in jumps:
        ph = float(prob.input_phases.get(k, DEFAULT_PHASE))
        ta, tb = float(d.t[k]), float(d.t[k + 1])
        steps.append({"rows": [int(d.rows[k]), int(d.rows[k + 1])], "between_s": [ta, tb], "phase": ph,
                      "t_step_s": ta + ph * (tb - ta), "q_before_lpm": float(d.q[k]) * 6e4,
                      "q_after_lpm": float(d.q[k + 1]) * 6e4})
    return {"steps": steps,
            "note": "each flow step logged between two readings happened at an unknown time inside that interval: "
                    "its phase (0 = at the reading before, 1 = at the reading after) is fitted as a nuisance "
                    "parameter, first with the declared model, then with the selected one"}


def use_final_phases(prob: Problem, sel, timing: dict) -> dict:
    """The selected model's own phases (fitted jointly with its effects) become the current ones for
    the final evaluation and the report; returns the updated ``input_timing``."""
    fit = sel.final_fit
    if not timing or fit is None or not fit.phases:
        return timing
    declared = timing["steps"]
    prob.input_phases = dict(fit.phases)
    prob.clear_cache()
    out = timing_report(prob, input_jumps(prob.data)) | {k: timing[k] for k in ("evaluations", "seconds")}
    for s_, d in zip(out["steps"], declared):
        s_["phase_declared_model"] = d["phase"]
    out["fitted_with"] = [e.name for e in sel.chain]
    return out
