"""Why: the reason for the decision in prose, and where a further measurement would decide."""
from __future__ import annotations

import math

import numpy as np

from valvelut.errors import ValveLutError

from .. import effects as fx
from ..measured import LPM, Measured
from .baseline import Baseline
from .labels import fmt_ms, pct, size_label
from .problem import Problem
from .scoring import norm_rms, within_noise
from .selection import Selection
from .stepresponse import step_features
from .thresholds import AMBIGUOUS, EXPLAINED_MIN, SELECT_MARGIN


def discriminating_points(prob: Problem, cfg_win: dict, alternatives: list, n_grid: int = 25) -> list:
    """Where a further measurement would tell the selected explanation from each alternative that the
    data cannot rule out: the two fitted models are evaluated along the data's own path (spring data:
    flows from half the smallest to 1.5x the largest measured flow; held stroke: the same, with the
    stroke following a straight line x(Q) through the data) and the point where they differ most,
    relative to the instrument accuracy, is returned with the difference in p and x [%].  Points the
    model would have to clamp (outside the table) or where the valve closes are skipped.
    ``alternatives``: [(name, cfg)]."""
    if prob.mode == "time" or not alternatives:
        return []
    d = prob.data
    qmin, qmax = float(np.min(d.q)), float(np.max(d.q))
    qg = np.linspace(0.5 * qmin, 1.5 * qmax, n_grid)
    if prob.mode == "held-stroke":
        if d.n < 2 or np.ptp(d.q) <= 0:
            return []
        c1, c0 = np.polyfit(d.q, d.x, 1)
        xg = c1 * qg + c0
    else:  # spring mode: the stroke is an output, not an input of the grid points
        xg = np.full(n_grid, float(np.median(d.x)) if d.has_x else 1e-4)
    model = prob.model
    acc = prob.accuracy

    def at(cfg, i):
        g = Measured(q=qg[i:i + 1], p=np.ones(1), x=xg[i:i + 1], source="grid")
        pr = Problem(data=g, model=model, mode=prob.mode, cfg0=prob.cfg0, accuracy=acc, model_uncertainty=False)
        before = int(getattr(model, "clamped", 0))
        try:
            pp, xx = pr.predict(cfg)
        except ValveLutError:
            return None
        if int(getattr(model, "clamped", 0)) != before or not np.isfinite(pp[0]) or \
                (prob.mode != "held-stroke" and not np.isfinite(xx[0])):
            return None
        return float(pp[0]), float(xx[0])

    ok = [i for i in range(n_grid) if xg[i] > 0]
    win = {i: at(cfg_win, i) for i in ok}
    out = []
    for name, cfg_alt in alternatives:
        best = None
        for i in ok:
            a = win[i]
            b = at(cfg_alt, i) if a else None
            if not a or not b or a[0] <= 0:
                continue
            dp = (b[0] - a[0]) / a[0]
            dx = (b[1] - a[1]) / a[1] if prob.mode != "held-stroke" and a[1] > 0 else 0.0
            z = math.hypot(dp, dx) / acc
            if best is None or z > best["separation_sigma"]:
                best = {"alternative": name, "q_lpm": float(qg[i] / LPM), "x_mm": float(xg[i] * 1e3),
                        "p_diff_pct": 100 * dp, "x_diff_pct": 100 * dx if prob.mode != "held-stroke" else None,
                        "separation_sigma": z, "inside_data_range": bool(qmin <= qg[i] <= qmax)}
        if best:
            out.append(best)
    return out


def pair_reason(rows: list, sel: Selection, base: Baseline, cfg0: dict, unexplained: bool) -> str:
    """A pair fitted jointly was selected."""
    pair, n_res = sel.pair, base.n_res
    a, b = (next(r for r in rows if r["effect"] == e) for e in pair["effects"])
    reason = (f"no single candidate explains the residual (the best, {rows[0]['effect']}, removes "
              f"{100 * rows[0]['explained']:.0f} % of the residual above the noise and leaves a normalised RMS of "
              f"{norm_rms(rows[0]['chi2'], n_res - rows[0]['k']):.2f}), but two together do: "
              f"{a['effect']} ({a['physics']}; fitted {size_label(fx.LIBRARY[a['effect']], cfg0, pair['params'])}) "
              f"and {b['effect']} ({b['physics']}; fitted {size_label(fx.LIBRARY[b['effect']], cfg0, pair['params'])}). "
              f"Signatures: {a['effect']}: {a['signature']}; {b['effect']}: {b['signature']}. The pair lowers the "
              f"{base.criterion} score by {pair['delta_score']:.1f} below the best single candidate (needed "
              f"{SELECT_MARGIN:g}) and leaves a residual within the noise.")
    if sel.ambiguous:
        reason += f" Not distinguishable from {', '.join(sel.ambiguous)} with these data (score within {AMBIGUOUS:g})."
    for e in sel.chain:
        if e.confounded:
            reason += f" Note: {e.confounded}."
    if unexplained:
        reason += " A residual well above the noise remains: something else is missing too."
    return reason


