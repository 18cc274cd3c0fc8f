"""Randomised robustness sweep of the closed loop on data it has not been tuned on.

Each trial draws a data kind (spring, spring with both branches, held stroke), a number of points,
a noise level, an effect of the library (or none) and its size from a wide range (from near the
noise to large), makes synthetic data with the reference valve and its CFD table
(``valvelut.lumped.synth.generate``, what ``valvelut synth`` does), runs the whole loop with default options
(``valvelut.lumped.loop.run_loop``, what ``valvelut loop`` does) and records what it selected, the size it
recovered and the error left.

    .venv/bin/python scripts/studies/loop_robustness_sweep.py --trials 120 --seed 1 --out reports/loop_robustness/sweep.json

(run from the repository, or give it with --root: --out and --keep are relative to it)

A trial counts as *found* when the loop selects the effect put in (alone or in a pair), *not_visible*
when it selects nothing and the declared model already fits the data within the noise (normalised
RMS <= 1.2), *missed* when it selects nothing otherwise, *ambiguous_named* when it selects another
effect but names the true one (ambiguous_with, also_consistent), *wrong* when it selects another
effect without naming it, and *unexplained* when it says so.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

from valvelut import config as vconfig
from valvelut.errors import ValveLutError
from valvelut.lumped import effects as fx
from valvelut.lumped import synth
from valvelut.lumped.forces import clamping
from valvelut.lumped.loop import run_loop
from valvelut.lumped.measured import LPM


def draw_size(rng, effect: str, cfg: dict) -> float:
    """The effect's parameter value (SI), log-uniform over a range from near the noise to large."""
    lu = lambda lo, hi: float(math.exp(rng.uniform(math.log(lo), math.log(hi))))  # noqa: E731
    sign = 1.0 if rng.random() < 0.5 else -1.0
    if effect == "dry_friction":
        return lu(1.0, 30.0)                       # N; loop width 2F/A_seat = 0.06-1.7 bar
    if effect == "back_pressure":
        return lu(3e9, 1e11)                       # Pa s2/m6; 0.035-1.2 bar at 65 l/min
    if effect == "stroke_offset":
        return sign * lu(0.01e-3, 0.15e-3)         # m
    if effect == "spring_rate":
        return cfg["spring"]["stiffness"] * lu(1.1, 2.5) ** sign   # N/m; 9150 N/m x or / 1.1-2.5
    if effect == "preload_error":
        return cfg["spring"]["preload"] * (1 + sign * lu(0.01, 0.15))
    if effect == "leakage":
        return lu(3e-12, 1e-10)                    # m3/(s Pa); 0.15-5 l/min at 8.4 bar
    if effect == "viscosity":
        return cfg["fluid"]["viscosity"] * lu(0.4, 2.5) ** sign
    if effect == "entrained_air":
        return cfg["fluid"]["bulk_modulus"] / lu(1.5, 15.0)   # Pa; 1.5 GPa -> 0.1-1 GPa
    if effect == "damping":
        return cfg["damping"]["viscous"] * lu(1.3, 4.0) ** sign
    raise ValueError(effect)


