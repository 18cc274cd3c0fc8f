"""``valvelut inspect LUT [--json] [--plot DIR] [--compare OLD]``, ``valvelut export LUT --format mat|csv -o FILE`` and
``valvelut fields CASE_DIR --out PNG [--field p|U|wall]`` (pictures of one CFD case, :mod:`valvelut.pipeline.render`).

``valvelut/cli.py`` calls :func:`register` with its argparse sub-parsers object; each
sub-command sets ``func`` to a handler taking the parsed arguments and returning the exit
status. Errors are valvelut.errors classes (ConfigError for a bad option, DataFileError for a bad file; the CLI
prints one line and exits 2).
"""
from __future__ import annotations

import argparse
import json
import sys

from valvelut.errors import ConfigError
from valvelut.io import check_output_dir, check_output_file


def register(subparsers) -> None:
    p = subparsers.add_parser("inspect", help="summarise a LUT file (axes, tables, convergence, provenance)",
                              description="Summarise a LUT file: axes with ranges and units, tables with "
                                          "min/max, converged and failed points, uncertainty, provenance.")
    p.add_argument("lut", metavar="LUT", help="LUT file (HDF5)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.add_argument("--plot", metavar="DIR", help="also write PNG plots into DIR: cd.png (Cd vs stroke per dp), "
                                                "force.png (axial and flow force vs stroke with the seed formulas), "
                                                "jet_angle.png (with the 69 deg von Mises line), uncertainty.png "
                                                "(status and uncertainty maps, failed points marked)")
    p.add_argument("--compare", metavar="OLD", help="instead of the summary, how LUT differs from the LUT file OLD: "
                                                   "axes, largest relative difference of cd and force_axial over "
                                                   "the common grid, cfd hash, git commit and dirty flag")
    p.set_defaults(func=cmd_inspect)

    p = subparsers.add_parser("export", help="export a LUT as CSV (long form) or MAT (Simulink n-D Lookup Table)",
                              description="Export a LUT. csv: one row per grid point, units in the column "
                                          "names. mat: breakpoints bp_stroke, bp_pressure_drop, tables "
                                          "(n_stroke, n_dp) named as in the LUT, struct units.")
    p.add_argument("lut", metavar="LUT", help="LUT file (HDF5)")
    p.add_argument("--format", required=True, choices=("mat", "csv"), dest="format", help="output format")
    p.add_argument("-o", "--out", required=True, metavar="FILE", help="output file")
    p.add_argument("--fill", choices=("nearest", "linear", "none"), default=None,
                   help="fill failed points along stroke (nearest|linear), or keep them as NaN (none); "
                        "without it a LUT with failed points is refused")
    p.set_defaults(func=cmd_export)

    p = subparsers.add_parser("fields", help="render pressure and velocity of one CFD case to PNG (pyvista, off screen)",
                              description="Render the mid-plane section of a finished (or only set-up) case, "
                                          "mirrored about the axis: gauge pressure [bar] and velocity magnitude "
                                          "[m/s], whole domain and a zoom on the gap, with colour bars.")
    p.add_argument("case", metavar="CASE_DIR", help="case folder (made by valvelut cfd solve / valvelut.pipeline.solve.setup)")
    p.add_argument("--out", "-o", required=True, metavar="PNG", help="output PNG file")
    p.add_argument("--field", choices=("p", "U", "wall"), default=None,
                   help="only this field (default: p and U); wall: pressure along the poppet wall (line plot)")
    p.add_argument("--time", type=float, default=None, help="time (iteration) to show (default: the latest)")
    p.add_argument("--zoom", type=float, default=None, metavar="MM",
                   help="half-width of the zoom window around the gap [mm] (default: max(5 gaps, 1 mm))")
    p.set_defaults(func=cmd_fields)


def cmd_inspect(args: argparse.Namespace) -> int:
    from valvelut import flags, lutexport, lutfile  # h5py: only when the command runs

    check_output_dir("--plot", getattr(args, "plot", None))
    table = lutfile.read(args.lut, allow_holes=True)
    if getattr(args, "compare", None):
        from valvelut import lutcompare

        diff = lutcompare.compare(table, lutfile.read(args.compare, allow_holes=True))
        print(json.dumps(diff, indent=2) if getattr(args, "json", False) else lutcompare.text(diff))
    elif getattr(args, "json", False):
        print(json.dumps({**lutexport.summary_dict(table), "flags": flags.flag_counts(table)}, indent=2,
                         sort_keys=False))
    else:
        print(lutexport.summary(table))
        print("\n".join(flags.table_lines(table)))  # cavitation, averaged, not converged: counts and where
    if getattr(args, "plot", None):
        from valvelut.lumped.forces import AnalyticForceModel  # the seed formulas drawn next to the table
        from valvelut.pipeline import plots

        def seed(cfg, **kw):  # the seed formulas; von Mises' jet angle is a cone's: other families take theirs
            f = cfg["forces"]
            if cfg["geometry"].get("kind", "cone") != "cone" and f["jet_angle_model"] == "von_mises":
                cfg = {**cfg, "forces": {**f, "jet_angle_model": "geometry"}}
            return AnalyticForceModel(cfg, **kw)

        written = plots.plot_lut(table, args.plot, formula=seed)
        print(f"wrote {len(written)} plots to {args.plot}: {', '.join(p.name for p in written)}", file=sys.stderr)
    return 0


def cmd_fields(args: argparse.Namespace) -> int:
    from valvelut.pipeline import render

    check_output_file("--out", args.out, (".png",)).parent.mkdir(parents=True, exist_ok=True)
    out = render.render(args.case, args.out, field=args.field, time=args.time, zoom_mm=args.zoom)
    print(f"wrote {out}", file=sys.stderr)
    return 0


def cmd_export(args: argparse.Namespace) -> int:
    from valvelut import lutexport, lutfile  # h5py: only when the command runs

    fill = getattr(args, "fill", None)
    if args.format not in ("mat", "csv"):
        raise ConfigError(f"--format {args.format!r}: expected mat or csv")
    out = check_output_file("-o/--out", args.out, (f".{args.format}",))
    if fill == "none":
        table = lutfile.read(args.lut, allow_holes=True)
    else:
        table = lutfile.read(args.lut, fill=fill)
    out.parent.mkdir(parents=True, exist_ok=True)  # missing folders are created, as for every output option
    out = lutexport.export(table, args.format, out)
    msg = f"wrote {out} ({args.format}, {table.shape[0]} x {table.shape[1]} points"
    if table.filled:
        msg += f", {len(table.filled)} filled ({table.fill})"
    print(msg + ")", file=sys.stderr)
    return 0
