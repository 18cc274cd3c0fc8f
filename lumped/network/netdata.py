"""Measured data of a network valve for ``valvelut loop`` (steady points; ``netloop`` fits them).

Columns name the node, link or part they were read at, in the units of the relief valve's loop:

    inputs    p_<pressure part>_bar (bar gauge) and q_<flow source>_lpm (l/min): set at every row; the
              network's ``[network] inlet`` must be one of them (the others are optional: a tank's pressure
              read per row); the parts not given keep the valve file's value
    measured  p_<node>_bar, q_<link>_lpm (a pipe's segments as the simulate CSV names them, ``feedback[0]``),
              x_<part>_mm: any number, at least one
    direction optional up | down: the branch of the friction part (``[network] friction_part``; empty: every
              moving part with friction); without it, rows whose inlet rises and falls take their branch from
              the row order (``valvelut.lumped.measured.infer_branches``, noted), else no branch (friction
              does not act on a steady point)

Refused in one line naming the file, line, column and value (``DataFileError``, exit 2): an unknown column (the
valid ones listed), a duplicated column, no input or no measured column, a wrong number of fields, an empty,
non-numeric, NaN/inf value, a direction other than up/down, a ``t_s`` column (the network loop is steady), a stroke
beyond the part's stops by more than 20 % of its travel, a pressure below -1.01325 bar gauge (below vacuum), or a
pressure column that looks like Pa (a value above 1e4 "bar").  Blank and ``#`` lines are skipped; rows are sorted
by branch (up, down, none) and inlet value, their line numbers kept.
"""
from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from valvelut.errors import DataFileError
from valvelut.io import read_text

from ..measured import BAR, LPM, MM, infer_branches

UNIT = {"p": ("bar", BAR), "q": ("lpm", LPM), "x": ("mm", MM)}
UNIT_TEXT = {"p": "bar", "q": "l/min", "x": "mm"}
STROKE_MARGIN = 0.2  # of the travel: a stroke reading beyond the stops by more is refused
VACUUM = -1.01325  # bar gauge


@dataclass
class Column:
    name: str  # the CSV header, e.g. p_out1_bar
    kind: str  # p | q | x
    target: str  # node, link or part name
    values: np.ndarray  # SI

    @property
    def key(self) -> str:
        """The network output it is compared with (``NetSteady.out``)."""
        return f"{self.kind}_{self.target}"

    @property
    def scale(self) -> float:
        return UNIT[self.kind][1]

    @property
    def unit(self) -> str:
        return UNIT_TEXT[self.kind]


@dataclass
class NetMeasured:
    inputs: list  # Column per input (the inlet first)
    measured: list  # Column per measured quantity
    direction: np.ndarray  # "up" | "down" | "none" per row
    rows: np.ndarray  # 1-based line numbers in the file
    source: str = "<memory>"
    notes: list = field(default_factory=list)
    has_direction: bool = False

    @property
    def n(self) -> int:
        return int(len(self.rows))

    @property
    def has_branches(self) -> bool:
        return any(d != "none" for d in self.direction)


def valid_columns(net) -> tuple[dict, dict]:
    """({input column: (kind, part)}, {measured column: (kind, target)}) of the network ``net``."""
    inputs = {f"p_{net.node_names[k]}_bar": ("p", net.node_names[k]) for k in net.boundaries}
    inputs.update({f"q_{n}_lpm": ("q", n) for n, _ in net.sources})
    meas = {f"p_{n}_bar": ("p", n) for k, n in enumerate(net.node_names)
            if "." not in n and net.node_kind[k] != "boundary"}
    meas.update({f"q_{lk.name}_lpm": ("q", lk.name) for lk in net.links})
    meas.update({f"x_{n}_mm": ("x", n) for n in net.part_names})
    return inputs, meas


def _number(text: str, src: str, line: int, col: str) -> float:
    s = text.strip()
    if s == "":
        raise DataFileError(f"{src}: line {line}: column {col} is empty")
    try:
        v = float(s)
    except ValueError:
        raise DataFileError(f"{src}: line {line}: column {col}: {s!r} is not a number") from None
    if not math.isfinite(v):
        raise DataFileError(f"{src}: line {line}: column {col}: {s!r} is not a finite number")
    return v


def read(path, net, inlet: str) -> NetMeasured:
    """Read and check a measured CSV of the network ``net`` whose driven part is ``inlet`` (see module doc)."""
    return parse(read_text(path, "measured data file"), net, inlet, str(Path(path)))


def _rows(text: str, src: str):
    lines = [(i + 1, ln) for i, ln in enumerate(text.lstrip("\ufeff").splitlines())]
    lines = [(i, ln) for i, ln in lines if ln.strip() and not ln.lstrip().startswith("#")]
    out = []
    for i, ln in lines:
        try:
            out.append((i, next(csv.reader([ln]))))
        except csv.Error as exc:
            raise DataFileError(f"{src}: line {i}: not a CSV row ({exc})") from None
    return out


