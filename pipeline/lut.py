"""LUT files: writing, reading, checking, summarising and exporting CFD look-up tables.

A LUT is an HDF5 file laid out as netCDF-4 / CF-1.8 (``xarray.open_dataset(path,
engine="h5netcdf")`` opens it): two dimension scales ``stroke`` [m] and
``pressure_drop`` [Pa], every table a dataset on (stroke, pressure_drop) with
``units``, ``long_name`` and ``coordinates``, a few 1-D tables over stroke, and
file attributes for provenance (``Conventions``, ``title``, ``source``,
``history``, ``valve`` and ``sweep`` as JSON, ``git_commit``, ``cfd_hash``...).

Only h5py and numpy are imported at module top (no VTK): the lumped model reads
LUTs without the CFD stack.  scipy is imported inside :func:`export`.

Public API::

    write(path, points, cfg, extra_attrs=None)   # atomic (temp file + os.replace)
    lut = read(path, fill=None)                  # -> Lut; checks units, holes, NaN
    summary(lut) -> str;  summary_dict(lut) -> dict
    export(lut, "csv" | "mat", out)              # atomic too
"""
from __future__ import annotations

import csv
import datetime as _dt
import io
import json
import math
import os
import subprocess
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable

import h5py
import numpy as np

from valvelut import paths
from valvelut.errors import ValveLutError
from valvelut.io import json_default as _json_default

LUT_FORMAT_VERSION = 1
AXES = ("stroke", "pressure_drop")
AXIS_META = {
    "stroke": {"units": "m", "long_name": "poppet stroke (lift from the seat)", "axis": "X"},
    "pressure_drop": {"units": "Pa", "long_name": "nominal pressure drop inlet - outlet (static)", "axis": "Y"},
}

# Status and turbulence codes (flag variables).
STATUS_CODES = {"converged": 0, "averaged": 1, "failed": 2, "missing": 3}
STATUS_NAMES = {v: k for k, v in STATUS_CODES.items()}
TURBULENCE_CODES = {"laminar": 0, "kOmegaSST": 1, "kEpsilon": 2, "realizableKE": 3, "kOmega": 4,
                    "SpalartAllmaras": 5}
TURBULENCE_NAMES = {v: k for k, v in TURBULENCE_CODES.items()}
INT_FILL = {"int8": -1, "int32": -1}


@dataclass(frozen=True)
class TableSpec:
    units: str
    long_name: str
    kind: str = "result"  # result (required finite at converged points, masked at failed ones) | diag | flag
    dtype: str = "float64"
    standard_name: str | None = None


