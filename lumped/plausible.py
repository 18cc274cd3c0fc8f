"""Plausibility of measured data against the valve, before the closed loop computes (issue 22).

Once the valve (and its force model) are known, :func:`check_measured` tests the columns of a
:class:`~valvelut.lumped.measured.Measured` against the valve's envelope and physics and refuses,
in one line (:class:`~valvelut.errors.DataFileError`, exit 2), what cannot be a reading of this valve:

- **strokes** (``x_mm``, the true stroke = reading - ``sensor.stroke_offset``) must lie in
  [``poppet.stroke_min``, ``poppet.stroke_max``] within ``STROKE_TOL`` (20 %) of ``stroke_max`` (a
  sensor's zero, the seed's own is 17 %; :data:`STROKE_TOL`); rows beyond are named;
- **pressures** (``p_bar``): the largest must lie between ``P_LOW`` x the cracking pressure
  (``spring.preload`` / seat area + outlet, :func:`cracking_pressure`) and the hardest limit the valve
  states: the larger of ``envelope.max_inlet_pressure`` x ``pressure_margin`` and the table's
  largest pressure drop (for this oil) + outlet (with ``--clamp`` also ``P_FREE`` x the cracking
  pressure; without envelope and table that alone); a row above the envelope but inside the table
  is computed, with a warning;
- **flows** (``q_lpm``): no row may pass more than ``FLOW_MARGIN`` x what the valve passes fully
  open (at ``stroke_max``) at the row's pressure drop, the model's own orifice law;
- with a stroke column, the flows must agree with the model's orifice flow at the measured strokes
  and pressures within ``RATIO_BAND`` (median over the rows): a single column off by a unit factor
  shows there even where its range does not.

A value off by a unit factor (:data:`UNITS`: Pa/kPa/psi/MPa for bar, um/m/in for mm, m3/s, l/s,
gpm for l/min) is named in the error: "p_bar looks like Pa: largest 1.356e+06 (the valve cracks at
8 bar, max inlet 16 bar)".  The checks are plain functions of (data, cfg, model): the loop calls
them before any fit, tests call them directly.

:func:`table_rows` is the loop's table rule (the geometry issue's ``--clamp``): the rows whose model
evaluation reads the CFD table outside its range; :func:`lut_flags_at` says which LUT flags
(cavitation) the data's operating points use.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from valvelut import flags as vflags
from valvelut.errors import DataFileError, OutOfTableError
from valvelut.valve import Valve

from . import hydraulics
from .forces import WIDEN_DP, WIDEN_X, adapt, clamping

BAR, MM, LPM = 1.0e5, 1.0e-3, 1.0 / 60000.0
STROKE_TOL = 0.2  # of stroke_max: a stroke sensor's zero may read this far past the stops (the seed's is 17 %)
P_LOW = 0.2  # the largest pressure of an open valve's data is at least this fraction of its cracking pressure
HINT_LOW = 0.5  # a unit is named only when it puts the largest pressure at or above this fraction of cracking
P_FREE = 50.0  # no envelope and no table: the largest plausible pressure is this many cracking pressures
FLOW_MARGIN = 1.5  # a row may pass this many times the fully open orifice flow (leaks, model error)
RATIO_BAND = (0.2, 5.0)  # measured flow / the model's orifice flow at the measured (x, dp), median over rows
X_LOW = 0.02  # the largest stroke of a data set is at least this fraction of stroke_max (unit tests only)

# file value = value in the column's unit x factor, for the unit the file may really be in
UNITS = {
    "p_bar": (("Pa", 1.0e5), ("kPa", 100.0), ("psi", 14.5038), ("MPa", 0.1)),
    "x_mm": (("um", 1000.0), ("m", 1.0e-3), ("in", 1.0 / 25.4)),
    "q_lpm": (("m3/s", 1.0 / 60000.0), ("l/s", 1.0 / 60.0), ("gpm", 1.0 / 3.78541)),
}
PHYSICS_FLAGS = {"cavitation": "single-phase CFD there"}  # LUT flag tables that mark a physical limit


def cracking_pressure(cfg: dict) -> float:
    """Inlet gauge pressure [Pa] at which the poppet lifts off its seat: (spring.preload + k stroke_min)
    / seat area + outlet pressure (the seat area of the valve's geometry family)."""
    a_seat = Valve.from_config(cfg).seat_area
    f0 = cfg["spring"]["preload"] + cfg["spring"]["stiffness"] * cfg["poppet"]["stroke_min"]
    return f0 / a_seat + float(hydraulics.outlet_pressure(cfg, 0.0))


@dataclass
class Limits:
    """What the valve makes plausible (SI)."""

    stroke_min: float
    stroke_max: float
    stroke_tol: float
    stroke_offset: float
    cracking: float
    max_inlet: float | None  # envelope.max_inlet_pressure, None when not stated
    p_envelope: float | None  # max_inlet x pressure_margin
    p_table: float | None  # the table's largest drop for this oil + outlet
    p_hard: float | None  # above this no row is computed

    @property
    def p_low(self) -> float:
        return P_LOW * self.cracking if self.cracking > 0 else 0.0

    @property
    def p_hint(self) -> float:
        return HINT_LOW * self.cracking if self.cracking > 0 else 0.0

    def pressure_text(self) -> str:
        parts = [f"the valve cracks at {self.cracking / BAR:.3g} bar"]
        if self.max_inlet:
            parts.append(f"max inlet {self.max_inlet / BAR:.3g} bar")
        if self.p_table:
            parts.append(f"table up to {self.p_table / BAR:.3g} bar")
        return ", ".join(parts)


def limits(cfg: dict, model, clamp: bool = False) -> Limits:
    """The limits of :func:`check_measured` for the valve ``cfg`` and its force model; with ``clamp``
    (the table may be clamped) the table's range does not bound the pressures, ``P_FREE`` x the
    cracking pressure does (with the envelope)."""
    pop, env = cfg["poppet"], cfg["envelope"]
    p_out = float(hydraulics.outlet_pressure(cfg, 0.0))
    max_inlet = env["max_inlet_pressure"] or None
    p_env = max_inlet * env["pressure_margin"] if max_inlet else None
    p_table = None
    rng = getattr(model, "dp_range", None)
    if rng and hasattr(model, "dp_scale") and all(math.isfinite(v) for v in rng):
        p_table = rng[1] / adapt(model, cfg).dp_scale() + p_out
    crack = cracking_pressure(cfg)
    free = P_FREE * crack if crack > 0 else None
    known = [v for v in (p_env, p_table) + ((free,) if clamp else ()) if v]
    p_hard = max(known) if known else free
    return Limits(pop["stroke_min"], pop["stroke_max"], STROKE_TOL * pop["stroke_max"],
                  cfg["sensor"]["stroke_offset"], crack, max_inlet, p_env, p_table, p_hard)


def lines(rows, values, unit: str, fmt: str = ".4g", most: int = 5) -> str:
    """'lines 3 (1.5 mm), 4 (1.4 mm), ...' for the first ``most`` rows in file order."""
    order = np.argsort(np.asarray(rows))
    rows, values = [int(rows[k]) for k in order], [float(values[k]) for k in order]
    txt = ", ".join(f"{r} ({v:{fmt}} {unit})" for r, v in zip(rows[:most], values[:most]))
    return ("line " if len(rows) == 1 else "lines ") + txt + (", ..." if len(rows) > most else "")


def unit_guess(column: str, largest: float, lo: float, hi: float | None, target: float | None,
               bigger: bool) -> str | None:
    """The unit of :data:`UNITS` that brings the largest value ``largest`` (in the column's unit) into
    [lo, hi]: factors > 1 when it is too large (``bigger``), < 1 when too small; of several, the one
    nearest ``target`` (log scale).  None when no unit explains it."""
    best = None
    for unit, f in UNITS[column]:
        if (f > 1) != bigger:
            continue
        v = largest / f
        if v >= lo and (hi is None or v <= hi):
            d = abs(math.log(v / target)) if target and v > 0 else 0.0
            if best is None or d < best[0]:
                best = (d, unit)
    return None if best is None else best[1]


def check_strokes(data, lim: Limits) -> None:
    """Strokes inside the stops (within the sensor tolerance), or the likely unit."""
    if not data.has_x:
        return
    xt = data.x - lim.stroke_offset
    hi = lim.stroke_max + lim.stroke_tol
    above = np.flatnonzero(xt > hi)
    src, smax = data.source, lim.stroke_max / MM
    if len(above):
        raw = float(np.max(data.x)) / MM
        unit = unit_guess("x_mm", raw, X_LOW * smax, hi / MM, 0.5 * smax, bigger=True)
        if unit:
            raise DataFileError(f"{src}: x_mm looks like {unit}: largest {raw:.4g} (stroke_max {smax:g} mm)")
        raise DataFileError(
            f"{src}: x_mm: {len(above)} row(s) above poppet.stroke_max {smax:g} mm (+{100 * STROKE_TOL:g} % for the "
            f"sensor's zero): {lines(data.rows[above], data.x[above] / MM, 'mm')}; check the stroke's unit and zero "
            f"(sensor.stroke_offset = {lim.stroke_offset / MM:g} mm) or the valve's poppet.stroke_max")
    below = np.flatnonzero(xt < lim.stroke_min - lim.stroke_tol)
    if len(below):
        raise DataFileError(
            f"{src}: x_mm: {len(below)} row(s) read a true stroke below poppet.stroke_min {lim.stroke_min / MM:g} mm "
            f"(reading - sensor.stroke_offset {lim.stroke_offset / MM:g} mm): "
            f"{lines(data.rows[below], data.x[below] / MM, 'mm')}; check the stroke's zero (sensor.stroke_offset)")


def check_pressures(data, lim: Limits) -> list[str]:
    """The largest pressure inside the valve's range, or the likely unit; warnings for rows above the
    envelope that the table still covers."""
    src = data.source
    k = int(np.argmax(data.p))
    pmax = float(data.p[k])
    target = lim.max_inlet or (1.5 * lim.cracking if lim.cracking > 0 else None)
    if lim.p_hard and pmax > lim.p_hard:
        unit = unit_guess("p_bar", pmax / BAR, lim.p_hint / BAR, lim.p_hard / BAR, target and target / BAR,
                          bigger=True)
        if unit:
            raise DataFileError(f"{src}: p_bar looks like {unit}: largest {pmax / BAR:.4g} ({lim.pressure_text()})")
        over = np.flatnonzero(data.p > lim.p_hard)
        raise DataFileError(
            f"{src}: p_bar: {len(over)} row(s) above {lim.p_hard / BAR:.4g} bar, the most this valve allows "
            f"({lim.pressure_text()}): {lines(data.rows[over], data.p[over] / BAR, 'bar')}; "
            f"check the pressure's unit (bar gauge) or widen envelope.max_inlet_pressure and the table")
    if lim.p_low and pmax < lim.p_low and not data.is_time_series:
        unit = unit_guess("p_bar", pmax / BAR, lim.p_hint / BAR, lim.p_hard and lim.p_hard / BAR,
                          target and target / BAR, bigger=False)
        if unit:
            raise DataFileError(f"{src}: p_bar looks like {unit}: largest {pmax / BAR:.4g} ({lim.pressure_text()})")
    warn = []
    if lim.p_envelope and pmax > lim.p_envelope:
        over = np.flatnonzero(data.p > lim.p_envelope)
        how = ("the table covers them" if lim.p_table and pmax <= lim.p_table else
               "clamped where the table ends (--clamp)" if lim.p_table else "by the analytic model")
        warn.append(f"{src}: p_bar: {len(over)} row(s) above the envelope's max inlet pressure "
                    f"{lim.max_inlet / BAR:.4g} bar x margin = {lim.p_envelope / BAR:.4g} bar, largest "
                    f"{pmax / BAR:.4g} bar (line {data.rows[k]}); computed, {how}")
    return warn


def orifice_flow(model, cfg: dict, x, dp) -> np.ndarray:
    """The model's seat flow [m3/s] at true stroke x and drop dp, the table clamped quietly (a bound,
    not an answer)."""
    m = adapt(model, cfg)
    with clamping(m, "quiet"):
        return np.asarray(m.flow(np.maximum(np.asarray(x, float), 0.0), np.maximum(np.asarray(dp, float), 1.0)),
                          float)


def check_flows(data, cfg: dict, model, lim: Limits) -> None:
    """No row above what the valve passes fully open at its pressure drop."""
    dp = data.p - np.asarray(hydraulics.outlet_pressure(cfg, data.q), float)
    if data.is_time_series:  # the inlet flow of a transient is not the seat's: against the largest drop
        dp = np.full(data.n, float(np.max(dp)))
    ok = dp > 0.05 * np.maximum(data.p, 1.0)  # rows at the outlet's pressure: left to the loop
    qfull = orifice_flow(model, cfg, np.full(data.n, lim.stroke_max), dp)
    bad = np.flatnonzero(ok & (data.q > FLOW_MARGIN * qfull))
    if not len(bad):
        return
    i = bad[int(np.argmax(data.q[bad] / qfull[bad]))]
    raise DataFileError(
        f"{data.source}: q_lpm: {len(bad)} row(s) pass more than the valve can: line {data.rows[i]}: "
        f"{data.q[i] / LPM:.4g} l/min at {data.p[i] / BAR:.4g} bar is {data.q[i] / qfull[i]:.3g} x the "
        f"{qfull[i] / LPM:.4g} l/min the valve passes fully open (poppet.stroke_max {lim.stroke_max / MM:g} mm, the "
        f"model's orifice law); check the flow's unit (l/min) and the valve file")


def flow_ratio(data, cfg: dict, model, lim: Limits, q=None, p=None, x=None) -> float:
    """Median of measured flow / the model's orifice flow at the measured (true) stroke and drop."""
    q = data.q if q is None else q
    p = data.p if p is None else p
    x = data.x if x is None else x
    xt = x - lim.stroke_offset
    dp = p - np.asarray(hydraulics.outlet_pressure(cfg, q), float)
    use = (xt > 0) & (dp > 0.05 * np.maximum(p, 1.0)) & (q > 0)
    if not np.any(use):
        return float("nan")
    qm = orifice_flow(model, cfg, xt[use], dp[use])
    return float(np.median(q[use] / np.maximum(qm, 1e-300)))


def in_range(column: str, values, lim: Limits) -> bool:
    """Whether a column read in another unit keeps its largest value in the range the valve allows."""
    v = float(np.max(values))
    if column == "x_mm":
        return X_LOW * lim.stroke_max <= v - lim.stroke_offset <= lim.stroke_max + lim.stroke_tol
    if column == "p_bar":
        return v >= lim.p_hint and not (lim.p_hard and v > lim.p_hard)
    return True


def check_consistency(data, cfg: dict, model, lim: Limits) -> list[str]:
    """Flows against the model's orifice flow at the measured strokes and pressures: a unit factor of
    one column that brings them together is refused with its name; an unexplained mismatch is a warning."""
    if not data.has_x or data.is_time_series:
        return []
    r = flow_ratio(data, cfg, model, lim)
    lo, hi = RATIO_BAND
    if not math.isfinite(r) or lo <= r <= hi:
        return []
    best = None
    attr = {"x_mm": "x", "q_lpm": "q", "p_bar": "p"}
    for col in ("x_mm", "q_lpm", "p_bar"):
        for unit, f in UNITS[col]:
            kw = {attr[col]: getattr(data, attr[col]) / f}
            if not in_range(col, kw[attr[col]], lim):
                continue
            r2 = flow_ratio(data, cfg, model, lim, **kw)
            if math.isfinite(r2) and lo <= r2 <= hi and (best is None or abs(math.log(r2)) < best[0]):
                best = (abs(math.log(r2)), col, unit, r2)
    why = (f"the flows are {r:.3g} x the model's orifice flow at the measured strokes and pressures, median, "
           f"plausible {lo:g}..{hi:g}")
    if best:
        _, col, unit, r2 = best
        big = {"x_mm": np.max(data.x) / MM, "q_lpm": np.max(data.q) / LPM, "p_bar": np.max(data.p) / BAR}[col]
        raise DataFileError(f"{data.source}: {col} looks like {unit}: largest {big:.4g} ({why}; read as {unit}: {r2:.3g} x)")
    return [f"{data.source}: {why}; no unit factor of one column explains it: check the data and the valve file"]


def check_measured(data, cfg: dict, model, clamp: bool = False) -> list[str]:
    """Every check of the module doc, in the order strokes, pressures, flows, consistency; raises
    :class:`DataFileError` on the first failure, returns the warning lines (without the prefix)."""
    lim = limits(cfg, model, clamp)
    check_strokes(data, lim)
    warn = check_pressures(data, lim)
    check_flows(data, cfg, model, lim)
    return warn + check_consistency(data, cfg, model, lim)


# --------------------------------------------------------------------------- the table's range and flags

def table_rows(model, x, dp) -> np.ndarray:
    """Indices of the queries (true stroke x [m], drop dp [Pa], the model's fluid) outside the CFD table
    (none for a model without a table)."""
    if not hasattr(model, "outside"):
        return np.array([], dtype=int)
    return np.flatnonzero(np.atleast_1d(model.outside(np.asarray(x, float), np.asarray(dp, float))))


def refuse_outside(model, x, dp, rows, src: str) -> None:
    """The loop's table rule without ``--clamp``: one line naming the first row outside the table, the
    table's range and the remedies."""
    out = table_rows(model, x, dp)
    if not len(out):
        return
    i = int(out[0])
    x0, x1 = model.x_range
    p0, p1 = model.dp_range
    scale = model.dp_scale() if hasattr(model, "dp_scale") else 1.0
    eq = "" if abs(scale - 1) < 1e-12 else f" (equivalent {float(dp[i]) * scale / BAR:.4g} bar at the table's oil)"
    what = WIDEN_X if (x[i] > x1 * (1 + 1e-12)) else WIDEN_DP
    raise OutOfTableError(
        f"{src}: line {int(rows[i])}: the data point reads the table at stroke {float(x[i]) / MM:.4g} mm, pressure drop "
        f"{float(dp[i]) / BAR:.4g} bar{eq}, outside its {x0 / MM:g}..{x1 / MM:g} mm x {p0 / BAR:g}..{p1 / BAR:g} bar "
        f"({len(out)} of {len(rows)} rows); {what} (which takes the table's edge there and marks the rows)")


def lut_flags_at(model, points) -> list[dict]:
    """The LUT's physics flags (:data:`PHYSICS_FLAGS`, e.g. cavitation) at the table points a list of
    operating points ``[(x, dp), ...]`` (true stroke [m], drop [Pa] at the model's fluid) read: for each
    flag the table sets, ``{"flag", "meaning", "table_points", "table_flagged", "used", "used_flagged",
    "points_flagged"}`` with ``used`` the grid points of the cells the points fall in
    (``valvelut.flags.cell_points``: the edge cell below the first stroke and outside), ``used_flagged``
    how many of those are flagged and ``points_flagged`` a 0/1 per point (its cell has a flagged corner).
    [] for a model without a table."""
    lut = getattr(model, "lut", None)
    if lut is None or not any(name in (getattr(lut, "tables", None) or {}) for name in PHYSICS_FLAGS):
        return []
    pts = np.asarray(list(points), float).reshape(-1, 2)
    scale = model.dp_scale() if hasattr(model, "dp_scale") else 1.0
    masks = vflags.flag_masks(lut)
    cells = vflags.cell_points(lut, pts[:, 0], pts[:, 1] * scale)
    used = {(int(a), int(b)) for a, b in cells.reshape(-1, 2)}
    out = []
    for name, meaning in PHYSICS_FLAGS.items():
        flag = masks.get(name)
        if flag is None:
            continue
        out.append({"flag": name, "meaning": meaning, "table_points": int(flag.size),
                    "table_flagged": int(np.count_nonzero(flag)), "used": len(used),
                    "used_flagged": int(sum(1 for c in used if flag[c])),
                    "points_flagged": flag[cells[..., 0], cells[..., 1]].any(axis=1).astype(int).tolist()})
    return out


def flag_note(f: dict, n_points: int) -> str:
    """The one note line of a flag entry of :func:`lut_flags_at` (without the ``valvelut: note:`` prefix)."""
    k = sum(f["points_flagged"])
    return (f"{f['flag']} flagged at {f['table_flagged']} of {f['table_points']} table points; the data's operating "
            f"points use {f['used_flagged']} of them ({k} of {n_points} points read a flagged cell; {f['meaning']})")


def check_command_flows(cfg: dict, model, q_lpm, option: str = "--q-lpm") -> None:
    """Inlet flows a command was given [l/min], before computing: none may exceed ``FLOW_MARGIN`` x what
    the valve passes fully open (poppet.stroke_max) at the largest plausible pressure (the envelope's
    max_inlet_pressure x pressure_margin, the table's range, else ``P_FREE`` x the cracking pressure), the
    model's orifice law: such a flow is a unit slip (m3/s, l/s given as l/min) or another valve, and would
    only give a saturated valve at a pressure far outside its envelope."""
    q = np.asarray(list(q_lpm), float) * LPM
    if not q.size:
        return
    lim = limits(cfg, model, clamp=True)
    p_cap = lim.p_hard
    if not p_cap:
        return
    p_out = float(hydraulics.outlet_pressure(cfg, 0.0))
    dp = max(p_cap - p_out, 1.0)
    qfull = float(orifice_flow(model, cfg, np.array([lim.stroke_max]), np.array([dp]))[0])
    if not (math.isfinite(qfull) and qfull > 0):
        return
    bad = q > FLOW_MARGIN * qfull
    if bad.any():
        i = int(np.argmax(q))
        raise DataFileError(
            f"{option}: {q[i] / LPM:g} l/min is {q[i] / qfull:.3g} x the {qfull / LPM:.4g} l/min this valve passes "
            f"fully open (poppet.stroke_max {lim.stroke_max / MM:g} mm) even at {p_cap / BAR:.3g} bar, a generous "
            f"bound on its inlet pressure ({lim.pressure_text()}); the option's unit is l/min")
