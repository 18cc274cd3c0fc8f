"""Subcommands of the lumped model: ``simulate``, ``transient``, ``stability``.

``register(subparsers)`` adds them to the ``valvelut`` parser (valvelut/cli.py).  Handlers
raise :class:`valvelut.errors.ValveLutError` for user errors (one line, exit 2) and write
output files atomically (temporary file + os.replace).

``valvelut simulate [--valve FILE] [--lut FILE] --q-lpm 10,20,30 [--direction up|down]
[--method direct|pseudo-dynamic] [--set KEY=VALUE ...] [--out FILE] [--model lut|analytic]``
prints/writes CSV with columns ``q_lpm,p_bar,x_mm,x_true_mm,dp_bar,p_out_bar,direction,method,
status`` (x_mm is the sensor reading x + sensor.stroke_offset, x_true_mm the true stroke).
Without --valve/--lut: cases/reference_prv.toml and luts/reference_prv.h5.  ``--model analytic``
uses the seed paper's formulas (``forces.*`` keys) instead of a LUT.
"""
from __future__ import annotations

import csv
import io
import math
import os
from pathlib import Path

from valvelut import config
from valvelut.errors import ValveLutError

LPM = 1.0 / 60000.0


def atomic_write_text(path: str | Path, text: str) -> None:
    path = Path(path)
    if path.parent and not path.parent.exists():
        path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    try:
        tmp.write_text(text)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def parse_floats(text: str, name: str) -> list[float]:
    try:
        vals = [float(t) for t in str(text).split(",") if t.strip()]
    except ValueError:
        raise ValveLutError(f"{name}: expected comma-separated numbers, got {text!r}") from None
    if not vals:
        raise ValveLutError(f"{name}: no values given")
    for v in vals:
        if not math.isfinite(v) or v < 0:
            raise ValveLutError(f"{name}: values must be finite and >= 0, got {v:g}")
    return vals


def load_model(args, cfg: dict):
    """Force model for the command: LUT (default reference LUT) or the analytic seed model."""
    from .forces import AnalyticForceModel, LutForceModel

    if getattr(args, "model", "lut") == "analytic":
        return AnalyticForceModel(cfg)
    path = Path(args.lut) if args.lut else config.REFERENCE_LUT
    if not path.is_file():
        raise ValveLutError(f"{path}: LUT file not found (use --lut FILE or --model analytic)")
    try:
        from pipeline import lut as lutmod
    except ModuleNotFoundError:
        raise ValveLutError("pipeline.lut is not available in this checkout (use --model analytic)") from None
    lut = lutmod.read(path)
    model = LutForceModel(lut, clamp=bool(getattr(args, "clamp", False)))
    _check_geometry(cfg, lut.valve, path)
    return model


def _check_geometry(cfg: dict, valve: dict, path) -> None:
    for key, val in cfg["geometry"].items():
        ref = valve.get("geometry", {}).get(key)
        if isinstance(val, float) and isinstance(ref, (int, float)) and abs(val - ref) > 1e-9 * max(abs(ref), 1e-12):
            raise ValveLutError(f"{path}: LUT computed for geometry.{key}={ref:g}, the valve has {val:g}")


def _add_common(p, lut=True):
    p.add_argument("--valve", help="valve definition TOML (default: cases/reference_prv.toml)")
    if lut:
        p.add_argument("--lut", help="LUT HDF5 (default: luts/reference_prv.h5)")
        p.add_argument("--model", choices=("lut", "analytic"), default="lut",
                       help="force model: CFD table (default) or the seed paper's formulas")
        p.add_argument("--clamp", action="store_true", help="clamp queries outside the LUT (counted, reported)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a parameter (SI)")


def _rows_to_csv(rows: list[dict]) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(rows[0].keys()), lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: (f"{v:.8g}" if isinstance(v, float) else v) for k, v in r.items()})
    return buf.getvalue()


def _report_clamps(model) -> None:
    import sys

    n = getattr(model, "clamped", 0)
    if n:
        print(f"valvelut: warning: {n} LUT queries clamped to the table edge", file=sys.stderr)


def cmd_simulate(args) -> int:
    from . import steady

    cfg = config.load(args.valve, args.set)
    q = parse_floats(args.q_lpm, "--q-lpm")
    model = load_model(args, cfg)
    ch = steady.characteristic(cfg, model, [v * LPM for v in q], direction=args.direction, method=args.method)
    text = _rows_to_csv(ch.rows())
    _report_clamps(model)
    if args.out:
        atomic_write_text(args.out, text)
    else:
        print(text, end="")
    return 0


def register(subparsers) -> None:
    p = subparsers.add_parser("simulate", help="steady characteristic of the lumped model (CSV)")
    _add_common(p)
    p.add_argument("--q-lpm", required=True, help="inlet flows [l/min], comma-separated")
    p.add_argument("--direction", choices=("up", "down"), default="up",
                   help="branch: approached from lower (up) or higher (down) flow; matters with friction")
    p.add_argument("--method", choices=("direct", "pseudo-dynamic"), default="direct")
    p.add_argument("--out", help="CSV file (default: stdout)")
    p.set_defaults(func=cmd_simulate)
