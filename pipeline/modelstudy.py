"""Flow-model studies: laminar versus kOmegaSST at (stroke, dp) points (:func:`model_study`), the
check of the turbulence rule against them (:func:`model_rule_check`), the Reynolds-number collapse
of the viscosity axis (:func:`re_collapse`) and the Cd-Re figure.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from valvelut import config as vconfig
from valvelut.valve import Valve
from valvelut.pipeline.case import choose_turbulence
from valvelut.pipeline.plots import pyplot, save_figure
from valvelut.pipeline.studyrun import RESULTS, run_point, slim, point_tag, with_overrides, write_json


MODEL_STUDY_POINTS = ((0.1e-3, 6e5), (0.25e-3, 9e5), (0.4e-3, 6e5), (0.55e-3, 9e5), (0.4e-3, 15e5),
                      (0.85e-3, 6e5), (0.85e-3, 15e5))


def model_study(cfg: dict, points: list[tuple[float, float]], out: str | Path | None = None,
                models=("laminar", "kOmegaSST"), root: str | Path | None = None, log=print) -> list[dict]:
    """Laminar versus kOmegaSST at (stroke, dp) points on the default mesh; returns records with both
    models' Cd, force, iterations, times and the relative differences (SST - laminar) / laminar."""
    root = Path(root) if root else RESULTS / "models"
    recs = []
    for x, dp in points:
        rec = {"stroke": x, "pressure_drop": dp}
        for m in models:
            c = with_overrides(cfg, {"solver.turbulence": m})
            pt = run_point(c, x, dp, root / f"{m}" / point_tag(x, dp), mesh_dir=root / "mesh" / f"x{x * 1e6:04.0f}um")
            rec[m] = slim(pt)
            log(f"model {m:9s} {point_tag(x, dp)}: {pt['status']} it={pt['iterations']} t={pt['wall_time']:.0f}s "
                f"cd={pt['cd']:.4f} F={pt['force_axial']:.2f} Re={pt['re_gap']:.0f} sem_cd={pt['sem_cd']:.2g}")
        if all(m in rec for m in ("laminar", "kOmegaSST")):
            a, b = rec["laminar"], rec["kOmegaSST"]
            rec["d_cd"] = (b["cd"] - a["cd"]) / a["cd"]
            rec["d_force"] = (b["force_axial"] - a["force_axial"]) / a["force_axial"]
            rec["d_flow_force"] = (b["flow_force"] - a["flow_force"]) / abs(a["flow_force"])
        recs.append(rec)
        if out:
            write_json(out, {"points": recs})
    return recs


def model_table(data: dict) -> str:
    rows = ["| stroke mm | dp bar | Re_gap | laminar: status, it, Cd, F N | kOmegaSST: status, it, Cd, F N | "
            "dCd % | dF % |", "|" + "---|" * 7]
    for r in data["points"]:
        a, b = r.get("laminar"), r.get("kOmegaSST")
        if not a or not b:
            continue
        rows.append(f"| {r['stroke'] * 1e3:.2f} | {r['pressure_drop'] / 1e5:.0f} | {a['re_gap']:.0f} | "
                    f"{a['status']}, {a['iterations']}, {a['cd']:.4f} (+-{100 * a['sem_cd']:.2f} %), "
                    f"{a['force_axial']:.1f} | {b['status']}, {b['iterations']}, {b['cd']:.4f}, "
                    f"{b['force_axial']:.1f} | {100 * r['d_cd']:+.1f} | {100 * r['d_force']:+.1f} |")
    return "\n".join(rows)


RE_TURBULENT_RECOMMENDED = 700.0  # estimated gap Re above which laminar steady iterations stop settling (section 3)


def model_rule_check(data: dict, re_turbulent: float = RE_TURBULENT_RECOMMENDED) -> list[dict]:
    """For each laminar/SST comparison point: did laminar settle (stopped by the mean rule), and
    which model does the rule pick with ``re_turbulent``?  The rule is right where it picks laminar
    exactly at the points where laminar settled."""
    cfg = vconfig.apply_overrides(vconfig.load(), {"solver.turbulence": "auto", "solver.re_turbulent": re_turbulent})
    out = []
    for r in data["points"]:
        lam = r.get("laminar")
        if not lam:
            continue
        picked, re_est = choose_turbulence(cfg, r["stroke"], r["pressure_drop"])
        out.append({"stroke": r["stroke"], "pressure_drop": r["pressure_drop"], "re_est": re_est,
                    "laminar_settled": lam["status"] == "converged", "picked": picked})
    return out


