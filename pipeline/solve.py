"""One CFD point: set up a steady pressure-driven simpleFoam case on a valve wedge and run it under
a convergence monitor.

``setup(cfg, mesh_dir, dp, case_dir)`` copies ``constant/polyMesh`` (and ``mesh.json``) from
``mesh_dir`` and writes ``0/``, ``constant/`` and ``system/`` through :func:`valvelut.pipeline.foam.write_dict`.
``run(cfg, case_dir)`` starts simpleFoam, follows the function-object ``.dat`` files while they grow,
stops the run cleanly once the integrals have settled, and writes ``case_dir/solve.json``.

Boundary conditions (kinematic pressure p/rho, incompressible): inlet p fixed at
(outlet.pressure + dp)/rho with U ``pressureInletOutletVelocity``; outlet p fixed at
outlet.pressure/rho with U ``inletOutlet``; walls (poppet, seat, chamber) no-slip; front/back wedge;
axis empty.  The forces function object uses ``rho rhoInf; rhoInf = fluid.density`` and
``pRef = outlet.pressure``, so forces are in N and gauge with respect to the outlet.

Numerics (measured on this machine, see shared/DESIGN.md): SIMPLEC (``consistent yes``), p
relaxation ``solver.relax_p`` (1), U ``solver.relax_U`` (0.9), linearUpwind for U, GAMG for p.

Turbulence rule (``solver.turbulence``):
    ``laminar`` / ``kOmegaSST`` are used as given.  ``auto`` estimates the flow from the orifice law
    with Cd = 0.7 on the seed paper's reference area A = pi d x,
        Q_est = 0.7 * pi d x * sqrt(2 dp / rho),
    and the gap Reynolds number Re = 2 Q_est / (pi d nu) = 1.4 x sqrt(2 dp/rho) / nu; it picks
    ``kOmegaSST`` when Re > ``solver.re_turbulent`` and ``laminar`` otherwise.  The choice and the
    estimate are stored in ``case_dir/case.json``.  kOmegaSST inlet values come from a turbulence
    intensity ``solver.turbulence_intensity`` and mixing length ``solver.turbulence_length_fraction``
    * d (``turbulentIntensityKineticEnergyInlet``, ``turbulentMixingLengthFrequencyInlet``); walls
    use kqR/omega/nutk wall functions.

Convergence (judged on integrals, not residuals: laminar residuals stall near 1e-4 while the
integrals are steady): past ``solver.min_iterations``, when the inlet flow, the area-averaged
inlet-outlet pressure difference and the axial poppet force each have a relative max-min spread
below ``solver.tolerance`` over the last ``solver.window`` iterations, the monitor sets
``stopAt writeNow`` in controlDict (OpenFOAM re-reads it, ``runTimeModifiable``) -> ``converged``.
At ``solver.max_iterations`` (or the wall-clock limit ``solver.timeout``) without settling the last
window is averaged: ``averaged`` when every
spread is below ``solver.max_spread``, else ``failed``.  Divergence -> ``failed`` with a reason:
NaN/inf in a monitored value, a solver crash (floating point exception, non-zero exit), a flow
imbalance |in-out|/in above ``solver.max_imbalance`` that keeps growing, or an absurd force
(|F| > 100 * dp * chamber cross-section) or pressure (|p| > 1000 * (dp + |p_out|)).
A settled or averaged case whose window-mean flow imbalance exceeds 5 % is failed too.
A failed case is a recorded outcome, not an exception; a missing mesh or case is a ValveLutError.

The monitor reads the .dat files (flushed every iteration; a crash can lose the last row, so the
iteration count also comes from the log).  ``solver.processes`` > 1 decomposes the case
(``method simple`` along x: Debian's scotch/metis are stubs), runs ``mpirun -np N`` and
reconstructs the last time; on small wedges one process is faster.

Measured (reference valve, 45 deg cone, 19 mm seat, laminar, 12 bar): mesh.refinement 0.4
(1,108 cells) converges in 350-700 iterations (3-13 s); refinement 1 (4,460 cells) keeps a 1-6 %
iteration-to-iteration spread of the flow (unsteady separated jet) and is window-averaged, with
window means within 0.3 % of the coarse ones.
"""
from __future__ import annotations

import json
import math
import os
import re
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from valvelut.pipeline import foam
from valvelut import paths
from valvelut.errors import ValveLutError
from valvelut.valve import Valve, wedge_scale as valve_wedge_scale

CD_ESTIMATE = 0.7  # orifice-law Cd used to estimate the gap Reynolds number for solver.turbulence = auto
C_MU = 0.09
FORCE_LIMIT_FACTOR = 100.0  # |F| above this * dp * chamber cross-section is divergence
PRESSURE_LIMIT_FACTOR = 1000.0  # |p| above this * (dp + |p_out|) is divergence
FINAL_IMBALANCE = 0.05  # |in-out|/in of the window means above this fails a settled/averaged case
STOP_GRACE = 60.0  # s to wait for simpleFoam to honour stopAt writeNow before terminating it
POLL = 0.2  # s between reads of the .dat files

# function object name -> (file, column) ; the monitor's series names
FO_FORCES = "forces"
SERIES = {
    "flow_in": ("flowInlet", "surfaceFieldValue.dat", "sum(phi)", -1.0),
    "flow_out": ("flowOutlet", "surfaceFieldValue.dat", "sum(phi)", 1.0),
    "p_in": ("pInlet", "surfaceFieldValue.dat", "areaAverage(p)", 1.0),
    "p_out": ("pOutlet", "surfaceFieldValue.dat", "areaAverage(p)", 1.0),
    "force_z": (FO_FORCES, "force.dat", "total_z", 1.0),
    # lateral force: zero on the wedge and the quarter body by symmetry, the side load of an
    # eccentric poppet on a half or full 3-D body (valvelut.pipeline.snappy)
    "force_x": (FO_FORCES, "force.dat", "total_x", 1.0),
    "force_y": (FO_FORCES, "force.dat", "total_y", 1.0),
    "force_pressure_z": (FO_FORCES, "force.dat", "pressure_z", 1.0),
    "force_viscous_z": (FO_FORCES, "force.dat", "viscous_z", 1.0),
    "p_min": ("pMinMax", "fieldMinMax.dat", "min(p)", 1.0),
    "p_max": ("pMinMax", "fieldMinMax.dat", "max(p)", 1.0),
}
REQUIRED = ("flow_in", "flow_out", "p_in", "p_out", "force_z")


# ------------------------------------------------------------------------------------ helpers

def gap_reynolds_estimate(cfg: dict, stroke: float, dp: float) -> tuple[float, float]:
    """(Q_est [m3/s], Re_gap [-]) from the orifice law with Cd = 0.7 on A = pi d x."""
    valve = Valve.from_config(cfg)
    rho, nu = cfg["fluid"]["density"], cfg["fluid"]["viscosity"]
    q = float(valve.orifice_flow(CD_ESTIMATE, stroke, dp, rho))
    return q, valve.gap_reynolds(q, nu)


def choose_turbulence(cfg: dict, stroke: float, dp: float) -> tuple[str, float]:
    """The turbulence model for this point (see the module docstring) and the estimated Re_gap."""
    _, re_gap = gap_reynolds_estimate(cfg, stroke, dp)
    choice = cfg["solver"]["turbulence"]
    if choice == "auto":
        choice = "kOmegaSST" if re_gap > cfg["solver"]["re_turbulent"] else "laminar"
    return choice, re_gap


