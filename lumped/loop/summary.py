"""Human-readable accounts of a loop report: the console summary and the Markdown ``--summary``."""
from __future__ import annotations

import math
from pathlib import Path

from .labels import open_note, pct


def print_summary(rep: dict) -> None:
    """The console account of a loop report (what ``valvelut loop`` prints)."""
    def fmt(s):
        f = lambda v: "n/a" if v is None else f"{v:.3f}"  # noqa: E731
        return (f"p rms {f(s['p_rms_pct'])} % max {f(s['p_max_pct'])} % | "
                f"x rms {f(s['x_rms_pct'])} % max {f(s['x_max_pct'])} %")

    print(f"mode: {rep['mode']} - {rep['mode_reason']}")
    for note in (rep.get("data") or {}).get("notes") or []:
        print(f"data: {note}")
    print(f"noise: p {rep['noise']['p_pct']:.3f} %, x {pct(rep['noise']['x_pct'])} % ({rep['noise']['source']})")
    for line in suspect_lines(rep):
        print(f"suspect rows: {line}")
    print(f"baseline: {fmt(rep['baseline'])}")
    print(f"{'effect':16s} {'score':>10s} {'d_score':>9s} {'p_rms%':>8s} {'x_rms%':>8s} {'sig.match':>9s}  size")
    for c in rep["candidates"]:
        xr = "n/a" if c["x_rms_pct"] is None else f"{c['x_rms_pct']:.3f}"
        pr = "n/a" if c["p_rms_pct"] is None else f"{c['p_rms_pct']:.3f}"
        print(f"{c['effect']:16s} {c['score']:10.2f} {c['delta_score']:9.2f} {pr:>8s} {xr:>8s} "
              f"{c['signature_match']:9.2f}  {c['size']}")
    for e in rep["excluded"]:
        print(f"{e['effect']:16s} not a candidate: {e['reason']}")
    pairs = rep.get("pair_round") or []
    if pairs:
        print("pairs fitted jointly (no single candidate explains the residual):")
        for c in pairs[:6]:
            print(f"  {c['effect']:30s} {c['score']:10.2f} {c['delta_score']:9.2f} "
                  f"{'n/a' if c['p_rms_pct'] is None else format(c['p_rms_pct'], '.3f'):>8s} "
                  f"{'n/a' if c['x_rms_pct'] is None else format(c['x_rms_pct'], '.3f'):>8s}  "
                  f"{'within the noise' if c['fits_noise'] else 'above the noise'}; {c['size']}")
    base = 2 if (pairs and rep["selected"]) else 1
    for i, rnd in enumerate(rep.get("further_rounds", [])):
        print(f"round {i + base + 1} (added to {', '.join(rep['selected_effects'][:i + base])}):")
        for c in rnd:
            print(f"  + {c['effect']:14s} {c['score']:10.2f} {c['delta_score']:9.2f} "
                  f"{'n/a' if c['p_rms_pct'] is None else format(c['p_rms_pct'], '.3f'):>8s} "
                  f"{'n/a' if c['x_rms_pct'] is None else format(c['x_rms_pct'], '.3f'):>8s}  {c['size']}")
    extra = rep.get("selected_effects", [])[1:]
    print(f"selected: {rep['selected']}" + (f" (+ {', '.join(extra)})" if extra else "")
          + f"   unexplained: {str(rep['unexplained']).lower()}")
    print(f"why: {rep['selected_reason']}")
    print(f"final: {fmt(rep['final'])}")
    for key, pu in (rep.get("final_params_uncertainty") or {}).items():
        print(f"fitted {key} = {pu['value']:.5g} (standard uncertainty {pu['sd']:.2g}; 95 % interval "
              f"{pu['ci95'][0]:.4g} to {pu['ci95'][1]:.4g}{open_note(pu)})")
    if "dynamics_identified" in rep:
        dy = rep["dynamics_identified"]
        print(f"step response identifies: effective bulk modulus {dy['fluid.bulk_modulus'] / 1e9:.4g} GPa "
              f"(capacity V/B = {dy['capacity_m3_per_Pa']:.3g} m3/Pa), damping {dy['damping.viscous']:.4g} N s/m"
              f" (normalised RMS {dy['norm_rms']:.2f})")
    if "final_loo" in rep:
        print(f"final, leave-one-out: {fmt(rep['final_loo'])}")


