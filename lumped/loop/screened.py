"""The loop run with the suspect-row screen (:mod:`.suspect`): without the suspects (the result reported)
and with them (``suspect_rows.with``); the report's ``suspect_rows`` entry."""
from __future__ import annotations

import dataclasses

import numpy as np

from ..measured import Measured
from .mode import resolve_mode
from .suspect import PRE_T, SCREEN_MIN, SUSPECT_T, applies, max_suspects, pre_screen, row_entry, screen

RULE = (f"a row's normalised residual (relative error / noise level) under the model fitted to the other rows, "
        f"and its departure from the robust (bisquare) trend of the others' residuals along the flow, per branch: "
        f"suspect when both exceed {SUSPECT_T:g} s, s the robust scale of the branch's departures, never below the "
        f"instruments' share of the noise level (1 noise unit on clean data); at most one row in six; before mode "
        f"detection, rows departing from the robust trend of ln p and ln x against ln Q by more than {PRE_T:g} robust "
        f"standard deviations are left out of the first run when the mode detected without them differs; sets of "
        f"{SCREEN_MIN} rows or more")


def run_screened(data: Measured, model, cfg0: dict, opts, log, run_steps):
    """The loop (``run_steps(data, model, cfg0, opts, log)``) with the suspect rows of ``data`` left out;
    the result's report carries ``suspect_rows`` (docs/closed_loop.md)."""
    if not applies(data):
        res = run_steps(data, model, cfg0, opts, log)
        res.report["suspect_rows"] = not_screened(data, res)
        return res
    runs = {}

    def run_without(rows: list):
        key = tuple(rows)
        if key not in runs:
            sub = data.subset(np.setdiff1d(np.arange(data.n), rows)) if rows else data
            if rows:
                log(f"suspect rows: line(s) {', '.join(str(data.rows[i]) for i in rows)} left out")
            runs[key] = run_steps(sub, model, cfg0, opts, log)
        return runs[key]

    sus = mode_decided_by(data, cfg0, model, opts, pre_screen(data, opts.accuracy))
    first = [int(data.rows[i]) for i in sus]
    res = run_without(sus)
    for _ in range(2):
        new, det = screen(data, res)
        if new == sus:
            break
        sus = new
        res = run_without(sus)
    else:
        det = screen(data, res)[1]
    entry = {"screened": True, "rule": RULE, "threshold_noise_units": SUSPECT_T, "max_rows": max_suspects(data.n),
             "n_rows": data.n, "rows": [row_entry(data, i, det) for i in sus], "mode_pre_screen": first}
    if sus:
        entry["without"] = outcome(res.report)
        with_all = runs.get(()) or run_steps(data, model, cfg0, with_options(opts, res), log)
        entry["with"] = outcome(with_all.report)
        if opts.mode == "auto":
            m_all, why = resolve_mode(data, cfg0, model, "auto")
            entry["with"]["mode_detected"] = m_all
            entry["with"]["mode_reason"] = why
        entry["statement"] = suspect_statement(entry)
        why = res.report["selected_reason"]
        res.report["selected_reason"] = entry["statement"] + " " + why[:1].upper() + why[1:]
    else:
        entry["statement"] = (f"no suspect row: none of the {data.n} rows departs from the rest by more than "
                              f"{SUSPECT_T:g} noise units")
    res.report["suspect_rows"] = entry
    return res


def mode_decided_by(data: Measured, cfg0: dict, model, opts, rows: list) -> list:
    """``rows`` (the pre-screen's) when auto mode detection gives another mode without them, else []: the
    first run leaves them out only where they would decide the mode (the screen after the fit decides
    which rows are suspect)."""
    if not rows or opts.mode != "auto":
        return []
    rest = data.subset(np.setdiff1d(np.arange(data.n), rows))
    return rows if resolve_mode(data, cfg0, model, "auto")[0] != resolve_mode(rest, cfg0, model, "auto")[0] else []


def with_options(opts, res):
    """The options of the run on all rows: the mode found without the suspects, and no more effects than
    were selected without them (at least one: the pair round on a set with a bad row is the loop's
    costliest step and cannot reach the noise while the row is in)."""
    n_eff = max(1, len(res.report["selected_effects"]))
    return dataclasses.replace(opts, mode=res.prob.mode, max_effects=min(opts.max_effects, n_eff))


def outcome(rep: dict) -> dict:
    """What a run concluded (the ``with`` and ``without`` entries of ``suspect_rows``)."""
    return {"n_points": rep["n_points"], "mode": rep["mode"], "selected": rep["selected"],
            "selected_effects": rep["selected_effects"], "unexplained": rep["unexplained"],
            "final": rep["final"], "final_norm_rms": rep["final_norm_rms"],
            "final_params": rep.get("final_params"), "baseline_norm_rms": rep["baseline_norm_rms"]}


def suspect_statement(entry: dict) -> str:
    """One sentence: the rows left out, and what the loop says with and without them."""
    rows = "; ".join(f"line {r['row']} ({r['column']} {r['value']:.4g}, model {r['model']:.4g} {unit(r)}, "
                     f"{r['off_noise_units']:+.1f} noise units off the rest)" for r in entry["rows"])
    w, wo = entry["with"], entry["without"]

    def says(o):
        eff = ", ".join(o["selected_effects"]) or "nothing selected"
        return f"{eff}, {'unexplained' if o['unexplained'] else 'explained'} (normalised RMS {o['final_norm_rms']:.2f})"

    mode = ""
    if w.get("mode_detected") and w["mode_detected"] != wo["mode"]:
        mode = f"; with them the mode detected would be {w['mode_detected']}"
    return (f"Suspect row(s) left out of the fit: {rows}. Without them: {says(wo)}; with them: {says(w)}{mode}.")


def unit(r: dict) -> str:
    """The unit of a suspect row's column."""
    return r["column"].split("_")[-1]


def not_screened(data: Measured, res) -> dict:
    """``suspect_rows`` of a set that is not screened: fewer than SCREEN_MIN rows (the row the final
    model is farthest from is named, not left out) or a time series."""
    if data.is_time_series:
        return {"screened": False, "n_rows": data.n, "rows": [],
                "statement": "time series: the samples are not screened for suspect rows"}
    _, det = screen(data, res)
    units = {k: np.abs(v) for k, v in det["values"].items()}
    far = int(np.argmax(np.max(np.vstack(list(units.values())), axis=0)))
    fr = row_entry(data, far, {**det, "units": units})
    return {"screened": False, "n_rows": data.n, "rows": [], "farthest": fr,
            "statement": (f"{data.n} rows (fewer than {SCREEN_MIN}): a bad row cannot be told from an effect, so no "
                          f"row is left out; the row farthest from the final model is line {fr['row']} "
                          f"({fr['column']}, {fr['off_noise_units']:+.1f} noise units)")}