def step_reason(prob: Problem, base: Baseline) -> str:
    """The step-response features behind a selection on a time series."""
    tf = step_features(prob, base.p, base.x)
    reason = (f"; step response: measured initial pressure rise {tf['measured']['rise_bar_per_ms']:.3g} "
              f"bar/ms vs {tf['model']['rise_bar_per_ms']:.3g} in the declared model")
    if prob.data.has_x:
        reason += (f", stroke overshoot {tf['measured']['x_overshoot']:.2f} vs "
                   f"{tf['model']['x_overshoot']:.2f}, oscillation period "
                   f"{fmt_ms(tf['measured']['period_ms'])} vs {fmt_ms(tf['model']['period_ms'])}")
    return reason + "."


def later_effects_reason(sel: Selection) -> str:
    """Effects added after the main one, and one held back."""
    reason = ""
    chain = sel.chain
    if len(chain) > 1:
        for c in chain[1:]:
            t = next(t for rnd in sel.further_rounds for t in rnd if t["effect"] == c.name
                     and t["effects"] == [e.name for e in chain[:chain.index(c) + 1]])
            reason += (f" A significant residual remained, and adding {c.name} ({c.physics}; fitted "
                       f"{t['size']}) lowered the score by a further {t['delta_score']:.1f}.")
    hb = sel.held_back
    if hb:
        reason += (f" Adding {hb['effect']} ({hb['size']}) would lower the score by a further "
                   f"{hb['delta_score']:.1f}, but the residual is already within the noise level, so it is "
                   "not added (further_held_back).")
    return reason


def single_reason(prob: Problem, rows: list, sel: Selection, base: Baseline, unexplained: bool) -> str:
    """A single main effect was selected (perhaps with further ones)."""
    b = rows[0]
    reason = (f"{sel.selected}: {b['physics']}. Signature: {b['signature']}. Fitted {b['size']}; it lowers the "
              f"{base.criterion} score by {b['delta_score']:.1f} (needed {SELECT_MARGIN:g}) and removes "
              f"{100 * b['explained']:.0f} % of the residual above the noise")
    if prob.mode == "time":
        reason += step_reason(prob, base)
    else:
        reason += (f"; its first-order signature matches {100 * b['signature_match']:.0f} % of the baseline "
                   f"residual pattern.")
    if len(rows) > 1:
        r2 = rows[1]
        reason += f" Runner-up {r2['effect']} (score {r2['score']:.1f} vs {b['score']:.1f})."
    if sel.ambiguous:
        reason += f" Not distinguishable from {', '.join(sel.ambiguous)} with these data (score within {AMBIGUOUS:g})."
    for e in sel.chain:
        if e.confounded:
            reason += f" Note: {e.confounded}."
    if sel.also:
        reason += (" Also consistent with the data within the noise, though less likely: "
                   + ", ".join(f"{a['effect']} ({a['size']}, score {a['score_gap']:+.1f})" for a in sel.also)
                   + f" (also_consistent; a gap below {SELECT_MARGIN:g} is not decisive).")
    reason += later_effects_reason(sel)
    if unexplained:
        reason += " A residual well above the noise remains: something else is missing too."
    return reason


