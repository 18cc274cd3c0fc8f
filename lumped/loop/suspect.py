"""Suspect rows: a robust screen for single bad readings (a mistyped pressure, a stroke off by a factor
of ten, a row with two columns swapped) in static data (docs/closed_loop.md, "Suspect rows").

The rule, in two stages, each a departure from a robust smooth trend along the flow, per branch:

- **pre-screen** (before mode detection, on the data alone): ln p and ln x against ln Q, a bisquare
  polynomial fit (cubic from 10 points per branch) started from the least-squares fit that leaves out
  the two rows whose omission lowers the sum of squares most (least trimmed squares); rows departing
  by more than ``PRE_T`` robust standard deviations (never fewer than the reading accuracy) are left
  out of the first run when auto mode detection gives another mode without them
  (:func:`.screened.mode_decided_by`), so that they do not decide the mode;
- **screen** (after the fit): the normalised residual of every row (relative error / noise level)
  under the model fitted to the other rows, and its departure from the same robust trend of the
  residuals of the others (an effect the library lacks leaves a smooth residual; a bad row does not
  follow it); a row is *suspect* when both exceed ``SUSPECT_T`` s, s the robust scale of the branch's
  departures, never below the instruments' share of the noise level (:func:`noise_floor`: 1 noise unit
  on clean data).  At most ``n // 6`` rows (10-11 rows: one; 12-17: two); more in one output (p or x)
  are a pattern, not bad rows, and name none.  The model is the run's final one; when that names no row
  and leaves the run unexplained, its best candidate's fit.

The loop is then run without the suspects (the result reported), and with them (``suspect_rows.with``);
the data are called explained when the rest is.  Fewer than ``SCREEN_MIN`` rows: no row is left out,
and the report says that a bad row cannot be told from an effect.
"""
from __future__ import annotations

from itertools import combinations

import numpy as np

from ..measured import BAR, LPM, MM, Measured
from .problem import Problem

SCREEN_MIN = 10  # rows needed before a row is named and left out
SUSPECT_T = 5.0  # noise units (and robust scales of the others' departures) a suspect departs by
PRE_T = 8.0  # robust standard deviations of the data-only pre-screen
TRIM2_MAX = 60  # up to this many points per branch the robust start leaves out any two rows
COLUMNS = {"p": ("p_bar", BAR), "x": ("x_mm", MM)}
HELD_NOTE = ("held stroke: p is predicted from the row's flow and stroke, so the bad reading may be any of "
             "q_lpm, p_bar and x_mm")