def wedge_scale(mesh_info: dict, wedge_deg: float) -> float:
    """Factor from wedge integrals (flows, forces) to 360 deg.

    Wedge vertices sit at (r cos(a/2), +-r sin(a/2), z), so wedge areas are sin(a)/(2 pi) of the full
    ones: the exact factor is 2 pi / sin(a) (360/a is low by 0.13 % at 5 deg).  mesh.json's
    ``scale_to_360`` is used when present.
    """
    if mesh_info.get("scale_to_360"):
        return float(mesh_info["scale_to_360"])
    return valve_wedge_scale(wedge_deg)


def read_boundary(case_dir: str | Path) -> dict[str, dict]:
    """Patches of constant/polyMesh/boundary: name -> {"type": .., "nFaces": ..}."""
    path = Path(case_dir) / "constant" / "polyMesh" / "boundary"
    if not path.is_file():
        raise ValveLutError(f"{path}: mesh boundary file not found (run the mesh step first)")
    text = re.sub(r"/\*.*?\*/", "", path.read_text(), flags=re.S)
    text = re.sub(r"//[^\n]*", "", text)
    text = text[text.index("}") + 1:] if "FoamFile" in text else text  # drop the header
    out = {}
    for m in re.finditer(r"(\w+)\s*\{([^{}]*)\}", text):
        body = m.group(2)
        typ = re.search(r"\btype\s+(\w+)\s*;", body)
        nf = re.search(r"\bnFaces\s+(\d+)\s*;", body)
        out[m.group(1)] = {"type": typ.group(1) if typ else "patch", "nFaces": int(nf.group(1)) if nf else 0}
    return out


def _mesh_info(mesh_dir: Path) -> dict:
    from valvelut.io import read_json

    return read_json(Path(mesh_dir) / "mesh.json", "mesh description (valvelut.pipeline.mesh.build writes it)")


def _clean_results(case_dir: Path) -> None:
    """Remove results of an earlier run (time folders > 0, postProcessing, logs, json outputs)."""
    for p in case_dir.iterdir():
        if p.is_dir():
            try:
                t = float(p.name)
            except ValueError:
                t = None
            if (t is not None and t > 0) or p.name in ("postProcessing",) or p.name.startswith("processor"):
                shutil.rmtree(p)
        elif p.name in ("solve.json", "point.json", "log.simpleFoam"):
            p.unlink()


# ------------------------------------------------------------------------------------ set-up

def setup(cfg: dict, mesh_dir: str | Path, dp: float, case_dir: str | Path,
          init_from: str | Path | None = None) -> dict:
    """Write a ready-to-run simpleFoam case for pressure drop ``dp`` [Pa] on the mesh in ``mesh_dir``.

    ``init_from``: a finished case on the same mesh at another pressure drop (the previous one of the
    sweep); its solution, scaled to ``dp`` (:func:`initialise_from`), is the initial field and the
    inlet pressure is not ramped.  A source that failed or has no solution gives a cold start (from
    rest, with the ramp); ``case.json`` says which (``initial_fields``).

    Returns (and writes ``case_dir/case.json``) the case description: dp, stroke, turbulence model,
    estimated gap Reynolds number, wedge angle, cells.
    """
    mesh_dir, case_dir = Path(mesh_dir), Path(case_dir)
    source, kind = _usable_source(init_from, mesh_dir, dp) if init_from else (None, None)
    if source is not None and int(cfg["solver"]["ramp_iterations"]) != 0:
        cfg = {**cfg, "solver": {**cfg["solver"], "ramp_iterations": 0}}
    src = mesh_dir / "constant" / "polyMesh"
    for name in ("points", "faces", "owner", "neighbour", "boundary"):
        if not (src / name).is_file() and not (src / (name + ".gz")).is_file():
            raise ValveLutError(f"{src}: mesh incomplete ({name} missing); run the mesh step first")
    if not (dp > 0 and math.isfinite(dp)):
        raise ValveLutError(f"pressure drop must be a finite value > 0 Pa, got {dp!r}")
    info = _mesh_info(mesh_dir)
    if "stroke" not in info:
        raise ValveLutError(f"{mesh_dir / 'mesh.json'}: no 'stroke' entry")
    case_dir.mkdir(parents=True, exist_ok=True)
    if case_dir.resolve() != mesh_dir.resolve():
        dst = case_dir / "constant" / "polyMesh"
        if dst.exists():
            shutil.rmtree(dst)
        dst.parent.mkdir(parents=True, exist_ok=True)
        shutil.copytree(src, dst)
        shutil.copy2(mesh_dir / "mesh.json", case_dir / "mesh.json")
    _clean_results(case_dir)
    if (case_dir / "0").exists():
        shutil.rmtree(case_dir / "0")

    patches = read_boundary(case_dir)
    for name in ("inlet", "outlet", "poppet"):
        if name not in patches:
            raise ValveLutError(f"{case_dir}: mesh has no '{name}' patch (patches: {', '.join(patches)})")

    stroke = float(info["stroke"])
    wedge = float(info.get("wedge_angle_deg", cfg["mesh"]["wedge_angle_deg"]))
    rho, nu = cfg["fluid"]["density"], cfg["fluid"]["viscosity"]
    p_out = cfg["outlet"]["pressure"]
    turbulence, re_est = choose_turbulence(cfg, stroke, dp)
    case = {
        "pressure_drop": float(dp), "stroke": stroke, "gap": info.get("gap"), "turbulence": turbulence,
        "re_gap_estimate": re_est, "wedge_angle_deg": wedge, "wedge_scale": wedge_scale(info, wedge),
        "cells": info.get("cells"), "density": rho, "viscosity": nu, "outlet_pressure": p_out,
        "p_inlet_kinematic": (p_out + dp) / rho, "p_outlet_kinematic": p_out / rho,
        "patches": {k: v["type"] for k, v in patches.items()},
        "geometry": dict(cfg["geometry"]),
    }
    _write_fields(cfg, case_dir, patches, case, stroke, dp)
    _write_constant(cfg, case_dir, turbulence)
    write_control_dict(cfg, case_dir)
    _write_schemes(case_dir, turbulence)
    _write_solution(cfg, case_dir, turbulence)
    if init_from is None:
        case["initial_fields"] = {"kind": "rest"}
    elif source is None:
        case["initial_fields"] = {"kind": "rest", "note": f"{init_from}: no usable solution (failed, missing, "
                                                          "or another mesh family or pressure drop); cold start"}
    else:  # scaled: same mesh; morphed: another stroke of the same blockMesh topology, cell by cell;
        # mapped: the same stroke on another mesh, interpolated
        src_dp = float(json.loads((source / "case.json").read_text())["pressure_drop"])
        fields = initialise_from(source, case_dir, src_dp, dp, case["p_outlet_kinematic"], mapped=kind == "mapped")
        case["initial_fields"] = {"kind": kind, "source": str(source), "source_pressure_drop": src_dp,
                                  "fields": fields}
    (case_dir / "case.json").write_text(json.dumps(case, indent=1))
    return case


