"""The decision: a single effect, a pair fitted jointly, or further effects added greedily; with the
runners-up the data cannot rule out (``ambiguous_with``, ``also_consistent``)."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .. import effects as fx
from .baseline import Baseline
from .fit import Fit, fit_effects_windowed, signature
from .labels import size_label
from .problem import Problem
from .scoring import aicc, error_summary, explained, leave_one_out, within_noise
from .thresholds import AMBIGUOUS, EXPLAINED_MIN, SELECT_MARGIN


@dataclass
class Selection:
    """What the loop selected: ``selected`` (the main effect's name or None), the effects in order
    (``chain``) and their joint fit (``final_fit``, leave-one-out ``chain_loo``, score ``chain_score``);
    ``best_partial`` (a decisive candidate that does not explain the residual), the pair round, the
    further rounds and an effect held back because the residual was already within the noise."""

    selected: str | None = None
    best_partial: str | None = None
    final_fit: Fit | None = None
    ambiguous: list = field(default_factory=list)
    also: list = field(default_factory=list)
    pair_round: list = field(default_factory=list)
    pair: dict | None = None
    chain: list = field(default_factory=list)
    chain_loo: dict | None = None
    chain_score: float = 0.0
    further_rounds: list = field(default_factory=list)
    held_back: dict | None = None


def joint_trial(prob: Problem, effects: list, cfg0: dict, starts, use_loo: bool, n_res: int,
                ref_score: float, excess: float) -> dict:
    """Several effects fitted together with the full model (greedy rounds, pairs): its score (LOO chi^2
    or AICc), gain over ``ref_score``, share of the residual ``excess`` above the noise explained,
    fitted values, errors; the fit and leave-one-out result under ``_fit``, ``_loo``."""
    f2 = fit_effects_windowed(prob, effects, cfg0, starts=starts)
    lo2 = leave_one_out(prob, effects, cfg0, f2.u) if use_loo else None
    sc = lo2["chi2"] if use_loo else aicc(f2.chi2, f2.k, n_res)
    pe, xe = prob.predict(f2.cfg)
    return {"effects": [e.name for e in effects], "score": sc, "delta_score": ref_score - sc, "chi2": f2.chi2,
            "k": f2.k, "explained": explained(f2.chi2, f2.k, n_res, excess),
            "params": f2.values(prob, cfg0), **error_summary(*prob.rel_errors(pe, xe)),
            **({"loo": error_summary(lo2["ep"], lo2["ex"])} if lo2 else {}), "_fit": f2, "_loo": lo2}


def select_single(rows: list, base: Baseline) -> Selection:
    """The best single candidate, selected when it gains the margin and fits to the noise or explains
    enough of the residual (``best_partial`` when it only gains); every row gets ``explained``."""
    sel = Selection()
    n_res, excess0, nv = base.n_res, base.excess, base.noise_var
    if rows:
        best = rows[0]
        f = best["_fit"]
        best["explained"] = explained(f.chi2, f.k, n_res, excess0)
        decisive = best["delta_score"] >= SELECT_MARGIN
        fits_noise = within_noise(f.chi2, n_res - f.k, nv)
        if decisive and (fits_noise or best["explained"] >= EXPLAINED_MIN):
            sel.selected = best["effect"]
            sel.final_fit = f
        elif decisive:
            sel.best_partial = best["effect"]
    for r in rows:
        if "explained" not in r:
            f = r["_fit"]
            r["explained"] = explained(f.chi2, f.k, n_res, excess0)
    if sel.selected:
        sel.ambiguous = [r["effect"] for r in rows[1:] if rows[0]["score"] - r["score"] > -AMBIGUOUS]
        # runners-up that also bring the residual to the noise and are not decisively worse: the data
        # prefer the winner, but do not rule these out (named, so that no small effect is a confident answer)
        sel.also = [{"effect": r["effect"], "score_gap": r["score"] - rows[0]["score"], "size": r["size"]}
                    for r in rows[1:] if r["effect"] not in sel.ambiguous
                    and r["score"] - rows[0]["score"] < SELECT_MARGIN and within_noise(r["chi2"], n_res - r["k"], nv)]
    return sel


def select_pair(sel: Selection, prob: Problem, rows: list, cfg0: dict, base: Baseline) -> None:
    """Two effects at once: when no single candidate explains the residual, every pair is fitted
    jointly; a pair is selected only if it brings the residual to the noise and beats the best
    single candidate by the selection margin (each member must earn its parameters)."""
    n_res, nv = base.n_res, base.noise_var
    single = {r["effect"]: r for r in rows}
    order = [fx.LIBRARY[r["effect"]] for r in rows]  # better single first within each pair
    for i, a in enumerate(order):
        for b in order[i + 1:]:
            ua, ub = single[a.name]["_fit"].u, single[b.name]["_fit"].u
            starts = [np.concatenate([ua, ub]), np.concatenate([ua, np.zeros_like(ub)]),
                      np.concatenate([np.zeros_like(ua), ub])]
            t = joint_trial(prob, [a, b], cfg0, starts, base.use_loo, n_res, rows[0]["score"], base.excess)
            t.update(effect=f"{a.name}+{b.name}", fits_noise=within_noise(t["chi2"], n_res - t["k"], nv),
                     size=f"{size_label(a, cfg0, t['params'])}; {size_label(b, cfg0, t['params'])}")
            sel.pair_round.append(t)
    sel.pair_round.sort(key=lambda t: t["score"])
    t = sel.pair_round[0] if sel.pair_round else None
    if t is not None and t["fits_noise"] and t["delta_score"] >= SELECT_MARGIN:
        sel.pair = t
        sel.selected, sel.best_partial = t["effects"][0], None
        sel.final_fit = t["_fit"]
        sel.ambiguous = [u["effect"] for u in sel.pair_round[1:] if t["score"] - u["score"] > -AMBIGUOUS]


def further_trials(prob: Problem, sel: Selection, cands: list, cfg0: dict, base: Baseline) -> list:
    """Every candidate not yet in the chain fitted together with it, best score first."""
    final_fit = sel.final_fit
    r_cur = final_fit.r
    excess_cur = final_fit.chi2 - (base.n_res - final_fit.k)
    trials = []
    for e in cands:
        if e in sel.chain:
            continue
        sig = signature(prob, e, final_fit.cfg, r_cur)
        if not np.any(sig["J"]):
            continue
        starts = [np.concatenate([final_fit.u, z]) for z in (np.zeros(len(sig["u_linear"])), sig["u_linear"],
                                                             0.5 * sig["u_linear"])]
        t = joint_trial(prob, sel.chain + [e], cfg0, starts, base.use_loo, base.n_res, sel.chain_score, excess_cur)
        t.update(effect=e.name, signature_match=sig["match"], size=size_label(e, cfg0, t["params"]))
        trials.append(t)
    trials.sort(key=lambda t: t["score"])
    return trials


def add_further(sel: Selection, prob: Problem, cands: list, cfg0: dict, base: Baseline, max_effects: int) -> None:
    """Further effects (greedy forward selection): only after a main effect, only while a significant
    residual remains, and each must pass the same test against the model with the effects so far."""
    n_res, nv = base.n_res, base.noise_var
    while sel.final_fit is not None and len(sel.chain) < max_effects:
        # a further effect is tried in any case (reported), but added only while the residual left is
        # significantly above the noise: below it, a gain in score is the fit of what the noise level
        # already allows for (the instruments and, with a CFD table, its own uncertainty)
        residual_left = not within_noise(sel.final_fit.chi2, n_res - sel.final_fit.k, nv)
        trials = further_trials(prob, sel, cands, cfg0, base)
        if not trials:
            break
        sel.further_rounds.append([{k: v for k, v in t.items() if not k.startswith("_")} for t in trials])
        t = trials[0]
        ok = t["delta_score"] >= SELECT_MARGIN and (within_noise(t["chi2"], n_res - t["k"], nv)
                                                    or t["explained"] >= EXPLAINED_MIN)
        if ok and not residual_left:
            sel.held_back = {"effect": t["effect"], "delta_score": t["delta_score"], "size": t["size"],
                             "p_rms_pct": t["p_rms_pct"], "x_rms_pct": t["x_rms_pct"], "loo": t.get("loo"),
                             "reason": "the residual left by the effects so far is within the noise level (instruments"
                                       " and the model's own uncertainty): not added"}
            ok = False
        if not ok:
            break
        sel.chain.append(fx.LIBRARY[t["effect"]])
        sel.final_fit, sel.chain_loo, sel.chain_score = t["_fit"], t["_loo"], t["score"]


def select(prob: Problem, rows: list, cands: list, cfg0: dict, base: Baseline, max_effects: int) -> Selection:
    """Single candidate, then (when none explains the residual) pairs, then further effects."""
    sel = select_single(rows, base)
    if sel.selected is None and sel.best_partial and max_effects >= 2 and len(cands) >= 2:
        select_pair(sel, prob, rows, cfg0, base)
    sel.chain = [fx.LIBRARY[sel.selected]] if sel.selected else []
    sel.chain_loo = rows[0]["_loo"] if (sel.selected and base.use_loo) else None
    sel.chain_score = rows[0]["score"] if sel.selected else base.score
    if sel.pair is not None:
        sel.chain = [fx.LIBRARY[e] for e in sel.pair["effects"]]
        sel.chain_loo, sel.chain_score = sel.pair["_loo"], sel.pair["score"]
    add_further(sel, prob, cands, cfg0, base, max_effects)
    return sel