def trial(rng, cfg, model, i: int, keep: Path | None = None, only=None, no_stroke: bool = False) -> dict | None:
    if no_stroke:  # p-Q data (a bench without a stroke sensor): held-stroke data need the stroke
        kind = str(rng.choice(["spring", "loop", "time"], p=[0.4, 0.35, 0.25]))
    else:
        kind = str(rng.choice(["spring", "loop", "held-stroke", "time"], p=[0.28, 0.24, 0.28, 0.2]))
    mode = {"held-stroke": "held-stroke", "time": "time"}.get(kind, "spring")
    branches = kind == "loop"
    pool = fx.TIME_EFFECTS if mode == "time" else fx.STATIC_EFFECTS
    allowed = [e for e in pool if fx.LIBRARY[e].identifiable(mode, branches)[0]
               and not (no_stroke and e in fx.STROKE_ONLY)]
    effect = None if rng.random() < 0.15 else str(rng.choice(allowed))
    size = draw_size(rng, effect, cfg) if effect else None
    n = int(rng.choice([8, 12, 20, 40]))
    noise = float(rng.choice([0.002, 0.002, 0.005]))
    q_lo, q_hi = float(rng.uniform(8, 20)), float(rng.uniform(45, 70))
    q = np.linspace(q_lo, q_hi, n) * LPM
    rec = {"i": i, "kind": kind, "effect": effect, "size": size, "n": n, "noise": noise,
           "q_range_lpm": [round(q_lo, 2), round(q_hi, 2)]}
    x_held = None
    time_opts = None
    if mode == "time":  # a flow step up, sampled every 10 us for 8-12 ms
        q0 = float(rng.uniform(12, 30))
        time_opts = {"q0_lpm": q0, "q1_lpm": q0 + float(rng.uniform(10, 30)), "t_step": 0.002,
                     "t_end": float(rng.uniform(0.008, 0.012))}
        rec["step_lpm"] = [round(time_opts["q0_lpm"], 2), round(time_opts["q1_lpm"], 2)]
        rec.pop("n")
        rec.pop("q_range_lpm")
    # static truths must lie in the CFD table (else there is no truth: "no_data"); a step response
    # may pass briefly outside it (pressure swings), and is simulated as the loop does, clamped to
    # the table's edge and counted (what `valvelut synth --clamp` does)
    model.clamped = 0
    try:
        with clamping(model, mode == "time"):
            if mode == "held-stroke":
                x_held = synth.held_strokes(synth.true_config(cfg, effect, size), model, q)
            data, _ = synth.generate(cfg, model, effect, size, mode=mode, q=q, branches=branches, noise=noise,
                                     seed=int(rng.integers(1 << 30)), x_held=x_held, time_opts=time_opts)
    except ValveLutError as e:
        rec["outcome"] = "no_data"
        rec["why"] = str(e)[:200]
        return rec
    finally:
        rec["truth_clamped"] = int(model.clamped)
    if no_stroke:
        data.x = np.full(data.n, np.nan)  # the stroke column dropped (written without x_mm by --keep)
    if keep is not None:
        keep.mkdir(parents=True, exist_ok=True)
        data.write_csv(keep / f"trial{i:03d}.csv")
    if only is not None and i not in only:
        return None
    t0 = time.perf_counter()
    try:
        res = run_loop(data, model, cfg, mode="auto", accuracy=noise, workers=1)
    except ValveLutError as e:
        rec["outcome"] = "error"
        rec["why"] = str(e)[:300]
        return rec
    rep = res.report
    rec["seconds"] = round(time.perf_counter() - t0, 2)
    sel = rep["selected"]
    sel_list = list(rep.get("selected_effects") or ([] if sel is None else [sel]))
    rec["selected"] = sel
    rec["unexplained"] = bool(rep["unexplained"])
    rec["baseline_p_rms"] = rep["baseline"]["p_rms_pct"]
    rec["final_p_rms"] = rep["final"]["p_rms_pct"]
    rec["final_x_rms"] = rep["final"]["x_rms_pct"]
    rec["baseline_norm_rms"] = rep["baseline_norm_rms"]
    if effect is None:
        rec["outcome"] = "correct_null" if not sel_list and not rec["unexplained"] else (
            "false_alarm" if sel_list else "unexplained")
    elif effect in sel_list:
        key = fx.LIBRARY[effect].params[0].key
        s, k = key.split(".")
        declared = cfg[s][k]
        fitted = rep["final_params"][key]
        rec["recovered"] = (fitted - declared) / (size - declared)
        pu = (rep.get("final_params_uncertainty") or {}).get(key)
        if pu:
            rec["rel_sd"] = pu["sd"] / abs(size - declared)
            lo, hi = pu["ci95"]
            opened = pu.get("open") or []  # a side where the model leaves the table: not bounded by the data
            rec["ci95_open"] = opened
            rec["in_ci95"] = bool((lo <= size or "lower" in opened) and (size <= hi or "upper" in opened))
        rec["outcome"] = "found" if len(sel_list) == 1 else "found_in_pair"
    elif effect in (rep.get("ambiguous_with") or []) + [a["effect"] for a in rep.get("also_consistent") or []]:
        # another effect selected, the true one named as indistinguishable or as also consistent
        rec["outcome"] = "ambiguous_named"
    elif rec["unexplained"]:
        rec["outcome"] = "unexplained"
    elif not sel_list:
        alt = rep.get("against_instruments_only") or {}
        rec["against_instruments_only"] = alt.get("selected_effects")
        # hidden by the CFD table's own uncertainty, but named in the report
        if effect in (alt.get("selected_effects") or []):
            rec["outcome"] = "named_not_adopted"
        else:  # not visible: the declared model already fits within the noise (normalised RMS <= 1.2)
            rec["outcome"] = "missed" if rec["baseline_norm_rms"] > 1.2 else "not_visible"
    else:
        rec["outcome"] = "wrong"
    # how visible the effect was: the baseline error against the noise level the loop used
    nz = rep.get("noise", {})
    rec["noise_p_pct"] = nz.get("p_pct")
    rec["noise_x_pct"] = nz.get("x_pct")
    return rec


OUTCOMES = ("found", "found_in_pair", "correct_null", "ambiguous_named", "named_not_adopted", "not_visible", "missed",
            "wrong",
            "unexplained", "false_alarm", "error", "no_data")