# Tables on (stroke, pressure_drop). Key = point-dict key (see docs/architecture.md).
TABLES: dict[str, TableSpec] = {
    "cd": TableSpec("1", "discharge coefficient Q / (pi d x sqrt(2 dp / rho)), referred to A(x) = pi d x"),
    "force_axial": TableSpec("N", "axial (+z, opening) fluid force on the poppet, 360 deg, gauge w.r.t. outlet"),
    "force_pressure": TableSpec("N", "pressure part of the axial fluid force on the poppet"),
    "force_viscous": TableSpec("N", "viscous part of the axial fluid force on the poppet"),
    "flow_force": TableSpec("N", "flow force dp * A_seat - force_axial"),
    "flow_rate": TableSpec("m3 s-1", "volume flow rate through the seat, 360 deg (inlet)"),
    "jet_angle": TableSpec("degree", "flux-weighted jet angle to the axis at the gap exit"),
    "p_min": TableSpec("Pa", "minimum gauge pressure in the domain"),
    "pressure_drop_actual": TableSpec("Pa", "area-averaged inlet minus outlet static pressure of the solution"),
    "re_gap": TableSpec("1", "gap Reynolds number 2 Q / (pi d nu)"),
    "flow_imbalance": TableSpec("1", "relative flow imbalance (inlet - outlet) / inlet"),
    "converged": TableSpec("1", "point converged (status converged or averaged)", "flag", "int8", "status_flag"),
    "status": TableSpec("1", "CFD point status", "flag", "int8", "status_flag"),
    "turbulence": TableSpec("1", "turbulence model of the CFD point", "flag", "int8"),
    "iterations": TableSpec("1", "solver iterations", "diag", "int32"),
    "wall_time": TableSpec("s", "solver wall-clock time", "diag"),
    "cells": TableSpec("1", "mesh cells (wedge)", "diag", "int32"),
    "residual_p": TableSpec("1", "final initial residual of p", "diag"),
    "residual_U": TableSpec("1", "final initial residual of U", "diag"),
    "spread_flow": TableSpec("1", "relative max-min spread of the flow rate over the final window", "diag"),
    "spread_force": TableSpec("1", "relative max-min spread of the axial force over the final window", "diag"),
    "spread_cd": TableSpec("1", "relative max-min spread of cd over the final window", "diag"),
    "uncertainty_cd": TableSpec("1", "relative standard uncertainty of cd (iterative spread; + mesh GCI)", "diag"),
    "uncertainty_force": TableSpec("1", "relative standard uncertainty of the axial force", "diag"),
    # mesh study (valvelut.pipeline.study, docs/cfd_fidelity.md): GCI of the table's mesh, iterative standard error
    "gci_cd": TableSpec("1", "grid convergence index (Roache, Fs 1.25) of cd on the table's mesh, relative", "diag"),
    "gci_force": TableSpec("1", "grid convergence index of the axial force on the table's mesh, relative", "diag"),
    "sem_cd": TableSpec("1", "relative standard error of the iteration mean of cd (autocorrelation-corrected)", "diag"),
    "sem_force": TableSpec("1", "relative standard error of the iteration mean of the axial force", "diag"),
    # start path (valvelut.pipeline.study.path_study): the table's value against the same point solved from rest
    "path_cd": TableSpec("1", "start-path difference of cd, |table / from rest - 1| (NaN: not studied)", "diag"),
    "path_force": TableSpec("1", "start-path difference of the axial force, |table / from rest - 1| (NaN: not studied)", "diag"),
    # finer mesh (valvelut.pipeline.study.attach_fine_mesh): the table mesh against a study's finest mesh
    "mesh_dev_cd": TableSpec("1", "|cd on the table's mesh / cd on the finest studied mesh - 1|, a floor of the mesh "
                                  "uncertainty (NaN: outside the studied strokes)", "diag"),
    "mesh_dev_force": TableSpec("1", "|axial force on the table's mesh / on the finest studied mesh - 1| (NaN: outside "
                                     "the studied strokes)", "diag"),
    # model form (valvelut.pipeline.study.attach_model): the steady model against transient laminar time means
    "model_cd": TableSpec("1", "model-form difference of cd, |steady model / transient laminar time mean - 1|, "
                               "interpolated in log Re (NaN: not studied)", "diag"),
    "model_force": TableSpec("1", "model-form difference of the axial force (NaN: not studied)", "diag"),
    # cavitation flag: minimum absolute pressure against fluid.vapour_pressure
    "p_min_abs": TableSpec("Pa", "minimum absolute pressure in the domain (p_min + fluid.atmospheric_pressure)", "diag"),
    "cavitation": TableSpec("1", "minimum absolute pressure below the vapour pressure (single-phase result "
                                 "not physical there)", "flag", "int8"),
}
RESULT_TABLES = tuple(k for k, s in TABLES.items() if s.kind == "result")
REQUIRED_TABLES = ("cd", "force_axial", "force_pressure", "force_viscous", "flow_force", "flow_rate",
                   "jet_angle", "converged")
FLAG_META = {
    "status": (list(STATUS_CODES.values()), " ".join(STATUS_CODES)),
    "converged": ([0, 1], "failed_or_missing converged"),
    "turbulence": (list(TURBULENCE_CODES.values()), " ".join(TURBULENCE_CODES)),
    "cavitation": ([0, 1], "no_cavitation p_min_abs_below_vapour_pressure"),
}

# 1-D tables over stroke (computed from the geometry of the valve).
STROKE_TABLES: dict[str, TableSpec] = {
    "reference_area": TableSpec("m2", "orifice reference area A(x) = pi d x (cd refers to it)"),
    "gap": TableSpec("m", "gap normal to the cone h = x sin(beta)"),
    "gap_area": TableSpec("m2", "true gap (frustum) area pi h (2 R_s - h cos(beta))"),
}

EXPECTED_UNITS = {**{k: v["units"] for k, v in AXIS_META.items()},
                  **{k: s.units for k, s in TABLES.items()},
                  **{k: s.units for k, s in STROKE_TABLES.items()}}
_UNIT_ALIASES = {"-": "1", "": "1", "m3/s": "m3 s-1", "m^3/s": "m3 s-1", "deg": "degree", "degrees": "degree",
                 "m^2": "m2"}

