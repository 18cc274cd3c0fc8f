"""Argument definitions of the commands whose implementation imports numpy/scipy/h5py.

Building the ``valvelut`` parser (valvelut/cli.py) must stay light, so ``valvelut --help`` and a
one-line error start fast: the options of ``simulate``, ``transient``, ``stability``
(implemented in ``valvelut.lumped.commands``), ``loop`` and ``synth`` (``valvelut.lumped.loop``)
are defined here, and each command's handler is named by a dotted string ``"module:function"``
that :func:`lazy` imports only when that command runs.
"""
from __future__ import annotations

import importlib

LUMPED = "valvelut.lumped.commands"
LOOP = "valvelut.lumped.loop.cli"
LUT_HELP = ("LUT HDF5 (default: the committed luts/<valve.name>.h5, else luts/reference_prv.h5); auto: the table the workflow computed for this valve's "
            "flow path, computed now (OpenFOAM) when there is none")

# defaults shown in the loop's options; the same values as valvelut.lumped.loop.thresholds.DEFAULT_ACCURACY
# and LOO_MAX (tests/core/test_errors.py checks), written here so that the parser does not import the loop
DEFAULT_ACCURACY = 0.002
LOO_MAX = 12


def resolve(target: str):
    """The function named ``"package.module:function"`` (imports its module)."""
    module, _, name = target.partition(":")
    return getattr(importlib.import_module(module), name)


def lazy(target: str):
    """A command handler for ``set_defaults(func=...)`` that imports ``target`` when the command runs."""
    def run(args):
        return resolve(target)(args)

    run.__name__ = run.__qualname__ = target.rpartition(":")[2]
    run.target = target  # type: ignore[attr-defined]  # read by the test that resolves every handler
    return run


def floats_arg(name: str):
    """An argparse ``type`` for comma-separated numbers (``valvelut.lumped.commands.parse_floats``)."""
    return lambda s: resolve(f"{LUMPED}:parse_floats")(s, name)


def add_common(p, lut=True):
    p.add_argument("--valve", help="valve definition TOML (default: cases/reference_prv.toml)")
    if lut:
        p.add_argument("--lut", help=LUT_HELP)
        p.add_argument("--model", choices=("lut", "analytic"), default="lut",
                       help="force model: CFD table (default) or the seed paper's formulas")
        p.add_argument("--clamp", action="store_true", help="clamp queries outside the LUT (counted, reported)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a parameter: SI, or with a unit (outlet.pressure=2bar, fluid.viscosity=46cSt)")


def add_keep_partial(p) -> None:
    p.add_argument("--keep-partial", action="store_true",
                   help="write results that did not converge or failed (with their status and reason) and exit 0 "
                        "with a warning, instead of exit 3 and no output")


def register_lumped(subparsers) -> None:
    """``simulate``, ``transient``, ``stability`` (moved from valvelut.lumped.commands.register)."""
    p = subparsers.add_parser("simulate", help="steady characteristic of the lumped model (CSV)")
    add_common(p)
    p.add_argument("--q-lpm", help="inlet flows [l/min], comma-separated; auto: four flows whose steady points lie "
                                   "inside the table (a network valve: the flow of its flow_source inlet)")
    p.add_argument("--p-bar", help="a network valve whose [network] inlet is a pressure part: inlet pressures "
                                   "[bar gauge], comma-separated (instead of --q-lpm)")
    p.add_argument("--direction", choices=("up", "down"), default="up",
                   help="branch: approached from lower (up) or higher (down) flow; matters with friction")
    p.add_argument("--method", choices=("direct", "pseudo-dynamic"), default="direct")
    p.add_argument("--band", action="store_true",
                   help="add p_band_bar, x_band_mm: ~95 %% band (+-2u) from the LUT's per-point uncertainty")
    p.add_argument("--out", help="CSV file (default: stdout)")
    add_keep_partial(p)
    p.add_argument("--plot", help="PNG: p and x against Q (points on LUT-flagged cells hollow-marked)")
    p.set_defaults(func=lazy(f"{LUMPED}:cmd_simulate"))
    register_dynamic(subparsers)


