"""Measured data for the closed loop: CSV reading, validation, units.

Contract (../shared/DESIGN.md): columns ``q_lpm`` [l/min], ``p_bar`` [bar gauge, inlet],
``x_mm`` [mm]; optional ``direction`` (``up``/``down``, the branch of a hysteresis loop) and
``t_s`` [s] (time series). Other columns are carried along as text.

Rules (each violation raises :class:`ValveLutError` with one line naming the file, the data row
(1-based line number in the file), the column and the value):

- a header line is required and must hold ``q_lpm`` and ``p_bar``, and ``x_mm`` where the stroke was
  measured (any order, case and surrounding blanks ignored); a column may appear only once.  A file
  without ``x_mm`` is read as a pressure-flow characteristic of a bench with no stroke sensor
  (:attr:`Measured.has_x` false, x NaN): the loop then fits p alone, and needs the stroke for
  held-stroke data;
- blank lines and lines starting with ``#`` are skipped; a UTF-8 byte-order mark is tolerated;
- the separator is a comma; a header with semicolons (or tabs) and no comma selects that separator
  instead, and then a decimal comma in the numbers is read as a point (``13,56`` = 13.56), as
  spreadsheets in many locales write them;
- every row must have as many fields as the header;
- values must be numbers (``nan``, ``inf`` and empty cells are refused) and not negative;
  in *static* data (no ``t_s``) a row with zero flow or zero stroke is a closed-valve point
  (below cracking): its percent error is undefined, so it is left out of the fit and listed in
  :attr:`Measured.notes` (a file of closed rows only is refused); an open row (flow and stroke
  > 0) needs a pressure > 0;
- ``direction`` must be ``up`` or ``down`` (case ignored); without it, static rows that rise and
  then fall in flow (a hysteresis test logged in time order) take their branch from the row order
  (:func:`infer_branches`, recorded in :attr:`Measured.notes`);
- ``t_s``: times must be distinct (two samples at one time are refused).

Order and duplicates (documented behaviour):

- static rows are sorted by branch (``up`` first) and by flow within a branch; the original line
  numbers are kept in :attr:`Measured.rows` and used in every message and in the report;
- duplicated static points (same flow and branch) are **kept** as repeat measurements: each one is
  a point of the fit, and their scatter is used in the noise estimate; a note is recorded;
- time series are sorted by time.
"""
from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from valvelut.errors import ValveLutError
from valvelut.io import atomic_write, read_text

LPM = 1.0 / 60000.0  # m3/s per l/min
BAR = 1.0e5  # Pa per bar
MM = 1.0e-3  # m per mm

REQUIRED = ("q_lpm", "p_bar", "x_mm")
NEEDED = ("q_lpm", "p_bar")  # x_mm may be absent: a p-Q characteristic without a stroke sensor
OPTIONAL = ("direction", "t_s")
DIRECTIONS = ("up", "down")


@dataclass
class Measured:
    """Measured points in SI units, sorted (see module doc)."""

    q: np.ndarray  # m3/s
    p: np.ndarray  # Pa gauge (inlet)
    x: np.ndarray  # m (NaN everywhere when the bench had no stroke sensor)
    direction: np.ndarray | None = None  # array of "up"/"down", or None (single branch)
    t: np.ndarray | None = None  # s, time series
    rows: np.ndarray | None = None  # 1-based line numbers in the source file
    extra: dict = field(default_factory=dict)  # other columns (text), same order
    source: str = "<memory>"
    notes: list = field(default_factory=list)

    def __post_init__(self):
        self.q = np.asarray(self.q, float)
        self.p = np.asarray(self.p, float)
        self.x = np.asarray(self.x, float)
        if self.direction is not None:
            self.direction = np.asarray(self.direction, dtype=object)
        if self.t is not None:
            self.t = np.asarray(self.t, float)
        if self.rows is None:
            self.rows = np.arange(2, 2 + len(self.q))
        self.rows = np.asarray(self.rows, int)

    @property
    def n(self) -> int:
        return int(len(self.q))

    @property
    def has_x(self) -> bool:
        """True when the data carry a stroke reading (False: a p-Q characteristic only)."""
        return bool(self.n) and bool(np.all(np.isfinite(self.x)))

    @property
    def has_branches(self) -> bool:
        return self.direction is not None and len(set(self.direction.tolist())) > 1

    @property
    def is_time_series(self) -> bool:
        return self.t is not None

    def directions(self) -> np.ndarray:
        """Branch of every point ("up" when the file has no ``direction`` column)."""
        if self.direction is None:
            return np.array(["up"] * self.n, dtype=object)
        return self.direction

    def subset(self, idx) -> Measured:
        idx = np.asarray(idx)
        return Measured(
            q=self.q[idx], p=self.p[idx], x=self.x[idx],
            direction=None if self.direction is None else self.direction[idx],
            t=None if self.t is None else self.t[idx],
            rows=self.rows[idx],
            extra={k: [v[i] for i in np.atleast_1d(np.arange(self.n)[idx])] for k, v in self.extra.items()},
            source=self.source, notes=list(self.notes),
        )

    def to_csv_text(self) -> str:
        buf = io.StringIO()
        cols = ["q_lpm", "p_bar"] + (["x_mm"] if self.has_x else [])
        if self.direction is not None:
            cols.append("direction")
        if self.t is not None:
            cols.insert(0, "t_s")
        cols += list(self.extra)
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(cols)
        for i in range(self.n):
            row = []
            for c in cols:
                if c == "q_lpm":
                    row.append(f"{self.q[i] / LPM:.6g}")
                elif c == "p_bar":
                    row.append(f"{self.p[i] / BAR:.6g}")
                elif c == "x_mm":
                    row.append(f"{self.x[i] / MM:.6g}")
                elif c == "direction":
                    row.append(self.direction[i])
                elif c == "t_s":
                    row.append(f"{self.t[i]:.9g}")
                else:
                    row.append(self.extra[c][i])
            w.writerow(row)
        return buf.getvalue()

    def write_csv(self, path: str | Path) -> None:
        atomic_write_text(path, self.to_csv_text())