# File attributes that summary() shows as provenance.
COMPRESS_MIN_SIZE = 512  # gzip only tables with at least this many values (tiny ones grow when chunked)


def _norm_unit(u: str) -> str:
    u = " ".join(str(u).split())
    return _UNIT_ALIASES.get(u, u)


# --------------------------------------------------------------------------- writing

def _point_label(p: dict) -> str:
    try:
        return f"(stroke={float(p.get('stroke')):.6g} m, pressure_drop={float(p.get('pressure_drop')):.6g} Pa)"
    except (TypeError, ValueError):
        return f"(stroke={p.get('stroke')!r}, pressure_drop={p.get('pressure_drop')!r})"


def _index(axis: np.ndarray, value: Any, name: str, label: str) -> int:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValveLutError(f"point {label}: {name} is not a number: {value!r}") from None
    if not math.isfinite(v):
        raise ValveLutError(f"point {label}: {name} must be finite, got {value!r}")
    tol = 1e-9 * max(abs(axis).max(), 1e-300)
    hits = np.flatnonzero(np.abs(axis - v) <= tol)
    if len(hits) != 1:
        raise ValveLutError(f"point {label}: {name} {v:.6g} is not on the sweep "
                            f"({', '.join(f'{a:.6g}' for a in axis)})")
    return int(hits[0])


def _status_of(p: dict, label: str) -> str:
    status = p.get("status")
    conv = p.get("converged")
    if status is None:
        if conv is None:
            raise ValveLutError(f"point {label}: has neither status nor converged")
        return "converged" if bool(conv) else "failed"
    if status not in ("converged", "averaged", "failed"):
        raise ValveLutError(f"point {label}: status {status!r} is not one of converged, averaged, failed")
    if conv is not None and bool(conv) != (status != "failed"):
        raise ValveLutError(f"point {label}: converged={conv!r} contradicts status {status!r}")
    return status


def _float(p: dict, key: str, label: str, required: bool) -> float:
    if key not in p or p[key] is None:
        if required:
            raise ValveLutError(f"point {label}: missing {key}")
        return math.nan
    v = p[key]
    if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, float, np.integer, np.floating)):
        raise ValveLutError(f"point {label}: {key} is not a number: {v!r}")
    v = float(v)
    if required and not math.isfinite(v):
        raise ValveLutError(f"point {label}: {key} must be finite at a converged point, got {v!r}")
    return v


def _int(p: dict, key: str, label: str) -> int:
    v = p.get(key)
    if v is None:
        return -1
    if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, float, np.integer, np.floating)):
        raise ValveLutError(f"point {label}: {key} is not a number: {v!r}")
    if isinstance(v, (float, np.floating)) and not math.isfinite(v):
        return -1
    if float(v) != int(v) or v < 0:
        raise ValveLutError(f"point {label}: {key} must be a whole number >= 0, got {v!r}")
    return int(v)


def _turbulence(p: dict, label: str) -> int:
    t = p.get("turbulence")
    if t is None:
        return -1
    if t not in TURBULENCE_CODES:
        raise ValveLutError(f"point {label}: turbulence {t!r} is not one of {', '.join(TURBULENCE_CODES)}")
    return TURBULENCE_CODES[t]


def grid_points(points: list[dict], cfg: dict) -> dict[str, np.ndarray]:
    """Place point dicts on the sweep grid; returns name -> (n_stroke, n_dp) arrays (also axes)."""
    strokes = np.asarray(cfg["sweep"]["strokes"], dtype=float)
    dps = np.asarray(cfg["sweep"]["pressure_drops"], dtype=float)
    shape = (len(strokes), len(dps))
    grids: dict[str, np.ndarray] = {}
    for name, spec in TABLES.items():
        if spec.dtype == "float64":
            grids[name] = np.full(shape, np.nan)
        else:
            grids[name] = np.full(shape, INT_FILL[spec.dtype], dtype=spec.dtype)
    grids["status"][:] = STATUS_CODES["missing"]
    grids["converged"][:] = 0
    seen: dict[tuple[int, int], str] = {}
    for k, p in enumerate(points):
        if not isinstance(p, dict):
            raise ValveLutError(f"point #{k}: expected a point dict, got {type(p).__name__}")
        label = _point_label(p)
        i = _index(strokes, p.get("stroke"), "stroke", label)
        j = _index(dps, p.get("pressure_drop"), "pressure_drop", label)
        if (i, j) in seen:
            raise ValveLutError(f"point {label}: duplicate point on the sweep grid (also point #{seen[(i, j)]})")
        seen[(i, j)] = str(k)
        status = _status_of(p, label)
        ok = status != "failed"
        grids["status"][i, j] = STATUS_CODES[status]
        grids["converged"][i, j] = int(ok)
        grids["turbulence"][i, j] = _turbulence(p, label)
        _cavitation(p, cfg, grids, i, j, label)
        for name, spec in TABLES.items():
            if name in ("status", "converged", "turbulence", "p_min_abs", "cavitation"):
                continue
            if spec.kind == "result":
                # failed points are masked: their values are never trusted
                grids[name][i, j] = _float(p, name, label, required=ok) if ok else math.nan
                if not ok:
                    _float(p, name, label, required=False)  # still refuse non-numbers
            elif spec.dtype == "int32":
                grids[name][i, j] = _int(p, name, label)
            else:
                grids[name][i, j] = _float(p, name, label, required=False)
    return grids


