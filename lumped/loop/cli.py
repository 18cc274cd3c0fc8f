"""``valvelut loop`` and ``valvelut synth``: argument handling, outputs (report, plots, summary,
fitted valve file).  A valve with parts (a network) goes to its own loop, ``valvelut.lumped.network.netloopcli``
(docs/network_loop.md)."""
from __future__ import annotations

import json
import sys

import numpy as np

from valvelut import config as vconfig
from valvelut import paths
from valvelut.errors import ValveLutError
from valvelut.io import check_outputs

from .. import plausible, synth
from ..commands import parse_floats
from ..forces import load_model
from ..measured import LPM, atomic_write_text, read_csv
from ..network.build import is_network
from ..network.netloopcli import cmd_loop_network
from .model import smoothed_lut_model
from .plots import write_plots
from .report import jsonable, write_report
from .run import run_loop
from .summary import markdown_summary, print_summary


def _rel(path) -> str:
    """A path relative to the repository when it lies inside it (reports stay portable)."""
    return paths.relative_to_checkout(path)


LOOP_FILES = {"--report": (".json",), "--summary": (".md", ".txt"), "--write-valve": (".toml",)}


def check_loop_outputs(args) -> None:
    """Every output option of ``loop`` usable before any work (valvelut.io's one rule)."""
    check_outputs(args, LOOP_FILES, ("--plots",))


def print_table_use(rep: dict, clamp: bool) -> None:
    """stderr: the data points clamped to the table (with --clamp) and the LUT flags they use."""
    dc = rep.get("data_clamped") or {}
    n = len(dc.get("points") or [])
    if dc.get("count") and clamp:
        rows = ", ".join(str(r) for r in dc["rows"][:8]) + (", ..." if len(dc["rows"]) > 8 else "")
        print(f"valvelut: warning: {dc['count']} of {n} data points read the LUT outside its range, clamped to its "
              f"edge (--clamp): line(s) {rows}; marked in the report (data_clamped) and the plots", file=sys.stderr)
    for f in rep.get("lut_flags") or []:
        if f["used_flagged"]:
            print(f"valvelut: note: {plausible.flag_note(f, n)}", file=sys.stderr)


def cmd_loop(args) -> int:
    check_loop_outputs(args)
    cfg = vconfig.load(args.valve, args.set)
    if is_network(cfg):  # a valve of parts: its own loop (lumped/network/netloopcli.py)
        return cmd_loop_network(args, cfg)
    if getattr(args, "candidates", None):
        raise ValveLutError("--candidates names parameters of a network valve's parts; on this valve give --effects")
    data = read_csv(args.measured)
    if not (0 < args.accuracy < 0.5):
        raise ValveLutError(f"--accuracy {args.accuracy:g}: expected a relative accuracy in (0, 0.5), e.g. 0.002")
    if args.max_effects < 1:
        raise ValveLutError(f"--max-effects {args.max_effects}: must be >= 1")
    model = load_model(args, cfg)
    clamp = bool(getattr(args, "clamp", False))
    warnings = plausible.check_measured(data, cfg, model, clamp)
    for w in warnings:
        print(f"valvelut: warning: {w}", file=sys.stderr)
    smooth_info = None
    if args.smooth_lut:
        model, smooth_info = smoothed_lut_model(model)
    names = [s.strip() for s in args.effects.split(",") if s.strip()] if args.effects else None
    log = (lambda m: print(m, file=sys.stderr)) if args.verbose else None
    res = run_loop(data, model, cfg, mode=args.mode, accuracy=args.accuracy, effect_names=names, loo=args.loo,
                   workers=args.workers, max_effects=args.max_effects,
                   model_uncertainty=args.model_uncertainty == "auto", log=log, clamp=clamp,
                   instruments=bool(getattr(args, "instruments", False)))
    rep = res.report
    rep["plausibility_warnings"] = warnings
    print_table_use(rep, clamp)
    if smooth_info:
        rep["lut_smoothing"] = smooth_info
    filled = getattr(getattr(model, "lut", None), "filled", None)
    if filled:
        rep["lut_filled_points"] = [list(map(float, f)) if isinstance(f, (tuple, list)) else f for f in filled]
    rep["inputs"] = {"measured": _rel(args.measured), "valve": _rel(args.valve or vconfig.REFERENCE_VALVE),
                     "force_model": "analytic" if getattr(args, "model", "lut") == "analytic" else
                     _rel(args.lut or vconfig.REFERENCE_LUT), "set": list(args.set),
                     "options": {k: getattr(args, k, None) for k in ("mode", "fill", "smooth_lut", "accuracy", "loo",
                                                                     "model_uncertainty", "max_effects", "effects",
                                                                     "clamp", "instruments")}}
    if args.write_valve:
        head = [f"valve fitted by `valvelut loop --measured {args.measured}`",
                f"selected effect: {rep['selected']}; {rep['selected_reason'][:200]}"]
        if rep["selected"]:
            for k, v in rep["final_params"].items():
                head.append(f"{k} = {v:.6g} (fitted)")
        vconfig.write_valve(args.write_valve, res.cfg_final, head)
        rep["valve_written"] = str(args.write_valve)
    if args.plots:
        rep["plots"] = write_plots(res, args.plots)
    if args.report:
        write_report(args.report, rep)
    if args.summary:
        atomic_write_text(args.summary, markdown_summary(rep))
    print_summary(rep)
    return 0


def cmd_synth(args) -> int:
    check_outputs(args, {"--out": (".csv",)})
    cfg = vconfig.load(args.valve, args.set)
    model = load_model(args, cfg)
    q = [float(v) * LPM for v in args.q_lpm.split(",")] if args.q_lpm else None
    x_held = None
    if args.mode == "held-stroke":
        qq = np.asarray(q) if q is not None else np.linspace(10.0, 65.0, args.n) * LPM
        if args.x_mm == "auto":  # set on the true valve, so that its pressures stay inside the table
            x_held = synth.held_strokes(synth.true_config(cfg, args.effect, args.size, args.truth_set), model, qq)
        else:
            x_held = np.asarray(parse_floats(args.x_mm, "--x-mm", positive=True)) * 1e-3
            if x_held.size == 1:
                x_held = np.full(qq.size, float(x_held[0]))
            if x_held.size != qq.size:
                raise ValveLutError(f"--x-mm: {x_held.size} strokes for {qq.size} flows")
        q = qq
    time_opts = {k: v for k, v in (("q0_lpm", args.q0_lpm), ("q1_lpm", args.q1_lpm),
                                   ("t_step", None if args.t_step_ms is None else args.t_step_ms * 1e-3),
                                   ("t_end", None if args.t_end_ms is None else args.t_end_ms * 1e-3)) if v is not None}
    data, truth = synth.generate(cfg, model, effect=args.effect, size=args.size, truth_set=args.truth_set,
                                 mode=args.mode, q=q, n=args.n, branches=args.branches, noise=args.noise,
                                 seed=args.seed, x_held=x_held, time_opts=time_opts)
    data.write_csv(args.out)
    if getattr(model, "clamped", 0):
        truth["clamped_queries"] = int(model.clamped)
        print(f"valvelut: warning: {model.clamped} LUT queries clamped to the table edge (--clamp)", file=sys.stderr)
    print(json.dumps(jsonable(truth)))
    return 0

