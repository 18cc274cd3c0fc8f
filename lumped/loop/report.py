"""The report: the JSON record of a loop run (fields in docs/closed_loop.md), assembled from the steps."""
from __future__ import annotations

import json
import math

import numpy as np

from ..measured import BAR, LPM, MM, atomic_write_text
from . import thresholds
from .baseline import Baseline
from .scoring import error_summary, norm_rms
from .selection import Selection

HELD_STROKE_NOTE = ("held-stroke (orifice) mode: the stroke is imposed, p is predicted from the measured Q and x "
                    "through the model's orifice relation, and the model stroke is the one that passes the "
                    "measured Q at the measured p. Effects acting on the spring force balance (preload_error, spring_rate, "
                    "dry_friction) cannot be identified in this mode and are not candidates.")


def public(d: dict) -> dict:
    """A row without its private entries (``_fit``, ``_loo``)."""
    return {k: v for k, v in d.items() if not k.startswith("_")}


def core_report(prob, mode_reason: str, base: Baseline, rows: list, sel: Selection, fin, excluded: list,
                reason: str) -> dict:
    """The report's fixed part: errors, candidates, decision, noise, scores, thresholds, data."""
    data = prob.data
    return {
        "baseline": error_summary(base.ep, base.ex),
        "candidates": [public(r) for r in rows],
        "selected": sel.selected,
        "final": error_summary(fin.ep, fin.ex),
        "unexplained": bool(fin.unexplained),
        "mode": prob.mode,
        "mode_reason": mode_reason,
        "criterion": base.criterion,
        "selected_reason": reason,
        "selected_effects": [c.name for c in sel.chain],
        "further_rounds": sel.further_rounds,
        "further_held_back": sel.held_back,
        "pair_round": [public(t) for t in sel.pair_round],
        "best_partial": sel.best_partial,
        "ambiguous_with": sel.ambiguous,
        "also_consistent": sel.also,
        "excluded": excluded,
        "noise": base.noise,
        "n_points": data.n,
        "n_residuals": base.n_res,
        "fit_outputs": list(prob.fit_outputs),
        "baseline_chi2": base.chi2,
        "baseline_norm_rms": norm_rms(base.chi2, base.n_res),
        "baseline_score": base.score,
        "final_chi2": fin.chi2,
        "final_norm_rms": fin.norm_rms,
        "final_chi2_p": fin.chi2_p,
        "final_clamped_queries": fin.clamped,
        "thresholds": thresholds.as_report(),
        "data": {"source": data.source, "notes": data.notes, "has_branches": data.has_branches},
    }


def per_point(prob, ep0, ex0, ep1, ex1, p0, x0, p1, x1, loo) -> list:
    """The per-point table (data, declared and final model, errors; none beyond 500 points)."""
    d = prob.data
    if d.n > 500:
        return []
    out = []
    for i in range(d.n):
        row = {"row": int(d.rows[i]), "q_lpm": d.q[i] / LPM, "p_bar": d.p[i] / BAR, "x_mm": d.x[i] / MM,
               "p_model0_bar": p0[i] / BAR, "x_model0_mm": x0[i] / MM,
               "p_err0_pct": 100 * ep0[i], "x_err0_pct": 100 * ex0[i],
               "p_model_bar": p1[i] / BAR, "x_model_mm": x1[i] / MM,
               "p_err_pct": 100 * ep1[i], "x_err_pct": 100 * ex1[i]}
        if d.direction is not None:
            row["direction"] = d.direction[i]
        if d.t is not None:
            row["t_s"] = float(d.t[i])
        if loo is not None:
            row["p_err_loo_pct"] = 100 * loo["ep"][i]
            row["x_err_loo_pct"] = 100 * loo["ex"][i]
        out.append(row)
    return out


def jsonable(o):
    """``o`` with numpy values as plain Python ones (non-finite floats as None), for JSON."""
    if isinstance(o, dict):
        return {str(k): jsonable(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [jsonable(v) for v in o]
    if isinstance(o, np.ndarray):
        return [jsonable(v) for v in o.tolist()]
    if isinstance(o, (np.floating, float)):
        v = float(o)
        return v if math.isfinite(v) else None
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.bool_):
        return bool(o)
    return o


def write_report(path, report: dict) -> None:
    atomic_write_text(path, json.dumps(jsonable(report), indent=2) + "\n")