def _cavitation(p: dict, cfg: dict, grids: dict, i: int, j: int, label: str) -> None:
    """p_min_abs = p_min (gauge) + fluid.atmospheric_pressure (or the point's own p_min_abs) and the
    cavitation flag p_min_abs < fluid.vapour_pressure (-1 where p_min is unknown)."""
    pa = _float(p, "p_min_abs", label, required=False)
    if not math.isfinite(pa):
        pm = _float(p, "p_min", label, required=False)
        pa = pm + cfg["fluid"].get("atmospheric_pressure", 101325.0) if math.isfinite(pm) else math.nan
    grids["p_min_abs"][i, j] = pa
    grids["cavitation"][i, j] = int(pa < cfg["fluid"]["vapour_pressure"]) if math.isfinite(pa) else -1


def stroke_tables(cfg: dict) -> dict[str, np.ndarray]:
    x = np.asarray(cfg["sweep"]["strokes"], dtype=float)
    g = cfg["geometry"]
    d = g["seat_diameter"]
    beta = math.radians(g["cone_half_angle_deg"])
    h = x * math.sin(beta)
    return {"reference_area": math.pi * d * x, "gap": h,
            "gap_area": math.pi * h * (2 * (d / 2) - h * math.cos(beta))}


def git_commit(repo: str | Path | None = None) -> tuple[str, str]:
    """(commit, dirty) of the valvelut repository, ("unknown", "unknown") without git."""
    repo = Path(repo) if repo else paths.checkout_root()
    if repo is None:  # an installed wheel: no repository to ask
        return "unknown", "unknown"
    try:
        out = subprocess.run(["git", "-C", str(repo), "rev-parse", "HEAD"], capture_output=True, text=True,
                             timeout=10)
        if out.returncode != 0 or not out.stdout.strip():
            return "unknown", "unknown"
        st = subprocess.run(["git", "-C", str(repo), "status", "--porcelain", "--untracked-files=no"],
                            capture_output=True, text=True, timeout=10)
        dirty = "unknown" if st.returncode != 0 else ("true" if st.stdout.strip() else "false")
        return out.stdout.strip(), dirty
    except (OSError, subprocess.SubprocessError):
        return "unknown", "unknown"


def _openfoam_version() -> str:
    try:
        from valvelut.pipeline import foam  # lazy: only for provenance
        return foam.version()
    except Exception:  # noqa: BLE001 - provenance must never break writing
        return "OpenFOAM (version unknown)"


def file_attrs(cfg: dict, extra_attrs: dict | None = None) -> dict[str, str]:
    """The file attributes written by :func:`write` (strings; dicts/lists as JSON)."""
    import valvelut
    from valvelut.config import cfd_hash

    extra = dict(extra_attrs or {})
    now = _dt.datetime.now(_dt.timezone.utc).replace(microsecond=0).isoformat().replace("+00:00", "Z")
    foam_version = str(extra.pop("openfoam_version", None) or _openfoam_version())
    command = str(extra.pop("command", None) or " ".join([Path(sys.argv[0]).name] + sys.argv[1:]) or "python")
    commit, dirty = git_commit()
    name = cfg.get("valve", {}).get("name", "valve")
    attrs = {
        "Conventions": "CF-1.8",
        "title": f"valvelut CFD look-up tables for valve {name}",
        "institution": "valvelut project",
        "source": f"valvelut {valvelut.__version__}; {foam_version}; simpleFoam on an axisymmetric wedge",
        "history": f"{now} {command}",
        "references": "Dalla Vedova, Maggiore & Riva: pressure relief valve CFD + Simulink (seed paper)",
        "comment": "cd refers to A(x) = pi d x; forces are 360 deg, +z opening, gauge w.r.t. the outlet; "
                   "failed points are masked (converged = 0, values = _FillValue)",
        "valvelut_version": valvelut.__version__,
        "openfoam_version": foam_version,
        "lut_format_version": str(LUT_FORMAT_VERSION),
        "valve_name": str(name),
        "valve": json.dumps(cfg, sort_keys=True, default=_json_default),
        "sweep": json.dumps(cfg["sweep"], sort_keys=True, default=_json_default),
        "git_commit": commit,
        "git_dirty": dirty,
        "cfd_hash": cfd_hash(cfg),
        "date_created": now,
    }
    for k, v in extra.items():
        attrs[str(k)] = v if isinstance(v, str) else json.dumps(v, sort_keys=True, default=_json_default)
    return attrs


