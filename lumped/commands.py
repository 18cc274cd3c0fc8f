"""Subcommands of the lumped model: ``simulate``, ``transient``, ``stability``, ``network``.

A valve file with parts (a network, ``valvelut.parts``) is handed to ``valvelut.lumped.network.commands``
(its inlet driven by ``--q-lpm`` or ``--p-bar``, columns named per node, link and part, ``valvelut network``
its picture); what follows is the relief valve of the standard sections, as it always was.

Their options are defined in ``valvelut/cli_args.py`` (so the parser stays light); the CLI
imports this module when one of them runs.  Handlers raise :class:`valvelut.errors.ValveLutError`
for user errors (one line, exit 2) and write output files atomically (temporary file + os.replace).

``valvelut simulate [--valve FILE] [--lut FILE] --q-lpm 10,20,30 [--direction up|down]
[--method direct|pseudo-dynamic] [--set KEY=VALUE ...] [--out FILE.csv] [--plot PNG] [--model lut|analytic]
[--keep-partial]`` prints/writes CSV with columns ``q_lpm,p_bar,x_mm,x_true_mm,dp_bar,p_out_bar,direction,
method,status,source,clamped[,p_band_bar,x_band_mm],reason,flags`` (x_mm is the sensor reading x +
sensor.stroke_offset, x_true_mm the true stroke; reason is empty for a converged point; flags: the LUT flags at
the table points the row interpolates from, ``valvelut.lumped.lutflags``, one note per flag on stderr;
``--plot PNG`` marks them).
Without --valve/--lut: cases/reference_prv.toml and luts/reference_prv.h5.  ``--model analytic``
uses the seed paper's formulas (``forces.*`` keys) instead of a LUT.

``valvelut transient [--valve/--lut/--model/--set] --input constant|step|ramp|sweep
(--q-lpm A[,B[,C]] | --p-bar A[,B[,C]]) [--t-start S] [--t-ramp S] [--t-end S] [--dt-out S]
[--out FILE.csv|FILE.h5] [--plot FILE.png] [--loop-plot FILE.png]``: hybrid transient
(``valvelut.lumped.transient.simulate``); sweep = up-down hysteresis test nominal -> high -> low -> nominal.
Columns t_s, x_mm (sensor), x_true_mm, v_m_s, p_bar, p_out_bar, q_in_lpm, q_out_lpm, q_seat_lpm,
q_leak_lpm, mode (0 stick, 1 slide, 2 rest on seat, 3 rest at max stroke).  A one-line summary
(events, final state, clamped LUT queries, wall time) goes to stderr.  ``--clamp`` lets a LUT
clamp (and count) queries outside the table instead of failing.

``valvelut stability [...] --q-lpm 1,2,10 [--map] [--loop] [--frictions ...] [--dampings ...]
[--out FILE.json] [--plot FILE.png]``: eigenvalues of the linearised model and the critical
damping per operating point; ``--map`` classifies transients (stable / oscillating / chattering)
over friction x damping at ``--map-q-lpm``; ``--loop`` adds the up-down loop width per friction.

Unconverged results (issue 22): a steady point ``not_converged``/``failed`` (``simulate``, the operating
points of ``stability``) or a transient that ends before t_end (``truncated``/``failed``) prints one
line per problem on stderr and exits 3 without writing anything, unless ``--keep-partial``: then the
rows are written with their status and reason, a warning is printed and the exit status is 0
(:func:`settle_problems`).  Output options are checked before any work (``valvelut.io.check_output_file``).
"""
from __future__ import annotations

import io
import json
import math
import sys
from pathlib import Path

import h5py
import numpy as np

from valvelut import config, lutfile, paths
from valvelut import flags as vflags
from valvelut.errors import ValveLutError
from valvelut.io import atomic_path, check_output_file