def max_suspects(n: int) -> int:
    """How many rows of ``n`` may be named (one or two bad points in a set of 10 or more)."""
    return max(1, n // 6) if n >= SCREEN_MIN else 0


def poly_degree(m: int) -> int:
    """Degree of the robust trend through ``m`` points of one branch."""
    return 3 if m >= 10 else 2 if m >= 7 else 1 if m >= 4 else 0


def robust_trend(s: np.ndarray, y: np.ndarray, floor: float) -> np.ndarray:
    """Bisquare (Tukey, c = 4.685) polynomial fit of ``y`` against ``s``, started from the least-squares
    fit of all points but the two whose omission lowers the sum of squares most (least trimmed squares:
    one or two bad points do not pull the start); the scale of the weights never below ``floor``; the
    fitted values."""
    m = len(y)
    deg = poly_degree(m)
    if deg == 0:
        return np.full(m, float(np.median(y)))
    span = float(np.ptp(s)) or 1.0
    a = np.vander((s - float(np.mean(s))) / (0.5 * span), deg + 1)
    k_out = 2 if m - 2 > deg + 2 else 1 if m - 1 > deg + 1 else 0
    outs = list(combinations(range(m), k_out)) if m <= TRIM2_MAX or k_out < 2 else \
        [(i,) for i in range(m)]
    best, coef = np.inf, None
    for out in outs:
        keep = np.ones(m, bool)
        keep[list(out)] = False
        c = np.linalg.lstsq(a[keep], y[keep], rcond=None)[0]
        rss = float(np.sum((y[keep] - a[keep] @ c) ** 2))
        if rss < best:
            best, coef = rss, c
    for _ in range(30):
        r = y - a @ coef
        sc = max(1.4826 * float(np.median(np.abs(r))), floor)
        w = np.clip(1.0 - (r / (4.685 * sc)) ** 2, 0.0, None) ** 2
        sw = np.sqrt(w)
        new = np.linalg.lstsq(a * sw[:, None], y * sw, rcond=None)[0]
        if np.allclose(new, coef, rtol=1e-10, atol=1e-12):
            coef = new
            break
        coef = new
    return a @ coef


def robust_scale(dev: np.ndarray, n_par: int) -> float:
    """1.4826 MAD of departures from a fit of ``n_par`` parameters (corrected for the points it used)."""
    m = len(dev)
    if m == 0:
        return 0.0
    mad = 1.4826 * float(np.median(np.abs(dev)))
    return mad * float(np.sqrt(m / max(m - n_par, 1)))


def departures(data: Measured, values: dict, coord: np.ndarray, floor: float) -> dict:
    """Per output name: the departure of each row from the robust trend of its branch against ``coord``
    (:func:`robust_trend`, weights' scale never below ``floor``) and the robust scale of that branch's
    departures (arrays over the rows)."""
    out = {}
    d = data.directions()
    for name, y in values.items():
        dev = np.zeros(data.n)
        scale = np.zeros(data.n)
        for b in ("up", "down"):
            idx = np.flatnonzero(d == b)
            if not len(idx):
                continue
            order = idx[np.argsort(coord[idx], kind="stable")]
            fit = robust_trend(coord[order], y[order], floor)
            dev[order] = y[order] - fit
            scale[order] = robust_scale(dev[order], poly_degree(len(order)) + 1)
        out[name] = (dev, scale)
    return out


def off_units(dev: dict, floor: dict, resid: dict | None = None) -> dict:
    """Per output: how far each row is off in units of its branch's scale s = max(robust scale of the
    departures, ``floor[output]``); with ``resid`` (normalised residuals under the model) the smaller of
    that and |residual| / s: a suspect is off both the model fitted to the other rows and the trend of
    their residuals (a polynomial trend is loose at the ends of a branch, a model that leaves a smooth
    residual is loose everywhere)."""
    out = {}
    for k, (d_, sc) in dev.items():
        s = np.maximum(sc, floor[k])
        u = np.abs(d_) / s
        out[k] = np.minimum(u, np.abs(resid[k]) / s) if resid is not None else u
    return out


def noise_floor(noise: dict, outputs) -> dict:
    """Per output, the least scale of the screen in noise units: 1, or the instruments' share of the noise
    level where the data's own scatter raised it (a bad row inflates that scatter: its residual in the
    run's noise units is then too small)."""
    out = {}
    for k in outputs:
        inst, pooled = noise.get(f"instrument_{k}_pct"), noise.get(f"{k}_pct")
        out[k] = min(1.0, inst / pooled) if inst and pooled else 1.0
    return out


def pick(data: Measured, units: dict, threshold: float) -> list:
    """Rows (indices) more than ``threshold`` off (``units``, :func:`off_units`) in some output.  An output in
    which more than :func:`max_suspects` rows are that far off shows a pattern, not bad rows, and names
    none; [] when the outputs together name more than that."""
    out = set()
    for u in units.values():
        over = np.flatnonzero(u > threshold)
        if len(over) <= max_suspects(data.n):
            out.update(int(i) for i in over)
    return sorted(out) if len(out) <= max_suspects(data.n) else []


def applies(data: Measured) -> bool:
    """True when the rows are screened: static data of at least SCREEN_MIN rows."""
    return (not data.is_time_series) and data.n >= SCREEN_MIN


def pre_screen(data: Measured, accuracy: float) -> list:
    """Indices of rows the data-only pre-screen leaves out of the first run (see module doc)."""
    if not applies(data):
        return []
    vals = {"p": np.log(data.p)}
    if data.has_x:
        vals["x"] = np.log(np.maximum(data.x, 1e-12))
    return pick(data, off_units(departures(data, vals, np.log(data.q), accuracy), dict.fromkeys(vals, accuracy)),
                PRE_T)


def full_problem(data: Measured, res) -> Problem:
    """A problem on all rows in the mode of run ``res``, the noise level of each row taken from the run's
    (interpolated along the flow per branch for the rows it left out)."""
    sub = res.prob
    full = Problem(data=data, model=sub.model, mode=sub.mode, cfg0=sub.cfg0, accuracy=sub.accuracy,
                   time_opts=sub.time_opts, model_uncertainty=sub.model_uncertainty)
    sp, sx = np.empty(data.n), np.empty(data.n)
    dd, ds = data.directions(), sub.data.directions()
    for b in ("up", "down"):
        i_full, i_sub = np.flatnonzero(dd == b), np.flatnonzero(ds == b)
        if not len(i_full):
            continue
        if not len(i_sub):
            i_sub = np.arange(sub.data.n)
        o = i_sub[np.argsort(sub.data.q[i_sub])]
        sp[i_full] = np.interp(data.q[i_full], sub.data.q[o], sub.sigma_p[o])
        sx[i_full] = np.interp(data.q[i_full], sub.data.q[o], sub.sigma_x[o])
    full.sigma_p, full.sigma_x = sp, sx
    return full


def screen(data: Measured, res) -> tuple[list, dict]:
    """(suspect indices, per-row detail) of all rows under the final model of run ``res`` (module doc); when
    that names none and leaves the run unexplained, under its best candidate's fit (a bad row can keep the
    effect the rest shows from being selected)."""
    prob = full_problem(data, res)
    floor = noise_floor(res.report["noise"], prob.fit_outputs)
    idx, det = screen_under(data, prob, res.cfg_final, floor)
    best = res.rows[0].get("_fit") if res.rows else None
    if not idx and res.report["unexplained"] and best is not None:
        idx_b, det_b = screen_under(data, prob, best.cfg, floor)
        if idx_b:
            return idx_b, det_b
    return idx, det


def screen_under(data: Measured, prob: Problem, cfg: dict, floor: dict) -> tuple[list, dict]:
    """(suspect indices, per-row detail) of all rows under the model of config ``cfg`` (``floor``:
    :func:`noise_floor`)."""
    p, x = prob.predict(cfg, want_x="x" in prob.fit_outputs)
    ep, ex = prob.rel_errors(p, x)
    vals = {"p": ep / prob.sigma_p}
    if "x" in prob.fit_outputs:
        vals["x"] = ex / prob.sigma_x
    vals = {k: np.where(np.isfinite(v), v, 1e3) for k, v in vals.items()}
    dev = departures(data, vals, data.q, 1.0)
    units = off_units(dev, floor, vals)
    idx = pick(data, units, SUSPECT_T) if applies(data) else []
    return idx, {"values": vals, "dev": dev, "units": units, "p": p, "x": x, "mode": prob.mode}


def row_entry(data: Measured, i: int, det: dict) -> dict:
    """The report's account of row ``i``: line, the column most off, its value, the model's, how far off
    (``off_noise_units``: (measured - model) / (measured x noise level), under the model fitted without
    the suspects; ``departure_noise_units``: from the trend of the other rows' residuals)."""
    col = max(det["units"], key=lambda k: float(det["units"][k][i]))
    name, unit = COLUMNS[col]
    meas = data.p[i] if col == "p" else data.x[i]
    model = det["p"][i] if col == "p" else det["x"][i]
    return {"row": int(data.rows[i]), "column": name, "value": float(meas / unit), "model": float(model / unit),
            "q_lpm": float(data.q[i] / LPM), "off_noise_units": -float(det["values"][col][i]),
            "residual_noise_units": {COLUMNS[k][0]: -float(v[i]) for k, v in det["values"].items()},
            "departure_noise_units": {COLUMNS[k][0]: -float(det["dev"][k][0][i]) for k in det["values"]},
            **({"note": HELD_NOTE} if det.get("mode") == "held-stroke" else {})}