def _header(head: list, hline: int, src: str, net, inlet: str) -> tuple[dict, dict]:
    inputs, meas = valid_columns(net)
    header = [h.strip().lower() for h in head]
    seen: set = set()
    valid = list(inputs) + list(meas) + ["direction"]
    for h in header:
        if h in seen:
            raise DataFileError(f"{src}: line {hline}: column {h!r} appears twice in the header")
        seen.add(h)
        if h == "t_s":
            raise DataFileError(f"{src}: line {hline}: column t_s: the loop of a network valve fits steady points "
                                "(a time series is not supported); leave the column out")
        if h not in valid:
            raise DataFileError(f"{src}: line {hline}: unknown column {h!r} for this network; valid: "
                                f"{', '.join(valid)}")
    kind = "p" if f"p_{inlet}_bar" in inputs else "q"
    first = f"{kind}_{inlet}_{UNIT[kind][0]}"
    if first not in header:
        raise DataFileError(f"{src}: missing the input column {first} (the network's inlet {inlet!r}; header: "
                            f"{','.join(header)})")
    if not any(h in meas for h in header):
        raise DataFileError(f"{src}: no measured column (header: {','.join(header)}); give one or more of "
                            f"{', '.join(meas)}")
    return ({h: inputs[h] for h in [first] + [h for h in header if h in inputs and h != first]},
            {h: meas[h] for h in header if h in meas})


def parse(text: str, net, inlet: str, src: str = "<text>") -> NetMeasured:
    rows = _rows(text, src)
    if not rows:
        raise DataFileError(f"{src}: empty file (expected a header naming the input p_{inlet}_bar or "
                            f"q_{inlet}_lpm and measured columns)")
    hline, head = rows[0]
    ins, meas = _header(head, hline, src, net, inlet)
    header = [h.strip().lower() for h in head]
    col = {h: k for k, h in enumerate(header)}
    body = rows[1:]
    if not body:
        raise DataFileError(f"{src}: no data rows after the header")
    vals: dict = {h: [] for h in list(ins) + list(meas)}
    dirs, lines = [], []
    for line, fields in body:
        if len(fields) != len(header):
            raise DataFileError(f"{src}: line {line}: {len(fields)} fields, the header has {len(header)}")
        for h in vals:
            vals[h].append(_number(fields[col[h]], src, line, h))
        if "direction" in col:
            s = fields[col["direction"]].strip().lower()
            if s not in ("up", "down"):
                raise DataFileError(f"{src}: line {line}: column direction: {fields[col['direction']].strip()!r} "
                                    "is not up or down")
            dirs.append(s)
        lines.append(line)
    lines_a = np.array(lines)
    for h, (kind, target) in list(ins.items()) + list(meas.items()):
        _plausible(h, kind, target, np.array(vals[h]), lines_a, net, src)
    inputs = [Column(h, k, t, np.array(vals[h]) * UNIT[k][1]) for h, (k, t) in ins.items()]
    measured = [Column(h, k, t, np.array(vals[h]) * UNIT[k][1]) for h, (k, t) in meas.items()]
    notes = []
    if dirs:
        direction = np.array(dirs, dtype=object)
    else:
        inferred = infer_branches(inputs[0].values)
        direction = inferred if inferred is not None else np.array(["none"] * len(lines), dtype=object)
        if inferred is not None:
            n_up = int(np.count_nonzero(inferred == "up"))
            notes.append(f"no direction column: the rows rise and fall in {inputs[0].name}, so the branches were "
                         f"taken from the row order (rising = up: {n_up} rows, falling = down: {len(lines) - n_up} "
                         "rows); add a direction column to set them otherwise")
    data = NetMeasured(inputs=inputs, measured=measured, direction=direction, rows=lines_a, source=src, notes=notes,
                       has_direction=bool(dirs))
    return _order(data)


def _plausible(h: str, kind: str, target: str, v: np.ndarray, lines: np.ndarray, net, src: str) -> None:
    """The relief loop's checks where they apply to a named column: strokes within the part's stops (+- 20 %
    of its travel), pressures above vacuum and not in Pa."""
    if kind == "x":
        law = net.parts[net.part_index(target)].law
        travel = law.stroke_max - law.stroke_min
        lo, hi = (law.stroke_min - STROKE_MARGIN * travel) / MM, (law.stroke_max + STROKE_MARGIN * travel) / MM
        bad = np.flatnonzero((v < lo) | (v > hi))
        if bad.size:
            k = bad[0]
            hint = " (looks like um)" if v[k] > 100 * hi else " (looks like m)" if 0 < abs(v[k]) < 1e-2 * hi and \
                np.max(np.abs(v)) < 1e-2 * hi else ""
            raise DataFileError(f"{src}: line {lines[k]}: column {h}: {v[k]:g} mm is outside the stops of {target} "
                                f"({law.stroke_min / MM:g}..{law.stroke_max / MM:g} mm, +- 20 % of its travel){hint}")
    elif kind == "p":
        if np.max(np.abs(v)) > 1e4:
            k = int(np.argmax(np.abs(v)))
            raise DataFileError(f"{src}: line {lines[k]}: column {h}: {v[k]:g} bar looks like Pa (the column is in "
                                "bar gauge)")
        bad = np.flatnonzero(v < VACUUM)
        if bad.size:
            raise DataFileError(f"{src}: line {lines[bad[0]]}: column {h}: {v[bad[0]]:g} bar gauge is below vacuum "
                                f"({VACUUM} bar gauge)")


def _order(d: NetMeasured) -> NetMeasured:
    """Sort by branch (up, down, none) and the inlet value within a branch (stable)."""
    rank = {"up": 0, "down": 1, "none": 2}
    key0 = np.array([rank[s] for s in d.direction])
    x = d.inputs[0].values
    order = np.lexsort((x, key0))
    for c in d.inputs + d.measured:
        c.values = c.values[order]
    d.direction = d.direction[order]
    d.rows = d.rows[order]
    return d