def _atomic(out: str | Path, writer: Callable[[Path], None]) -> Path:
    """Run ``writer(tmp)`` on a temp file beside ``out``, then os.replace; remove the temp file on error."""
    out = Path(out)
    folder = out.parent if str(out.parent) else Path(".")
    if not folder.is_dir():
        raise ValveLutError(f"{out}: folder {folder} does not exist")
    fd, tmp_name = tempfile.mkstemp(prefix=f".{out.name}.", suffix=".tmp", dir=folder)
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        writer(tmp)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, out)
    except BaseException:
        try:
            tmp.unlink()
        except FileNotFoundError:
            pass
        raise
    return out


def _dataset(f: h5py.File, name: str, data: np.ndarray, spec: TableSpec, dims: list, coords: str) -> None:
    kw: dict[str, Any] = {}
    if data.size >= COMPRESS_MIN_SIZE:
        kw.update(compression="gzip", compression_opts=4, shuffle=True, chunks=True)
    if spec.dtype == "float64":
        fill = np.float64(np.nan)
    else:
        fill = np.dtype(spec.dtype).type(INT_FILL[spec.dtype])
    needs_fill = name not in ("converged", "status")
    if needs_fill:
        kw["fillvalue"] = fill
    ds = f.create_dataset(name, data=np.asarray(data, dtype=spec.dtype), **kw)
    if needs_fill:
        ds.attrs["_FillValue"] = fill
    ds.attrs["units"] = spec.units
    ds.attrs["long_name"] = spec.long_name
    if spec.standard_name:
        ds.attrs["standard_name"] = spec.standard_name
    if name in FLAG_META:
        values, meanings = FLAG_META[name]
        ds.attrs["flag_values"] = np.asarray(values, dtype=spec.dtype)
        ds.attrs["flag_meanings"] = meanings
    ds.attrs["coordinates"] = coords
    for k, scale in enumerate(dims):
        ds.dims[k].attach_scale(scale)


def write(path: str | Path, points: list[dict], cfg: dict, extra_attrs: dict | None = None) -> Path:
    """Write a LUT from point dicts of the sweep in ``cfg`` (atomically). Returns the path.

    Missing and failed points are masked (converged = 0, values NaN = _FillValue); a point
    off the sweep grid, a duplicate, or a bad value is a ValveLutError naming the point, and
    then no file is left under ``path`` (an existing file there is kept unchanged).
    """
    path = Path(path)
    attrs = file_attrs(cfg, extra_attrs)
    strokes = np.asarray(cfg["sweep"]["strokes"], dtype=float)
    dps = np.asarray(cfg["sweep"]["pressure_drops"], dtype=float)
    if np.any(np.diff(strokes) <= 0) or np.any(np.diff(dps) <= 0):
        raise ValveLutError(f"{path}: sweep axes must be strictly increasing")

    def writer(tmp: Path) -> None:
        with h5py.File(tmp, "w", track_order=True) as f:
            for k, v in attrs.items():
                f.attrs[k] = v
            scales = {}
            for name, values in (("stroke", strokes), ("pressure_drop", dps)):
                ds = f.create_dataset(name, data=values)
                for k, v in AXIS_META[name].items():
                    ds.attrs[k] = v
                ds.make_scale(name)
                scales[name] = ds
            dims2 = [scales["stroke"], scales["pressure_drop"]]
            for name, data in stroke_tables(cfg).items():
                _dataset(f, name, data, STROKE_TABLES[name], [scales["stroke"]], "stroke")
            # point values are checked while the temp file is open: a bad point fails midway
            grids = grid_points(points, cfg)
            for name, spec in TABLES.items():
                _dataset(f, name, grids[name], spec, dims2, "stroke pressure_drop")

    return _atomic(path, writer)