def register_dynamic(subparsers) -> None:
    """``transient`` and ``stability`` (moved from valvelut.lumped.commands._register_dynamic)."""
    p = subparsers.add_parser("transient", help="hybrid transient of the lumped model (CSV/HDF5, PNG)")
    add_common(p)
    p.add_argument("--input", choices=("constant", "step", "ramp", "sweep"), default="step",
                   help="signal shape: constant A | step A->B | ramp A->B | sweep nominal[,high,low] (up-down test; "
                        "with one flow: high = 1.1 x the flow that saturates the valve, low = 0)")
    p.add_argument("--q-lpm", help="inlet flow values [l/min] for the signal")
    p.add_argument("--p-bar", help="inlet pressure values [bar gauge] for the signal (instead of --q-lpm)")
    p.add_argument("--t-start", type=float, default=None, help="signal start [s] (default 0.01)")
    p.add_argument("--t-ramp", type=float, default=None, help="ramp time / sweep span time [s] (default 0.02)")
    p.add_argument("--t-end", type=float, help="end time [s] (default 0.1, or the end of the sweep)")
    p.add_argument("--dt-out", type=float, default=None, help="uniform output step [s] (default: solver steps)")
    p.add_argument("--rtol", type=float, default=1e-6)
    p.add_argument("--max-events", type=int, default=200000,
                   help="events (impacts, stick, breakaway) before the run stops with an error (default 200000)")
    p.add_argument("--out", help="CSV or HDF5 (.h5) output (default: CSV on stdout)")
    p.add_argument("--plot", help="PNG: x, v, p, flows vs time")
    p.add_argument("--loop-plot", help="PNG: p vs Q and x vs p (hysteresis loop of a sweep)")
    add_keep_partial(p)
    p.set_defaults(func=lazy(f"{LUMPED}:cmd_transient"))

    p = subparsers.add_parser("stability", help="eigenvalues at operating points; friction x damping map")
    add_common(p)
    p.add_argument("--q-lpm", default=None, help="operating points [l/min] (default 1,2,5,10,30,65 on the relief "
                                                 "valve; a network valve: its flow_source inlet)")
    p.add_argument("--p-bar", help="a network valve whose [network] inlet is a pressure part: operating points "
                                   "[bar gauge]")
    p.add_argument("--map", action="store_true", help="classify transients over --frictions x --dampings")
    p.add_argument("--loop", action="store_true", help="up-down loop width for each friction (at --loop-damping)")
    p.add_argument("--frictions", default="0,0.25,0.5,1,2,4", help="friction forces FS = FD [N]")
    p.add_argument("--dampings", default="0,5,10,20,40,60", help="viscous damping [N s/m]")
    p.add_argument("--map-q-lpm", type=float, default=1.0, help="flow of the map [l/min]")
    p.add_argument("--loop-q-lpm", type=floats_arg("--loop-q-lpm"), default=[20.0, 70.0, 0.5],
                   help="nominal,high,low flow of the up-down sweep [l/min]")
    p.add_argument("--loop-damping", type=float, default=5.0)
    p.add_argument("--t-end", type=float, default=0.03, help="transient length per map cell [s]")
    p.add_argument("--t-ramp", type=float, default=0.5, help="sweep span time [s]")
    p.add_argument("--out", help="JSON output")
    p.add_argument("--plot", help="PNG map (+ loop widths)")
    add_keep_partial(p)
    p.set_defaults(func=lazy(f"{LUMPED}:cmd_stability"))

    p = subparsers.add_parser("network", help="the valve's network of parts (nodes, links, moving parts, state "
                                              "vector); --plot draws it")
    add_common(p)
    p.add_argument("--plot", help="PNG/PDF/SVG: the network as a picture (parts and links)")
    p.set_defaults(func=lazy(f"{LUMPED}:cmd_network"))

    p = subparsers.add_parser("regulator", help="seed b's studies of a regulator built as a network: regulation "
                                                "characteristic, hysteresis test, friction-stability trade-off, "
                                                "oscillation threshold, stability map, input transient")
    add_common(p)
    for name, text in (("characteristic", "output and command pressure against inlet pressure and against flow"),
                       ("hysteresis", "the command pressure swept up and down: loop width against 2 F_s / A_eff"),
                       ("tradeoff", "friction against tracking error band and oscillation"),
                       ("threshold", "the dry-friction oscillation threshold by --methods"),
                       ("map", "friction x damping: oscillates or stable (transients)"),
                       ("input-transient", "seed b's Fig. 6 input pressure: output pressure, output and leakage flow")):
        p.add_argument(f"--{name}", dest=name.replace("-", "_"), action="store_true", help=text)
    p.add_argument("--all", action="store_true", help="every study")
    p.add_argument("--p-bar", help="inlet pressures of the characteristic [bar] (default 0.4-1.5 x nominal)")
    p.add_argument("--q-lpm", help="delivered flows of the characteristic [l/min] (default 0.4-1.4 x nominal)")
    p.add_argument("--rate", type=float, default=0.25, help="command sweep rate of the hysteresis test [bar/s]")
    p.add_argument("--frictions", help="frictions of the trade-off and the map [N] (default 0.1-2 x nominal)")
    p.add_argument("--dampings", help="dampings of the map [N s/m] (default 0.25-16 x nominal)")
    p.add_argument("--friction-range", help="LO,HI [N]: a friction that oscillates and one that does not "
                                            "(default 0.2 and 1.3 x nominal)")
    p.add_argument("--methods", default="orbits,transients,harmonic",
                   help="threshold methods: orbits (periodic orbits, Poincare shooting), transients (bisection), "
                        "harmonic (describing function)")
    p.add_argument("--t-run", type=float, default=0.3, help="transient length of each oscillation test [s]")
    p.add_argument("--t-end", type=float, default=1.0, help="length of the input transient [s]")
    p.add_argument("--transient-csv", help="CSV of the input transient's time series")
    p.add_argument("--out", help="JSON of every result")
    p.add_argument("--plots", help="folder for the PNGs of the studies")
    p.set_defaults(func=lazy(f"{LUMPED}:cmd_regulator"))