def markdown_summary(rep: dict, title: str = "Closed loop") -> str:
    """A short Markdown account of a loop report, in the order a bench engineer reads it: the data (and
    what is suspect in them), the mode, the noise, the declared model, the candidates, the one chosen
    and the errors after it (with the residual plots)."""
    f = _f
    L = [f"# {title}", "", "## 1. Data", ""]
    inp = rep.get("inputs", {})
    if inp:
        L += [f"Measured data `{inp.get('measured')}`, valve `{inp.get('valve')}`, force model "
              f"`{inp.get('force_model')}`" + (f", overrides {inp.get('set')}" if inp.get("set") else "") + ".", ""]
    for note in (rep.get("data") or {}).get("notes") or []:
        L += [f"**Data:** {note}.", ""]
    L += _md_table_use(rep)
    sl = suspect_lines(rep)
    if sl:
        L += ["**Suspect rows:**", ""] + [f"- {line}" for line in sl] + [""]
    steps = (rep.get("input_timing") or {}).get("steps") or []
    if steps:
        L += ["**Logged flow steps** (each happened at an unknown time between two readings: fitted):", ""]
        L += [f"- rows {s_['rows'][0]}-{s_['rows'][1]} ({f(s_['q_before_lpm'], 1)} -> {f(s_['q_after_lpm'], 1)} "
              f"l/min): at {1e3 * s_['t_step_s']:.5f} ms, phase {s_['phase']:.3f} of the interval" for s_ in steps]
        L += [""]
    mr = rep["mode_reason"]
    L += ["## 2. Mode", "", f"**Mode: {rep['mode']}.** {mr[:1].upper() + mr[1:]}.", ""]
    if rep.get("mode_note"):
        L += [rep["mode_note"], ""]
    fa = rep.get("flow_area_check")
    if fa and fa.get("zero_flow_stroke_mm") is not None:
        L += [f"**Flow-area check:** {fa['explanation']}: zero flow at x = {fa['zero_flow_stroke_mm']:.3f} mm "
              f"reported.", ""]
    fo = rep.get("free_orifice") or {}
    if fo.get("k_s"):
        parts = []
        for key, label in (("k_s", "Cd pi d and stroke zero"), ("k_s_R", "+ series restriction")):
            r = fo.get(key)
            if r:
                parts.append(f"{label}: p {f(r['p_rms_pct'])} / {f(r['p_max_pct'])} % rms / max"
                             + (f", leave-one-out {f(r['loo_p_rms_pct'])} / {f(r['loo_p_max_pct'])} %"
                                if "loo_p_rms_pct" in r else ""))
        L += [f"**Free-orifice reference** ({fo['explanation']}): " + "; ".join(parts) + ".", ""]
    n = rep["noise"]
    L += ["## 3. Noise", "", f"**Noise level:** p {f(n['p_pct'])} %, x {f(n['x_pct'])} % ({n['explanation']}).", ""]
    L += ["## 4. The declared model (baseline)", ""] + _md_errors(rep, ("baseline",)) + [""]
    L += ["## 5. Candidates", ""] + _md_rounds(rep) + [""]
    L += ["## 6. Chosen", ""] + _md_chosen(rep)
    L += ["## 7. After", ""] + _md_errors(rep, ("baseline", "final", "final_loo")) + _md_per_point(rep)
    if rep.get("plots"):
        L += ["", "Plots (the residuals before and after: residuals.png): "
              + ", ".join(f"[{Path(p).name}]({Path(p).name})" for p in rep["plots"])]
    return "\n".join(L) + "\n"


