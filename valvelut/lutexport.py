"""Summaries and exports of a LUT (``valvelut inspect``, ``valvelut export``): text, dict, CSV, MAT.

The table itself is read by :func:`valvelut.lutfile.read`; scipy is imported inside :func:`export`.
"""
from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from valvelut.errors import ConfigError
from valvelut.lutfile import (
    FLAG_META,
    RESULT_TABLES,
    STATUS_CODES,
    STATUS_NAMES,
    TURBULENCE_NAMES,
    Lut,
    atomic_file,
    format_points,
    range_of,
    uncertainty_budget,
)


def summary_dict(lut: Lut) -> dict:
    """Everything :func:`summary` prints, as plain JSON-able data (``inspect --json``)."""
    tables = {}
    for name, a in list(lut.tables.items()) + list(lut.per_stroke.items()):
        if name in FLAG_META:
            continue
        values = a.astype(float)
        if a.dtype.kind in "iu":
            values = np.where(a < 0, np.nan, values)
        if a.ndim == 2 and name in RESULT_TABLES:
            values = np.where(lut.converged | lut.filled_mask, values, np.nan)
        lo, hi = range_of(values)
        tables[name] = {"min": lo, "max": hi, "units": lut.units.get(name, ""),
                        "long_name": lut.long_names.get(name, name)}
    status = lut.tables.get("status")
    counts = {}
    if status is not None:
        counts = {STATUS_NAMES.get(int(c), str(c)): int((status == c).sum()) for c in np.unique(status)}
    unc = {}
    for name in ("uncertainty_cd", "uncertainty_force"):
        if name in lut.tables:
            lo, hi = range_of(np.where(lut.converged, lut.tables[name], np.nan))
            vals = lut.tables[name][lut.converged & np.isfinite(lut.tables[name])]
            unc[name] = {"min": lo, "max": hi, "median": float(np.median(vals)) if vals.size else None}
    budget: dict[str, dict] = {}
    for q in ("cd", "force"):
        if f"uncertainty_{q}" in lut.tables and lut.converged.any():
            budget[q] = {term: {"median": float(np.median(v[lut.converged])), "max": float(np.max(v[lut.converged]))}
                         for term, v in uncertainty_budget(lut, q).items()}
    attrs = lut.attrs
    return {
        "path": str(lut.path),
        "axes": {n: {"n": int(v.size), "min": float(v[0]), "max": float(v[-1]), "units": lut.units[n],
                     "values": v.tolist()} for n, v in lut.axes.items()},
        "tables": tables,
        "points": int(lut.converged.size),
        "converged": int(lut.converged.sum()),
        "status_counts": counts,
        "failed_points": [{"stroke": x, "pressure_drop": dp} for x, dp in lut.holes],
        "filled_points": [{"stroke": x, "pressure_drop": dp} for x, dp in lut.filled],
        "fill": lut.fill,
        "uncertainty": unc,
        "uncertainty_budget": budget,
        "provenance": {k: attrs.get(k, "unknown") for k in
                       ("valve_name", "title", "source", "openfoam_version", "valvelut_version", "git_commit",
                        "git_dirty", "cfd_hash", "date_created", "history")},
    }


def _g(v: float | None, scale: float = 1.0) -> str:
    return "-" if v is None else f"{v * scale:.5g}"


def summary(lut: Lut) -> str:
    """Human-readable summary of a LUT (for ``valvelut inspect``)."""
    d = summary_dict(lut)
    lines = [f"LUT {d['path']}"]
    p = d["provenance"]
    name = p["valve_name"] if p["valve_name"] != "unknown" else lut.valve.get("valve", {}).get("name", "?")
    lines.append(f"  valve        {name}   (cfd_hash {p['cfd_hash']})")
    lines.append(f"  source       {p['source']}")
    lines.append(f"  OpenFOAM     {p['openfoam_version']}")
    lines.append(f"  git commit   {p['git_commit']}" + ("  (dirty)" if p["git_dirty"] == "true" else ""))
    lines.append(f"  created      {p['date_created']}")
    lines.append("axes")
    for n, ax in d["axes"].items():
        lines.append(f"  {n:<22} {ax['n']:>3} values  {_g(ax['min'])} .. {_g(ax['max'])} [{ax['units']}]")
    lines.append("tables (converged points)")
    for n, t in d["tables"].items():
        lines.append(f"  {n:<22} {_g(t['min']):>12} .. {_g(t['max']):<12} [{t['units']}]")
    counts = ", ".join(f"{k} {v}" for k, v in d["status_counts"].items())
    lines.append(f"points                 {d['converged']}/{d['points']} converged ({counts})")
    if d["failed_points"]:
        lines.append(f"  failed/missing: {format_points([(q['stroke'], q['pressure_drop']) for q in d['failed_points']], 50)}")
    if d["filled_points"]:
        lines.append(f"  filled ({d['fill']}): {len(d['filled_points'])} point(s)")
    for n, u in d["uncertainty"].items():
        lines.append(f"{n:<22} {_g(u['min'], 100)} .. {_g(u['max'], 100)} % (median {_g(u['median'], 100)} %)")
    if d["uncertainty_budget"]:
        lines.append("uncertainty budget     median / max % over the points, terms added in quadrature")
        for q, terms in d["uncertainty_budget"].items():
            lines.append(f"  {q:<20} " + "; ".join(f"{t} {100 * v['median']:.2f} / {100 * v['max']:.2f}"
                                                   for t, v in terms.items() if v["max"] > 0))
    return "\n".join(lines)