from . import forces, lutflags, plausible, plots, stability, steady, transient
from .cliutil import (
    PLOT_SUFFIXES,
    PROBLEMS,
    atomic_write_text,
    check_transient_times,
    input_signal,
    parse_floats,
    rows_to_csv,
    settle_problems,
    transient_options,
)
from .forces import load_model, query_marks
from .network import build, regcommands
from .network import commands as netcommands
from .steady import BAR, LPM, MM  # one place for the CLI units
from .tableflows import table_flows


def _report_clamps(model, where: str = "marked in the output: clamped = 1") -> None:
    n = getattr(model, "clamped", 0)
    if n:
        print(f"valvelut: warning: {n} LUT queries clamped to the table edge ({where})", file=sys.stderr)


STABILITY_Q_LPM = "1,2,5,10,30,65"  # the default operating points of `stability` on the relief valve


def relief_input(args, command: str) -> None:
    """The relief valve is driven by its inlet flow: --q-lpm is needed, --p-bar refused (one line each)."""
    if getattr(args, "p_bar", None) is not None:
        raise ValveLutError(f"{command} --p-bar: the relief valve is driven by its inlet flow: give --q-lpm (l/min); "
                            "--p-bar drives a network valve whose [network] inlet is a pressure part")
    if args.q_lpm is None and command == "simulate":
        raise ValveLutError(f"{command}: give --q-lpm (inlet flows [l/min], comma-separated, or auto)")


def cmd_network(args) -> int:
    """``valvelut network``: the valve's network of parts as text, --plot as a picture."""
    return netcommands.describe(args)


def cmd_regulator(args) -> int:
    """``valvelut regulator``: seed b's studies of a regulator network (lumped/network/regcommands.py)."""
    return regcommands.run(args)


def cmd_simulate(args) -> int:
    check_output_file("--out", args.out, (".csv",))
    cfg = config.load(args.valve, args.set)
    if build.is_network(cfg):  # a valve of parts (lumped/network/commands.py)
        return netcommands.simulate(args, cfg)
    relief_input(args, "simulate")
    model = load_model(args, cfg)
    if args.q_lpm.strip() == "auto":  # flows whose steady points lie inside the table
        q = [round(v / LPM, 4) for v in table_flows(cfg, model)]
    else:
        q = parse_floats(args.q_lpm, "--q-lpm", positive=True)
        plausible.check_command_flows(cfg, model, q)
    ch = steady.characteristic(cfg, model, [v * LPM for v in q], direction=args.direction, method=args.method)
    rows = ch.rows()
    if args.band:
        rows = _with_band(args, cfg, rows, [v * LPM for v in q])
    for r, pt in zip(rows, ch.points):  # the last column: why a point is not_converged / failed
        r["reason"] = pt.reason
    settle_problems([f"q={pt.q / LPM:g} l/min ({pt.method}): {pt.status}: {pt.reason}" for pt in ch.points
                     if pt.status in PROBLEMS], args.keep_partial, "point(s)")
    hits = lutflags.model_flags(model, cfg, ch.x, ch.dp)  # LUT flags (cavitation, ...): a last column + notes
    rows = lutflags.with_flag_column(rows, hits)
    text = rows_to_csv(rows)
    _report_clamps(model)
    for line in vflags.note_lines(hits):
        print(line, file=sys.stderr)
    law = sum(1 for r in rows if r.get("source") == "law")
    if law:
        print(f"valvelut: note: {law} of {len(rows)} points below the first CFD stroke (near-closed law, column "
              f"source = law; its band: +-{forces.U_LAW:.0%} of Cd and flow force at the seat)", file=sys.stderr)
    if args.out:
        atomic_write_text(args.out, text)
    else:
        print(text, end="")
    if getattr(args, "plot", None):
        plots.characteristic(rows, args.plot)
    return 0


BAND_COVERAGE = 2.0  # the LUT stores standard uncertainties; the band is +-2u (~95 %)


