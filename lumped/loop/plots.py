"""PNG plots of a loop run: residuals, characteristic (or time series), held-stroke flow area."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from valvelut.errors import ValveLutError
from valvelut.io import atomic_path

from .. import hydraulics, steady
from ..balance import Poppet
from ..forces import clamping
from ..measured import BAR, LPM, MM
from .problem import Problem
from .run import LoopResult


def _savefig(fig, path: Path) -> None:
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110)


MARKS = {"up": ("o", "^"), "down": ("s", "v")}  # (declared, final) marker per branch


def write_plots(result: LoopResult, outdir, title: str = "") -> list[str]:
    """residuals.png, characteristic.png (static) or timeseries.png (time series); flow_area.png
    (held stroke)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    outdir = Path(outdir)
    files = [plot_residuals(result, outdir, plt, title), plot_characteristic(result, outdir, plt, title)]
    if result.prob.mode == "held-stroke":
        files.append(_plot_flow_area(result, outdir, plt))
    return files


def x_axis(prob: Problem):
    """(abscissa values, label) of the plots: time for a time series, else the flow."""
    d = prob.data
    if prob.mode == "time":
        return d.t, "t [s]"
    return d.q / LPM, "Q [l/min]"


def plot_residuals(result: LoopResult, outdir: Path, plt, title: str) -> str:
    """residuals.png: relative errors of the declared and the final model with the noise band."""
    prob = result.prob
    rep = result.report
    d = prob.data
    ep0, ex0 = prob.rel_errors(*result.pred0)
    ep1, ex1 = prob.rel_errors(*result.pred1)
    sel = rep["selected"] or "nothing added"
    xcoord, xlabel = x_axis(prob)
    dirs = d.directions()
    marks = MARKS

    fig, axes = plt.subplots(2, 1, figsize=(7.5, 6.5), sharex=True)
    for ax, e0, e1, name, sig in ((axes[0], ep0, ep1, "p", prob.sigma_p), (axes[1], ex0, ex1, "x", prob.sigma_x)):
        if name == "x" and not d.has_x:
            ax.text(0.5, 0.5, "no stroke column (x_mm) in the data: p alone was fitted", transform=ax.transAxes,
                    ha="center", va="center", fontsize=9, color="0.3")
            ax.set_ylabel("x: (model - measured)/measured [%]")
            ax.set_xlim(float(np.min(xcoord)), float(np.max(xcoord)))
            continue
        for b in ("up", "down"):
            s = dirs == b
            if not np.any(s):
                continue
            lab = f" ({b})" if d.has_branches else ""
            ms = 3 if d.n > 60 else 6
            ax.plot(xcoord[s], 100 * e0[s], marks[b][0], mfc="none", color="tab:red", ms=ms,
                    label=f"declared model{lab}")
            ax.plot(xcoord[s], 100 * e1[s], marks[b][1], color="tab:blue", ms=ms, label=f"+ {sel}{lab}")
            pp = rep.get("per_point") or []
            key = f"{name}_err_loo_pct"
            if rep["selected"] and pp and key in pp[0]:
                loo = np.array([r[key] for r in pp], float)
                ax.plot(xcoord[s], loo[s], "D", mfc="none", color="tab:green", ms=ms + 1,
                        label=f"+ {sel}, leave-one-out{lab}")
        _mark_table_source(ax, rep, xcoord, 100 * e1)
        mark_data_table(ax, rep, xcoord, 100 * e0)
        order = np.argsort(xcoord)
        ax.fill_between(xcoord[order], -200 * sig[order], 200 * sig[order], color="0.85", label="±2σ noise level")
        ax.axhline(0, color="k", lw=0.6)
        ax.set_ylabel(f"{name}: (model - measured)/measured [%]")
        if name == "p" and prob.mode == "held-stroke":
            ax.set_title("held-stroke mode: p from measured Q, x", fontsize=9)
        ax.legend(fontsize=7, loc="best")
        ax.grid(alpha=0.3)
    axes[1].set_xlabel(xlabel)
    fig.suptitle(title or f"closed loop residuals ({prob.mode} mode)", fontsize=10)
    fig.tight_layout()
    _savefig(fig, outdir / "residuals.png")
    plt.close(fig)
    return str(outdir / "residuals.png")


