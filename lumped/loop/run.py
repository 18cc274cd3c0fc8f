"""``run_loop``: the closed loop as a pipeline of named steps (see the package doc)."""
from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass

import numpy as np

from .. import effects as fx
from .. import hydraulics, plausible
from ..balance import Poppet
from ..forces import adapt, clamping, query_marks
from ..measured import Measured
from . import explain
from .baseline import Baseline, evaluate_baseline
from .candidates import candidate_round
from .fit import param_intervals, param_values
from .mode import resolve_mode
from .problem import Problem
from .reference import flow_area_check, free_orifice_of
from .report import HELD_STROKE_NOTE, core_report, per_point
from .screened import run_screened
from .scoring import chi2_sf, error_summary, norm_rms, within_noise
from .selection import Selection, select
from .stepresponse import identify_dynamics, static_levels, step_features
from .thresholds import DEFAULT_ACCURACY
from .timing import fit_input_timing, use_final_phases


@dataclass
class LoopOptions:
    """The options of one run (``run_loop``'s keywords)."""

    mode: str = "auto"
    accuracy: float = DEFAULT_ACCURACY
    effect_names: list | None = None
    loo: str = "auto"
    workers: int | None = None
    time_opts: dict | None = None
    max_effects: int = 2
    model_uncertainty: bool = True
    clamp: bool | None = None
    instruments: bool = False  # the static instrument errors as candidates (valvelut.lumped.effects.INSTRUMENT_EFFECTS)


@dataclass
class LoopResult:
    """What a run gives: the report and what the plots and the valve file need."""

    report: dict
    prob: Problem
    cfg0: dict
    cfg_final: dict
    pred0: tuple  # declared model (p, x) at the data
    pred1: tuple  # final model
    rows: list  # the first round's candidates, best first (with their fits under "_fit")


@dataclass
class FinalModel:
    """The selected model (or the declared one) evaluated afresh at the data."""

    cfg: dict
    p: np.ndarray
    x: np.ndarray
    ep: np.ndarray
    ex: np.ndarray
    chi2: float
    clamped: int
    norm_rms: float
    chi2_p: float
    unexplained: bool


def run_loop(data: Measured, model, cfg0: dict, mode: str = "auto", accuracy: float = DEFAULT_ACCURACY,
             effect_names=None, loo: str = "auto", workers: int | None = None, time_opts: dict | None = None,
             max_effects: int = 2, model_uncertainty: bool = True, log=None, clamp: bool | None = None,
             instruments: bool = False) -> LoopResult:
    """The whole loop; returns the report and the objects needed for plots/valve file.

    ``clamp`` is the table rule for the data (the command's ``--clamp``): False refuses a measured
    point whose operating point (:func:`operating_points`) lies outside the table (one line naming the row,
    :func:`valvelut.lumped.plausible.refuse_outside`); True accepts it, clamped, and lists the rows in
    the report (``data_clamped``); None (callers of the library before the rule) only lists them.

    Static data of 10 rows or more are screened for suspect rows (a mistyped reading): the report is the
    loop's on the other rows, with ``suspect_rows`` (:mod:`.screened`, docs/closed_loop.md).

    The fits may wander outside the CFD table, so the model clamps (and counts) while the loop runs;
    its ``clamp`` setting is restored afterwards (a caller that then makes data with it still gets
    an error outside the table, not a silent clamp)."""
    opts = LoopOptions(mode, accuracy, effect_names, loo, workers, time_opts, max_effects, model_uncertainty, clamp,
                       instruments)
    with clamping(model, True):  # the final evaluation reports the clamps
        return run_screened(data, model, cfg0, opts, log or (lambda msg: None), run_steps)


def run_steps(data: Measured, model, cfg0: dict, opts: LoopOptions, log) -> LoopResult:
    """Mode, baseline, candidates, selection, final model, explanation, report."""
    t0 = time.perf_counter()
    prob, mode_reason = set_up(data, model, cfg0, opts, log)
    table = table_use(prob, cfg0, opts.clamp)
    timing = fit_input_timing(prob, cfg0, log)  # time series: the logged steps' phases (a nuisance)
    base = evaluate_baseline(prob, cfg0, opts.loo, log)
    cands, excluded = fx.candidates(prob.mode, data.has_branches, opts.effect_names, has_x=data.has_x,
                                    instruments=opts.instruments)
    rows = candidate_round(prob, cands, cfg0, base, opts.workers)
    sel = select(prob, rows, cands, cfg0, base, opts.max_effects)
    timing = use_final_phases(prob, sel, timing)
    fin = evaluate_final(prob, cfg0, sel, base)
    reason = explain.selected_reason(prob, rows, sel, base, cfg0, fin.unexplained)
    report = core_report(prob, mode_reason, base, rows, sel, fin, excluded, reason)
    add_held_stroke_checks(report, prob, cfg0, base)
    add_final_details(report, prob, cfg0, base, sel, fin)
    if prob.mode == "time":
        add_time_series(report, prob, cfg0, base, sel, fin)
    add_discriminating_points(report, prob, rows, sel, fin)
    add_query_marks(report, prob, fin)
    report.update(table)
    if timing:
        report["input_timing"] = timing
    if prob.model_uncertainty and "model_cd_pct" in base.noise and not sel.selected:
        check_against_instruments(report, data, model, cfg0, opts, prob.mode)
    report["seconds"] = time.perf_counter() - t0
    return LoopResult(report, prob, cfg0, fin.cfg, (base.p, base.x), (fin.p, fin.x), rows)


