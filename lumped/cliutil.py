"""Helpers the lumped commands share (``valvelut.lumped.commands`` for the relief valve and
``valvelut.lumped.network.commands`` for a network): number lists, CSV rows, unconverged results,
input signals and the transient time options.

    parse_floats(text, name, positive=False) -> list[float]     comma-separated numbers, one-line errors
    rows_to_csv(rows) -> str                                     dict rows as CSV (floats to 8 digits)
    settle_problems(problems, keep, what)                        unconverged results: exit 3 or --keep-partial
    input_signal(kind, values, scale, t_start, t_ramp, auto_hi=None)  constant | step | ramp | sweep
    transient_options(args)                                      defaults and checks of the time options
    check_transient_times(args, sig, t_end, t_end_given)         contradicting / unused time options
"""
from __future__ import annotations

import csv
import io
import math
import sys
from pathlib import Path

from valvelut.errors import CaseFailedError, ValveLutError
from valvelut.io import atomic_write

from . import inputs


def atomic_write_text(path: str | Path, text: str) -> None:
    atomic_write(path, text)  # temp file + os.replace (valvelut/io.py)


def parse_floats(text: str, name: str, positive: bool = False) -> list[float]:
    """Comma-separated finite numbers >= 0 (> 0 with ``positive``); one-line error naming ``name``
    and the bad item (an empty item, as in ``1,,2``, is refused; a trailing comma is allowed)."""
    if not str(text).strip():
        raise ValveLutError(f"{name}: no values given")
    items = [t.strip() for t in str(text).split(",")]
    if items and not items[-1] and len(items) > 1:
        items.pop()
    vals = []
    for t in items:
        if not t:
            raise ValveLutError(f"{name}: empty value in {text!r}; give comma-separated numbers")
        try:
            vals.append(float(t))
        except ValueError:
            hint = " (give the number only: the option's unit is fixed)" if t[:1].isdigit() or t[:1] in "+-." else ""
            raise ValveLutError(f"{name}: {t!r} is not a number{hint}; expected comma-separated numbers, "
                                f"got {text!r}") from None
    if not vals:
        raise ValveLutError(f"{name}: no values given")
    for v in vals:
        if not math.isfinite(v) or v < 0 or (positive and v == 0):
            raise ValveLutError(f"{name}: values must be finite and {'> 0' if positive else '>= 0'}, got {v:g}")
    return vals


def rows_to_csv(rows: list[dict]) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(rows[0].keys()), lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: (f"{v:.8g}" if isinstance(v, float) else v) for k, v in r.items()})
    return buf.getvalue()


PROBLEMS = ("not_converged", "failed", "truncated")


def settle_problems(problems: list[str], keep: bool, what: str) -> None:
    """One stderr line per problem; then exit 3 (CaseFailedError, nothing written) unless the user passed
    --keep-partial (``keep``): then a warning, and the caller writes the rows with their status."""
    if not problems:
        return
    for line in problems:
        print(f"valvelut: {'warning' if keep else 'error'}: {line}", file=sys.stderr)
    if keep:
        print(f"valvelut: warning: {len(problems)} {what} not converged or failed, kept with their status and "
              "reason (--keep-partial)", file=sys.stderr)
        return
    raise CaseFailedError(f"{len(problems)} {what} not converged or failed; nothing written (--keep-partial "
                          "writes them with their status and reason)")


def input_signal(kind: str, values: list[float], scale: float, t_start: float, t_ramp: float, auto_hi=None):
    v = [a * scale for a in values]
    need = {"constant": 1, "step": 2, "ramp": 2, "sweep": 3}[kind]
    if kind == "sweep" and len(v) == 1 and auto_hi is not None:
        v = [v[0], auto_hi, 0.0]
    if len(v) != need:
        raise ValveLutError(f"--input {kind} needs {need} value(s) in --q-lpm/--p-bar, got {len(v)}")
    if kind == "constant":
        return inputs.Constant(v[0])
    if kind == "step":
        return inputs.Step(t_start, v[0], v[1])
    if kind == "ramp":
        return inputs.Ramp(t_start, t_start + t_ramp, v[0], v[1])
    return inputs.updown(v[0], v[1], v[2], t_ramp, t_start=t_start)


PLOT_SUFFIXES = (".png", ".pdf", ".svg")  # what matplotlib writes from the name
T_START, T_RAMP = 0.01, 0.02  # defaults of --t-start, --t-ramp [s]


def check_transient_times(args, sig, t_end: float, t_end_given: bool) -> None:
    """Refuse time options that contradict each other (one line naming both values); warn about ones that
    are not used or that cut the signal short."""
    end = f"--t-end {t_end:g} s" + ("" if t_end_given else " (the default)")
    uses_start = args.input != "constant"
    if uses_start and args.t_start >= t_end:
        raise ValveLutError(f"--t-start {args.t_start:g} s is not before {end}: the {args.input} would never start")
    if args.dt_out is not None and args.dt_out > t_end:
        raise ValveLutError(f"--dt-out {args.dt_out:g} s is longer than the run ({end})")
    unused = [o for o, v, used in (("--t-start", args.t_start_given, uses_start),
                                   ("--t-ramp", args.t_ramp_given, args.input in ("ramp", "sweep"))) if v and not used]
    if unused:
        print(f"valvelut: warning: {', '.join(unused)} not used by --input {args.input}", file=sys.stderr)
    last = float(sig.times[-1]) if args.input in ("ramp", "sweep") else None
    if last is not None and last > t_end * (1 + 1e-12):
        print(f"valvelut: warning: the {args.input} ends at {last:g} s, after {end}: the run stops before it ends",
              file=sys.stderr)


def transient_options(args) -> None:
    """Fill the defaults of --t-start / --t-ramp (remembering whether they were given) and refuse a bad time,
    tolerance or event option (one line)."""
    args.t_start_given, args.t_ramp_given = args.t_start is not None, args.t_ramp is not None
    args.t_start = T_START if args.t_start is None else args.t_start
    args.t_ramp = T_RAMP if args.t_ramp is None else args.t_ramp
    for name, val in (("--t-ramp", args.t_ramp), ("--rtol", args.rtol), ("--dt-out", args.dt_out),
                      ("--t-end", args.t_end)):
        if val is not None and not (math.isfinite(val) and val > 0):
            raise ValveLutError(f"{name} must be > 0, got {val:g}")
    if not (math.isfinite(args.t_start) and args.t_start >= 0):
        raise ValveLutError(f"--t-start must be >= 0, got {args.t_start:g}")
    if args.rtol >= 1:
        raise ValveLutError(f"--rtol must be < 1 (a relative tolerance), got {args.rtol:g}")
    if args.max_events < 1:
        raise ValveLutError(f"--max-events must be >= 1, got {args.max_events}")
