"""The LUT's per-point uncertainty from the studies a valve names (``uncertainty.mesh_study``,
``path_study``, ``fine_mesh_study``, ``model_study``): read and checked in one place
(:func:`uncertainty_studies`) and attached to the points (:func:`attach_studies`: mesh GCI with the
iterative and imbalance terms, start path, finer-mesh floor, model form); plus the leave-one-out
interpolation error between strokes.
"""
from __future__ import annotations

import math

import numpy as np

from valvelut import config as vconfig
from valvelut.config import SCHEMA
from valvelut.errors import DataFileError, ValveLutError
from valvelut.io import read_json
from valvelut.lutfile import GCI_DIVISOR as U_GCI, IMBALANCE_DIVISOR as U_IMBALANCE
from valvelut.lutfile import MODEL_DIVISOR as U_MODEL, PATH_DIVISOR as U_PATH
from valvelut.pipeline.family import MALFORMED, PATH_START_KEYS, check_family, check_table_mesh
from valvelut.pipeline.gci import GciResult, cell_size, gci_for_mesh


def default_gci(data: dict, refinement: float) -> list[dict]:
    """Per study point, the GCI of Cd and force on the mesh of ``refinement`` (one of the study's meshes,
    else :func:`valvelut.pipeline.gci.gci_for_mesh` at its cell size, from the cell count scaling ~ refinement^2)."""
    out = []
    for r in data["points"]:
        rec = {"stroke": r["stroke"], "pressure_drop": r["pressure_drop"], "gci_default": {}}
        refs = [float(v) for v in r["refinements"]]
        for q, key in (("cd", "cd"), ("force_axial", "force")):
            if q not in r:
                continue
            g = r[q]
            hit = [k for k, f in enumerate(refs) if abs(f - refinement) < 1e-6]
            if hit:
                rec["gci_default"][key] = g["gci"][hit[0]]
            else:
                res = GciResult(**{k: (tuple(v) if isinstance(v, list) else v) for k, v in g.items()
                                   if k in GciResult.__dataclass_fields__})
                n = r["cells"][0] * (refinement / refs[0]) ** 2
                rec["gci_default"][key] = gci_for_mesh(res, cell_size(n))
        out.append(rec)
    return out


def mesh_uncertainty_grid(study_points: list[dict], strokes, dps, quantity: str = "cd") -> np.ndarray:
    """Relative mesh uncertainty (GCI of the default mesh) on a (stroke, dp) grid from a mesh study:
    at each stroke, the largest GCI over dp of the study points, linearly interpolated in stroke
    (constant beyond the studied strokes).  ``study_points``: records with ``stroke`` and
    ``gci_default`` {quantity: value}."""
    xs = sorted({p["stroke"] for p in study_points})
    g = [max(p["gci_default"][quantity] for p in study_points if p["stroke"] == x) for x in xs]
    col = np.interp(np.asarray(strokes, dtype=float), xs, g)
    return np.repeat(col[:, None], len(dps), axis=1)


def attach_uncertainty(points: list[dict], data: dict, refinement: float) -> None:
    """Per-point uncertainty for the LUT: gci_cd / gci_force from the mesh study (largest over dp at the
    studied strokes, interpolated in stroke) and the combined relative standard uncertainty
    uncertainty_* = sqrt(sem^2 + (GCI/2)^2) (GCI read as a ~95 % band, k = 2), for Cd also
    + flow_imbalance^2 / 3 (the inlet-outlet imbalance of the averaged solution, rectangular)."""
    recs = default_gci(data, refinement)
    xs = np.array([p["stroke"] for p in points])
    for key in ("cd", "force"):
        pts = [r for r in recs if key in r["gci_default"]]
        if not pts:
            continue
        g = mesh_uncertainty_grid(pts, xs, [0.0], key)[:, 0]
        for p, gi in zip(points, g):
            p[f"gci_{key}"] = float(gi)
            name = "uncertainty_cd" if key == "cd" else "uncertainty_force"
            sem = p.get(f"sem_{key}")
            if sem is None:  # a workflow point (valvelut.pipeline.post): its uncertainty so far is the iterative one
                sem = p.get(name)
            sem = float(sem) if sem is not None and math.isfinite(float(sem)) else 0.0
            p[f"sem_{key}"] = sem
            # Cd is from the inlet flow; an inlet-outlet imbalance left in the averaged solution is a
            # type-B uncertainty of it (rectangular over the imbalance: |imb| / sqrt(3))
            imb = abs(float(p.get("flow_imbalance") or 0.0)) if key == "cd" else 0.0
            imb = imb if math.isfinite(imb) else 0.0
            p[name] = math.sqrt(sem ** 2 + (gi / U_GCI) ** 2 + (imb / U_IMBALANCE) ** 2)