def operating_points(prob: Problem, cfg0: dict) -> tuple[np.ndarray, np.ndarray]:
    """(true stroke, pressure drop) of each measured point, where the table is read at it: the measured
    stroke less the declared sensor offset, within the stops unless it was held (without a stroke column the declared model's stroke at the
    measured flow, the table clamped quietly) and the measured inlet less the declared outlet pressure."""
    d = prob.data
    if d.has_x:
        x = d.x
    else:
        with clamping(prob.model, "quiet"):
            x = prob.predict(cfg0)[1]
        prob.clear_cache()
    pop = Poppet.from_config(cfg0)
    xt = np.maximum(np.nan_to_num(np.asarray(pop.true_stroke(x), float)), 0.0)
    if prob.mode != "held-stroke":  # a sprung poppet is between its stops: a reading past one is the sensor's
        # noise or zero (check_strokes bounds it), and the model reads the table there at the stop; a held
        # stroke (spacer) is read where it was measured
        xt = np.clip(xt, max(pop.stroke_min, 0.0), pop.stroke_max)
    dp = np.maximum(d.p - np.asarray(hydraulics.outlet_pressure(cfg0, d.q), float), 0.0)
    return xt, dp


def table_use(prob: Problem, cfg0: dict, clamp: bool | None) -> dict:
    """The table rule for the data and the LUT's flags at their operating points (report keys
    ``data_clamped`` and ``lut_flags``); raises without ``clamp`` (see :func:`run_loop`).  The rule is
    on the data: where the declared or a fitted model reads the table beyond its edge away from the
    data, that is the fit's (``final_point_clamped``, ``final_clamped_queries``)."""
    model = adapt(prob.model, cfg0)
    xt, dp = operating_points(prob, cfg0)
    rows = prob.data.rows
    if clamp is False:
        plausible.refuse_outside(model, xt, dp, rows, prob.data.source)
    out = plausible.table_rows(model, xt, dp)
    return {"data_clamped": {"count": int(len(out)), "rows": [int(rows[i]) for i in out],
                             "points": [int(i in set(out.tolist())) for i in range(prob.data.n)]},
            "lut_flags": plausible.lut_flags_at(model, list(zip(xt, dp)))}


def add_query_marks(report: dict, prob: Problem, fin: FinalModel) -> None:
    """Per measured point, where the final model's answer comes from: ``final_point_source`` (cfd, law:
    below the table's first stroke, the near-closed law; analytic) and ``final_point_clamped`` (1 where
    its table query lies outside the table and was clamped)."""
    x = np.asarray(fin.x, dtype=float).ravel() - fin.cfg["sensor"]["stroke_offset"]  # the true stroke
    p = np.asarray(fin.p, dtype=float).ravel()
    if x.size == 0 or x.size != p.size:
        return
    model = adapt(prob.model, fin.cfg)
    src, clp = query_marks(model, np.nan_to_num(x), np.nan_to_num(p - fin.cfg["outlet"]["pressure"]))
    report["final_point_source"] = [str(s) for s in src]
    report["final_point_clamped"] = [int(c) for c in clp]


def set_up(data: Measured, model, cfg0: dict, opts: LoopOptions, log) -> tuple[Problem, str]:
    """(the problem, why this mode)."""
    mode, mode_reason = resolve_mode(data, cfg0, model, opts.mode)
    log(f"mode: {mode} ({mode_reason})")
    prob = Problem(data=data, model=model, mode=mode, cfg0=cfg0, accuracy=opts.accuracy,
                   time_opts=opts.time_opts or {}, model_uncertainty=opts.model_uncertainty)
    return prob, mode_reason


def evaluate_final(prob: Problem, cfg0: dict, sel: Selection, base: Baseline) -> FinalModel:
    """The final model at the data, evaluated afresh so that its clamped table queries are counted."""
    model = prob.model
    cfg_final = sel.final_fit.cfg if sel.final_fit else cfg0
    if hasattr(model, "clamped"):
        model.clamped = 0
    prob.clear_cache()
    p1, x1 = prob.predict(cfg_final)
    clamped = int(getattr(model, "clamped", 0))
    ep1, ex1 = prob.rel_errors(p1, x1)
    r1 = prob.residuals(cfg_final)
    chi2_1 = float(r1 @ r1)
    dof1 = base.n_res - (sel.final_fit.k if sel.final_fit else 0)
    return FinalModel(cfg_final, p1, x1, ep1, ex1, chi2_1, clamped, norm_rms(chi2_1, dof1), chi2_sf(chi2_1, dof1),
                      not within_noise(chi2_1, dof1, base.noise_var))