# --------------------------------------------------------------------------- reading

@dataclass
class Lut:
    """A LUT read from file. Grids are (n_stroke, n_dp) float arrays (flags as ints)."""
    path: Path
    axes: dict[str, np.ndarray]
    tables: dict[str, np.ndarray]
    units: dict[str, str]
    attrs: dict[str, Any]
    valve: dict
    converged: np.ndarray
    per_stroke: dict[str, np.ndarray] = field(default_factory=dict)
    long_names: dict[str, str] = field(default_factory=dict)
    filled: list[tuple[float, float]] = field(default_factory=list)
    filled_mask: np.ndarray | None = None
    fill: str | None = None

    @property
    def stroke(self) -> np.ndarray:
        return self.axes["stroke"]

    @property
    def pressure_drop(self) -> np.ndarray:
        return self.axes["pressure_drop"]

    @property
    def shape(self) -> tuple[int, int]:
        return (len(self.axes["stroke"]), len(self.axes["pressure_drop"]))

    @property
    def holes(self) -> list[tuple[float, float]]:
        """(stroke, pressure_drop) of points that are not converged (filled or not)."""
        return [(float(self.stroke[i]), float(self.pressure_drop[j])) for i, j in np.argwhere(~self.converged)]


def _attr(v: Any) -> Any:
    if isinstance(v, bytes):
        return v.decode("utf-8", "replace")
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, np.generic):
        return v.item()
    return v


def _fmt_pts(pts: Iterable[tuple[float, float]], limit: int = 8) -> str:
    pts = list(pts)
    text = ", ".join(f"({x * 1e3:.4g} mm, {dp / 1e5:.4g} bar)" for x, dp in pts[:limit])
    return text + (f" and {len(pts) - limit} more" if len(pts) > limit else "")


def read(path: str | Path, fill: str | None = None, allow_holes: bool = False) -> Lut:
    """Read and check a LUT file.

    Failed/missing points (holes) are refused unless ``fill`` is "nearest" or "linear" (filled
    along stroke at fixed pressure drop; the filled points are listed in ``lut.filled``) or
    ``allow_holes`` is true (holes stay NaN; for inspecting a file).
    """
    path = Path(path)
    if fill not in (None, "nearest", "linear"):
        raise ValveLutError(f"fill={fill!r}: expected nearest or linear")
    if not path.exists():
        raise ValveLutError(f"{path}: LUT file not found")
    if not path.is_file():
        raise ValveLutError(f"{path}: not a file")
    try:
        lut = _read(path)
    except ValveLutError:
        raise
    except (OSError, KeyError, ValueError, TypeError, RuntimeError) as exc:
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise ValveLutError(f"{path}: not a readable LUT file (corrupt, truncated or not HDF5: {msg})") from None
    _check_converged_values(lut)
    holes = lut.holes
    if holes:
        if fill:
            _fill(lut, fill)
        elif not allow_holes:
            raise ValveLutError(f"{path}: {len(holes)} failed/missing point(s) {_fmt_pts(holes)}; "
                                f"rerun them, or fill them along stroke (fill='nearest' or 'linear'; CLI --fill)")
    return lut