def _with_band(args, cfg: dict, rows: list[dict], q) -> list[dict]:
    """Rows with p_band_bar, x_band_mm: the half-widths of the ~95 % band (+-2u of the LUT's per-point
    uncertainty_cd / uncertainty_force: iterative and, when the LUT carries a mesh study, the GCI)."""
    if getattr(args, "model", "lut") == "analytic":
        raise ValveLutError("--band needs a LUT (its per-point uncertainty); the analytic model has none")

    t = lutfile.read(Path(args.lut) if args.lut else paths.committed_lut(cfg["valve"]["name"]))
    for name in ("uncertainty_cd", "uncertainty_force"):
        if name not in t.tables:
            raise ValveLutError(f"{t.path}: --band: the LUT has no {name} table")
    b = steady.characteristic_band(cfg, t.axes["stroke"], t.axes["pressure_drop"], t.tables["cd"],
                                   t.tables["force_axial"], BAND_COVERAGE * t.tables["uncertainty_cd"],
                                   BAND_COVERAGE * t.tables["uncertainty_force"], q, t.valve, args.direction,
                                   args.method)
    bad = [r["q_lpm"] for r, ok in zip(rows, b["band_ok"]) if not ok]
    if bad:
        print(f"valvelut: warning: --band: no band at q = {', '.join(f'{v:g}' for v in bad)} l/min (a perturbed "
              "characteristic did not converge there; p_band_bar, x_band_mm = nan)", file=sys.stderr)
    out = []
    for r, dp_, dx in zip(rows, b["p_band"], b["x_band"]):
        r = dict(r)
        r["p_band_bar"] = float(dp_) / BAR
        r["x_band_mm"] = float(dx) / MM
        out.append(r)
    return out


# ------------------------------------------------------------------ transient

def write_transient(tr, path: str | Path, attrs: dict | None = None) -> None:
    """CSV (columns of Transient.columns()) or HDF5 (.h5/.hdf5: one dataset per column with units)."""
    path = Path(path)
    cols = tr.columns()
    if path.suffix.lower() in (".h5", ".hdf5"):
        units = {"t_s": "s", "x_mm": "mm", "x_true_mm": "mm", "v_m_s": "m s-1", "p_bar": "bar", "p_out_bar": "bar",
                 "q_in_lpm": "l min-1", "q_out_lpm": "l min-1", "q_seat_lpm": "l min-1", "q_leak_lpm": "l min-1",
                 "mode": "1", "source": "", "clamped": "1"}
        with atomic_path(path) as tmp, h5py.File(tmp, "w") as f:
            for k, v in cols.items():
                v = np.asarray(v)
                ds = f.create_dataset(k, data=v.astype("S") if v.dtype.kind == "U" else v)
                ds.attrs["units"] = units[k]
            f.attrs["events"] = json.dumps([{k: float(v) if not isinstance(v, str) else v for k, v in e.items()}
                                            for e in tr.events])
            f.attrs["mode_names"] = "0 stick, 1 slide, 2 rest on seat, 3 rest at max stroke"
            f.attrs["clamped"] = tr.clamped
            for k, v in (attrs or {}).items():
                f.attrs[k] = v
        return
    buf = io.StringIO()
    names = list(cols)
    buf.write(",".join(names) + "\n")
    arrs = [np.asarray(cols[k]) for k in names]
    for i in range(len(tr.t)):
        buf.write(",".join(f"{a[i]:.9g}" if a.dtype.kind == "f" else str(a[i]) for a in arrs) + "\n")
    atomic_write_text(path, buf.getvalue())