def _mark_table_source(ax, rep: dict, xc, y) -> None:
    """Ring the final model's points below the table's first stroke (near-closed law) and cross those whose
    table query was clamped (report ``final_point_source`` / ``final_point_clamped``)."""
    src = np.asarray(rep.get("final_point_source") or [], dtype=object)
    clp = np.asarray(rep.get("final_point_clamped") or [], dtype=int)
    if src.size != np.size(xc) or clp.size != np.size(xc):
        return
    law, cl = src == "law", clp > 0
    if np.any(law):
        ax.plot(xc[law], y[law], "o", mfc="none", mec="0.4", ms=10, label="final: near-closed law (no CFD point)")
    if np.any(cl):
        ax.plot(xc[cl], y[cl], "kx", ms=9, label=f"final: table clamped ({int(cl.sum())})")


def mark_data_table(ax, rep: dict, xc, y) -> None:
    """Mark the data points whose declared-model evaluation was clamped to the table (``data_clamped``,
    with --clamp) and those reading a LUT cell with a physics flag (``lut_flags``, e.g. cavitation)."""
    n = np.size(xc)
    dc = np.asarray((rep.get("data_clamped") or {}).get("points") or [], dtype=int)
    if dc.size == n and np.any(dc > 0):
        s = dc > 0
        ax.plot(xc[s], y[s], "+", color="k", ms=12, mew=1.5, label=f"data: table clamped ({int(s.sum())})")
    for f, color in zip(rep.get("lut_flags") or [], ("tab:purple", "tab:orange")):
        fl = np.asarray(f.get("points_flagged") or [], dtype=int)
        if fl.size == n and np.any(fl > 0):
            s = fl > 0
            ax.plot(xc[s], y[s], "*", color=color, ms=11, mfc="none",
                    label=f"LUT: {f['flag']} flagged cell ({int(s.sum())}; {f['meaning']})")


def plot_characteristic(result: LoopResult, outdir: Path, plt, title: str) -> str:
    """characteristic.png (p and x against Q: data, declared and final model) or timeseries.png."""
    prob = result.prob
    rep = result.report
    d = prob.data
    sel = rep["selected"] or "nothing added"
    _, xlabel = x_axis(prob)
    dirs = d.directions()
    marks = MARKS
    fig, axes = plt.subplots(2, 1, figsize=(7.5, 6.5), sharex=True)
    p0, x0 = result.pred0
    p1, x1 = result.pred1
    if prob.mode == "time":
        axes[0].plot(d.t, d.p / BAR, ".", color="k", ms=2, label="measured")
        axes[0].plot(d.t, p0 / BAR, "-", color="tab:red", label="declared model")
        axes[0].plot(d.t, p1 / BAR, "-", color="tab:blue", label=f"+ {sel}")
        axes[1].plot(d.t, d.x / MM, ".", color="k", ms=2, label="measured")
        axes[1].plot(d.t, x0 / MM, "-", color="tab:red")
        axes[1].plot(d.t, x1 / MM, "-", color="tab:blue")
        name = "timeseries.png"
    else:
        curves = model_curves(prob, result.cfg0, result.cfg_final)
        for b in ("up", "down"):
            s = dirs == b
            if not np.any(s):
                continue
            lab = f" ({b})" if d.has_branches else ""
            axes[0].plot(d.q[s] / LPM, d.p[s] / BAR, marks[b][0], color="k", mfc="none", label=f"measured{lab}")
            if b == "up":
                mark_data_table(axes[0], rep, d.q / LPM, d.p / BAR)
            if d.has_x:
                axes[1].plot(d.q[s] / LPM, d.x[s] / MM, marks[b][0], color="k", mfc="none")
            for key, color, what in (("base", "tab:red", "declared model"), ("final", "tab:blue", f"+ {sel}")):
                if (key, b) in curves:
                    qq, pp, xx = curves[(key, b)]
                    ls = "-" if b == "up" else "--"
                    axes[0].plot(qq / LPM, pp / BAR, ls, color=color, label=f"{what}{lab}")
                    if prob.mode != "held-stroke":
                        axes[1].plot(qq / LPM, xx / MM, ls, color=color)
            if prob.mode == "held-stroke":
                # the model's stroke for the measured Q and p (the orifice relation inverted), at the points
                axes[1].plot(d.q[s] / LPM, x0[s] / MM, "x", color="tab:red", ms=8, label="declared model")
                if rep["selected"]:
                    axes[1].plot(d.q[s] / LPM, x1[s] / MM, "+", color="tab:blue", ms=10, mew=1.5, label=f"+ {sel}")
                axes[1].legend(fontsize=7)
        name = "characteristic.png"
        if not d.has_x:
            axes[1].set_title("the model's stroke (the data have no stroke column)", fontsize=8)
        if prob.mode == "held-stroke":
            axes[0].set_title("held stroke: p of the model along the measured (Q, x) path", fontsize=8)
            axes[1].set_title("model stroke: the one that passes the measured Q at the measured p", fontsize=8)
    axes[0].set_ylabel("inlet pressure p [bar]")
    axes[1].set_ylabel("stroke x [mm]")
    axes[1].set_xlabel(xlabel)
    axes[0].legend(fontsize=7)
    for ax in axes:
        ax.grid(alpha=0.3)
    fig.suptitle(title or ("step response: data and model" if prob.mode == "time" else
                          f"characteristic and data ({prob.mode} mode)"), fontsize=10)
    fig.tight_layout()
    _savefig(fig, outdir / name)
    plt.close(fig)
    return str(outdir / name)