def _read(path: Path) -> Lut:
    with h5py.File(path, "r") as f:
        attrs = {k: _attr(v) for k, v in f.attrs.items()}
        axes, units, long_names = {}, {}, {}
        for name in AXES:
            if name not in f or not isinstance(f[name], h5py.Dataset):
                raise ValveLutError(f"{path}: missing axis {name}")
            ds = f[name]
            a = np.asarray(ds[()], dtype=float)
            if a.ndim != 1 or a.size == 0:
                raise ValveLutError(f"{path}: axis {name} must be a non-empty 1-D array, has shape {a.shape}")
            if not np.all(np.isfinite(a)):
                raise ValveLutError(f"{path}: axis {name} has non-finite values")
            if a.size > 1 and np.any(np.diff(a) <= 0):
                raise ValveLutError(f"{path}: axis {name} is not strictly increasing: {a.tolist()}")
            _check_units(path, name, ds)
            axes[name] = a
            units[name] = _norm_unit(_attr(ds.attrs["units"]))
            long_names[name] = str(_attr(ds.attrs.get("long_name", name)))
        shape = (len(axes["stroke"]), len(axes["pressure_drop"]))
        for name in REQUIRED_TABLES:
            if name not in f:
                raise ValveLutError(f"{path}: missing table {name}")
        tables, per_stroke = {}, {}
        for name, ds in f.items():
            if name in AXES or not isinstance(ds, h5py.Dataset):
                continue
            _check_units(path, name, ds)
            data = ds[()]
            if name in STROKE_TABLES or data.ndim == 1:
                if data.shape != shape[:1]:
                    raise ValveLutError(f"{path}: table {name} has shape {data.shape}, expected {shape[:1]}")
                per_stroke[name] = np.asarray(data, dtype=float)
            else:
                if data.shape != shape:
                    raise ValveLutError(f"{path}: table {name} has shape {data.shape}, expected {shape}")
                if data.dtype.kind == "f":
                    data = np.asarray(data, dtype=float)
                else:
                    data = np.asarray(data)
                tables[name] = data
            units[name] = _norm_unit(_attr(ds.attrs["units"]))
            long_names[name] = str(_attr(ds.attrs.get("long_name", name)))
    if "valve" not in attrs:
        raise ValveLutError(f"{path}: missing file attribute valve (the valve definition as JSON)")
    for key in ("valve", "sweep"):
        if key in attrs and isinstance(attrs[key], str):
            try:
                attrs[key] = json.loads(attrs[key])
            except json.JSONDecodeError as exc:
                raise ValveLutError(f"{path}: file attribute {key} is not valid JSON ({exc})") from None
    from valvelut.config import resolve
    try:
        valve = resolve(attrs["valve"], f"{path} (attribute valve)")
    except ValveLutError as exc:
        raise ValveLutError(f"{path}: valve definition in the file is not valid: {exc}") from None
    conv = tables["converged"]
    if not np.all(np.isin(conv, (0, 1))):
        raise ValveLutError(f"{path}: table converged must hold 0/1, has {np.unique(conv).tolist()}")
    return Lut(path=path, axes=axes, tables=tables, units=units, attrs=attrs, valve=valve,
               converged=conv.astype(bool), per_stroke=per_stroke, long_names=long_names,
               filled_mask=np.zeros(shape, dtype=bool))


def _check_units(path: Path, name: str, ds: h5py.Dataset) -> None:
    if "units" not in ds.attrs:
        raise ValveLutError(f"{path}: {name} has no units attribute")
    got = _norm_unit(_attr(ds.attrs["units"]))
    want = EXPECTED_UNITS.get(name)
    if want is not None and got != _norm_unit(want):
        raise ValveLutError(f"{path}: {name} is in {got!r}, expected {want!r}")


def _check_converged_values(lut: Lut) -> None:
    for name in RESULT_TABLES:
        if name not in lut.tables:
            continue
        bad = lut.converged & ~np.isfinite(lut.tables[name])
        if bad.any():
            i, j = np.argwhere(bad)[0]
            raise ValveLutError(f"{lut.path}: table {name} has NaN at converged point(s) "
                                f"{_fmt_pts([(lut.stroke[i], lut.pressure_drop[j])])} ({int(bad.sum())} in all)")


def _fill(lut: Lut, method: str) -> None:
    """Fill holes of the result tables along stroke at fixed pressure drop."""
    x = lut.stroke
    conv = lut.converged
    for j, dp in enumerate(lut.pressure_drop):
        ok = conv[:, j]
        if not ok.any():
            raise ValveLutError(f"{lut.path}: cannot fill at pressure_drop {dp:.6g} Pa: no converged point "
                                f"at any stroke")
        holes = np.flatnonzero(~ok)
        if holes.size == 0:
            continue
        xs = x[ok]
        for name in RESULT_TABLES:
            if name not in lut.tables:
                continue
            col = lut.tables[name][:, j]
            ys = col[ok]
            if method == "nearest":
                idx = np.abs(x[holes][:, None] - xs[None, :]).argmin(axis=1)
                col[holes] = ys[idx]
            else:  # linear inside, constant (nearest end value) outside the converged range
                col[holes] = np.interp(x[holes], xs, ys)
        for i in holes:
            lut.filled_mask[i, j] = True
            lut.filled.append((float(x[i]), float(dp)))
    lut.filled.sort()
    lut.fill = method


# --------------------------------------------------------------------------- summary

def _range(a: np.ndarray) -> tuple[float | None, float | None]:
    a = np.asarray(a, dtype=float)
    a = a[np.isfinite(a)]
    if a.size == 0:
        return None, None
    return float(a.min()), float(a.max())