def check_path_study(data: dict, cfg: dict, source: str = "path study") -> None:
    """DataFileError unless the path study ``data`` was run on ``cfg``'s valve and mesh with the same
    start settings (it measures what those settings put in the table)."""
    if "family" not in data or "start" not in data:
        raise DataFileError(f"{source}: not a path study (no 'family'/'start' record; rerun valvelut study path)")
    check_table_mesh(data, cfg, source, kind="path")

    start = {k: cfg["solver"].get(k) for k in PATH_START_KEYS}
    # a key added to the schema after the study was run: the study ran at its default
    old = {k: data["start"].get(k, SCHEMA["solver"][k].default) for k in PATH_START_KEYS}
    diff = [f"solver.{k}: {old[k]!r} vs {v!r}" for k, v in start.items() if old[k] != v]
    if diff:
        raise DataFileError(f"{source}: path study of other start settings (differs in {'; '.join(diff[:3])})")


def attach_path(points: list[dict], data: dict) -> int:
    """Start-path term of the LUT's per-point uncertainty: at each point of the path study,
    ``path_cd`` / ``path_force`` = |table / from rest - 1| and uncertainty_* grows by it, read as the
    half-width of the two states' band: u = sqrt(u^2 + (path/2)^2).  Points not in the study keep
    theirs (their tables hold NaN there).  Returns the number of points touched."""
    n = 0
    for rec in data.get("points", []):
        for p in points:
            if not (math.isclose(p.get("stroke", math.nan), rec["stroke"], rel_tol=1e-9)
                    and math.isclose(p.get("pressure_drop", math.nan), rec["pressure_drop"], rel_tol=1e-9)):
                continue
            for q, name in (("cd", "uncertainty_cd"), ("force", "uncertainty_force")):
                d = rec.get(f"path_{q}")
                if d is None or not math.isfinite(float(d)):
                    continue
                p[f"path_{q}"] = abs(float(d))
                u = p.get(name)
                u = float(u) if u is not None and math.isfinite(float(u)) else 0.0
                p[name] = math.sqrt(u ** 2 + (abs(float(d)) / U_PATH) ** 2)
            n += 1
    return n


def fine_mesh_deviation(data: dict, refinement: float) -> list[dict]:
    """Per point of a mesh study that has meshes finer than ``refinement`` (the table's, which must be
    one of its meshes there): the table mesh's observed relative difference from the finest mesh,
    ``dev_cd`` / ``dev_force`` = f(table mesh) / f(finest) - 1.  Points without a finer mesh, or
    without the table's mesh, are skipped."""
    out = []
    for r in data.get("points", []):
        refs = [float(v) for v in r["refinements"]]
        hit = [k for k, f in enumerate(refs) if abs(f - refinement) < 1e-6]
        fine = int(np.argmax(refs))
        if not hit or refs[fine] <= refinement + 1e-6:
            continue
        rec = {"stroke": float(r["stroke"]), "pressure_drop": float(r["pressure_drop"]), "finest": refs[fine]}
        for q, key in (("cd", "cd"), ("force_axial", "force")):
            phi = (r.get(q) or {}).get("phi")
            if phi and all(v is not None and math.isfinite(float(v)) for v in (phi[hit[0]], phi[fine])) and phi[fine]:
                rec[f"dev_{key}"] = float(phi[hit[0]]) / float(phi[fine]) - 1.0
        out.append(rec)
    return out


