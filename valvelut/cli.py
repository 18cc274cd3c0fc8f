"""``valvelut`` command line.

Contract (see ../shared/DESIGN.md): every error a user can cause prints one line on stderr naming
the key/column/file and the bad value and exits with status 2, without a traceback and without
leaving a partial output file; a computation that failed (valvelut.errors.CaseFailedError: a
diverged or crashed CFD case, a mesh failing its checks, a solver that did not converge) prints
one line too and exits with status 3.  The classes and codes: valvelut/errors.py.

Building the parser imports no numpy/scipy/h5py (tests/core/test_errors.py): a command's
implementation is imported when that command runs.  The commands:

- here: ``config``, ``cfd ...`` (the steps the Snakefile runs: geometry, mesh,
  solve, post, lut) and ``run`` (the whole workflow through Snakemake);
- ``simulate``, ``transient``, ``stability`` (``valvelut.lumped.commands``) and ``loop``, ``synth``
  (``valvelut.lumped.loop.cli``): options in ``valvelut.cli_args``, handlers imported on dispatch;
- ``valvelut.pipeline.lut_cli``: ``inspect``, ``export``, ``fields``;
- ``valvelut.pipeline.study_cli``: ``study`` (mesh study, flow models, 3-D check); both modules
  are light (their handlers import the pipeline when they run) and offer ``register(subparsers)``.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from . import __version__, cli_args, config, parts, paths
from .errors import ConfigError, ValveLutError
from .io import check_output_dir, check_output_file, read_json, write_json
from .pipeline import lut_cli, study_cli

# ----------------------------------------------------------------- config

RELIEF_SECTIONS = ("poppet", "spring", "damping", "friction", "outlet", "hydraulics", "sensor")


def cmd_config(args) -> int:
    cfg = config.load(args.valve, args.set)
    if args.schema:
        rows = parts.describe_parts() if args.parts else config.describe()
        if args.table:
            print(schema_table(rows))
        else:  # JSON: the sections' keys, then every part kind's (a part's nan default: null)
            rows = rows if args.parts else rows + parts.describe_parts()
            print(json.dumps([{k: (None if isinstance(v, float) and v != v else v) for k, v in r.items()}
                              for r in rows], indent=2))
    else:
        print(json.dumps(cfg, indent=2))
        if cfg.get("parts"):
            kinds = ", ".join(f"{n} ({p['kind']})" for n, p in cfg["parts"].items())
            print(f"valvelut: note: a network of {len(cfg['parts'])} parts: {kinds} (JSON key parts; `valvelut "
                  f"network` draws it); the sections {', '.join(RELIEF_SECTIONS)} are the relief valve's, not used by "
                  "a network", file=sys.stderr)
    return 0


def schema_table(rows: list[dict]) -> str:
    """`valvelut config --schema --table`: the rows of config.describe() as text: key, unit, bounds,
    default, meaning."""
    cells = [(r["key"], r["unit"] or "", r["bounds"], json.dumps(r["default"]), r["doc"]) for r in rows]
    head = ("key", "unit", "bounds", "default", "meaning")
    widths = [max(len(c[i]) for c in [head, *cells]) for i in range(4)]
    return "\n".join("  ".join(c.ljust(w) for c, w in zip(r[:4], widths)) + "  " + r[4] for r in [head, *cells])


# ----------------------------------------------------------------- cfd steps

def _index(values: list, i: int, key: str) -> float:
    if not 0 <= i < len(values):
        raise ConfigError(f"{key} index {i} outside 0..{len(values) - 1}")
    return values[i]


def cmd_geometry(args) -> int:
    from valvelut.pipeline import geometry

    cfg = config.load(args.valve, args.set)
    x = _index(cfg["sweep"]["strokes"], args.stroke_index, "sweep.strokes")
    out = Path(args.out)
    if geometry.uses_blockmesh(cfg):
        prof = geometry.profile(cfg, x)
        surf = geometry.poppet_surface(cfg, x)
        fluid = geometry.fluid_surface(cfg, x)
        info = {"stroke": x, "gap": prof.gap, "seat_area": prof.seat_area, "reference_area": prof.reference_area,
                "gap_area": prof.gap_area, "points": {k: list(v) for k, v in prof.points.items()}}
    else:
        info = geometry.family_info(cfg, x)
        surf, fluid = geometry.domain_surfaces(cfg, x)
    info.update({
        "poppet_watertight": bool(surf.is_watertight),
        "poppet_projected_area": geometry.projected_area(surf),
        "poppet_wetted_area": float(surf.area),
        "fluid_watertight": bool(fluid.is_watertight),
        "fluid_volume": float(fluid.volume),
    })
    out.mkdir(parents=True, exist_ok=True)
    surf.export(out / "poppet.stl")
    fluid.export(out / "fluid.stl")
    write_json(out / "geometry.json", info)
    return 0


def cmd_valve_geometry(args) -> int:
    """``valvelut geometry``: the valve's family, contact line, areas and jet angle at its strokes; with
    ``--plot`` its profile picture."""
    from valvelut.pipeline import profileplot

    check_output_file("--plot", args.plot, (".png",))
    cfg = config.load(args.valve, args.set)
    strokes = [float(s) for s in args.stroke] if args.stroke else list(cfg["sweep"]["strokes"])
    table = profileplot.summary(cfg, strokes)
    if args.plot:
        Path(args.plot).parent.mkdir(parents=True, exist_ok=True)  # missing folders are created (valvelut/io.py)
        profileplot.plot(cfg, strokes if args.stroke else [strokes[0], strokes[-1]], Path(args.plot))
        table["plot"] = str(args.plot)
    print(json.dumps(table, indent=2))
    return 0


def cmd_mesh(args) -> int:
    from valvelut.pipeline import meshing

    cfg = config.load(args.valve, args.set)
    x = _index(cfg["sweep"]["strokes"], args.stroke_index, "sweep.strokes")
    info = meshing.build(cfg, x, Path(args.out))
    print(f"mesh ({meshing.mesher(cfg)}) stroke={x * 1e3:.3f} mm cells={info['cells']} across_gap={info['cells_across_gap']} "
          f"nonOrtho={info['max_non_orthogonality']:.1f} skew={info['max_skewness']:.2f}")
    return 0


def cmd_solve(args) -> int:
    """Set up and run one case; a failed case is retried once with safer settings (valvelut.pipeline.retry)."""
    from valvelut.pipeline import start

    cfg = config.load(args.valve, args.set)
    dp = _index(cfg["sweep"]["pressure_drops"], args.dp_index, "sweep.pressure_drops")
    case = Path(args.out)
    info = start.solve_case(cfg, Path(args.mesh), dp, case, init_from=args.init_from,
                            log=lambda msg: print(msg, file=sys.stderr))
    st = info["start"]
    print(f"solve {case.name}: initial fields {st['kind']}"
          + (f" from {st['source']}" if st.get("source") else "") + (f" ({st['note']})" if st.get("note") else ""),
          file=sys.stderr)
    n = len(info.get("attempts", [])) or 1
    print(f"solve {case.name}: status={info.get('status')} iterations={info.get('iterations')} "
          f"wall={info.get('wall_time', float('nan')):.1f}s attempts={n}")
    if info.get("status") == "failed":
        print(f"valvelut: warning: {case}: failed after {n} attempt(s): {info.get('reason', '')}", file=sys.stderr)
    return 0


def cmd_post(args) -> int:
    from valvelut.pipeline import post

    cfg = config.load(args.valve, args.set)
    pt = post.point(cfg, Path(args.case))
    if args.out:
        write_json(args.out, pt)
    print(f"post {Path(args.case).name}: status={pt['status']} Q={pt['flow_rate'] * 6e4:.2f} l/min "
          f"cd={pt['cd']:.4f} F={pt['force_axial']:.2f} N")
    return 0


def cmd_lut(args) -> int:
    from valvelut.pipeline import lut

    cfg = config.load(args.valve, args.set)
    config.check_study_files(cfg, args.valve or config.REFERENCE_VALVE)  # the studies the table's terms come from
    points = [read_json(p) for p in args.points]
    if any(cfg["uncertainty"][k] for k in config.UNCERTAINTY_FILES):
        # the mesh GCI, start path, finer mesh and model form the valve's studies give: valvelut.pipeline.study
        from valvelut.pipeline import study

        study.attach_studies(points, cfg)
    lut.write(args.out, points, cfg)
    failed = [f"x={p['stroke'] * 1e3:.3f}mm dp={p['pressure_drop'] / 1e5:.2f}bar" for p in points
              if not p.get("converged")]
    print(f"lut {args.out}: {len(points)} points, {len(failed)} failed")
    if failed:
        print(f"valvelut: warning: {args.out}: {len(failed)} failed point(s) masked: {', '.join(failed)}", file=sys.stderr)
    return 0


def cmd_sweep(args) -> int:
    """Print the sweep and the CFD hash (what the Snakefile computes)."""
    cfg = config.load(args.valve, args.set)
    print(json.dumps({"name": cfg["valve"]["name"], "cfd_hash": config.cfd_hash(cfg),
                      "strokes": cfg["sweep"]["strokes"], "pressure_drops": cfg["sweep"]["pressure_drops"]}, indent=2))
    return 0


def cmd_run(args) -> int:
    """Run the whole workflow (geometry -> LUT -> characteristic) through Snakemake
    (:func:`valvelut.pipeline.workflow.run_workflow`: resumable after a crash or ``kill -9``)."""
    from valvelut.pipeline.workflow import run_workflow

    root = paths.checkout_root() or Path.cwd()
    check_output_dir("--directory", args.directory)
    check_output_file("--lut", args.lut, (".h5", ".hdf5"))
    workdir = Path(args.directory).resolve() if args.directory else root
    valve = Path(args.valve).resolve() if args.valve else config.REFERENCE_VALVE
    config.check_study_files(config.load(valve), valve)  # a bad valve leaves no new folder behind
    if not workdir.is_dir():  # a new working folder: made here (snakemake runs inside it)
        workdir.mkdir(parents=True)
        print(f"valvelut: note: created the working folder {workdir}", file=sys.stderr)
    return run_workflow(valve, workdir, cores=args.cores, lut=Path(args.lut) if args.lut else None,
                        dry_run=args.dry_run, extra=args.snakemake_args)


def _add_valve(p):
    p.add_argument("--valve", help="valve definition TOML (default: cases/reference_prv.toml)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a parameter: SI, or with a unit (outlet.pressure=2bar, fluid.viscosity=46cSt)")


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="valvelut", description=__doc__.split("\n")[0])
    ap.add_argument("--version", action="version", version=f"valvelut {__version__}")
    sub = ap.add_subparsers(dest="command", required=True)

    p = sub.add_parser("config", help="print the fully resolved valve parameters as JSON")
    _add_valve(p)
    p.add_argument("--schema", action="store_true", help="print every parameter with default, unit, bounds and "
                                                         "meaning (JSON; then the keys of each part kind)")
    p.add_argument("--table", action="store_true", help="with --schema: as a text table (the sections' keys; with "
                                                        "--parts the part kinds')")
    p.add_argument("--parts", action="store_true", help="with --schema: only the keys of each part kind of a network "
                                                        "(<kind>.<sub>.<key>; valvelut/parts.py)")
    p.set_defaults(func=cmd_config)

    p = sub.add_parser("geometry", help="the valve's geometry family, contact line, seat and flow areas, jet angle "
                                        "(JSON); --plot PNG draws its profile")
    _add_valve(p)
    p.add_argument("--stroke", action="append", metavar="X", help="stroke [m] (repeat; default: the sweep's)")
    p.add_argument("--plot", metavar="PNG", help="write the profile picture (body, poppet closed and open, throat)")
    p.set_defaults(func=cmd_valve_geometry)

    p = sub.add_parser("run", help="run the whole workflow (Snakemake) for a valve")
    p.add_argument("--valve")
    p.add_argument("--lut", help="where to write the LUT (default results/<name>/<name>.h5; the "
                                           "committed luts/<name>.h5 is never written)")
    p.add_argument("--cores", type=int, default=2)
    p.add_argument("--directory", help="working directory for results (default: the repository)")
    p.add_argument("-n", "--dry-run", action="store_true")
    p.add_argument("snakemake_args", nargs="*", help="extra arguments for snakemake (after --)")
    p.set_defaults(func=cmd_run)

    cfd = sub.add_parser("cfd", help="single CFD workflow steps (what the Snakefile runs)")
    csub = cfd.add_subparsers(dest="step", required=True)
    p = csub.add_parser("sweep", help="print the sweep and CFD hash")
    _add_valve(p)
    p.set_defaults(func=cmd_sweep)
    p = csub.add_parser("geometry", help="profile checks and trimesh surfaces for one stroke")
    _add_valve(p)
    p.add_argument("--stroke-index", type=int, required=True)
    p.add_argument("--out", required=True)
    p.set_defaults(func=cmd_geometry)
    p = csub.add_parser("mesh", help="wedge mesh (blockMesh for a sharp-seat cone, gmsh otherwise) + checkMesh for one stroke")
    _add_valve(p)
    p.add_argument("--stroke-index", type=int, required=True)
    p.add_argument("--out", required=True)
    p.set_defaults(func=cmd_mesh)
    p = csub.add_parser("solve", help="set up and run one steady case")
    _add_valve(p)
    p.add_argument("--mesh", required=True)
    p.add_argument("--dp-index", type=int, required=True)
    p.add_argument("--out", required=True)
    p.add_argument("--init-from", help="finished case on the same mesh (another dp) whose solution, scaled, "
                                       "starts this one (solver.initial_fields = previous_dp)")
    p.set_defaults(func=cmd_solve)
    p = csub.add_parser("post", help="integrate forces and flows of one case")
    _add_valve(p)
    p.add_argument("--case", required=True)
    p.add_argument("--out")
    p.set_defaults(func=cmd_post)
    p = csub.add_parser("lut", help="collect point files into an HDF5 LUT")
    _add_valve(p)
    p.add_argument("--out", "-o", required=True)
    p.add_argument("points", nargs="+")
    p.set_defaults(func=cmd_lut)

    cli_args.register_lumped(sub)
    cli_args.register_loop(sub)
    lut_cli.register(sub)
    study_cli.register(sub)
    return ap


def inject_tables(args) -> None:
    """The table provider of a lumped command (``args.tables``): with ``--lut auto`` the workflow computes
    the valve's table when it has none (:class:`valvelut.pipeline.tables.WorkflowTables`, in the checkout
    or the working folder); else the command reads the ``--lut`` file."""
    if getattr(args, "lut", None) == "auto":
        from valvelut.pipeline.tables import WorkflowTables

        args.tables = WorkflowTables(paths.checkout_root() or Path.cwd(),
                                     log=lambda msg: print(f"valvelut: {msg}", file=sys.stderr))


def main(argv: list[str] | None = None) -> int:
    ap = build_parser()
    args = ap.parse_args(argv)
    try:
        inject_tables(args)
        return int(args.func(args) or 0)
    except ValveLutError as exc:  # one line; 2 for what the user caused, 3 for a failed computation
        print(f"valvelut: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("valvelut: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # e.g. `valvelut inspect X | head`
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 0


if __name__ == "__main__":
    sys.exit(main())