def _usable_source(init_from: str | Path, mesh_dir: Path, dp: float) -> tuple[Path | None, str | None]:
    """(``init_from``, how) if it is a finished, not failed case with a solution time folder that can
    start a case on ``mesh_dir`` at ``dp``: ``scaled`` on the same mesh (same stroke and cells),
    ``mapped`` from the same stroke on another mesh of the family (interpolated, :func:`cell_map`),
    ``morphed`` from another stroke of the same blockMesh family (same cell count and block counts:
    cell i is the same logical cell, so the fields are copied cell by cell, as if the mesh had moved
    with the poppet; ``mapFields`` crashes on the wedge's empty axis patch in v1912); else (None, None)."""
    src = Path(init_from)
    try:
        case = json.loads((src / "case.json").read_text())
        solved = json.loads((src / "solve.json").read_text())
        here = _mesh_info(mesh_dir)
    except (OSError, ValueError, ValveLutError):
        return None, None
    if solved.get("status") == "failed" or not _solution_times(src):
        return None, None
    same_stroke = math.isclose(float(case.get("stroke", -1.0)), float(here.get("stroke", -2.0)), rel_tol=1e-9)
    if case.get("cells") != here.get("cells"):
        # the same stroke on another mesh (the coarse-mesh start, valvelut.pipeline.start): interpolated
        return (src, "mapped") if same_stroke else (None, None)
    if same_stroke:
        return src, "scaled"
    try:
        there = _mesh_info(src)
    except (OSError, ValueError, ValveLutError):
        return None, None
    if there.get("counts") and there.get("counts") == here.get("counts"):
        return src, "morphed"
    return None, None


def keep_solution(case_dir: str | Path, iteration: int | None = None) -> Path | None:
    """Leave one solution time folder in ``case_dir``: the one of ``iteration`` if it was written,
    else the latest; returns it (None when there is none)."""
    times = _solution_times(Path(case_dir))
    if not times:
        return None
    chosen = times[-1]
    if iteration is not None:
        exact = [t for t in times if abs(float(t.name) - iteration) < 1e-9]
        if exact:
            chosen = exact[0]
    for t in times:
        if t != chosen:
            shutil.rmtree(t)
    return chosen


_BINARY = re.compile(rb"^\s*format\s+binary\s*;", re.M)


def to_ascii(case_dir: str | Path, time_dir: str | Path) -> bool:
    """Rewrite the solution in ``time_dir`` (written in binary) in ASCII with the case's precision
    (``foamFormatConvert``; the values are the same to the 10 digits an ASCII run writes), so that the
    text-level field tools (:func:`initialise_from`, :func:`cell_map` users) read it; the case's
    controlDict says ascii afterwards.  False when it was ASCII already."""
    case_dir, time_dir = Path(case_dir), Path(time_dir)
    fields = [f for f in time_dir.iterdir() if f.is_file()]
    if not any(_BINARY.search(f.read_bytes()[:2000]) for f in fields):
        return False
    cd = case_dir / "system" / "controlDict"
    cd.write_text(re.sub(r"(\bwriteFormat\s+)binary", r"\1ascii", cd.read_text()))
    foam.run("foamFormatConvert", case_dir, ["-time", time_dir.name, "-noConstant"])
    if any(_BINARY.search(f.read_bytes()[:2000]) for f in time_dir.iterdir() if f.is_file()):
        raise ValveLutError(f"{time_dir}: foamFormatConvert left binary fields (see {case_dir / 'log.foamFormatConvert'})")
    return True


def _solution_times(case_dir: Path) -> list[Path]:
    out = []
    for p in Path(case_dir).iterdir():
        if p.is_dir():
            try:
                if float(p.name) > 0:
                    out.append(p)
            except ValueError:
                pass
    return sorted(out, key=lambda p: float(p.name))


_INTERNAL = re.compile(r"internalField\s+(nonuniform\s+List<(\w+)>\s*(\d+)\s*\((.*?)\)\s*;|uniform\s+([^;]+);)", re.S)


def _scale_values(text: str, kind: str, factor: float, offset: float = 0.0) -> str:
    if kind == "scalar":
        vals = np.array(text.split(), dtype=float)
        return "\n".join(f"{offset + factor * (v - offset):.9g}" for v in vals)
    rows = re.findall(r"\(([^()]*)\)", text)
    out = []
    for r in rows:
        v = np.array(r.split(), dtype=float) * factor
        out.append("(" + " ".join(f"{c:.9g}" for c in v) + ")")
    return "\n".join(out)


def cell_centres_rz(case_dir: str | Path) -> np.ndarray:
    """(n, 2) axial z and radius r of the cell centres of a wedge case (the wedge is about the z axis,
    symmetric about the x-z plane: valvelut.pipeline.mesh), in OpenFOAM's cell order."""
    import pyvista

    case_dir = Path(case_dir)
    foam_file = case_dir / "case.foam"
    if not foam_file.exists():
        foam_file.touch()
    reader = pyvista.POpenFOAMReader(str(foam_file))
    reader.disable_all_patch_arrays()
    reader.enable_patch_array("internalMesh")
    reader.cell_to_point_creation = False
    mesh = reader.read()["internalMesh"]
    c = np.asarray(mesh.cell_centers().points, dtype=float)
    return np.column_stack([c[:, 2], np.hypot(c[:, 0], c[:, 1])])


def cell_map(source_rz: np.ndarray, target_rz: np.ndarray):
    """Linear interpolation from one cell set to another in the (z, r) plane: ``(index, weights)``
    arrays of shape (n_target, 3), so that ``(values[index] * weights).sum(1)`` (scalars) is the
    value at each target centre.  A target centre outside the source centres' hull (next to walls,
    where the centres of the finer mesh are nearer the wall) takes its nearest source cell."""
    from scipy.spatial import Delaunay, cKDTree

    scale = np.ptp(source_rz, axis=0)
    scale[scale == 0] = 1.0
    src, dst = source_rz / scale, target_rz / scale
    tri = Delaunay(src)
    simplex = tri.find_simplex(dst)
    index = np.zeros((len(dst), 3), dtype=int)
    weights = np.zeros((len(dst), 3))
    inside = simplex >= 0
    t = tri.transform[simplex[inside]]
    b = np.einsum("nij,nj->ni", t[:, :2], dst[inside] - t[:, 2])
    weights[inside] = np.column_stack([b, 1.0 - b.sum(1)])
    index[inside] = tri.simplices[simplex[inside]]
    _, near = cKDTree(src).query(dst[~inside])
    index[~inside, 0] = near
    weights[~inside, 0] = 1.0
    return index, weights


def _map_values(text: str, kind: str, index: np.ndarray, weights: np.ndarray) -> str:
    if kind == "scalar":
        v = np.array(text.split(), dtype=float)
        return "\n".join(f"{x:.9g}" for x in (v[index] * weights).sum(1))
    v = np.array([r.split() for r in re.findall(r"\(([^()]*)\)", text)], dtype=float)
    out = (v[index] * weights[..., None]).sum(1)
    return "\n".join("(" + " ".join(f"{c:.9g}" for c in row) + ")" for row in out)