def cmd_transient(args) -> int:
    check_output_file("--out", args.out, (".csv", ".h5", ".hdf5"))
    check_output_file("--plot", args.plot, PLOT_SUFFIXES)
    check_output_file("--loop-plot", args.loop_plot, PLOT_SUFFIXES)
    cfg = config.load(args.valve, args.set)
    if build.is_network(cfg):
        return netcommands.transient(args, cfg)
    if (args.q_lpm is None) == (args.p_bar is None):
        raise ValveLutError("transient: give exactly one of --q-lpm (inlet flow) or --p-bar (inlet pressure)")
    transient_options(args)
    model = load_model(args, cfg)
    if args.q_lpm is not None:
        auto = 1.1 * steady.saturation_flow(cfg, model, "up") if args.input == "sweep" else None
        qs = parse_floats(args.q_lpm, "--q-lpm")
        plausible.check_command_flows(cfg, model, qs)
        sig = input_signal(args.input, qs, LPM, args.t_start, args.t_ramp, auto)
        kw = {"q_in": sig}
    else:
        sig = input_signal(args.input, parse_floats(args.p_bar, "--p-bar"), 1e5, args.t_start, args.t_ramp)
        kw = {"p_in": sig}
    t_end = args.t_end
    if t_end is None:
        t_end = sig.times[-1] if args.input == "sweep" else 0.1
    check_transient_times(args, sig, t_end, args.t_end is not None)
    tr = transient.simulate(cfg, model, t_end, rtol=args.rtol, dt_out=args.dt_out, keep_partial=args.keep_partial,
                            max_events=args.max_events, **kw)
    settle_problems([tr.reason] if tr.status != "complete" else [], args.keep_partial, "transient(s)")
    kinds = {}
    for e in tr.events:
        kinds[e["kind"]] = kinds.get(e["kind"], 0) + 1
    law = int(np.count_nonzero(np.asarray(tr.columns()["source"]) == "law"))
    end = "" if tr.status == "complete" else f" ({tr.status}: last sample t={tr.t[-1]:.6g} s)"
    # a complete run's last sample is the state at t_end exactly (transient.output_times)
    print(f"transient {t_end:g} s{end}: x_end={tr.x_sensor[-1] * 1e3:.5g} mm p_end={tr.p[-1] / 1e5:.5g} bar "
          f"events={kinds or 'none'} clamped={tr.clamped} wall={tr.wall:.3f}s", file=sys.stderr)
    if tr.clamped:
        print(f"valvelut: warning: {tr.clamped} LUT queries clamped to the table edge "
              f"({int(np.sum(tr.columns()['clamped']))} output rows, column clamped = 1)", file=sys.stderr)
    if law:
        print(f"valvelut: note: {law} output rows below the first CFD stroke (near-closed law, column source = law)",
              file=sys.stderr)
    if args.out:
        write_transient(tr, args.out, {"input": args.input})
    if args.plot:
        plots.transient(tr, args.plot)
    if args.loop_plot:
        plots.loop(tr, args.loop_plot)
    if not args.out:
        buf = io.StringIO()
        cols = tr.columns()
        buf.write(",".join(cols) + "\n")
        arrs = [np.asarray(cols[k]) for k in cols]
        for i in range(len(tr.t)):
            buf.write(",".join(f"{a[i]:.9g}" if a.dtype.kind == "f" else str(a[i]) for a in arrs) + "\n")
        print(buf.getvalue(), end="")
    return 0


# ------------------------------------------------------------------ stability

