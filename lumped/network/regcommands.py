"""``valvelut regulator``: seed b's studies of a regulator built as a network (``valvelut.lumped.network.studies``).

    valvelut regulator --valve cases/thrust_regulator.toml --characteristic [--p-bar LIST] [--q-lpm LIST]
    valvelut regulator ... --hysteresis [--rate 0.25]          (bar/s)
    valvelut regulator ... --tradeoff [--frictions LIST]       (N)
    valvelut regulator ... --threshold [--methods orbits,transients,harmonic] [--friction-range LO,HI]
    valvelut regulator ... --map [--frictions LIST] [--dampings LIST]
    valvelut regulator ... --input-transient [--t-end 1.0]
    --plots DIR (PNG per study), --out FILE.json (every number printed)

Each study prints its result lines on stdout; nothing is written before every check has passed.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from valvelut import config
from valvelut.errors import ConfigError
from valvelut.io import check_output_dir, check_output_file

from ..cliutil import atomic_write_text, parse_floats
from . import regfigures, studies
from .commands import load_network

STUDIES = ("characteristic", "hysteresis", "tradeoff", "threshold", "map", "input_transient")


def _regulator(args, cfg):
    net = load_network(args, cfg)  # the tables as the other commands read them
    models = {lk.name: lk.model for lk in net.links if hasattr(lk, "model")}
    model = next(iter(models.values()), None)
    return studies.Regulator(cfg, model, lambda name: models[name] if name in models else model)


def _floats(text, name, default):
    return default if text is None else parse_floats(text, name, positive=True)


def run(args) -> int:
    chosen = [s for s in STUDIES if getattr(args, s)]
    if args.all:
        chosen = list(STUDIES)
    if not chosen:
        raise ConfigError("regulator: name a study: --characteristic, --hysteresis, --tradeoff, --threshold, --map, "
                          "--input-transient (or --all)")
    check_output_file("--out", args.out, (".json",))
    check_output_file("--transient-csv", args.transient_csv, (".csv",))
    if args.plots:
        check_output_dir("--plots", args.plots)
    cfg = config.load(args.valve, args.set)
    reg = _regulator(args, cfg)
    name = cfg["valve"]["name"]
    out: dict = {"valve": name, "friction_part": reg.part, "nominal_friction_N": reg.friction}
    plots = Path(args.plots) if args.plots else None
    if plots:
        plots.mkdir(parents=True, exist_ok=True)
    for s in chosen:
        out[s] = globals()[f"_{s}"](args, reg, plots, name)
    if args.out:
        atomic_write_text(args.out, json.dumps(out, indent=1, default=float) + "\n")
    return 0


def _characteristic(args, reg, plots, name):
    pn = reg.p_nominal
    ps = np.array(_floats(args.p_bar, "--p-bar", list(np.round(np.linspace(0.4, 1.5, 12) * pn / 1e5, 3)))) * 1e5
    rows = reg.characteristic(ps)
    print(f"# regulation characteristic against inlet pressure ({reg.output}: output, {reg.command}: command)")
    print(f"p_{reg.inlet}_bar,p_{reg.output}_bar,p_{reg.command}_bar,status,at")
    for p, r in zip(ps, rows):
        print(f"{p / 1e5:.6g},{r.out[f'p_{reg.output}'] / 1e5:.6g},{r.out[f'p_{reg.command}'] / 1e5:.6g},{r.status},"
              + "/".join(r.at))
    res = {"inlet_bar": list(ps / 1e5), "output_bar": [r.out[f"p_{reg.output}"] / 1e5 for r in rows],
           "command_bar": [r.out[f"p_{reg.command}"] / 1e5 for r in rows], "status": [r.status for r in rows]}
    q_rows = []
    if reg.load:
        q_nom = reg.nominal.out[f"q_{reg.load}"]
        qs = np.array(_floats(args.q_lpm, "--q-lpm", list(np.round(np.linspace(0.4, 1.4, 11) * q_nom * 6e4, 3)))) / 6e4
        q_rows = reg.characteristic_flow(qs)
        for q, r in zip(qs, q_rows):
            r.out["q_delivered"] = q
        print(f"# against the delivered flow (the load {reg.load} opened), inlet {reg.p_nominal / 1e5:g} bar")
        print(f"q_{reg.load}_lpm,p_{reg.output}_bar,p_{reg.command}_bar,status")
        for q, r in zip(qs, q_rows):
            print(f"{q * 6e4:.6g},{r.out[f'p_{reg.output}'] / 1e5:.6g},{r.out[f'p_{reg.command}'] / 1e5:.6g},{r.status}")
        res.update(flow_lpm=list(qs * 6e4), flow_output_bar=[r.out[f"p_{reg.output}"] / 1e5 for r in q_rows])
    if plots:
        regfigures.characteristic(rows, q_rows, ps, reg.output, reg.command, plots / "characteristic.png",
                                  f"{name}: regulation characteristic")
    return res


def _hysteresis(args, reg, plots, name):
    p0 = reg.nominal.out[f"p_{reg.command}"]
    lo, hi = reg.command_range(0.7 * p0, 1.3 * p0)
    h = reg.hysteresis(args.rate * 1e5, lo, hi)
    dev = h.width / h.expected - 1.0
    print(f"hysteresis: command {lo / 1e5:.4g} -> {hi / 1e5:.4g} -> {lo / 1e5:.4g} -> {hi / 1e5:.4g} bar at "
          f"{args.rate:g} bar/s: loop width {h.width / 1e5:.5f} bar at output {h.mid_output / 1e5:.4g} bar; "
          f"2 F_s / A_eff = 2 x {h.friction:g} N / {abs(h.a_eff) * 1e6:.5g} mm2 = {h.expected / 1e5:.5f} bar "
          f"({100 * dev:+.2f} %)")
    if plots:
        regfigures.hysteresis(h, plots / "hysteresis.png", f"{name}: hysteresis test (seed b Fig. 10)")
    return {"rate_bar_s": args.rate, "command_lo_bar": lo / 1e5, "command_hi_bar": hi / 1e5, "width_bar": h.width / 1e5,
            "law_bar": h.expected / 1e5, "deviation": dev, "a_eff_m2": h.a_eff, "friction_N": h.friction}


def _frictions(args, reg):
    f0 = reg.friction if reg.friction > 0 else 1.0
    return _floats(args.frictions, "--frictions", [round(f0 * k, 4) for k in (0.1, 0.3, 0.5, 0.7, 0.85, 1.0, 1.5, 2.0)])


def _pressures(reg):
    return np.linspace(0.8, 1.5, 8) * reg.p_nominal


def _tradeoff(args, reg, plots, name):
    rows = reg.tradeoff(_frictions(args, reg), _pressures(reg), args.t_run)
    print(f"# friction-stability trade-off of {reg.part} (tracking band: output between the up and down branches over "
          f"{_pressures(reg)[0] / 1e5:g}-{_pressures(reg)[-1] / 1e5:g} bar inlet; oscillates: a kick of "
          f"{reg.kick() * 1e3:.3g} mm still swings after {args.t_run:g} s)")
    print("friction_N,tracking_band_bar,oscillates,amplitude_mm")
    for r in rows:
        print(f"{r.friction:g},{r.band / 1e5:.5g},{str(r.oscillates).lower()},{r.amplitude * 1e3:.4g}")
    osc = [r.friction for r in rows if r.oscillates]
    still = [r.friction for r in rows if not r.oscillates]
    thr = 0.5 * (max(osc) + min(f for f in still if f > max(osc))) if osc and any(f > max(osc) for f in still) else None
    if plots:
        regfigures.tradeoff(rows, thr, plots / "tradeoff.png", f"{name}: friction against tracking error and stability")
    return {"rows": [r.__dict__ for r in rows], "threshold_between_N": thr}


def _threshold(args, reg, plots, name):
    f_lo, f_hi = (parse_floats(args.friction_range, "--friction-range", positive=True) if args.friction_range
                  else [0.2 * reg.friction, 1.3 * reg.friction])
    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    res, found = {}, {}
    for m in methods:
        th = reg.threshold(m, f_lo, f_hi, args.t_run)
        print(studies.describe_threshold(th))
        if m == "harmonic":
            found[m] = th.threshold
            res[m] = {"F_star_N": th.threshold, "Y_mm": th.amplitude_at_threshold * 1e3,
                      "rows": [{k: float(v) for k, v in r.items()} for r in th.rows]}
        else:
            found[m] = th.friction
            res[m] = {"F_star_N": th.friction, "bracket_N": list(th.bracket),
                      "trials": [list(map(float, t)) for t in th.trials]}
        if m == "harmonic" and plots:
            regfigures.harmonic_balance(th, {k: v for k, v in found.items() if k != "harmonic"},
                                        plots / "harmonic_balance.png", f"{name}: describing function of the friction")
    if "orbits" in found and "transients" in found:
        d = studies.agreement(found["orbits"], found["transients"])
        print(f"agreement: periodic orbits {found['orbits']:.4g} N against transients {found['transients']:.4g} N: "
              f"{100 * d:.2f} %")
        res["agreement"] = d
    return res


def _map(args, reg, plots, name):
    fr = _frictions(args, reg)
    c0 = reg.damping if reg.damping > 0 else 10.0
    cs = _floats(args.dampings, "--dampings", [round(c0 * k, 4) for k in (0.25, 1.0, 4.0, 16.0)])
    osc = reg.stability_map(fr, cs, args.t_run)
    print(f"# stability map of {reg.part}: rows friction [N], columns damping [N s/m]; x oscillates, . stable")
    print("friction_N," + ",".join(f"{c:g}" for c in cs))
    for i, f in enumerate(fr):
        print(f"{f:g}," + ",".join("x" if o else "." for o in osc[i]))
    if plots:
        regfigures.stability_map(np.array(fr), np.array(cs), osc, plots / "stability_map.png",
                                 f"{name}: friction against damping")
    return {"frictions_N": fr, "dampings_Ns_m": cs, "oscillates": osc.tolist()}


def _input_transient(args, reg, plots, name):
    tr, cols = reg.input_transient(args.t_end)
    steady = {k: float(v[-1]) for k, v in cols.items() if k != "t_s"}
    peak = {k: float(np.max(v)) for k, v in cols.items() if k != "t_s"}
    print(f"input transient {args.t_end:g} s (seed b Fig. 6 profile): "
          + ", ".join(f"{k} end {steady[k]:.5g} peak {peak[k]:.5g}" for k in steady)
          + f"; wall {tr.wall:.2f} s, {tr.nfev} evaluations, {len(tr.events)} events")
    if plots:
        regfigures.input_transient(cols, plots / "input_transient.png", f"{name}: input-pressure transient (seed b Figs. 6-8)")
    if args.transient_csv:
        keys = list(cols)
        lines = [",".join(keys)] + [",".join(f"{cols[k][j]:.9g}" for k in keys) for j in range(len(cols["t_s"]))]
        atomic_write_text(args.transient_csv, "\n".join(lines) + "\n")
    return {"t_end_s": args.t_end, "end": steady, "peak": peak, "wall_s": tr.wall,
            "events": len(tr.events), "finite": bool(all(math.isfinite(v) for v in steady.values()))}