def initialise_from(source_case: str | Path, case_dir: str | Path, dp_source: float, dp_new: float,
                    p_out_kinematic: float = 0.0, mapped: bool = False) -> list[str]:
    """Initial internal fields of ``case_dir`` (same mesh) from the latest solution of ``source_case``
    at another pressure drop, scaled to the new one (the flow pattern hardly changes with dp: Cd
    depends on the Reynolds number only, which changes by the root of the dp ratio): p - p_out by
    dp_new/dp_source, U, omega and nut by its square root, k by the ratio.  Boundary conditions stay
    the new case's.  Returns the fields initialised.

    ``mapped``: the source is another mesh of the same stroke (the coarse-mesh start): the fields
    are interpolated to this mesh's cell centres (:func:`cell_map`) before scaling.

    Measured (reference valve, refinement 2, kOmegaSST, 0.4 mm): 15 bar from the 12 bar solution
    stops after 210 iterations instead of 1,110 from rest, with Cd and force within 0.04 %."""
    src, dst = Path(source_case), Path(case_dir)
    times = _solution_times(src)
    if not times:
        raise ValveLutError(f"{src}: no solution to initialise from")
    last = times[-1]
    ratio = dp_new / dp_source
    factors = {"p": (ratio, p_out_kinematic), "U": (math.sqrt(ratio), 0.0), "k": (ratio, 0.0),
               "omega": (math.sqrt(ratio), 0.0), "nut": (math.sqrt(ratio), 0.0)}
    index = weights = None
    if mapped:
        index, weights = cell_map(cell_centres_rz(src), cell_centres_rz(dst))
    done = []
    for name, (f, off) in factors.items():
        s, d = last / name, dst / "0" / name
        if not (s.is_file() and d.is_file()):
            continue
        m = _INTERNAL.search(s.read_text())
        if not m or not m.group(1).startswith("nonuniform"):
            continue
        kind, n, body = m.group(2), m.group(3), m.group(4)
        if mapped:
            n = str(len(index))
            body = _map_values(body, kind, index, weights)
        new_internal = f"internalField nonuniform List<{kind}> {n}\n(\n{_scale_values(body, kind, f, off)}\n);"
        dtext = d.read_text()
        dtext = re.sub(r"internalField\s+uniform\s+[^;]+;", lambda _: new_internal, dtext, count=1)
        d.write_text(dtext)
        done.append(name)
    return done


def _bc(patches: dict, special: dict, wall: dict) -> dict:
    out = {}
    for name, p in patches.items():
        if p["type"] in ("wedge", "empty", "symmetry", "symmetryPlane", "cyclic"):
            out[name] = {"type": p["type"]}
        elif name in special:
            out[name] = special[name]
        else:
            out[name] = dict(wall)
    return out


def _write_fields(cfg, case_dir, patches, case, stroke, dp) -> None:
    pin, pout = case["p_inlet_kinematic"], case["p_outlet_kinematic"]
    zero = "uniform (0 0 0)"
    ramp = int(cfg["solver"]["ramp_iterations"])
    if ramp > 0:  # inlet pressure from p_out + 1 % dp to p_out + dp over `ramp` iterations (time = iteration)
        p0 = pout + 0.01 * (pin - pout)
        inlet_p = {"type": "uniformFixedValue", "uniformValue": f"table ((0 {p0:.10g}) ({ramp} {pin:.10g}))",
                   "value": f"uniform {p0:.10g}"}
    else:
        inlet_p = {"type": "fixedValue", "value": f"uniform {pin:.10g}"}
    U = {"dimensions": "[0 1 -1 0 0 0 0]", "internalField": zero,
         "boundaryField": _bc(patches,
                              {"inlet": {"type": "pressureInletOutletVelocity", "value": zero},
                               "outlet": {"type": "inletOutlet", "inletValue": zero, "value": zero}},
                              {"type": "noSlip"})}
    p = {"dimensions": "[0 2 -2 0 0 0 0]", "internalField": f"uniform {pout:.10g}",
         "boundaryField": _bc(patches,
                              {"inlet": inlet_p,
                               "outlet": {"type": "fixedValue", "value": f"uniform {pout:.10g}"}},
                              {"type": "zeroGradient"})}
    foam.write_dict(case_dir / "0" / "U", U, cls="volVectorField")
    foam.write_dict(case_dir / "0" / "p", p, cls="volScalarField")
    if case["turbulence"] != "kOmegaSST":
        return
    s = cfg["solver"]
    g = cfg["geometry"]
    q_est, _ = gap_reynolds_estimate(cfg, stroke, dp)
    a_in = Valve.from_config(cfg).inlet_area
    u0 = max(q_est / a_in, 1e-6)
    inten = s["turbulence_intensity"]
    length = s["turbulence_length_fraction"] * g["seat_diameter"]
    k0 = 1.5 * (inten * u0) ** 2
    w0 = math.sqrt(k0) / (C_MU ** 0.25 * length)
    case.update({"k_inlet": k0, "omega_inlet": w0, "mixing_length": length, "intensity": inten})
    k = {"dimensions": "[0 2 -2 0 0 0 0]", "internalField": f"uniform {k0:.6g}",
         "boundaryField": _bc(patches,
                              {"inlet": {"type": "turbulentIntensityKineticEnergyInlet", "intensity": inten,
                                         "value": f"uniform {k0:.6g}"},
                               "outlet": {"type": "inletOutlet", "inletValue": f"uniform {k0:.6g}",
                                          "value": f"uniform {k0:.6g}"}},
                              {"type": "kqRWallFunction", "value": f"uniform {k0:.6g}"})}
    om = {"dimensions": "[0 0 -1 0 0 0 0]", "internalField": f"uniform {w0:.6g}",
          "boundaryField": _bc(patches,
                               {"inlet": {"type": "turbulentMixingLengthFrequencyInlet", "mixingLength": length,
                                          "value": f"uniform {w0:.6g}"},
                                "outlet": {"type": "inletOutlet", "inletValue": f"uniform {w0:.6g}",
                                           "value": f"uniform {w0:.6g}"}},
                               {"type": "omegaWallFunction", "value": f"uniform {w0:.6g}"})}
    nut = {"dimensions": "[0 2 -1 0 0 0 0]", "internalField": "uniform 0",
           "boundaryField": _bc(patches,
                                {"inlet": {"type": "calculated", "value": "uniform 0"},
                                 "outlet": {"type": "calculated", "value": "uniform 0"}},
                                {"type": "nutkWallFunction", "value": "uniform 0"})}
    foam.write_dict(case_dir / "0" / "k", k, cls="volScalarField")
    foam.write_dict(case_dir / "0" / "omega", om, cls="volScalarField")
    foam.write_dict(case_dir / "0" / "nut", nut, cls="volScalarField")


def _write_constant(cfg, case_dir, turbulence) -> None:
    nu = cfg["fluid"]["viscosity"]
    foam.write_dict(case_dir / "constant" / "transportProperties",
                    {"transportModel": "Newtonian", "nu": f"[0 2 -1 0 0 0 0] {nu:.10g}"})
    if turbulence == "kOmegaSST":
        tp = {"simulationType": "RAS", "RAS": {"RASModel": "kOmegaSST", "turbulence": "on", "printCoeffs": "off"}}
    else:
        tp = {"simulationType": "laminar"}
    foam.write_dict(case_dir / "constant" / "turbulenceProperties", tp)