def add_held_stroke_checks(report: dict, prob: Problem, cfg0: dict, base: Baseline) -> None:
    """Held stroke: the flow-area line and the free-orifice reference (what the data alone allow)."""
    if prob.mode != "held-stroke":
        return
    data = prob.data
    if data.n >= 2:
        report["flow_area_check"] = flow_area_check(data, cfg0)
        report["free_orifice"] = free_orifice_of(data, cfg0, base.use_loo)
    report["mode_note"] = HELD_STROKE_NOTE


def add_final_details(report: dict, prob: Problem, cfg0: dict, base: Baseline, sel: Selection,
                      fin: FinalModel) -> None:
    """Leave-one-out errors, the per-point table, the fitted parameters and their intervals."""
    use_loo, final_fit = base.use_loo, sel.final_fit
    if use_loo:
        report["final_loo"] = (error_summary(sel.chain_loo["ep"], sel.chain_loo["ex"]) if final_fit
                               else error_summary(fin.ep, fin.ex))
    report["per_point"] = per_point(prob, base.ep, base.ex, fin.ep, fin.ex, base.p, base.x, fin.p, fin.x,
                                    sel.chain_loo if (use_loo and final_fit) else None)
    if final_fit:
        report["final_params"] = param_values(sel.chain, cfg0, final_fit.u, prob.ctx)
        report["final_params_uncertainty"] = param_intervals(prob, final_fit, cfg0)
        report["selected_reason"] = explain.open_interval_note(report["selected_reason"],
                                                               report["final_params_uncertainty"])


def add_time_series(report: dict, prob: Problem, cfg0: dict, base: Baseline, sel: Selection,
                    fin: FinalModel) -> None:
    """Step response: capacity and damping identified, step features, steady levels."""
    chain, final_fit = sel.chain, sel.final_fit
    u_sel = {e.name: u for e, u in zip(chain, np.split(final_fit.u, np.cumsum([len(c.params) for c in chain])[:-1]))} \
        if final_fit else {}
    st = [np.zeros(2), np.array([float(u_sel.get("entrained_air", [0.0])[0]), float(u_sel.get("damping", [0.0])[0])])]
    report["dynamics_identified"] = identify_dynamics(prob, cfg0, base.noise_var, starts=st)
    tf0 = step_features(prob, base.p, base.x)
    report["step_features"] = {"measured": tf0["measured"], "declared_model": tf0["model"],
                               "final_model": step_features(prob, fin.p, fin.x)["model"]}
    lv = static_levels(prob, fin.ep, fin.ex)
    report["static_levels"] = lv
    if lv["significant"] and fin.unexplained:
        report["selected_reason"] = explain.static_levels_note(report["selected_reason"], lv)


def add_discriminating_points(report: dict, prob: Problem, rows: list, sel: Selection, fin: FinalModel) -> None:
    """Where a further measurement would tell the single selected effect from the runners-up the data
    cannot rule out."""
    if not (sel.selected and sel.pair is None and len(sel.chain) == 1):
        return
    named = sel.ambiguous + [a["effect"] for a in sel.also]
    alts = [r for r in rows[1:] if r["effect"] in named]
    if not alts:
        return
    report["discriminating_points"] = explain.discriminating_points(prob, fin.cfg, [(r["effect"], r["_fit"].cfg)
                                                                                  for r in alts])
    report["selected_reason"] = explain.discriminating_note(report["selected_reason"],
                                                            report["discriminating_points"], prob.mode)


def check_against_instruments(report: dict, data: Measured, model, cfg0: dict, opts: LoopOptions, mode: str) -> None:
    """Nothing selected with the CFD table's own uncertainty in the noise level: what the same data
    say against the instruments alone (the table taken as exact; a second run of the loop in the
    mode found), so that an effect the table's uncertainty hides is named, not lost."""
    sub_opts = dataclasses.replace(opts, mode=mode, model_uncertainty=False)
    sr = run_steps(data, model, cfg0, sub_opts, lambda msg: None).report
    report["against_instruments_only"] = {
        "selected": sr["selected"], "selected_effects": sr["selected_effects"], "unexplained": sr["unexplained"],
        "final": sr["final"], "final_params": sr.get("final_params"), "noise_p_pct": sr["noise"]["p_pct"],
        "noise_x_pct": sr["noise"]["x_pct"]}
    report["selected_reason"] = explain.instruments_only_note(report["selected_reason"], report["noise"], sr)