# --------------------------------------------------------------------------- export

_SUFFIX = {"1": "", "m": "m", "Pa": "Pa", "N": "N", "m3 s-1": "m3_per_s", "degree": "deg", "s": "s",
           "m2": "m2"}


def _column(name: str, unit: str) -> str:
    suffix = _SUFFIX.get(unit, unit.replace(" ", "_").replace("/", "_per_"))
    return f"{name}_{suffix}" if suffix else name


def _export_tables(lut: Lut) -> list[str]:
    return list(lut.tables)


def _write_csv(lut: Lut, tmp: Path) -> None:
    tmp.write_text(_csv_text(lut), encoding="utf-8")


def export(lut: Lut, fmt: str, out: str | Path) -> Path:
    """Export a LUT as "csv" (long form, one row per grid point) or "mat" (Simulink n-D Lookup Table)."""
    out = Path(out)
    if fmt == "csv":
        return atomic_file(out, lambda tmp: _write_csv(lut, tmp))
    if fmt == "mat":
        return atomic_file(out, lambda tmp: _write_mat(lut, tmp))
    raise ConfigError(f"export format {fmt!r}: expected mat or csv")


def _csv_text(lut: Lut) -> str:
    names = _export_tables(lut)
    header = [_column("stroke", lut.units["stroke"]), _column("pressure_drop", lut.units["pressure_drop"])]
    header += [_column(n, lut.units.get(n, "1")) for n in lut.per_stroke]
    header += [_column(n, lut.units.get(n, "1")) for n in names]
    header.append("filled")
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    for i, x in enumerate(lut.stroke):
        for j, dp in enumerate(lut.pressure_drop):
            row: list[Any] = [repr(float(x)), repr(float(dp))]
            row += [repr(float(lut.per_stroke[n][i])) for n in lut.per_stroke]
            for n in names:
                v = lut.tables[n][i, j]
                if n == "status":
                    row.append(STATUS_NAMES.get(int(v), str(int(v))))
                elif n == "turbulence":
                    row.append(TURBULENCE_NAMES.get(int(v), ""))
                elif np.issubdtype(np.asarray(v).dtype, np.integer):
                    row.append("" if (v < 0 and n != "converged") else str(int(v)))
                else:
                    row.append("" if not math.isfinite(v) else repr(float(v)))
            row.append(int(lut.filled_mask[i, j]) if lut.filled_mask is not None else 0)
            w.writerow(row)
    return buf.getvalue()


def _write_mat(lut: Lut, tmp: Path) -> None:
    from scipy.io import savemat

    data: dict[str, Any] = {
        "bp_stroke": np.asarray(lut.stroke, dtype=float),
        "bp_pressure_drop": np.asarray(lut.pressure_drop, dtype=float),
    }
    units = {"bp_stroke": lut.units["stroke"], "bp_pressure_drop": lut.units["pressure_drop"]}
    long_names = {"bp_stroke": lut.long_names.get("stroke", "stroke"),
                  "bp_pressure_drop": lut.long_names.get("pressure_drop", "pressure drop")}
    for n, a in list(lut.tables.items()) + list(lut.per_stroke.items()):
        arr = np.asarray(a, dtype=float)
        if np.asarray(a).dtype.kind in "iu" and n not in ("converged", "status"):
            arr = np.where(np.asarray(a) < 0, np.nan, arr)
        data[n] = arr
        units[n] = lut.units.get(n, "1")
        long_names[n] = lut.long_names.get(n, n)
    data["filled"] = np.asarray(lut.filled_mask, dtype=float)
    units["filled"] = "1"
    long_names["filled"] = f"point filled on reading ({lut.fill or 'none'})"
    data["units"] = units
    data["long_names"] = long_names
    data["status_codes"] = {k: float(v) for k, v in STATUS_CODES.items()}
    prov = summary_dict(lut)["provenance"]
    prov["valve"] = json.dumps(lut.attrs.get("valve", {}), sort_keys=True)
    data["provenance"] = {k: str(v) for k, v in prov.items()}
    with open(tmp, "wb") as fh:
        savemat(fh, data, do_compression=True, oned_as="column")