def summary_md(recs: list, seed: int, no_stroke: bool = False) -> str:
    """Markdown: outcomes per data kind, size recovery of the found effects, the failures listed."""
    kinds = ["spring", "loop", "held-stroke", "time"]
    used = [o for o in OUTCOMES if any(r["outcome"] == o for r in recs)]
    lines = [f"Randomised sweep, seed {seed}, {len(recs)} trials (`scripts/studies/loop_robustness_sweep.py`"
             + (", `--no-stroke`: no x column" if no_stroke else "") + ").", "",
             "Outcomes as in the script's docstring and README.md.", "",
             "| data | trials | " + " | ".join(used) + " |", "|---|---|" + "---|" * len(used)]
    for k in kinds + ["all"]:
        rk = [r for r in recs if k == "all" or r["kind"] == k]
        if not rk:
            continue
        lines.append(f"| {k} | {len(rk)} | " + " | ".join(str(sum(r['outcome'] == o for r in rk)) for o in used) + " |")
    rec = [r["recovered"] for r in recs if "recovered" in r]
    if rec:
        dev = np.abs(np.array(rec) - 1.0) * 100
        lines += ["", f"Size recovered (fitted change / true change) over {len(rec)} found effects: median deviation "
                      f"{np.median(dev):.2f} %, 90th percentile {np.percentile(dev, 90):.2f} %, largest {dev.max():.1f} %; "
                      f"within 20 %: {int(np.sum(dev <= 20))} of {len(rec)}."]
    cov = [r["in_ci95"] for r in recs if "in_ci95" in r]
    if cov:
        n_open = sum(bool(r.get("ci95_open")) for r in recs if "in_ci95" in r)
        lines += ["", f"The true size lies inside the loop's reported 95 % interval (`final_params_uncertainty`) in "
                      f"{sum(cov)} of {len(cov)} found effects ({100 * sum(cov) / len(cov):.0f} %)"
                      + (f"; {n_open} of these intervals are reported open on one side (the model leaves the CFD "
                         f"table there)" if n_open else "") + "."]
    bad = [r for r in recs if r["outcome"] in ("missed", "wrong", "unexplained", "false_alarm", "error",
                                               "ambiguous_named", "named_not_adopted", "not_visible")]
    if bad:
        lines += ["", "| trial | data | effect put in | size (SI) | n | noise | baseline p rms % | loop noise p % | "
                      "baseline normalised RMS | outcome | selected | against instruments only |",
                  "|---|---|---|---|---|---|---|---|---|---|---|---|"]
        for r in bad:
            sz = "" if r["size"] is None else f"{r['size']:.3g}"
            lines.append(f"| {r['i']} | {r['kind']} | {r['effect']} | {sz} | {r.get('n', '')} | {r['noise']} | "
                         f"{r.get('baseline_p_rms', float('nan')):.2f} | {r.get('noise_p_pct') or float('nan'):.2f} | "
                         f"{r.get('baseline_norm_rms', float('nan')):.2f} | "
                         f"{r['outcome']} | {r.get('selected')} | {r.get('against_instruments_only') or ''} |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=60)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--valve", default=None)
    ap.add_argument("--lut", default=None)
    ap.add_argument("--model", choices=("lut", "analytic"), default="lut",
                    help="force model of both the data and the loop (as valvelut synth/loop --model)")
    ap.add_argument("--root", default=".", help="the repository (default: the working directory)")
    ap.add_argument("--out", default="reports/loop_robustness/sweep.json", help="relative to ROOT")
    ap.add_argument("--keep", help="write each trial's data CSV to this folder, relative to ROOT (valvelut loop --measured DIR/trialNNN.csv)")
    ap.add_argument("--no-stroke", action="store_true",
                    help="drop the stroke column: p-Q data of a bench without a stroke sensor (spring, loop, time)")
    ap.add_argument("--only", help="comma-separated trial numbers to run the loop on (the others are drawn, not run)")
    a = ap.parse_args(argv)
    cfg = vconfig.load(a.valve, [])
    from valvelut.lumped import commands

    class Args:  # what the CLI passes
        lut = a.lut
        model = a.model
        valve = a.valve

    model = commands.load_model(Args, cfg)
    rng = np.random.default_rng(a.seed)
    recs = []
    only = {int(v) for v in a.only.split(",")} if a.only else None
    keep = Path(a.root) / a.keep if a.keep else None
    for i in range(a.trials):
        r = trial(rng, cfg, model, i, keep, only, no_stroke=a.no_stroke)
        if r is None:
            continue
        recs.append(r)
        print(json.dumps({k: (round(v, 4) if isinstance(v, float) else v) for k, v in r.items()}), flush=True)
    out = Path(a.root) / a.out
    tmp = out.with_suffix(".tmp")
    tmp.write_text(json.dumps({"seed": a.seed, "trials": recs}, indent=1, default=float))
    tmp.replace(out)
    md = out.with_suffix(".md")
    md.write_text(summary_md(recs, a.seed, a.no_stroke))
    outcomes = {}
    for r in recs:
        outcomes[r["outcome"]] = outcomes.get(r["outcome"], 0) + 1
    print(json.dumps(outcomes))
    return 0


if __name__ == "__main__":
    sys.exit(main())