def attach_fine_mesh(points: list[dict], data: dict, refinement: float) -> int:
    """Finer-mesh term of the LUT's per-point uncertainty.  A three-mesh GCI can understate the error
    (on the reference valve the table's Cd at 0.85 mm is 1.3-1.8 % above a 4x finer mesh, where the
    first triplet's GCI said 0.55-0.89 %): where ``data`` (a mesh study with meshes finer than the
    table's) shows the table mesh's difference from its finest mesh, that difference is a floor of the
    mesh part of the uncertainty: u_mesh = max(GCI / 2, |dev|), u = sqrt(u^2 - (GCI/2)^2 + u_mesh^2).
    ``mesh_dev_cd`` / ``mesh_dev_force``: |dev|, largest over dp at each studied stroke, linear in
    stroke between the studied strokes and nothing outside them (no evidence there; the GCI stands).
    Call after :func:`attach_uncertainty`.  Returns the number of points touched."""
    recs = fine_mesh_deviation(data, refinement)
    n = set()
    for key in ("cd", "force"):
        rs = [r for r in recs if f"dev_{key}" in r]
        xs = sorted({r["stroke"] for r in rs})
        if not xs:
            continue
        dev = [max(abs(r[f"dev_{key}"]) for r in rs if r["stroke"] == x) for x in xs]
        name = "uncertainty_cd" if key == "cd" else "uncertainty_force"
        for k, p in enumerate(points):
            x = float(p.get("stroke", math.nan))
            if not (xs[0] * (1 - 1e-9) <= x <= xs[-1] * (1 + 1e-9)):
                continue
            d = float(np.interp(x, xs, dev))
            p[f"mesh_dev_{key}"] = d
            g = p.get(f"gci_{key}")
            half = float(g) / U_GCI if g is not None and math.isfinite(float(g)) else 0.0
            u = p.get(name)
            u = float(u) if u is not None and math.isfinite(float(u)) else 0.0
            if d > half:
                p[name] = math.sqrt(max(u ** 2 - half ** 2, 0.0) + d ** 2)
            n.add(k)
    return len(n)


def check_model_study(data: dict, cfg: dict, source: str = "model study") -> None:
    """DataFileError unless ``data`` is a transient study (:func:`valvelut.pipeline.transient.transient_study`, or merged) of
    ``cfg``'s valve, flow model and table mesh with at least one usable point."""
    if "family" not in data or "points" not in data or not any("transient" in r for r in data["points"]):
        raise DataFileError(f"{source}: not a transient study (rerun valvelut study transient)")
    check_table_mesh(data, cfg, source, kind="transient")
    if not model_form_terms(data):
        raise DataFileError(f"{source}: no point with both a steady and a transient result")


MODEL_RE_GROUP = 1.1  # points whose gap Re lie within this ratio are one node of the model-form term


def model_form_terms(data: dict) -> list[tuple[float, float, float]]:
    """(gap Re, |d_cd|, |d_force|) of the usable transient-study points, sorted by Re: the steady
    model's (the table's) relative difference from the laminar time mean.  Points at nearly the same
    Re (within ``MODEL_RE_GROUP`` of the group's lowest; e.g. two strokes at the same Re, the check of
    the Re collapse) are one node at their geometric-mean Re with the larger difference of each."""
    pts = []
    for r in data.get("points", []):
        dc, df = r.get("d_cd_steady"), r.get("d_force_steady")
        re_ = (r.get("steady") or {}).get("re_gap")
        if None in (dc, df, re_) or not all(math.isfinite(float(v)) for v in (dc, df, re_)) or float(re_) <= 0:
            continue
        pts.append((float(re_), abs(float(dc)), abs(float(df))))
    groups: list[list[tuple[float, float, float]]] = []
    for t in sorted(pts):
        if groups and t[0] <= groups[-1][0][0] * MODEL_RE_GROUP:
            groups[-1].append(t)
        else:
            groups.append([t])
    return [(math.exp(sum(math.log(t[0]) for t in g) / len(g)), max(t[1] for t in g), max(t[2] for t in g))
            for g in groups]


def attach_model(points: list[dict], data: dict) -> int:
    """Model-form term of the LUT's per-point uncertainty: at each point the steady model's difference
    from a transient laminar time mean (:func:`valvelut.pipeline.transient.transient_study`), interpolated in log gap Reynolds
    number between the studied points and constant beyond them (the band's Re sets it, not the
    stroke: both the jet's unsteadiness and the turbulence model's effect follow Re).  Read as a
    rectangular half-width (the table may be off by up to d either way): u = sqrt(u^2 + d^2 / 3);
    ``model_cd`` / ``model_force`` = d.  Returns the number of points touched."""
    terms = model_form_terms(data)
    if not terms:
        return 0
    lre = np.log([t[0] for t in terms])
    n = 0
    for p in points:
        re_ = p.get("re_gap")
        if re_ is None or not math.isfinite(float(re_)) or float(re_) <= 0:
            continue
        for col, q, name in ((1, "cd", "uncertainty_cd"), (2, "force", "uncertainty_force")):
            d = float(np.interp(math.log(float(re_)), lre, [t[col] for t in terms]))
            p[f"model_{q}"] = d
            u = p.get(name)
            u = float(u) if u is not None and math.isfinite(float(u)) else 0.0
            p[name] = math.sqrt(u ** 2 + (d / U_MODEL) ** 2)
        n += 1
    return n