def _function_objects(cfg: dict) -> dict:
    rho, p_out = cfg["fluid"]["density"], cfg["outlet"]["pressure"]
    every = {"writeControl": "timeStep", "writeInterval": 1}
    fos = {
        FO_FORCES: {"type": "forces", "libs": ['"libforces.so"'], **every, "log": "false",
                    "patches": ["poppet"], "rho": "rhoInf", "rhoInf": rho, "pRef": p_out, "CofR": "(0 0 0)"},
        "solverInfo": {"type": "solverInfo", "libs": ['"libutilityFunctionObjects.so"'], **every,
                       "fields": ["U", "p"], "writeResidualFields": "no"},
        "pMinMax": {"type": "fieldMinMax", "libs": ['"libfieldFunctionObjects.so"'], **every, "log": "false",
                    "fields": ["p"], "mode": "magnitude", "location": "false"},
    }
    for name, patch, op, fld in (("flowInlet", "inlet", "sum", "phi"), ("flowOutlet", "outlet", "sum", "phi"),
                                 ("pInlet", "inlet", "areaAverage", "p"), ("pOutlet", "outlet", "areaAverage", "p")):
        fos[name] = {"type": "surfaceFieldValue", "libs": ['"libfieldFunctionObjects.so"'], **every, "log": "false",
                     "writeFields": "false", "regionType": "patch", "name": patch, "operation": op, "fields": [fld]}
    return fos


def write_control_dict(cfg: dict, case_dir: str | Path, stop_at: str = "endTime", write_every: int | None = None,
                       keep: int = 0, write_format: str = "ascii") -> Path:
    """controlDict of a case: ``max_iterations`` steps, written at the end, or every ``write_every``
    steps keeping the last ``keep`` solutions (purgeWrite; the running-mean monitor uses that to end
    on the solution of the iteration its rule stopped at, whenever the solver saw the stop).
    ``write_format`` "binary" for those checkpoints (the monitor converts the one it keeps back to
    ASCII, :func:`to_ascii`): ASCII checkpoints every 10 iterations cost 6-8 % of the solver time."""
    n = int(cfg["solver"]["max_iterations"])
    if write_format not in ("ascii", "binary"):
        raise ValveLutError(f"write_format must be ascii or binary, got {write_format!r}")
    cd = {"application": "simpleFoam", "startFrom": "startTime", "startTime": 0, "stopAt": stop_at,
          "endTime": n, "deltaT": 1, "writeControl": "timeStep", "writeInterval": write_every or n, "purgeWrite": keep,
          "writeFormat": write_format, "writePrecision": 10, "writeCompression": "off", "timeFormat": "general",
          "timePrecision": 8, "runTimeModifiable": "true", "functions": _function_objects(cfg)}
    return foam.write_dict(Path(case_dir) / "system" / "controlDict", cd)


TEMPLATE = paths.case_template()


def _template(name: str) -> dict:
    """A dictionary of the case template ``cases/template/system/<name>`` (parsed by PyFoam)."""
    path = TEMPLATE / "system" / name
    if not path.is_file():
        raise ValveLutError(f"{path}: case template file missing")
    return foam.read_dict(path).content


def _write_schemes(case_dir, turbulence) -> None:
    """fvSchemes of the case template, as is (laminar cases ignore the k/omega entries)."""
    foam.write_dict(case_dir / "system" / "fvSchemes", _template("fvSchemes"))


def _write_solution(cfg, case_dir, turbulence) -> None:
    """fvSolution of the case template with the relaxation and correctors of the valve file."""
    s = cfg["solver"]
    d = _template("fvSolution")
    d["SIMPLE"]["nNonOrthogonalCorrectors"] = int(s["non_orthogonal_correctors"])
    d["solvers"]["p"]["relTol"] = s["p_relative_tolerance"]
    d["relaxationFactors"]["fields"]["p"] = s["relax_p"]
    eqs = d["relaxationFactors"]["equations"]
    eqs["U"] = s["relax_U"]
    key = '"(k|omega)"'
    if turbulence == "kOmegaSST":
        eqs[key] = s["relax_turbulence"]
    elif key in eqs:
        del eqs[key]
    foam.write_dict(case_dir / "system" / "fvSolution", d)


TRANSIENT_SCHEMES = ("backward", "Euler")


def check_transient(duration: float, max_co: float, ddt: str) -> None:
    """ValveLutError (one line) unless the transient settings are usable."""
    if not (isinstance(duration, (int, float)) and math.isfinite(duration) and duration > 0):
        raise ValveLutError(f"transient duration must be a finite time > 0 s, got {duration!r}")
    if not (isinstance(max_co, (int, float)) and math.isfinite(max_co) and 0 < max_co <= 5):
        raise ValveLutError(f"transient max_co must be in (0, 5], got {max_co!r}")
    if ddt not in TRANSIENT_SCHEMES:
        raise ValveLutError(f"transient ddt must be one of {', '.join(TRANSIENT_SCHEMES)}, got {ddt!r}")


def make_transient(cfg: dict, case_dir: str | Path, duration: float, max_co: float = 1.0,
                   ddt: str = "backward") -> dict:
    """Turn a laminar case made by :func:`setup` (started from a steady solution: no ramp) into a
    pimpleFoam case that runs ``duration`` seconds of physical time at Courant number ``max_co``
    (adjustable time step), for the time mean of a flow that has no steady solution.

    The same function objects as the steady case write every time step (their first column is the
    time); only the final fields are written.  fvSchemes: the case template's with a ``ddt`` time
    scheme and without ``bounded`` (a steady-state correction); fvSolution: PISO (one outer
    corrector, two pressure correctors), no relaxation, final tolerances 1e-7 (p) and 1e-8 (U).  The first time step
    is a fifth of the Courant limit in the gap at the orifice velocity sqrt(2 dp / rho).  Returns
    (and adds to ``case.json`` as ``transient``) the settings."""
    case_dir = Path(case_dir)
    case = json.loads((case_dir / "case.json").read_text())
    if case.get("turbulence") != "laminar":
        raise ValveLutError(f"{case_dir}: a transient case must be laminar (set up with solver.turbulence = laminar), "
                            f"got {case.get('turbulence')!r}")
    check_transient(duration, max_co, ddt)
    info = _mesh_info(case_dir)
    n_gap = int(info.get("cells_across_gap") or cfg["mesh"]["cells_across_gap"])
    u_jet = math.sqrt(2.0 * case["pressure_drop"] / case["density"])
    dt0 = 0.2 * max_co * float(case["gap"]) / n_gap / u_jet
    cd = {"application": "pimpleFoam", "startFrom": "startTime", "startTime": 0, "stopAt": "endTime",
          "endTime": f"{duration:.10g}", "deltaT": f"{dt0:.6g}", "writeControl": "adjustableRunTime",
          "writeInterval": f"{duration:.10g}", "purgeWrite": 0, "writeFormat": "ascii", "writePrecision": 10,
          "writeCompression": "off", "timeFormat": "general", "timePrecision": 10, "runTimeModifiable": "true",
          "adjustTimeStep": "yes", "maxCo": max_co, "maxDeltaT": 1, "functions": _function_objects(cfg)}
    foam.write_dict(case_dir / "system" / "controlDict", cd)
    path = foam.write_dict(case_dir / "system" / "fvSchemes", _template("fvSchemes"))
    text = re.sub(r"\bsteadyState\b", ddt, path.read_text())
    path.write_text(re.sub(r"\bbounded\s+Gauss\b", "Gauss", text))
    sol = _template("fvSolution")
    p = dict(sol["solvers"]["p"], relTol=0.01, tolerance=1e-7)
    u = {"solver": "smoothSolver", "smoother": "symGaussSeidel", "tolerance": 1e-8, "relTol": 0}
    sol = {"solvers": {"p": p, "pFinal": dict(p, relTol=0), "U": dict(u, relTol=0.1), "UFinal": u},
           "PIMPLE": {"momentumPredictor": "yes", "nOuterCorrectors": 1, "nCorrectors": 2,
                      "nNonOrthogonalCorrectors": int(cfg["solver"]["non_orthogonal_correctors"])}}
    foam.write_dict(case_dir / "system" / "fvSolution", sol)
    settings = {"duration": duration, "max_co": max_co, "ddt": ddt, "delta_t0": dt0, "u_orifice": u_jet}
    case["transient"] = settings
    (case_dir / "case.json").write_text(json.dumps(case, indent=1))
    return settings


