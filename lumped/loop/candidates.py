"""The first round: every candidate effect fitted alone with the full model (process pool for large
data sets), scored and ranked."""
from __future__ import annotations

import os
import time

import numpy as np

from .. import effects as fx
from .baseline import Baseline
from .fit import bounds, fit_effects, fit_effects_windowed, signature
from .labels import size_label
from .problem import Problem
from .scoring import aicc, bic, error_summary, leave_one_out


def fit_candidate(prob: Problem, e, cfg0: dict, r0: np.ndarray, use_loo: bool) -> dict:
    """One effect fitted alone: its fit, first-order signature, predictions and leave-one-out result."""
    if prob.mode == "time":  # transients: the signature of the early response (before phases drift)
        w = prob.time_windows()[0]
        sig = signature(prob, e, cfg0, prob.residuals(cfg0, w), idx=w)
        sig["J"] = None  # not a Jacobian of the full record: the fit builds its own
    else:
        sig = signature(prob, e, cfg0, r0)
    lo, hi, _ = bounds([e], cfg0, prob.ctx)
    ulin = sig["u_linear"]
    known = {tuple(np.zeros(len(lo))): r0, **sig["known"]}
    if sig["J"] is not None and not np.any(sig["J"]):  # the data do not see this effect at all
        f = fit_effects(prob, [e], cfg0, starts=[np.zeros(len(lo))], max_nfev=0, J0=sig["J"], known=known)
        return {"fit": f, "signature": sig, "pred": prob.predict(f.cfg), **({"loo": leave_one_out(prob, [], cfg0, f.u)} if use_loo else {})}
    starts = [np.zeros(len(lo)), ulin, 0.5 * ulin]
    if prob.mode == "time" and len(lo) == 1:
        # transients are far from linear in the capacity and the damping: add a coarse grid of starts
        grid = (-20.0, -12.0, -6.0, 6.0, 12.0) if e.params[0].transform == "log" else (-8.0, -4.0, 4.0, 10.0, 25.0)
        starts += [np.array([g]) for g in grid if lo[0] <= g <= hi[0]]
    f = fit_effects_windowed(prob, [e], cfg0, starts=starts, J0=sig["J"], known=known)
    out = {"fit": f, "signature": {k: v for k, v in sig.items() if k != "known"}}
    out["pred"] = prob.predict(f.cfg)
    if use_loo:
        out["loo"] = leave_one_out(prob, [e], cfg0, f.u)
    return out


def worker(args):
    """:func:`fit_candidate` by effect name, timed (runs in a worker process)."""
    prob, name, cfg0, r0, use_loo = args
    e = fx.LIBRARY[name]
    t = time.perf_counter()
    out = fit_candidate(prob, e, cfg0, r0, use_loo)
    out["seconds"] = time.perf_counter() - t
    out["fit"].effects = [name]  # keep it picklable and light
    return name, out


def fit_all(prob: Problem, cands: list, cfg0: dict, base: Baseline, workers: int | None) -> dict:
    """{name: fit_candidate result} of every candidate; the fits are independent: spread over
    processes for large data sets only (``workers``: None = automatic)."""
    results = {}
    jobs = [(prob, e.name, cfg0, base.r, base.use_loo) for e in cands]
    auto = min(len(jobs), os.cpu_count() or 1, 4) if prob.data.n * len(jobs) > 3000 else 1
    nworkers = workers if workers is not None else auto
    if nworkers > 1 and len(jobs) > 1 and prob.mode != "held-stroke":
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(max_workers=nworkers, mp_context=mp.get_context("fork")) as ex:
            for name, out in ex.map(worker, jobs):
                results[name] = out
    else:
        for j in jobs:
            name, out = worker(j)
            results[name] = out
    return results


def candidate_row(prob: Problem, e, out: dict, cfg0: dict, base: Baseline) -> dict:
    """The report row of one candidate (its fit and leave-one-out result kept under ``_fit``, ``_loo``)."""
    n_res = base.n_res
    f = out["fit"]
    f.effects = [e]
    prob.remember_phases(f.cfg, f.phases, f.chi2)  # fitted in a worker process: its phases come with it
    pe, xe = out["pred"]
    epe, exe = prob.rel_errors(pe, xe)
    s = error_summary(epe, exe)
    k = f.k
    row = {"effect": e.name, "params": f.values(prob, cfg0), "score": None,
           "p_rms_pct": s["p_rms_pct"], "p_max_pct": s["p_max_pct"],
           "x_rms_pct": s["x_rms_pct"], "x_max_pct": s["x_max_pct"],
           "chi2": f.chi2, "k": k, "aicc": aicc(f.chi2, k, n_res), "bic": bic(f.chi2, k, n_res),
           "signature_match": out["signature"]["match"], "signature": e.signature, "physics": e.physics,
           "change": e.describe_change(cfg0, f.values(prob, cfg0)),
           "size": size_label(e, cfg0, f.values(prob, cfg0)), "fit_evaluations": f.nfev,
           "seconds": out.get("seconds")}
    if base.use_loo:
        lo_ = out["loo"]
        row["loo_chi2"] = lo_["chi2"]
        row["loo"] = error_summary(lo_["ep"], lo_["ex"])
        row["score"] = lo_["chi2"]
    else:
        row["score"] = row["aicc"]
    row["delta_score"] = base.score - row["score"]
    row["_fit"] = f
    row["_loo"] = out.get("loo")
    return row


def candidate_round(prob: Problem, cands: list, cfg0: dict, base: Baseline, workers: int | None) -> list:
    """Every candidate fitted alone: report rows, best score first."""
    results = fit_all(prob, cands, cfg0, base, workers)
    rows = [candidate_row(prob, e, results[e.name], cfg0, base) for e in cands]
    rows.sort(key=lambda r: r["score"])
    return rows