def uncertainty_studies(cfg: dict) -> dict[str, dict]:
    """The studies a valve names (``uncertainty.mesh_study``, ``path_study``, ``fine_mesh_study``,
    ``model_study``), read and checked against it: {key: data}.  A study of another valve, mesh or
    start setting is a one-line DataFileError naming the key and the file (``valvelut run`` calls this
    before any case runs, ``valvelut cfd lut`` before it writes)."""
    vconfig.check_study_files(cfg)  # a missing one: which, and what to do
    out = {}
    f = float(cfg["mesh"]["refinement"])
    for key in vconfig.UNCERTAINTY_FILES:
        path = cfg["uncertainty"][key]
        if not path:
            continue
        src = f"uncertainty.{key} {path}"
        data = read_json(path, "study")
        if not isinstance(data, dict):
            raise DataFileError(f"{src}: not a study (a JSON object expected)")
        try:
            if key == "mesh_study":
                check_family(data, cfg, src)
                default_gci(data, f)
            elif key == "path_study":
                check_path_study(data, cfg, src)
            elif key == "fine_mesh_study":
                check_family(data, cfg, src)
                if not fine_mesh_deviation(data, f):
                    raise DataFileError(f"{src}: no point with both the table's mesh (refinement {f:g}) and a finer one")
            elif key == "model_study":
                check_model_study(data, cfg, src)
        except ValveLutError:
            raise
        except MALFORMED as exc:
            raise DataFileError(f"{src}: malformed study ({type(exc).__name__}: {exc})") from None
        out[key] = data
    return out


def attach_studies(points: list[dict], cfg: dict, studies: dict[str, dict] | None = None) -> None:
    """Every uncertainty term the valve's studies give (:func:`uncertainty_studies`), on the points
    with a result: the mesh GCI with the iterative and imbalance terms (:func:`attach_uncertainty`),
    the start path (:func:`attach_path`), the finer-mesh floor (:func:`attach_fine_mesh`) and the
    model form (:func:`attach_model`)."""
    studies = uncertainty_studies(cfg) if studies is None else studies
    pts = [p for p in points if p.get("cd") is not None]
    f = float(cfg["mesh"]["refinement"])
    steps = (("mesh_study", lambda d: attach_uncertainty(pts, d, f)), ("path_study", lambda d: attach_path(pts, d)),
             ("fine_mesh_study", lambda d: attach_fine_mesh(pts, d, f)), ("model_study", lambda d: attach_model(pts, d)))
    for key, attach in steps:
        if key in studies:
            try:
                attach(studies[key])
            except ValveLutError:
                raise
            except MALFORMED as exc:
                raise DataFileError(f"uncertainty.{key} {cfg['uncertainty'][key]}: malformed study "
                                    f"({type(exc).__name__}: {exc})") from None


def interpolation_error(x, y, kind: str = "linear") -> np.ndarray:
    """Leave-one-out interpolation error along axis 0 of a table y[x, ...]: at each inner x_i the
    difference between y_i and the interpolation of its neighbours (linear, or a cubic through four
    neighbours where available), relative to |y_i|.  Boundary rows are NaN.

    For linear interpolation the error of the full table at mid-intervals is about a quarter of the
    leave-one-out error (it scales with the square of the spacing, which leaving one out doubles)."""
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    if y.ndim == 1:
        y = y[:, None]
    err = np.full(y.shape, np.nan)
    for i in range(1, len(x) - 1):
        if kind == "cubic" and 2 <= i <= len(x) - 3:
            idx = [i - 2, i - 1, i + 1, i + 2]
            for j in range(y.shape[1]):
                c = np.polyfit(x[idx], y[idx, j], 3)
                err[i, j] = np.polyval(c, x[i]) - y[i, j]
        else:
            w = (x[i] - x[i - 1]) / (x[i + 1] - x[i - 1])
            err[i] = (1 - w) * y[i - 1] + w * y[i + 1] - y[i]
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.squeeze(np.abs(err) / np.abs(y))


def suggest_strokes(x, y, tol: float, kind: str = "linear") -> list[float]:
    """Midpoints to add where the estimated (full-table) interpolation error exceeds ``tol``:
    the leave-one-out error at x_i / 4 is charged to both intervals next to x_i."""
    x = np.asarray(x, dtype=float)
    e = np.atleast_2d(interpolation_error(x, y, kind).T).T
    e = e.reshape(len(x), -1)
    e = np.array([np.max(r[np.isfinite(r)]) if np.any(np.isfinite(r)) else 0.0 for r in e]) / 4.0
    add = set()
    for i in range(1, len(x) - 1):
        if e[i] > tol:
            add.add(0.5 * (x[i - 1] + x[i]))
            add.add(0.5 * (x[i] + x[i + 1]))
    return sorted(add)