def atomic_write_text(path: str | Path, text: str) -> None:
    """Write a text file through a temporary file and ``os.replace`` (never half-written)."""
    atomic_write(path, text)


def _number(text: str, src: str, line: int, col: str, decimal_comma: bool = False) -> float:
    s = text.strip()
    if s == "":
        raise ValveLutError(f"{src}: line {line}: column {col} is empty")
    try:
        v = float(s.replace(",", ".") if decimal_comma else s)
    except ValueError:
        raise ValveLutError(f"{src}: line {line}: column {col}: {s!r} is not a number") from None
    if not math.isfinite(v):
        raise ValveLutError(f"{src}: line {line}: column {col}: {s!r} is not a finite number")
    if v < 0:
        raise ValveLutError(f"{src}: line {line}: column {col}: {s} is negative")
    return v


def read_csv(path: str | Path) -> Measured:
    """Read and validate a measured CSV file (see module doc for the rules)."""
    return parse_csv(read_text(path, "measured data file"), str(Path(path)))


def _fields(ln: str, src: str, line: int, delimiter: str = ",") -> list[str]:
    try:
        return next(csv.reader([ln], delimiter=delimiter))
    except csv.Error as exc:  # e.g. a field above the csv module's size limit
        raise ValveLutError(f"{src}: line {line}: not a CSV row ({exc})") from None


def parse_csv(text: str, src: str = "<text>") -> Measured:
    lines = [(i + 1, ln) for i, ln in enumerate(text.lstrip("\ufeff").splitlines())]
    lines = [(i, ln) for i, ln in lines if ln.strip() and not ln.lstrip().startswith("#")]
    if not lines:
        raise ValveLutError(f"{src}: empty file (expected a header with {', '.join(REQUIRED)})")
    header_line, header_text = lines[0]
    delim = next((c for c in ",;\t" if c in header_text), ",")  # the first of these the header uses
    header = [h.strip().lower() for h in _fields(header_text, src, header_line, delim)]
    seen = set()
    for h in header:
        if h in seen:
            raise ValveLutError(f"{src}: line {header_line}: column {h!r} appears twice in the header")
        seen.add(h)
    missing = [c for c in NEEDED if c not in header]
    if missing:
        raise ValveLutError(f"{src}: missing column {missing[0]} (header: {header_text.strip()!r}; "
                            f"required: {', '.join(NEEDED)}, and x_mm where the stroke was measured)")
    numeric = [c for c in REQUIRED if c in header]
    body = lines[1:]
    if not body:
        raise ValveLutError(f"{src}: no data rows after the header")
    col = {h: k for k, h in enumerate(header)}
    is_ts = "t_s" in col
    has_dir = "direction" in col
    q, p, x, d, t, rows = [], [], [], [], [], []
    dc = delim != ","  # decimal commas allowed in the numbers (a point stays a point)
    extra_cols = [h for h in header if h not in REQUIRED + OPTIONAL]
    extra = {h: [] for h in extra_cols}
    closed_rows = []
    for line, ln in body:
        fields = _fields(ln, src, line, delim)
        if len(fields) != len(header):
            raise ValveLutError(f"{src}: line {line}: {len(fields)} fields, the header has {len(header)}")
        vals = {}
        for c in numeric:
            vals[c] = _number(fields[col[c]], src, line, c, dc)
        if has_dir:
            s = fields[col["direction"]].strip().lower()
            if s not in DIRECTIONS:
                raise ValveLutError(f"{src}: line {line}: column direction: {fields[col['direction']].strip()!r} "
                                    f"is not up or down")
        if not is_ts:
            if vals["q_lpm"] == 0 or vals.get("x_mm") == 0:
                closed_rows.append(line)  # the valve closed: left out, see below
                continue
            if vals["p_bar"] == 0:
                raise ValveLutError(f"{src}: line {line}: column p_bar is 0 with {vals['q_lpm']:g} l/min through "
                                    f"the valve (an open valve passing flow needs a pressure > 0)")
        q.append(vals["q_lpm"] * LPM)
        p.append(vals["p_bar"] * BAR)
        x.append(vals["x_mm"] * MM if "x_mm" in vals else math.nan)
        if has_dir:
            d.append(s)
        if is_ts:
            t.append(_number(fields[col["t_s"]], src, line, "t_s", dc))
        for h in extra_cols:
            extra[h].append(fields[col[h]].strip())
        rows.append(line)

    if not q:
        raise ValveLutError(f"{src}: no row with the valve open: every one of the {len(closed_rows)} rows has zero "
                            f"flow or stroke (the percent error of a closed valve is undefined)")
    direction = np.array(d, dtype=object) if has_dir else None
    notes = []
    if closed_rows:
        shown = ", ".join(str(r) for r in closed_rows[:8]) + (", ..." if len(closed_rows) > 8 else "")
        notes.append(f"{len(closed_rows)} closed-valve row(s) (zero flow or stroke) left out of the fit, the percent "
                     f"error of a closed valve being undefined: line(s) {shown}")
    if not has_dir and not is_ts:
        direction = infer_branches(np.array(q))
        if direction is not None:
            n_up = int(np.count_nonzero(direction == "up"))
            notes.append(f"no direction column: the rows rise and fall in flow, so the branches were taken from "
                         f"the row order (flow rising = up: {n_up} rows, falling = down: {len(q) - n_up} rows); "
                         f"add a direction column to set them otherwise")
    m = Measured(q=np.array(q), p=np.array(p), x=np.array(x), direction=direction,
                 t=np.array(t) if is_ts else None, rows=np.array(rows), extra=extra, source=src, notes=notes)
    return _order(m)