def selected_reason(prob: Problem, rows: list, sel: Selection, base: Baseline, cfg0: dict, unexplained: bool) -> str:
    """The argument for what was (or was not) selected."""
    if sel.pair is not None:
        return pair_reason(rows, sel, base, cfg0, unexplained)
    if sel.selected:
        return single_reason(prob, rows, sel, base, unexplained)
    if sel.best_partial:
        return (f"no candidate explains the residual: the best, {sel.best_partial}, lowers the score by "
                f"{rows[0]['delta_score']:.1f} but leaves a residual well above the noise (normalised RMS "
                f"{norm_rms(rows[0]['chi2'], base.n_res - rows[0]['k']):.2f}) and removes only "
                f"{100 * rows[0]['explained']:.0f} % of the residual above the noise (a main effect must bring "
                f"the residual to the noise or remove {100 * EXPLAINED_MIN:.0f} % of it)")
    if within_noise(base.chi2, base.n_res, base.noise_var):
        return ("the declared model agrees with the data within the noise; no candidate lowers the score by "
                f"{SELECT_MARGIN:g} or more")
    return (f"the residual is above the noise (normalised RMS {norm_rms(base.chi2, base.n_res):.2f}) but no candidate "
            f"lowers the score by {SELECT_MARGIN:g} or more")


def open_interval_note(reason: str, intervals: dict) -> str:
    """The reason with a note for each fitted parameter whose 95 % interval is open (the model leaves
    the CFD table there)."""
    for key, pu in intervals.items():
        if pu.get("open"):
            bound = {("upper",): f"a lower bound ({pu['ci95'][0]:.4g})",
                     ("lower",): f"an upper bound ({pu['ci95'][1]:.4g})"}.get(tuple(pu["open"]), "no bound")
            reason = (reason.rstrip().rstrip(".") + f". For {key} the data "
                      f"give only {bound}: the 95 % interval is open {' and '.join(pu['open'])}, "
                      f"where the model leaves the CFD table and stops responding (a table "
                      f"over a wider range would decide).")
    return reason


def static_levels_note(reason: str, lv: dict) -> str:
    """Time series: the reason with the steady levels that differ from the model (static characteristic)."""
    parts = [f"{v} {lv[f'{v}_before_pct']:+.2f} % before, {lv[f'{v}_after_pct']:+.2f} % after"
             for v in ("p", "x") if lv.get(f"{v}_before_pct") is not None
             and lv.get(f"{v}_after_pct") is not None]
    return (reason.rstrip().rstrip(".") +
            f". The steady levels before and after the step differ from the model "
            f"({'; '.join(parts)}): an effect on the static characteristic (preload, "
            f"spring rate, back pressure, leakage, viscosity, stroke zero), which a step "
            f"response's candidates (capacity, damping) cannot make; run the loop on "
            f"static data of the same valve to identify it (static_levels).")


def discriminating_note(reason: str, points: list, mode: str) -> str:
    """The reason with the measurements that would decide between the explanations."""
    parts = [f"{t['alternative']}: at {t['q_lpm']:.3g} l/min" + (f", x {t['x_mm']:.3g} mm" if mode == "held-stroke"
                                                                  else "")
             + f" the two differ by {t['p_diff_pct']:+.2f} % in p"
             + (f" and {t['x_diff_pct']:+.2f} % in x" if t.get("x_diff_pct") is not None else "")
             + f" ({t['separation_sigma']:.1f} x the instrument accuracy"
             + ("" if t["inside_data_range"] else ", outside the measured flows") + ")"
             for t in points]
    if parts:
        reason += " A measurement that would decide (discriminating_points): " + "; ".join(parts) + "."
    return reason


def instruments_only_note(reason: str, noise: dict, sr: dict) -> str:
    """The reason with what the data would select against the instruments alone (``sr``: that run's
    report), when that selects something."""
    if not sr["selected"]:
        return reason
    sizes = "; ".join(c["size"] for c in sr["candidates"] if c["effect"] in sr["selected_effects"][:1])
    if not reason.rstrip().endswith("."):
        reason = reason.rstrip() + "."
    return reason + (
        f" Against the instruments alone (the CFD table taken as exact: noise p {sr['noise']['p_pct']:.2f} %, "
        f"x {pct(sr['noise']['x_pct'], 2)} % instead of {noise['p_pct']:.2f} %, {pct(noise['x_pct'], 2)} %) the data "
        f"would select {' + '.join(sr['selected_effects'])} ({sizes}; p rms {sr['final']['p_rms_pct']:.2f} %): "
        "an effect of the size of the table's own uncertainty, which these data cannot tell from the table's "
        "error (against_instruments_only; --model-uncertainty off to adopt it).")