def suspect_lines(rep: dict) -> list[str]:
    """The suspect-row screen's account (``suspect_rows``): the rows left out, how far off, the result
    without and with them; fewer than 10 rows: that a bad row cannot be told from an effect."""
    sr = rep.get("suspect_rows")
    if not sr:
        return []
    if not sr.get("rows"):
        return [sr["statement"] + "."]
    out = [f"line {r['row']}: {r['column']} {r['value']:.4g} (model {r['model']:.4g} {r['column'].split('_')[-1]}), "
           f"{r['off_noise_units']:+.1f} noise units off the rest: left out" + (f" ({r['note']})" if r.get("note") else "")
           for r in sr["rows"]]

    def says(o):
        eff = ", ".join(o["selected_effects"]) or "nothing selected"
        fin = o["final"]
        return (f"{eff}, {'unexplained' if o['unexplained'] else 'explained'} (p rms {pct(fin['p_rms_pct'], 3)} %, "
                f"x rms {pct(fin['x_rms_pct'], 3)} %, normalised RMS {o['final_norm_rms']:.2f}, "
                f"{o['n_points']} points)")

    out.append(f"without them: {says(sr['without'])}")
    w = sr["with"]
    mode = (f"; the mode detected with them: {w['mode_detected']}" if w.get("mode_detected")
            and w["mode_detected"] != sr["without"]["mode"] else "")
    out.append(f"with them: {says(w)}{mode}")
    return out


def _md_table_use(rep: dict) -> list[str]:
    """Plausibility warnings, data points clamped to the table (--clamp), LUT flags at the data."""
    L = []
    for w in rep.get("plausibility_warnings") or []:
        L += [f"**Warning:** {w}.", ""]
    dc = rep.get("data_clamped") or {}
    if dc.get("count"):
        L += [f"**Table:** {dc['count']} data point(s) outside the LUT's range, clamped to its edge (--clamp): "
              f"line(s) {', '.join(str(r) for r in dc['rows'])}.", ""]
    for fl in rep.get("lut_flags") or []:
        if fl.get("used_flagged"):
            L += [f"**LUT flag:** {fl['flag']} at {fl['used_flagged']} of the {fl['used']} table points the data "
                  f"read ({sum(fl['points_flagged'])} of {len(fl['points_flagged'])} points; {fl['meaning']}).", ""]
    return L


def _f(v, d=2):
    return pct(v, d)


def _md_errors(rep: dict, keys: tuple) -> list[str]:
    """The errors table of the report's summaries ``keys`` (baseline, final, final_loo)."""
    f = _f
    names = {"baseline": "declared model (baseline)", "final": "final (fit to all points)",
             "final_loo": "final, leave-one-out"}
    L = ["| | p rms % | p max % | x rms % | x max % |", "|---|---|---|---|---|"]
    for key in keys:
        if key in rep:
            s_ = rep[key]
            L.append(f"| {names[key]} | {f(s_['p_rms_pct'])} | {f(s_['p_max_pct'])} | {f(s_['x_rms_pct'])} | "
                     f"{f(s_['x_max_pct'])} |")
    return L


def _md_chosen(rep: dict) -> list[str]:
    """The decision and its reason, fitted parameters."""
    L = [f"**Selected: {rep['selected']}**" + (f" (+ {', '.join(rep['selected_effects'][1:])})"
                                              if len(rep.get('selected_effects', [])) > 1 else "")
         + f"; unexplained: {str(rep['unexplained']).lower()}.", "", rep["selected_reason"], ""]
    pus = rep.get("final_params_uncertainty") or {}
    if pus:
        L += ["Fitted parameters (linearised at the optimum, scaled by the reduced chi-square when above 1):", "",
              "| parameter | value | standard uncertainty | 95 % interval |", "|---|---|---|---|"]
        L += [f"| `{k}` | {v['value']:.5g} | {v['sd']:.2g} | {v['ci95'][0]:.4g} to {v['ci95'][1]:.4g}"
              f"{open_note(v)} |" for k, v in pus.items()]
        L += [""]
    return L