# ------------------------------------------------------------------------------------ .dat files

class DatFile:
    """Incremental reader of an OpenFOAM function-object .dat file; columns by header name."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self.offset = 0
        self.columns: list[str] | None = None
        self.rows: list[list[float]] = []

    def update(self) -> int:
        """Read complete new lines; returns the number of new rows."""
        if not self.path.is_file():
            return 0
        with open(self.path, "rb") as fh:
            fh.seek(self.offset)
            data = fh.read()
        end = data.rfind(b"\n")
        if end < 0:
            return 0
        self.offset += end + 1
        new = 0
        for line in data[:end].decode(errors="replace").splitlines():
            s = line.strip()
            if not s:
                continue
            if s.startswith("#"):
                toks = [_strip_group(t) for t in s.lstrip("#").split()]
                if toks and toks[0] == "Time":
                    self.columns = toks
                continue
            vals = []
            for t in s.split():
                try:
                    vals.append(float(_strip_group(t)))
                except ValueError:
                    vals.append(float("nan"))
            self.rows.append(vals)
            new += 1
        return new

    def column(self, name: str) -> np.ndarray:
        if self.columns is None or name not in self.columns:
            raise KeyError(f"{self.path}: no column {name!r} (header {self.columns})")
        i = self.columns.index(name)
        return np.array([r[i] if i < len(r) else np.nan for r in self.rows], dtype=float)

    def times(self) -> np.ndarray:
        return np.array([r[0] for r in self.rows], dtype=float)


def _strip_group(tok: str) -> str:
    """'(total_x' -> 'total_x', 'total_z)' -> 'total_z', 'sum(phi)' unchanged (v1912 vector groups)."""
    while tok.startswith("(") and tok.count("(") > tok.count(")"):
        tok = tok[1:]
    while tok.endswith(")") and tok.count(")") > tok.count("("):
        tok = tok[:-1]
    return tok


def _fo_file(case_dir: Path, fo: str, fname: str) -> Path:
    """postProcessing/<fo>/<startTime>/<fname> (the newest start-time folder)."""
    base = case_dir / "postProcessing" / fo
    if base.is_dir():
        dirs = sorted((d for d in base.iterdir() if d.is_dir()), key=lambda d: _num(d.name))
        if dirs:
            return dirs[-1] / fname
    return base / "0" / fname


def _num(s: str) -> float:
    try:
        return float(s)
    except ValueError:
        return -1.0


class CaseReader:
    """All monitored series of a running or finished case, aligned on iteration number."""

    def __init__(self, case_dir: str | Path, scale: float = 1.0):
        self.case_dir = Path(case_dir)
        self.scale = scale
        self.files: dict[tuple[str, str], DatFile] = {}

    def _file(self, fo: str, fname: str) -> DatFile:
        key = (fo, fname)
        f = self.files.get(key)
        if f is None or not f.path.is_file():
            path = _fo_file(self.case_dir, fo, fname)
            if f is None or path != f.path:
                f = DatFile(path)
                self.files[key] = f
        return f

    def update(self) -> None:
        for fo, fname, _, _ in SERIES.values():
            self._file(fo, fname)
        self._file("solverInfo", "solverInfo.dat")
        for f in self.files.values():
            f.update()

    def series(self) -> dict[str, np.ndarray]:
        """Iteration-aligned arrays: 'iteration' + SERIES names (flows with sign: in > 0, out > 0)."""
        cols, times = {}, {}
        for name, (fo, fname, col, sign) in SERIES.items():
            f = self._file(fo, fname)
            try:
                cols[name] = sign * f.column(col)
                times[name] = f.times()
            except KeyError:
                if name in REQUIRED:
                    return {}
        n = min(len(v) for v in cols.values()) if cols else 0
        out = {"iteration": times["flow_in"][:n] if n else np.array([])}
        for name, v in cols.items():
            out[name] = v[:n]
        return out

    def residuals(self) -> dict[str, float]:
        f = self._file("solverInfo", "solverInfo.dat")
        out = {}
        if f.columns and f.rows:
            last = f.rows[-1]
            for i, c in enumerate(f.columns):
                if c.endswith("_initial") and i < len(last):
                    out[c[: -len("_initial")]] = last[i]
        return out


def final_residuals(reader: "CaseReader") -> dict:
    """``residual_p``, ``residual_U`` and all ``residuals`` (initial ones of the last iteration or time
    step) of a run, for its solve.json.  U: the (r, z) components (Ux, Uz); the tangential Uy of a
    wedge is ~0 and its normalised residual is noise."""
    res = reader.residuals()
    res_u = [v for k, v in res.items() if k in ("Ux", "Uz")] or [v for k, v in res.items() if k.startswith("U")]
    return {"residual_p": res.get("p", float("nan")), "residual_U": max(res_u) if res_u else float("nan"),
            "residuals": res}


# ------------------------------------------------------------------------------------ monitor

def spread(a: np.ndarray) -> float:
    """Relative max-min spread of a series (inf when its mean is 0 but it varies)."""
    a = np.asarray(a, dtype=float)
    if a.size == 0 or not np.all(np.isfinite(a)):
        return float("inf")
    rng = float(a.max() - a.min())
    m = abs(float(a.mean()))
    if m == 0.0:
        return 0.0 if rng == 0.0 else float("inf")
    return rng / m


@dataclass
class Verdict:
    action: str  # continue | stop (settled) | fail
    status: str = "running"
    reason: str = ""
    spreads: dict = field(default_factory=dict)


@dataclass
class Limits:
    min_iterations: int
    window: int
    tolerance: float
    max_spread: float
    max_imbalance: float = 0.5
    ramp: int = 0  # iterations of the inlet pressure ramp (nothing is judged settled before ramp + window)
    force_limit: float = float("inf")  # N in the wedge's own units (unscaled)
    pressure_limit: float = float("inf")  # kinematic

    @classmethod
    def from_cfg(cls, cfg: dict, case: dict | None = None) -> "Limits":
        s = cfg["solver"]
        lim = cls(int(s["min_iterations"]), int(s["window"]), float(s["tolerance"]), float(s["max_spread"]),
                  float(s["max_imbalance"]), int(s["ramp_iterations"]))
        if case:
            dp = case["pressure_drop"]
            rc = cfg["geometry"]["chamber_diameter"] / 2
            lim.force_limit = FORCE_LIMIT_FACTOR * dp * math.pi * rc ** 2 / case.get("wedge_scale", 1.0)
            lim.pressure_limit = PRESSURE_LIMIT_FACTOR * (dp + abs(case.get("outlet_pressure", 0.0))) / case["density"]
        return lim


def window_spreads(s: dict[str, np.ndarray], window: int) -> dict[str, float]:
    w = slice(-window, None)
    dp = s["p_in"][w] - s["p_out"][w]
    out = {"flow": spread(s["flow_in"][w]), "dp": spread(dp), "force": spread(s["force_z"][w])}
    with np.errstate(divide="ignore", invalid="ignore"):
        cd = s["flow_in"][w] / np.sqrt(np.abs(dp))
    out["cd"] = spread(cd)
    return out


def judge(s: dict[str, np.ndarray], lim: Limits) -> Verdict:
    """Verdict on a running case from its iteration-aligned series (see the module docstring)."""
    if not s or len(s.get("iteration", [])) == 0:
        return Verdict("continue")
    it = s["iteration"]
    for name, v in s.items():
        if name == "iteration":
            continue
        bad = ~np.isfinite(v)
        if bad.any():
            i = int(np.argmax(bad))
            return Verdict("fail", "failed", f"non-finite {name} at iteration {it[i]:g} (diverged)")
    f_abs = np.abs(s["force_z"])
    if f_abs.max() > lim.force_limit:
        i = int(np.argmax(f_abs > lim.force_limit))
        return Verdict("fail", "failed", f"absurd poppet force {s['force_z'][i]:.3g} N (wedge) at iteration "
                                         f"{it[i]:g} > limit {lim.force_limit:.3g} N (diverged)")
    for name in ("p_min", "p_max"):
        if name in s and np.abs(s[name]).max() > lim.pressure_limit:
            i = int(np.argmax(np.abs(s[name]) > lim.pressure_limit))
            return Verdict("fail", "failed", f"absurd pressure {name}={s[name][i]:.3g} m2/s2 at iteration "
                                             f"{it[i]:g} (diverged)")
    n = len(it)
    if it[-1] >= max(lim.min_iterations, lim.ramp + lim.window) and n >= lim.window:
        w = slice(-lim.window, None)
        with np.errstate(divide="ignore", invalid="ignore"):
            imb = np.abs((s["flow_in"][w] - s["flow_out"][w]) / s["flow_in"][w])
        if np.all(imb > lim.max_imbalance) and imb[-1] > imb[0]:
            return Verdict("fail", "failed", f"flow imbalance {imb[-1]:.3g} growing at iteration {it[-1]:g} "
                                             f"(diverged)")
        sp = window_spreads(s, lim.window)
        if max(sp["flow"], sp["dp"], sp["force"]) < lim.tolerance:
            return Verdict("stop", "converged", "", sp)
        return Verdict("continue", "running", "", sp)
    return Verdict("continue")


def final_verdict(s: dict[str, np.ndarray], lim: Limits) -> Verdict:
    """Verdict when the iteration budget is used up (no divergence found)."""
    v = judge(s, lim)
    if v.action in ("fail", "stop"):
        return v
    if not s or len(s["iteration"]) < lim.window:
        n = len(s["iteration"]) if s else 0
        return Verdict("fail", "failed", f"only {n} iterations written (< window {lim.window})")
    sp = window_spreads(s, lim.window)
    worst = max(sp["flow"], sp["dp"], sp["force"])
    if worst < lim.tolerance:
        return Verdict("stop", "converged", "", sp)
    if worst < lim.max_spread:
        return Verdict("stop", "averaged", f"not settled; window-averaged (max spread {worst:.3g})", sp)
    return Verdict("fail", "failed", f"did not settle: max spread {worst:.3g} over the last {lim.window} "
                                     f"iterations >= solver.max_spread {lim.max_spread:g}", sp)


def window_means(s: dict[str, np.ndarray], window: int) -> dict[str, float]:
    w = slice(-window, None)
    out = {k: float(np.mean(v[w])) for k, v in s.items() if k != "iteration" and len(v)}
    if "p_min" in s and len(s["p_min"]):
        out["p_min_window"] = float(np.min(s["p_min"][w]))
    return out


# ------------------------------------------------------------------------------------ run

def request_stop(case_dir: str | Path) -> None:
    """Set ``stopAt writeNow`` in the case's controlDict (simpleFoam re-reads it and stops cleanly)."""
    path = Path(case_dir) / "system" / "controlDict"
    text = path.read_text()
    new = re.sub(r"\bstopAt\s+\w+\s*;", "stopAt writeNow;", text, count=1)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(new)
    tmp.replace(path)