UNCERTAINTY_TERMS = ("iterative", "mesh", "imbalance", "start path", "model form")
# How each study's figure becomes a standard uncertainty (the one place: valvelut.pipeline.study.attach_* and
# uncertainty_budget both use these): the GCI is a ~95 % band (k = 2); the start path is the half-width
# of the two states' band; the flow imbalance and the model form are rectangular half-widths (sqrt 3).
GCI_DIVISOR = 2.0
PATH_DIVISOR = 2.0
IMBALANCE_DIVISOR = math.sqrt(3.0)
MODEL_DIVISOR = math.sqrt(3.0)


def uncertainty_budget(lut: Lut, quantity: str = "cd") -> dict[str, np.ndarray]:
    """The relative standard uncertainty ``uncertainty_<quantity>`` ("cd" or "force") split into the
    terms `valvelut cfd lut` combined in quadrature (valvelut.pipeline.study.attach_*): iterative (sem of the
    mean), mesh (max(GCI/2, finer-mesh difference)), imbalance (Cd only: |in - out|/in / sqrt 3),
    start path (path/2) and model form (model/sqrt 3); a term the table does not hold is 0.  A table
    without ``sem_<quantity>`` (no mesh study named) holds the iterative uncertainty only."""
    if quantity not in ("cd", "force"):
        raise ValveLutError(f"uncertainty budget of {quantity!r}: cd or force")
    t = lut.tables
    total = t.get(f"uncertainty_{quantity}")
    if total is None:
        raise ValveLutError(f"{lut.path}: no uncertainty_{quantity} table")

    def get(name):
        a = t.get(name)
        return np.zeros(lut.shape) if a is None else np.where(np.isfinite(a), np.abs(a), 0.0)

    zero = np.zeros(lut.shape)
    sem = t.get(f"sem_{quantity}")
    if sem is None or not np.isfinite(sem).any():
        return {"iterative": np.where(np.isfinite(total), total, 0.0), "mesh": zero, "imbalance": zero,
                "start path": zero, "model form": zero}
    return {"iterative": get(f"sem_{quantity}"),
            "mesh": np.maximum(get(f"gci_{quantity}") / GCI_DIVISOR, get(f"mesh_dev_{quantity}")),
            "imbalance": get("flow_imbalance") / IMBALANCE_DIVISOR if quantity == "cd" else zero,
            "start path": get(f"path_{quantity}") / PATH_DIVISOR,
            "model form": get(f"model_{quantity}") / MODEL_DIVISOR}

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
        lo, hi = _range(values)
        tables[name] = {"min": lo, "max": hi, "units": lut.units.get(name, ""),
                        "long_name": lut.long_names.get(name, name)}
    status = lut.tables.get("status")
    counts = {}
    if status is not None:
        counts = {STATUS_NAMES.get(int(c), str(c)): int((status == c).sum()) for c in np.unique(status)}
    unc = {}
    for name in ("uncertainty_cd", "uncertainty_force"):
        if name in lut.tables:
            lo, hi = _range(np.where(lut.converged, lut.tables[name], np.nan))
            vals = lut.tables[name][lut.converged & np.isfinite(lut.tables[name])]
            unc[name] = {"min": lo, "max": hi, "median": float(np.median(vals)) if vals.size else None}
    budget = {}
    for q in ("cd", "force"):
        if f"uncertainty_{q}" in lut.tables and lut.converged.any():
            budget[q] = {term: {"median": float(np.median(v[lut.converged])), "max": float(np.max(v[lut.converged]))}
                         for term, v in uncertainty_budget(lut, q).items()}
    a = lut.attrs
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
        "provenance": {k: a.get(k, "unknown") for k in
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
        lines.append(f"  failed/missing: {_fmt_pts([(q['stroke'], q['pressure_drop']) for q in d['failed_points']], 50)}")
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


def export(lut: Lut, fmt: str, out: str | Path) -> Path:
    """Export a LUT as "csv" (long form, one row per grid point) or "mat" (Simulink n-D Lookup Table)."""
    out = Path(out)
    if fmt == "csv":
        return _atomic(out, lambda tmp: tmp.write_text(_csv_text(lut), encoding="utf-8"))
    if fmt == "mat":
        return _atomic(out, lambda tmp: _write_mat(lut, tmp))
    raise ValveLutError(f"export format {fmt!r}: expected mat or csv")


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
