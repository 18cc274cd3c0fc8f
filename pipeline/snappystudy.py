"""The 3-D snappyHexMesh body (:mod:`valvelut.pipeline.snappy`) against the 2-D wedge at one point
(:func:`compare_3d`).
"""
from __future__ import annotations

import hashlib
import json
import math
import time
from pathlib import Path

from valvelut import config as vconfig
from valvelut.pipeline import post, snappy
from valvelut.pipeline.case import setup
from valvelut.pipeline.monitor import cpu_time
from valvelut.pipeline.runner import run_case
from valvelut.pipeline.studyrun import (MESH_SPEC, RESULTS, mesh_is_current, point_extra, run_point, slim, point_tag,
                                        with_overrides, write_json)


def _files_digest(folder) -> str:
    """12 hex digits of the STL files of ``folder`` (names and contents): imported surfaces that change
    make another mesh."""
    h = hashlib.sha256()
    for f in sorted(Path(folder).glob("*.stl")):
        h.update(f.name.encode())
        h.update(f.read_bytes())
    return h.hexdigest()[:12]


def compare_3d(cfg: dict, stroke: float, dp: float, background: float = 1.0e-3, gap_level: int = 3,
               out: str | Path | None = None, root: str | Path | None = None, processes: int | None = None,
               ring_margin: float | None = None, feature_level: int | None = None, layers: int = 0,
               body: str = "quarter", eccentricity: float = 0.0, surfaces: str | Path | None = None,
               surface_scale: float = 1.0, location=None, log=print) -> dict:
    """The 3-D snappyHexMesh body (:mod:`valvelut.pipeline.snappy`: quarter, or half / full with an eccentric
    poppet) against the 2-D wedge at one point, same turbulence model, same set-up, stop rule and
    post-processing.  CPU time = wall x MPI ranks.  Half and full bodies also give the lateral force
    on the poppet (``force_lateral``, N, +x = the side the poppet is moved to).  ``surfaces``: the 3-D
    body from CAD surfaces (:func:`valvelut.pipeline.snappy.import_surfaces`) against the valve file's wedge."""
    snappy.check_body(cfg, stroke, body, eccentricity)  # before any case runs

    root = Path(root) if root else RESULTS / "snappy"
    wedge = run_point(cfg, stroke, dp, root / "wedge" / point_tag(stroke, dp))
    log(f"3d: wedge cd={wedge['cd']:.4f} F={wedge['force_axial']:.2f} cells={wedge['cells']} "
        f"t={wedge['wall_time']:.0f}s ({wedge['turbulence']})")
    nproc = processes or int(cfg["solver"]["processes"])
    c3 = with_overrides(cfg, {"solver.turbulence": wedge["turbulence"], "solver.processes": nproc})
    mtag = (f"mesh_bg{background * 1e3:.2f}mm_l{gap_level}" + (f"_m{ring_margin * 1e3:.2f}mm" if ring_margin else "")
            + (f"_layers{layers}" if layers else "") + (f"_{body}" if body != "quarter" else "")
            + (f"_e{eccentricity * 1e6:.0f}um" if eccentricity else "")
            + (f"_cad-{_files_digest(surfaces)}" if surfaces is not None else ""))
    mdir = root / mtag / point_tag(stroke, dp)
    t0 = time.time()

    spec3 = json.loads(json.dumps(vconfig.cfd_spec(c3), default=str))
    mspec = {"stroke": stroke, "geometry": spec3.get("geometry"), "background": background, "gap_level": gap_level,
             "ring_margin": ring_margin, "feature_level": feature_level, "layers": layers,
             "body": body, "eccentricity": eccentricity,
             "surfaces": None if surfaces is None else {"digest": _files_digest(surfaces), "scale": surface_scale,
                                                        "location": None if location is None else list(location)}}
    if not mesh_is_current(mdir, mspec):
        minfo = snappy.build(c3, stroke, mdir, background=background, gap_level=gap_level,
                             ring_margin=ring_margin, feature_level=feature_level, layers=layers,
                             body=body, eccentricity=eccentricity, surfaces=surfaces,
                             surface_scale=surface_scale, location=location)
        write_json(mdir / MESH_SPEC, mspec)
    else:
        minfo = json.loads((mdir / "mesh.json").read_text())
    t_mesh = time.time() - t0
    log(f"3d: snappy mesh {minfo['cells']} cells, checkMesh ok={minfo['check_mesh_ok']}, "
        f"volume {minfo['volume']:.4g} vs {minfo['volume_expected']:.4g} m3, {minfo.get('mesh_time', t_mesh):.0f}s")
    case = mdir.parent / (mdir.name + "_case")
    if (case / "point.json").is_file() and (case / "solve.json").is_file():  # finished before: reuse
        info = json.loads((case / "solve.json").read_text())
    else:
        setup(c3, mdir, dp, case)
        info = run_case(c3, case)
    p3 = post.point(c3, case)
    p3.update(point_extra(c3, p3, info))
    # CPU seconds from the solver logs (ExecutionTime; wall clock is meaningless on a shared machine)
    cpu2 = cpu_time(root / "wedge" / point_tag(stroke, dp) / "case") * int(cfg["solver"]["processes"])
    cpu3 = cpu_time(case) * nproc
    rec = {"stroke": stroke, "pressure_drop": dp, "turbulence": wedge["turbulence"],
           "wedge": slim(wedge), "snappy": slim(p3), "mesh_3d": minfo,
           "d_cd": (p3["cd"] - wedge["cd"]) / wedge["cd"],
           "d_force": (p3["force_axial"] - wedge["force_axial"]) / wedge["force_axial"],
           "d_flow_force": (p3["flow_force"] - wedge["flow_force"]) / abs(wedge["flow_force"]),
           "cpu_wedge": cpu2, "cpu_3d": cpu3, "cpu_ratio": cpu3 / cpu2, "processes_3d": nproc,
           "iterations_wedge": wedge["iterations"], "iterations_3d": p3["iterations"],
           "per_iteration_ratio": (cpu3 / max(p3["iterations"], 1)) / (cpu2 / max(wedge["iterations"], 1)),
           "body": body, "eccentricity": eccentricity, "force_lateral": None}
    if body != "quarter":  # the quarter's lateral integrals are zero by its symmetry, not measured
        means = json.loads((case / "solve.json").read_text()).get("means") or {}
        scale = float(minfo["scale_to_360"])
        fx = float(means.get("force_x", float("nan"))) * scale
        fy = float(means.get("force_y", float("nan"))) * scale if body == "full" else 0.0  # half: symy
        rec["force_lateral"] = {"x": fx, "y": fy, "magnitude": math.hypot(fx, fy),
                                "per_axial": math.hypot(fx, fy) / abs(p3["force_axial"])}
        log(f"3d: lateral force {fx:+.3f} N along x, {fy:+.3f} N along y "
            f"({100 * rec['force_lateral']['per_axial']:.2f} % of the axial force)")
    log(f"3d: snappy cd={p3['cd']:.4f} ({100 * rec['d_cd']:+.2f} %) F={p3['force_axial']:.2f} "
        f"({100 * rec['d_force']:+.2f} %) cpu {cpu3:.0f}s vs {cpu2:.0f}s = {rec['cpu_ratio']:.0f}x")
    if out:
        write_json(out, rec)
    return rec