def re_collapse(cfg: dict, stroke: float = 0.4e-3, dp: float = 6e5, factors=(0.5, 1.0, 2.0),
                out: str | Path | None = None, root: str | Path | None = None, log=print) -> dict:
    """Viscosity axis by similarity: at one stroke, viscosities nu * f with pressure drops dp * f^2 have
    the same gap Reynolds number, so Cd and the force coefficient F / (dp A_seat) must agree (the
    incompressible solution depends on Re and the geometry only; the turbulence model's inlet values
    scale the same way).  Runs the points and reports the spread of Cd and of the force coefficient."""
    root = Path(root) if root else RESULTS / "re_collapse"
    nu0 = cfg["fluid"]["viscosity"]
    a_seat = Valve.from_config(cfg).seat_area
    recs = []
    for f in factors:
        c = with_overrides(cfg, {"fluid.viscosity": nu0 * f})
        d = dp * f * f
        pt = run_point(c, stroke, d, root / f"nu{nu0 * f * 1e6:05.1f}cSt" / point_tag(stroke, d))
        rec = slim(pt) | {"viscosity": nu0 * f, "force_coefficient": pt["force_axial"] / (d * a_seat)}
        recs.append(rec)
        log(f"re: nu={nu0 * f * 1e6:.1f} cSt dp={d / 1e5:.2f} bar Re={pt['re_gap']:.0f} cd={pt['cd']:.5f} "
            f"Fc={rec['force_coefficient']:.5f} ({pt['turbulence']})")
    cds = np.array([r["cd"] for r in recs])
    fcs = np.array([r["force_coefficient"] for r in recs])
    res = {"stroke": stroke, "points": recs, "cd_spread": float(np.ptp(cds) / cds.mean()),
           "force_coefficient_spread": float(np.ptp(fcs) / fcs.mean())}
    if out:
        write_json(out, res)
    return res


def plot_cd_re(points: list[dict], path: str | Path, models: dict | None = None, cfg: dict | None = None) -> Path:
    """Cd and the force coefficient F/(dp A_seat) against the gap Reynolds number, one line per stroke
    (the table's points), with the laminar / kOmegaSST comparison points when given; A_seat of the
    valve ``cfg`` (default: the reference valve)."""
    plt = pyplot()
    a_seat = Valve.from_config(cfg or vconfig.load()).seat_area
    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    xs = sorted({p["stroke"] for p in points})
    for x in xs:
        ps = sorted((p for p in points if p["stroke"] == x and p.get("cd") is not None
                     and p.get("status") != "failed"), key=lambda p: p["re_gap"])
        if not ps:
            continue
        re_ = [p["re_gap"] for p in ps]
        ax[0].plot(re_, [p["cd"] for p in ps], "o-", ms=3, label=f"{x * 1e3:.2f} mm")
        ax[1].plot(re_, [p["force_axial"] / (p["pressure_drop"] * a_seat) for p in ps], "o-", ms=3)
    if models:
        for m, mk in (("laminar", "k^"), ("kOmegaSST", "rv")):
            pts = [r[m] for r in models["points"] if m in r]
            ax[0].plot([p["re_gap"] for p in pts], [p["cd"] for p in pts], mk, mfc="none", label=m + " (4,460 cells)")
            ax[1].plot([p["re_gap"] for p in pts], [p["force_axial"] / (p["pressure_drop"] * a_seat) for p in pts],
                       mk, mfc="none")
    ax[0].set_xlabel("gap Reynolds number 2Q/(pi d nu)")
    ax[0].set_ylabel("Cd (referred to pi d x)")
    ax[1].set_xlabel("gap Reynolds number 2Q/(pi d nu)")
    ax[1].set_ylabel("F / (dp A_seat)")
    ax[0].legend(fontsize=7)
    for a in ax:
        a.grid(alpha=0.3)
    fig.tight_layout()

    return save_figure(fig, path)
