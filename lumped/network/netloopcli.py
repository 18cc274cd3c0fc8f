"""``valvelut loop`` on a valve with parts (``valvelut.lumped.loop.cli.cmd_loop`` hands it here).

    valvelut loop --valve NETWORK.toml --measured CSV [--candidates part.sub.key,...] [--accuracy 0.002]
                  [--report FILE.json] [--plots DIR] [--lut FILE | --model analytic] [--set KEY=VALUE] [-v]

The CSV (``netdata``): an input column naming the inlet part (p_<part>_bar or q_<source>_lpm), measured columns
p_<node>_bar, q_<link>_lpm, x_<part>_mm, optional direction.  Prints the errors before and after per column, the
candidates (``netloop``) and the decision, e.g. ``the residual is explained by diaphragm.friction.static = 45 N
(declared 30 N; error 0.62 % -> 0.0001 %)``.  ``--plots DIR``: one PNG per measured column (measured, declared
model, final model against the inlet), residuals.png.  The relief loop's options that have no meaning here are
refused in one line.
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from valvelut import paths
from valvelut.errors import ValveLutError
from valvelut.io import atomic_path

from ..loop.report import write_report
from . import netdata, netloop
from .commands import check_table, inlet, load_network

REFUSED = (("--effects", "effects", None, "name the parameters with --candidates part.sub.key,..."),
           ("--mode", "mode", "auto", "the network loop fits steady points"),
           ("--fill", "fill", None, "the tables of a network are read as they are"),
           ("--smooth-lut", "smooth_lut", False, "the tables of a network are read as they are"),
           ("--summary", "summary", None, "the report (--report) holds the account"),
           ("--write-valve", "write_valve", None, "the fitted value is in the report (final_params); "
                                                  "apply it with --set"),
           ("--loo", "loo", "auto", "the network loop scores by chi^2"),
           ("--max-effects", "max_effects", 2, "one parameter is fitted at a time"))


def refuse_options(args) -> None:
    for opt, attr, default, why in REFUSED:
        if getattr(args, attr, default) not in (default, None, False):
            raise ValveLutError(f"loop {opt}: not available on a network valve ({why})")


def cmd_loop_network(args, cfg: dict) -> int:
    refuse_options(args)
    if not (0 < args.accuracy < 0.5):
        raise ValveLutError(f"--accuracy {args.accuracy:g}: expected a relative accuracy in (0, 0.5), e.g. 0.002")
    net = load_network(args, cfg)
    name, _ = inlet(net)
    data = netdata.read(args.measured, net, name)
    names = [s.strip() for s in args.candidates.split(",") if s.strip()] if getattr(args, "candidates", None) else None
    if names is not None and not names:
        raise ValveLutError("--candidates: no parameter named (e.g. --candidates diaphragm.friction.static,filter.area)")
    log = (lambda m: print(m, file=sys.stderr)) if getattr(args, "verbose", False) else None
    clamp = bool(getattr(args, "clamp", False))
    res = netloop.run(net, data, args.accuracy, names, log,
                      check=lambda outs: check_table(outs, net, clamp, "data point(s) of the declared model"))
    rep = res.report
    rep["inputs"] = {"measured": paths.relative_to_checkout(args.measured),
                     "valve": paths.relative_to_checkout(args.valve), "set": list(args.set),
                     "options": {"accuracy": args.accuracy, "candidates": names}}
    if args.plots:
        rep["plots"] = write_plots(res, args.plots, cfg["valve"]["name"])
    if args.report:
        write_report(args.report, rep)
    print_summary(rep)
    return 0


def _e(v, spec=".3f") -> str:
    return "n/a" if v is None else format(v, spec)


def _errors(label: str, err: dict) -> list[str]:
    lines = [f"{label}: rms {_e(err['rms_pct'])} % max {_e(err['max_pct'])} % (of the readings)"]
    for col, e in err["columns"].items():
        unit = next(k[4:] for k in e if k.startswith("rms_") and k != "rms_pct")
        lines.append(f"  {col:24s} rms {_e(e['rms_pct'])} % ({_e(e['rms_' + unit], '.4g')} {unit}) "
                     f"max {_e(e['max_pct'])} % ({_e(e['max_' + unit], '.4g')} {unit})")
    return lines


def print_summary(rep: dict) -> None:
    print(f"mode: {rep['mode']} - {rep['mode_reason']}")
    for note in rep["data"]["notes"]:
        print(f"data: {note}")
    print(f"noise: {rep['noise']['pct']:.3f} % of each reading ({rep['noise']['source']})")
    print("\n".join(_errors("baseline", rep["baseline"])))
    print(f"{'candidate':36s} {'chi2':>11s} {'d_chi2':>11s} {'rms%':>8s}  value (declared)")
    for c in rep["candidates"]:
        if c["fitted"]:
            print(f"{c['effect']:36s} {c['chi2']:11.4g} {c['delta_chi2']:11.4g} {_e(c.get('rms_pct')):>8s}  "
                  f"{c['value']:.5g} ({c['value0']:.5g}) {c['unit']}" + (" at its bound" if c["at_bound"] else ""))
        else:
            print(f"{c['effect']:36s} {c['chi2_linearised']:11.4g} {'':>11s} {'':>8s}  screened only (linearised)")
    for e in rep["excluded"]:
        print(f"{e['effect']:36s} not a candidate: {e['reason']}")
    print(f"selected: {rep['selected']}   unexplained: {str(rep['unexplained']).lower()}")
    print(f"why: {rep['selected_reason']}")
    if rep["runner_up"]:
        print(f"runner-up: {rep['runner_up']}")
    print("\n".join(_errors("final", rep["final"])))
    for key, pu in rep["final_params_uncertainty"].items():
        print(f"fitted {key} = {pu['value']:.5g} {pu['unit']} (standard uncertainty {pu['sd']:.2g}; 95 % interval "
              f"{pu['ci95'][0]:.4g} to {pu['ci95'][1]:.4g}{'; at its bound' if pu['at_bound'] else ''})")
    if rep.get("explanation"):
        print(rep["explanation"])
    else:
        print("no named parameter is claimed: " + rep["selected_reason"])


# ------------------------------------------------------------------ plots

def _save(fig, path: Path) -> None:
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110)


def write_plots(res, outdir, title: str = "") -> list[str]:
    """<column>.png per measured column (measured, declared and final model against the inlet), residuals.png."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    d, rep = res.data, res.report
    xin = d.inputs[0]
    xv = xin.values / xin.scale
    sel = rep["selected"] or "nothing claimed"
    files = []
    for j, c in enumerate(d.measured):
        fig, ax = plt.subplots(figsize=(7, 4.5))
        for br, mk in (("up", "^"), ("down", "v"), ("none", "o")):
            m = d.direction == br
            if not np.any(m):
                continue
            lab = "" if br == "none" else f" ({br})"
            ax.plot(xv[m], c.values[m] / c.scale, mk, color="k", mfc="none", label=f"measured{lab}")
            ax.plot(xv[m], res.pred0[m, j] / c.scale, "--", color="tab:red", label=f"declared model{lab}")
            ax.plot(xv[m], res.pred1[m, j] / c.scale, "-", color="tab:blue", label=f"with {sel}{lab}")
        ax.set_xlabel(f"{xin.name} [{xin.unit}]")
        ax.set_ylabel(f"{c.name} [{c.unit}]")
        ax.set_title(f"{title}: {c.name}, measured vs model before / after", fontsize=10)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        path = outdir / f"{c.name}.png"
        _save(fig, path)
        plt.close(fig)
        files.append(str(path))
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for j, c in enumerate(d.measured):
        ref = np.maximum(np.abs(c.values), 0.05 * np.max(np.abs(c.values)) or c.scale)
        ax.plot(xv, 100 * (res.pred0[:, j] - c.values) / ref, "x", label=f"{c.name} declared")
        ax.plot(xv, 100 * (res.pred1[:, j] - c.values) / ref, "o", mfc="none", label=f"{c.name} with {sel}")
    band = rep["noise"]["pct"]
    ax.axhspan(-band, band, color="0.85", label="instrument accuracy")
    ax.set_xlabel(f"{xin.name} [{xin.unit}]")
    ax.set_ylabel("model - measured [% of reading]")
    ax.set_title(f"{title}: residuals", fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    path = outdir / "residuals.png"
    _save(fig, path)
    plt.close(fig)
    files.append(str(path))
    return files
