"""Physics flags of a LUT at the points a command used (cavitation, averaged and unconverged CFD points).

Public API (stable)::

    FLAGS                                  {name: what it means for the results} (the flags reported)
    flag_masks(lut) -> {name: bool grid}   (n_stroke, n_dp) grids of the flags set in the table
    cell_points(lut, x, dp) -> int array (n, 4, 2)   the (i, j) table points each query interpolates from
    flags_at(lut, x, dp) -> {name: FlagHits}          flags set at the table points the queries use
    row_flags(hits, n) -> list[str]        per query: the flags of its cell, ``;``-joined ("" if none)
    note_lines(hits) -> list[str]          one ``valvelut: note: `` line per flag
    table_lines(lut, limit=8) -> list[str] the flag counts of the whole table (``valvelut inspect``)

The flags (``valvelut.lutfile.TABLES`` kind ``flag`` and the status table):

* ``cavitation``: table ``cavitation`` = 1, the minimum absolute pressure of the CFD solution lies below
  ``fluid.vapour_pressure``.  The CFD is single-phase: there the real flow cavitates and the forces may
  be off.
* ``averaged``: table ``status`` = averaged, the solution did not settle and its values are the mean
  over the final window (see ``uncertainty_*``).
* ``not_converged``: table ``converged`` = 0, a failed or missing point (the model only reads such a
  table when it was filled, ``--fill``: its value there comes from the neighbours).

A query (stroke x [m], drop dp [Pa] on the table's own axis: at another oil the equivalent drop
dp' = dp * model.dp_scale()) interpolates from the four corners of the grid cell it lies in; a query
outside the table or below the first stroke (the near-closed law, anchored on the first row) takes the
nearest edge cell.  The interpolant is a spline, so further points weigh in a little; the cell's
corners are the ones that carry it.  Core module (numpy only): the lumped model and the pipeline
import it.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .lutfile import STATUS_CODES, format_points

FLAGS = {
    "cavitation": "p_min below the vapour pressure: single-phase CFD there, forces may be off",
    "averaged": "unsteady CFD point: its values are a time average over the final window",
    "not_converged": "failed CFD point: its values are filled from its neighbours",
}


@dataclass
class FlagHits:
    """One flag at the points a command used: ``points`` (x, dp) of the flagged table points, ``n_used``
    the distinct table points the queries interpolate from, ``rows`` per query True where its cell has a
    flagged corner."""

    name: str
    points: list = field(default_factory=list)
    n_used: int = 0
    rows: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))

    @property
    def description(self) -> str:
        return FLAGS[self.name]


def flag_masks(lut) -> dict[str, np.ndarray]:
    """Bool grids (n_stroke, n_dp) of every flag of :data:`FLAGS` that the table sets at least once."""
    shape = lut.shape
    out = {}
    cav = lut.tables.get("cavitation")
    if cav is not None:
        out["cavitation"] = np.asarray(cav) == 1
    status = lut.tables.get("status")
    if status is not None:
        out["averaged"] = np.asarray(status) == STATUS_CODES["averaged"]
    out["not_converged"] = ~np.asarray(lut.converged, dtype=bool)
    return {k: v for k, v in out.items() if v.shape == shape and v.any()}


def cell_points(lut, x, dp) -> np.ndarray:
    """(n, 4, 2) indices (i stroke, j dp) of the corners of the cell each query (x, dp) lies in (module doc)."""
    xs, ps = np.asarray(lut.stroke, dtype=float), np.asarray(lut.pressure_drop, dtype=float)
    x = np.atleast_1d(np.asarray(x, dtype=float))
    dp = np.atleast_1d(np.abs(np.asarray(dp, dtype=float)))
    x, dp = np.broadcast_arrays(x, dp)
    x, dp = x.ravel(), dp.ravel()
    i = np.clip(np.searchsorted(xs, x, side="right") - 1, 0, xs.size - 2)
    j = np.clip(np.searchsorted(ps, dp, side="right") - 1, 0, ps.size - 2)
    # a query exactly on a grid line uses that point only from its own side: still the cell's corners
    corners = [(i, j), (i + 1, j), (i, j + 1), (i + 1, j + 1)]
    return np.stack([np.stack(c, axis=-1) for c in corners], axis=1)


def flags_at(lut, x, dp) -> dict[str, FlagHits]:
    """The flags of :func:`flag_masks` set at one or more table points that the queries (x, dp) use."""
    masks = flag_masks(lut)
    if not masks:
        return {}
    cells = cell_points(lut, x, dp)
    used = sorted({(int(a), int(b)) for a, b in cells.reshape(-1, 2)})
    xs, ps = lut.stroke, lut.pressure_drop
    out = {}
    for name, m in masks.items():
        pts = [(float(xs[a]), float(ps[b])) for a, b in used if m[a, b]]
        if pts:
            rows = m[cells[..., 0], cells[..., 1]].any(axis=1)
            out[name] = FlagHits(name, pts, len(used), rows)
    return out


def row_flags(hits: dict[str, FlagHits], n: int) -> list[str]:
    """Per query the flags of its cell, joined by ``;`` (an empty string where none is set)."""
    return [";".join(h.name for h in hits.values() if h.rows[k]) for k in range(n)]


def note_lines(hits: dict[str, FlagHits], what: str = "these results") -> list[str]:
    """One note per flag: ``valvelut: note: cavitation flagged at 3 of the 4 table points these results
    interpolate (...)``."""
    return [f"valvelut: note: {h.name} flagged at {len(h.points)} of the {h.n_used} table points {what} "
            f"interpolate ({h.description})" for h in hits.values()]


def table_lines(lut, limit: int = 8) -> list[str]:
    """The flag counts of the whole table and where they are (``valvelut inspect``)."""
    masks = flag_masks(lut)
    n = int(np.prod(lut.shape))
    if not masks:
        return [f"flags                  none set ({', '.join(FLAGS)})"]
    lines = ["flags"]
    xs, ps = lut.stroke, lut.pressure_drop
    for name, m in masks.items():
        pts = [(float(xs[a]), float(ps[b])) for a, b in np.argwhere(m)]
        strokes = sorted({x for x, _ in pts})
        dps = sorted({d for _, d in pts})
        lines.append(f"  {name:<20} {int(m.sum())}/{n} points ({FLAGS[name]})")
        if len(pts) <= limit:
            lines.append(f"    at {format_points(pts, limit)}")
        else:
            lines.append(f"    strokes {_list(strokes, 1e3, 'mm', limit)}; dp {_list(dps, 1e-5, 'bar', limit)}")
    return lines


def flag_counts(lut) -> dict:
    """JSON form of :func:`table_lines` (``inspect --json``): {name: {count, points: [{stroke, pressure_drop}]}}."""
    xs, ps = lut.stroke, lut.pressure_drop
    return {name: {"count": int(m.sum()), "meaning": FLAGS[name],
                   "points": [{"stroke": float(xs[a]), "pressure_drop": float(ps[b])} for a, b in np.argwhere(m)]}
            for name, m in flag_masks(lut).items()}


def _list(vals, scale, unit, limit):
    text = ", ".join(f"{v * scale:.4g}" for v in vals[:limit])
    return text + (f" and {len(vals) - limit} more" if len(vals) > limit else "") + f" {unit}"