def register_loop(subparsers) -> None:
    """``loop`` and ``synth`` (moved from valvelut.lumped.loop.register)."""
    p = subparsers.add_parser("loop", help="closed loop: compare with measured data, find and add the missing effect")
    p.add_argument("--measured", required=True,
                   help="measured CSV (q_lpm,p_bar[,x_mm][,direction][,t_s]; without x_mm p is fitted alone; "
                        "without direction a loop logged in time order takes its branches from the row order)")
    p.add_argument("--valve", help="valve definition TOML (default: cases/reference_prv.toml)")
    p.add_argument("--lut", help=LUT_HELP)
    p.add_argument("--model", choices=("lut", "analytic"), default="lut",
                   help="force model: CFD table (default) or the seed paper's formulas")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a parameter: SI, or with a unit (outlet.pressure=2bar, fluid.viscosity=46cSt)")
    p.add_argument("--fill", choices=("nearest", "linear"),
                   help="read a LUT with failed CFD points, filling them along the stroke (reported)")
    p.add_argument("--smooth-lut", action="store_true",
                   help="use a weighted smooth surface through the CFD points (polynomial in x, ln dp; degree "
                        "by leave-one-out over the table) instead of interpolating every point (reported)")
    p.add_argument("--report", help="write the report JSON here")
    p.add_argument("--plots", help="write PNG plots into this folder")
    p.add_argument("--summary", help="write a Markdown summary of the report here")
    p.add_argument("--mode", choices=("auto", "spring", "held-stroke", "time"), default="auto")
    p.add_argument("--write-valve", help="write the valve file with the selected effect's fitted parameters")
    p.add_argument("--effects", help="comma-separated candidate effects (default: the whole library but the "
                                     "instrument errors)")
    p.add_argument("--instruments", action="store_true",
                   help="also try the bench instruments' gain and zero errors (pressure, flow, stroke) as candidates")
    p.add_argument("--candidates", help="network valve: the part parameters to ask about, part.sub.key,... "
                                        "(default: every one the network generates)")
    p.add_argument("--accuracy", type=float, default=DEFAULT_ACCURACY,
                   help="relative instrument accuracy of Q, p, x readings (default 0.002)")
    p.add_argument("--loo", choices=("auto", "on", "off"), default="auto",
                   help=f"leave-one-out scoring (auto: data sets up to {LOO_MAX} points)")
    p.add_argument("--model-uncertainty", choices=("auto", "off"), default="auto",
                   help="add the LUT's own Cd uncertainty (table uncertainty_cd) to the noise level (auto)")
    p.add_argument("--max-effects", type=int, default=2,
                   help="effects added at most (a further one only while a significant residual remains; when no "
                        "single effect explains the data, pairs are fitted jointly)")
    p.add_argument("--workers", type=int, default=None, help="processes for the candidate fits (default: 1, up to 4 for large data sets)")
    p.add_argument("--clamp", action="store_true",
                   help="accept data whose model evaluation reads the LUT outside its range, clamped to its edge "
                        "(rows listed on stderr, in the report and the plots) instead of refusing them")
    p.add_argument("--verbose", "-v", action="store_true")
    p.set_defaults(func=lazy(f"{LOOP}:cmd_loop"))

    p = subparsers.add_parser("synth", help="synthetic measured data: the model plus one effect plus noise")
    p.add_argument("--valve")
    p.add_argument("--lut")
    p.add_argument("--model", choices=("lut", "analytic"), default="lut")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument("--effect", help="effect of the library to add (see lumped/effects.py)")
    p.add_argument("--size", type=float, help="the effect's parameter value (SI, its config key)")
    p.add_argument("--truth-set", action="append", default=[], metavar="KEY=VALUE",
                   help="any other parameter change in the 'true' valve (e.g. an effect outside the library)")
    p.add_argument("--mode", choices=("spring", "held-stroke", "time"), default="spring")
    p.add_argument("--q-lpm", help="flows [l/min], comma-separated (default: --n points 10..65 l/min)")
    p.add_argument("--n", type=int, default=50)
    p.add_argument("--branches", action="store_true", help="up and down branch (a loop)")
    p.add_argument("--noise", type=float, default=0.002, help="relative noise on Q, p, x (default 0.002)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--x-mm", default="auto",
                   help="held-stroke mode: the true strokes, mm (one, or one per flow), or 'auto' (default): "
                        "set so that the pressure rises evenly with the flow across the model's range")
    p.add_argument("--q0-lpm", type=float, help="time mode: flow before the step, l/min (default 20)")
    p.add_argument("--q1-lpm", type=float, help="time mode: flow after the step, l/min (default 40)")
    p.add_argument("--t-step-ms", type=float, help="time mode: time of the step, ms (default 2)")
    p.add_argument("--t-end-ms", type=float, help="time mode: end of the record, ms (default 10)")
    p.add_argument("--clamp", action="store_true", help="clamp LUT queries outside the table (counted) instead of refusing")
    p.add_argument("--out", required=True)
    p.set_defaults(func=lazy(f"{LOOP}:cmd_synth"))