MAX_RUNS = 4  # a file order with more monotone runs than this is not read as a loop (e.g. randomised order)
MIN_RUN = 2  # steps per run


def infer_branches(q: np.ndarray) -> np.ndarray | None:
    """Branches of static rows without a ``direction`` column, from the order they were recorded in.

    A hysteresis test is logged as the flow rises and then falls (or the other way, or a few such
    sweeps).  When the rows in file order form 2 to ``MAX_RUNS`` monotone runs of at least ``MIN_RUN``
    steps each, every row takes the direction of the step that led to it (the first row that of the
    step after it), so the highest flow belongs to the rising branch: "up", "down".  A monotone file
    (one branch, in whatever order it was typed) or one in randomised order (many short runs) gives
    None: a single branch, as before.
    """
    q = np.asarray(q, float)
    if len(q) < 2 * MIN_RUN + 1:
        return None
    s = np.sign(np.diff(q))
    nz = np.flatnonzero(s)
    if not len(nz):
        return None
    # a repeated flow continues the current run
    for i in range(len(s)):
        if s[i] == 0:
            s[i] = s[i - 1] if i > 0 and s[i - 1] != 0 else s[nz[0]]
    edges = np.flatnonzero(np.diff(s) != 0)
    runs = np.diff(np.concatenate([[0], edges + 1, [len(s)]]))
    if len(runs) < 2 or len(runs) > MAX_RUNS or np.any(runs < MIN_RUN):
        return None
    d = np.concatenate([[s[0]], s])
    return np.where(d > 0, "up", "down").astype(object)


def _order(m: Measured) -> Measured:
    """Sort as documented, refuse duplicate times, note duplicate static points."""
    src = m.source
    if m.is_time_series:
        order = np.argsort(m.t, kind="stable")
        out = m.subset(order)
        dt = np.diff(out.t)
        if np.any(dt == 0):
            k = int(np.argmax(dt == 0))
            raise ValveLutError(f"{src}: line {out.rows[k + 1]}: column t_s: time {out.t[k + 1]:g} s repeats "
                                f"line {out.rows[k]}")
        if not np.all(np.diff(order) > 0):
            out.notes.append("rows were not in time order; sorted by t_s")
        return out
    branch = np.array([0 if s == "up" else 1 for s in m.directions()])
    order = np.lexsort((m.q, branch))
    out = m.subset(order)
    if not np.all(np.diff(order) > 0):
        out.notes.append("rows sorted by branch (up first) and by flow within a branch")
    b = np.array([0 if s == "up" else 1 for s in out.directions()])
    dup = np.nonzero((np.diff(out.q) == 0) & (np.diff(b) == 0))[0]
    if len(dup):
        pairs = ", ".join(f"lines {out.rows[k]}/{out.rows[k + 1]}" for k in dup[:5])
        out.notes.append(f"{len(dup)} repeated point(s) at the same flow and branch kept as repeat "
                         f"measurements ({pairs})")
    return out