def cmd_stability(args) -> int:
    check_output_file("--out", args.out, (".json",))
    check_output_file("--plot", args.plot, PLOT_SUFFIXES)
    cfg = config.load(args.valve, args.set)
    if build.is_network(cfg):
        return netcommands.stability(args, cfg)
    relief_input(args, "stability")
    args.q_lpm = STABILITY_Q_LPM if args.q_lpm is None else args.q_lpm
    for name, val in (("--t-end", args.t_end), ("--t-ramp", args.t_ramp), ("--map-q-lpm", args.map_q_lpm)):
        if not (math.isfinite(val) and val > 0):
            raise ValveLutError(f"{name} must be > 0, got {val:g}")
    model = load_model(args, cfg)
    out = {"points": []}
    lines, problems = [], []
    qs = parse_floats(args.q_lpm, "--q-lpm")
    plausible.check_command_flows(cfg, model, qs)
    for q in qs:
        st = steady.solve(cfg, model, q * LPM)  # no linearisation about a point that is not a steady state
        if st.status in PROBLEMS:
            problems.append(f"q={q:g} l/min: steady point {st.status}: {st.reason}")
            out["points"].append({"q_lpm": q, "status": st.status, "reason": st.reason})
            continue
        lin = stability.linearise(cfg, model, q * LPM)
        cc = stability.critical_damping(cfg, model, q * LPM)
        pt = lin["point"]
        src, clp = query_marks(forces.adapt(model, cfg), pt.x, pt.dp)
        out["points"].append({"q_lpm": q, "p_bar": pt.p / 1e5, "x_mm": pt.x_sensor / 1e-3, "status": pt.status,
                              "source": str(src[0]), "clamped": int(clp[0]),
                              "eigenvalues": [[e.real, e.imag] for e in lin["eigenvalues"]], "stable": lin["stable"],
                              "frequency_hz": lin["frequency_hz"], "damping_ratio": lin["damping_ratio"],
                              "critical_damping": cc})
        ev = ", ".join(f"{e.real:.4g}{e.imag:+.4g}j" for e in lin["eigenvalues"])
        mark = {"law": " (near-closed law)", "cfd": "", "analytic": ""}[str(src[0])] + (" CLAMPED" if clp[0] else "")
        lines.append(f"q={q:g} l/min p={pt.p / 1e5:.4g} bar x={pt.x_sensor * 1e3:.4g} mm{mark} "
                     f"{'stable' if lin['stable'] else 'UNSTABLE'} eig=[{ev}] c_crit={cc:.4g} N s/m")
    settle_problems(problems, args.keep_partial, "operating point(s)")
    if args.map or args.loop:
        fr = parse_floats(args.frictions, "--frictions")
        dm = parse_floats(args.dampings, "--dampings")
        if args.map:
            res = stability.stability_map(cfg, model, args.map_q_lpm * LPM, fr, dm, t_end=args.t_end)
            out["map"] = res
            lines.append(f"map at q={args.map_q_lpm:g} l/min (rows friction {fr} N, columns damping {dm} N s/m):")
            lines += ["  F=" + f"{f:g}: " + " ".join(f"{c:11s}" for c in row) for f, row in zip(fr, res["classes"])]
            if any(map(any, res["clamped"])):  # --clamp: say where (rows friction, columns damping)
                lines.append("  clamped LUT queries per cell: " + "; ".join(
                    f"F={f:g}: " + " ".join(str(n) for n in row) for f, row in zip(fr, res["clamped"])))
        else:
            res = {"q": args.map_q_lpm * LPM, "friction": fr, "damping": dm, "classes": None}
        if args.loop:
            lw = stability.loop_widths(cfg, model, args.loop_q_lpm[0] * LPM, fr, args.loop_damping,
                                       args.loop_q_lpm[1] * LPM, args.loop_q_lpm[2] * LPM, t_ramp=args.t_ramp)
            out["loop_width"] = lw
            res["loop_width"] = lw
            lines.append(f"loop widths at c={args.loop_damping:g} N s/m:")
            lines += [f"  F={f:g} N: width={w / 1e5:.4g} bar (2F/A_eff={p / 1e5:.4g} bar) {c}"
                      + (f" (clamped {n} LUT queries)" if n else "")
                      for f, w, p, c, n in zip(lw["friction"], lw["width_pa"], lw["predicted_pa"], lw["classes"],
                                               lw.get("clamped", [0] * len(lw["friction"])))]
        if args.plot and res.get("classes"):
            plots.stability_map(res, args.plot)
    print("\n".join(lines))
    _report_clamps(model, "points marked CLAMPED, map cells and loops listed above; JSON: clamped")
    if args.out:
        atomic_write_text(args.out, json.dumps(out, indent=2, default=lambda o: o.__dict__ if hasattr(o, "__dict__")
                                               else str(o)) + "\n")
    return 0