@dataclass
class MonitorEnd:
    """How a monitored solver run ended (:func:`monitor`)."""
    stop_requested: bool = False  # the monitor asked the solver to write and stop (stopAt writeNow)
    killed: bool = False  # terminated: a failing verdict, or a stop not honoured within STOP_GRACE
    timed_out: bool = False  # the wall-clock limit asked for the stop
    failure: "Verdict | None" = None  # the failing verdict that ended it


def monitor(proc, case_dir: str | Path, reader: "CaseReader", decide, timeout: float = 0.0) -> MonitorEnd:
    """Poll a running solver (``proc`` from :func:`valvelut.pipeline.foam.popen`) until it exits: every
    ``POLL`` s read its .dat files and call ``decide(series)``, which returns None (go on), "stop"
    (ask it to write its fields and stop: ``stopAt writeNow``) or a failing :class:`Verdict`
    (terminate it).  A stop not honoured within ``STOP_GRACE`` s is enforced by terminating;
    ``timeout`` > 0 s of wall clock asks for the stop as well.  The one polling loop of both stop
    rules (:func:`run_window`, :func:`valvelut.pipeline.study.run_case`)."""
    end = MonitorEnd()
    t0 = time.time()
    asked = None
    try:
        while proc.poll() is None:
            time.sleep(POLL)
            reader.update()
            if asked is not None:
                if time.time() - asked > STOP_GRACE:
                    proc.terminate()
                    end.killed = True
                continue
            if timeout and time.time() - t0 > timeout:
                end.timed_out = True
                request_stop(case_dir)
                asked, end.stop_requested = time.time(), True
                continue
            s = reader.series()
            if not s:
                continue
            act = decide(s)
            if act == "stop":
                request_stop(case_dir)
                asked, end.stop_requested = time.time(), True
            elif isinstance(act, Verdict):
                end.failure = act
                proc.terminate()
                end.killed = True
                break
    finally:
        foam.finish(proc)
        if end.killed or proc.returncode != 0:
            # a solver terminated (or crashed) while writing leaves a half-written time folder
            drop_incomplete_times(case_dir)
    return end


_END_DIVIDER = b"// " + b"*" * 73 + b" //"