def _plot_flow_area(result: LoopResult, outdir: Path, plt) -> str:
    """Held stroke: the measured 'flow area' Q / sqrt(2 dp/rho) (= Cd pi d x_true by the definition of
    Cd) against the reported stroke, with a straight line through it: where it crosses zero is where
    flow starts; the model's values (declared and final) at the same points."""
    prob = result.prob
    d = prob.data
    rho = result.cfg0["fluid"]["density"]

    def area(cfg, p):
        dp = np.maximum(p - np.asarray(hydraulics.outlet_pressure(cfg, d.q), float), 1.0)
        return d.q / np.sqrt(2 * dp / rho) * 1e6  # mm2

    a_meas = area(result.cfg0, d.p)
    coef = np.polyfit(d.x, a_meas, 1) if d.n >= 2 else np.array([np.nan, np.nan])
    x0 = -coef[1] / coef[0] if coef[0] else np.nan
    fig, ax = plt.subplots(figsize=(7.5, 4.5))
    ax.plot(d.x / MM, a_meas, "o", color="k", mfc="none", label="measured: Q / sqrt(2 p / rho)")
    xx = np.linspace(min(0.0, x0 * 1e3 if np.isfinite(x0) else 0.0), float(np.max(d.x / MM)) * 1.05, 50)
    ax.plot(xx, np.polyval(coef, xx * MM), ":", color="0.4",
            label=f"straight line: zero flow area at x = {x0 * 1e3:.3f} mm reported")
    p0, _ = result.pred0
    p1, _ = result.pred1
    ax.plot(d.x / MM, area(result.cfg0, p0), "x", color="tab:red", ms=8, label="declared model (same Q, x)")
    if result.report["selected"]:
        ax.plot(d.x / MM, area(result.cfg_final, p1), "+", color="tab:blue", ms=10, mew=1.5,
                label=f"+ {result.report['selected']}")
    elif result.report.get("best_partial") and result.rows:
        f = result.rows[0]["_fit"]
        pb, _ = prob.predict(f.cfg, want_x=False)
        ax.plot(d.x / MM, area(f.cfg, pb), "+", color="tab:orange", ms=10, mew=1.5,
                label=f"+ {result.report['best_partial']} (best partial, not selected)")
    ax.axhline(0, color="k", lw=0.6)
    ax.axvline(0, color="k", lw=0.6)
    ax.set_xlabel("reported stroke x [mm]")
    ax.set_ylabel("flow area Cd pi d x_true [mm2]")
    ax.set_title("held stroke: where does the flow start?", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    path = Path(outdir) / "flow_area.png"
    _savefig(fig, path)
    plt.close(fig)
    return str(path)


def model_curves(prob: Problem, cfg0, cfg1) -> dict:
    """{(base|final, branch): (Q, p, x)} along the data's flows, the table clamped quietly."""
    with clamping(prob.model, "quiet"):  # as in the fits: a curve may reach just past the table's edge
        return _curves(prob, cfg0, cfg1)


def _curves(prob: Problem, cfg0, cfg1) -> dict:
    d = prob.data
    out = {}
    dirs = d.directions()
    for b in ("up", "down"):
        s = np.flatnonzero(dirs == b)
        if not len(s):
            continue
        qlo, qhi = d.q[s].min(), d.q[s].max()
        qq = np.linspace(qlo, qhi, 40 if prob.mode == "spring" else 60)
        for key, cfg in (("base", cfg0), ("final", cfg1)):
            if key == "final" and cfg is cfg0:
                continue
            try:
                if prob.mode == "spring":
                    ch = steady.characteristic(cfg, prob.model, qq, direction=b)
                    out[(key, b)] = (qq, ch.p, ch.x_sensor)
                else:
                    order = s[np.argsort(d.q[s])]
                    xs = np.interp(qq, d.q[order], d.x[order])
                    xt = np.maximum(Poppet.from_config(cfg).true_stroke(xs), 0)
                    pp = np.atleast_1d(steady.orifice_pressure(cfg, prob.model, qq, xt))
                    out[(key, b)] = (qq, pp, xs)
            except ValveLutError:
                pass
    return out