def _md_rounds(rep: dict) -> list[str]:
    """Tables of the candidates, the pairs and the further rounds; the excluded effects."""
    f = _f
    L = []
    L += [f"Candidates ({rep['criterion']} score, lower is better; baseline {f(rep['baseline_score'], 1)}):", "",
          "| effect | score | gain | p rms % | x rms % | signature match | fitted |", "|---|---|---|---|---|---|---|"]
    for c in rep["candidates"]:
        L.append(f"| {c['effect']} | {f(c['score'], 1)} | {f(c['delta_score'], 1)} | {f(c['p_rms_pct'])} | "
                 f"{f(c['x_rms_pct'])} | {f(c['signature_match'])} | {c['size']} |")
    pairs = rep.get("pair_round") or []
    if pairs:
        L += ["", "No single candidate explains the residual: pairs fitted jointly (gain over the best single "
                  "candidate):", "", "| pair | score | gain | p rms % | x rms % | residual | fitted |",
              "|---|---|---|---|---|---|---|"]
        for c in pairs:
            L.append(f"| {c['effect']} | {f(c['score'], 1)} | {f(c['delta_score'], 1)} | {f(c['p_rms_pct'])} | "
                     f"{f(c['x_rms_pct'])} | {'within the noise' if c['fits_noise'] else 'above the noise'} | {c['size']} |")
    base = 2 if (pairs and rep["selected"]) else 1
    for i, rnd in enumerate(rep.get("further_rounds", [])):
        L += ["", f"Further effects tried together with {', '.join(rep['selected_effects'][:i + base])}:", "",
              "| + effect | score | gain | p rms % | x rms % | fitted |", "|---|---|---|---|---|---|"]
        for c in rnd:
            L.append(f"| {c['effect']} | {f(c['score'], 1)} | {f(c['delta_score'], 1)} | {f(c['p_rms_pct'])} | "
                     f"{f(c['x_rms_pct'])} | {c['size']} |")
    if rep["excluded"]:
        L += ["", "Not candidates in this mode:", ""]
        L += [f"- `{e['effect']}`: {e['reason']}" for e in rep["excluded"]]
    return L


def _md_per_point(rep: dict) -> list[str]:
    """The per-point table."""
    L = []
    pp = rep.get("per_point") or []
    if pp:
        loo = "p_err_loo_pct" in pp[0]
        L += ["", "Per point (errors = 100 (model - measured)/measured):", "",
              "| line | Q l/min | p bar | x mm | p model0 | x model0 | p model | x model | err p % | err x % |"
              + (" LOO p % | LOO x % |" if loo else ""),
              "|---|---|---|---|---|---|---|---|---|---|" + ("---|---|" if loo else "")]
        def g(v, spec):  # a number of the per-point table, or "–" (no stroke reading, no model answer)
            return "–" if v is None or not math.isfinite(v) else format(v, spec)

        for r in pp:
            L.append(f"| {r['row']} | {g(r['q_lpm'], '.2f')} | {g(r['p_bar'], '.3f')} | {g(r['x_mm'], '.4f')} | "
                     f"{g(r['p_model0_bar'], '.3f')} | {g(r['x_model0_mm'], '.4f')} | {g(r['p_model_bar'], '.3f')} | "
                     f"{g(r['x_model_mm'], '.4f')} | {g(r['p_err_pct'], '+.2f')} | {g(r['x_err_pct'], '+.2f')} |"
                     + (f" {g(r['p_err_loo_pct'], '+.2f')} | {g(r['x_err_loo_pct'], '+.2f')} |" if loo else ""))
    return L