def drop_incomplete_times(case_dir: str | Path) -> list[Path]:
    """Remove the solution time folders (> 0) of ``case_dir`` and of its ``processor*`` folders that
    a solver stopped mid-write left incomplete: one without a field file of the case's initial
    folder ``0`` (the fields the case solves for), or with a field file that lacks OpenFOAM's closing
    divider (cut off).  Returns the removed folders (readers would otherwise fail on them, or worse,
    start another case from a truncated field)."""
    case_dir = Path(case_dir)
    removed = []
    for root in [case_dir, *sorted(case_dir.glob("processor*"))]:
        zero = root / "0"
        if not zero.is_dir():
            continue
        need = [f.name for f in zero.iterdir() if f.is_file() and not f.name.endswith(".orig")]
        for t in _solution_times(root):
            if not all(_field_complete(t, name) for name in need):
                shutil.rmtree(t)
                removed.append(t)
    return removed


def _field_complete(time_dir: Path, name: str) -> bool:
    f = time_dir / name
    if not f.is_file():
        return (time_dir / (name + ".gz")).is_file()  # compressed: present is all that is checked
    with open(f, "rb") as fh:
        fh.seek(max(0, f.stat().st_size - 400))
        return _END_DIVIDER in fh.read()


def run(cfg: dict, case_dir: str | Path) -> dict:
    """Run a case made by :func:`setup`: ``solver.stop_rule`` "mean" hands it to
    :func:`valvelut.pipeline.study.run_case` (running-mean rule for oscillating cases), "window" to
    :func:`run_window` below."""
    case_dir = Path(case_dir)
    if not (case_dir / "case.json").is_file() or not (case_dir / "system" / "controlDict").is_file():
        raise ValveLutError(f"{case_dir}: not a case made by valvelut.pipeline.solve.setup (case.json/controlDict missing)")
    if cfg["solver"].get("stop_rule", "window") == "mean":
        from valvelut.pipeline import study

        return study.run_case(cfg, case_dir)
    return run_window(cfg, case_dir)


def run_window(cfg: dict, case_dir: str | Path) -> dict:
    """Run simpleFoam on a case made by :func:`setup` under the convergence monitor.

    Returns (and writes ``case_dir/solve.json``) status (converged / averaged / failed), reason,
    iterations, wall_time, final initial residuals, window spreads and window means.
    """
    case_dir = Path(case_dir)
    cpath = case_dir / "case.json"
    if not cpath.is_file() or not (case_dir / "system" / "controlDict").is_file():
        raise ValveLutError(f"{case_dir}: not a case made by valvelut.pipeline.solve.setup (case.json/controlDict missing)")
    if not (case_dir / "constant" / "polyMesh" / "boundary").is_file():
        raise ValveLutError(f"{case_dir}: mesh missing (constant/polyMesh/boundary)")
    case = json.loads(cpath.read_text())
    _clean_results(case_dir)
    write_control_dict(cfg, case_dir)
    # timeStampMaster with fileModificationSkew 10 s: age the file so the later edit is seen at once
    old = time.time() - 3600
    os.utime(case_dir / "system" / "controlDict", (old, old))
    lim = Limits.from_cfg(cfg, case)
    reader = CaseReader(case_dir)
    nproc = int(cfg["solver"]["processes"])
    if nproc > 1:
        _decompose(case_dir, nproc)
    t0 = time.time()
    proc, log = foam.popen("simpleFoam", case_dir, parallel=nproc)
    verdict = Verdict("continue")
    stop_at = None
    timeout = float(cfg["solver"].get("timeout", 0.0) or 0.0)

    def decide(s):
        nonlocal verdict, stop_at
        v = judge(s, lim)
        if v.action == "stop":
            verdict, stop_at = v, float(s["iteration"][-1])
            return "stop"
        if v.action == "fail":
            verdict = v
            return v
        return None

    end = monitor(proc, case_dir, reader, decide, timeout)
    killed, timed_out = end.killed, end.timed_out
    wall = time.time() - t0
    reader.update()
    s = reader.series()
    rc = proc.returncode
    if verdict.action != "fail":
        if rc != 0 and not killed:
            verdict = Verdict("fail", "failed", f"simpleFoam crashed (exit {rc}): {foam._last_error(log)}")
            # a crash can come with a last row of finite numbers: still failed
        elif verdict.action == "stop":
            fv = judge(s, lim)  # re-judge with the rows written while stopping
            if fv.action == "fail":
                verdict = fv
            elif stop_at is not None and s:
                # statistics over the window the decision was taken on (the 1-2 rows written while
                # stopping would shift it and could nudge a spread over the tolerance)
                keep = s["iteration"] <= stop_at
                s = {k: v[keep] for k, v in s.items()}
                verdict.spreads = window_spreads(s, lim.window)
        else:
            verdict = final_verdict(s, lim)
            if timed_out:
                verdict.reason = (f"wall-clock limit solver.timeout={timeout:g} s reached; " + verdict.reason).rstrip("; ")
    if verdict.status in ("converged", "averaged") and s:
        means = window_means(s, lim.window)
        imb = (means["flow_in"] - means["flow_out"]) / means["flow_in"] if means["flow_in"] else float("inf")
        if not abs(imb) < FINAL_IMBALANCE:
            verdict = Verdict("fail", "failed", f"flow imbalance {imb:.3g} of the window means >= "
                                                f"{FINAL_IMBALANCE:g}", verdict.spreads)
    n_it = int(s["iteration"][-1]) if s and len(s["iteration"]) else 0
    n_it = max(n_it, _last_log_time(log))  # .dat rows are buffered: a crash can lose the last ones
    window = min(lim.window, len(s["iteration"])) if s else 0
    means = window_means(s, window) if window else {}
    out = {
        "status": verdict.status, "converged": verdict.status != "failed", "reason": verdict.reason,
        "iterations": n_it, "wall_time": wall, "returncode": rc, "stopped_by_monitor": end.stop_requested,
        **final_residuals(reader), "window": window,
        "spread_flow": verdict.spreads.get("flow", float("nan")),
        "spread_dp": verdict.spreads.get("dp", float("nan")),
        "spread_force": verdict.spreads.get("force", float("nan")),
        "spread_cd": verdict.spreads.get("cd", float("nan")),
        "means": means, "turbulence": case["turbulence"], "pressure_drop": case["pressure_drop"],
        "stroke": case["stroke"], "latest_time": _latest_time(case_dir),
    }
    if nproc > 1 and out["status"] != "failed":
        foam.run("reconstructPar", case_dir, ["-latestTime"], check=False)
        out["latest_time"] = _latest_time(case_dir)
    (case_dir / "solve.json").write_text(json.dumps(out, indent=1, default=float))
    return out


def _decompose(case_dir: Path, n: int) -> None:
    # Debian's scotch/metis are stubs here: simple decomposition along x (radial)
    foam.write_dict(case_dir / "system" / "decomposeParDict",
                    {"numberOfSubdomains": n, "method": "simple",
                     "simpleCoeffs": {"n": f"({n} 1 1)", "delta": 0.001}})
    foam.run("decomposePar", case_dir, ["-force"])


def _last_log_time(log: Path) -> int:
    try:
        with open(log, "rb") as fh:
            fh.seek(max(0, Path(log).stat().st_size - 20000))
            tail = fh.read().decode(errors="replace")
    except OSError:
        return 0
    times = re.findall(r"^Time = ([0-9.eE+-]+)\s*$", tail, flags=re.M)
    return int(float(times[-1])) if times else 0


def _latest_time(case_dir: Path) -> float:
    times = [_num(p.name) for p in case_dir.iterdir() if p.is_dir() and _num(p.name) >= 0]
    return max(times) if times else 0.0
