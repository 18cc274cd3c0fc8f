"""Plots of a LUT for ``valvelut inspect LUT --plot DIR`` (PNG, matplotlib with the Agg backend).

``plot_lut(lut, out_dir, formula) -> list[Path]`` writes four figures (names in :data:`FIGURES`):

- ``cd.png``: discharge coefficient (referred to A(x) = pi d x) against stroke, one line per
  pressure drop, with the analytic model's constant Cd (``forces.discharge_coefficient``).
- ``force.png``: left, the axial fluid force on the poppet against stroke per pressure drop with
  the seed model (eq. (3) with eq. (4): dp A_seat - 2 Cd dp cos(theta) A(x)) and the closed-seat
  force dp A_seat; right, the flow force dp A_seat - F against stroke with the seed formulas:
  eq. (4) 2 Cd dp cos(theta) A(x) at the seed's constant Cd and jet angle, and the momentum form
  rho Q^2 cos(theta) / (Cd A(x)) with the CFD flow Q (same Cd and theta).  Both formulas come from
  the seed model the caller passes as ``formula`` (``valvelut inspect`` passes
  :class:`valvelut.lumped.forces.AnalyticForceModel`; no formula is repeated here): eq. (4) is its
  small-stroke branch (``switch_stroke`` = inf), the momentum form its large-stroke branch
  (``switch_stroke`` = 0) evaluated at the pressure drop whose eq. (1) flow is the CFD flow.
- ``jet_angle.png``: the flux-weighted jet angle against stroke per pressure drop, with the 69 deg
  von Mises line for a sharp edge at large openings and the Simscape von Mises fit over the gap.
- ``uncertainty.png``: maps over (stroke, pressure drop) of the point status (converged /
  averaged / failed / missing, iterations written in), the relative uncertainty of Cd and of the
  force [%]; failed and missing points are crossed out; below, the uncertainty budget against
  stroke (each term of :func:`valvelut.pipeline.lut.uncertainty_budget`, median over the pressure drops).

Failed/missing points are gaps in the line plots, marked with a cross at the bottom edge.
matplotlib is imported inside the functions (``valvelut.pipeline.lut`` and ``lumped`` stay light).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from valvelut import flags
from valvelut.errors import ConfigError
from valvelut.io import atomic_path
from valvelut.lutfile import STATUS_CODES, STATUS_NAMES, UNCERTAINTY_TERMS, uncertainty_budget
from valvelut.valve import Valve

FIGURES = ("cd.png", "force.png", "jet_angle.png", "uncertainty.png")
VON_MISES_DEG = 69.0
DPI = 110


def pyplot():
    """matplotlib.pyplot with the Agg backend (imported on first use)."""
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def _colours(n: int):
    plt = pyplot()
    cmap = plt.get_cmap("viridis")
    return [cmap(0.1 + 0.75 * k / max(n - 1, 1)) for k in range(n)]


def _ok(lut) -> np.ndarray:
    """Points with values to plot: converged, or filled on reading (drawn hollow)."""
    filled = lut.filled_mask if lut.filled_mask is not None else np.zeros(lut.shape, dtype=bool)
    return lut.converged | filled


def _mark_failed(ax, x_mm: np.ndarray, bad: np.ndarray, colour) -> None:
    """A cross at the bottom edge of ``ax`` for every stroke of a column without a value."""
    if bad.any():
        ax.plot(x_mm[bad], np.full(int(bad.sum()), 0.02), "x", color=colour, ms=8, mew=2,
                transform=ax.get_xaxis_transform(), clip_on=False)


def _failed_legend(ax, lut) -> None:
    if (~lut.converged).any():
        ax.plot([], [], "x", color="0.3", ms=8, mew=2, label="failed/missing (at stroke)")


FLAG_MARKERS = {"cavitation": ("o", 11), "averaged": ("s", 12), "not_converged": ("D", 12)}


def mark_flags(ax, lut, x_mm: np.ndarray, y: np.ndarray, ok: np.ndarray) -> list:
    """Hollow markers around the points of ``y`` (n_stroke, n_dp) where a LUT flag is set
    (``valvelut.flags``: cavitation, averaged, not converged); returns the legend handles."""
    from matplotlib.lines import Line2D

    handles = []
    for name, m in flags.flag_masks(lut).items():
        mk, ms = FLAG_MARKERS.get(name, ("o", 11))
        sel = m & ok & np.isfinite(y)
        i, _ = np.nonzero(sel)
        ax.plot(x_mm[i], y[sel], mk, ms=ms, mfc="none", mec="0.15", mew=1.3, ls="none", zorder=5)
        handles.append(Line2D([], [], marker=mk, ms=ms * 0.8, mfc="none", mec="0.15", mew=1.3, ls="none",
                              label=f"{name} flagged ({int(m.sum())} points)"))
    return handles


def _title(lut) -> str:
    name = lut.attrs.get("valve_name") or lut.valve.get("valve", {}).get("name", "valve")
    text = f"{name}: {int(lut.converged.sum())}/{lut.converged.size} points usable"
    status = lut.tables.get("status")
    if status is not None:
        counts = [f"{STATUS_NAMES.get(int(c), str(c))} {int((status == c).sum())}" for c in np.unique(status)]
        text += f" ({', '.join(counts)})"
    if lut.filled:
        text += f", {len(lut.filled)} filled ({lut.fill})"
    return text


def save_figure(fig, path: str | Path) -> Path:
    """Write ``fig`` to ``path`` (PNG, atomically: never a half-written file) and close it."""
    path = Path(path)

    with atomic_path(path) as tmp:  # temp file + os.replace: never a half-written PNG
        fig.savefig(tmp, dpi=DPI)
    pyplot().close(fig)
    return path


def _ref_area(lut) -> str:
    """The area the table's Cd refers to, short (LUT attribute ``cd_reference``; older tables: π d x)."""
    ref = str(lut.attrs.get("cd_reference", "") or "pi*d*x")
    short = ref.split(":")[0].strip()
    return {"pi*d*x": "π d x", "pi*d_c*x": "π d_c x"}.get(short, short)


def _seed_theta_label(model) -> str:
    if model.jet_angle == "von_mises":
        return "von Mises fit"
    if model.jet_angle == "geometry":
        return "the geometry's"
    return f"{math.degrees(model.jet_angle):.0f}°"


def seed_curves(cfg: dict, x: np.ndarray, dp: float, q_cfd: np.ndarray | None = None, *,
                formula) -> dict[str, np.ndarray]:
    """Seed-formula values at strokes ``x`` [m] and pressure drop ``dp`` [Pa] (constant Cd, theta).
    ``formula(cfg, **kw)``: the seed model (the caller passes
    ``valvelut.lumped.forces.AnalyticForceModel``; ``switch_stroke`` picks its branch).

    Returns ``force`` (eq. (3) with eq. (4)) [N], ``flow_force_eq4`` [N] and, with the CFD flow
    ``q_cfd`` [m3/s] at those strokes, ``flow_force_momentum`` = rho Q_cfd^2 cos(theta)/(Cd A(x)) [N].
    """
    x = np.asarray(x, dtype=float)
    eq4 = formula(cfg, switch_stroke=math.inf)  # small-stroke branch everywhere: eq. (4)
    out = {"force": np.asarray(eq4.force(x, dp), dtype=float),
           "flow_force_eq4": np.asarray(eq4.flow_force(x, dp), dtype=float)}
    if q_cfd is not None:
        mom = formula(cfg, switch_stroke=0.0)  # large-stroke branch everywhere: momentum form
        q_model = np.asarray(mom.flow(x, dp), dtype=float)
        with np.errstate(divide="ignore", invalid="ignore"):
            # the momentum form in the model uses its eq. (1) flow: evaluate it at the pressure drop
            # whose eq. (1) flow is the CFD flow (Q ~ sqrt(dp)), i.e. rho Q_cfd^2 cos(theta) / (Cd A)
            dp_eq = dp * (np.asarray(q_cfd, dtype=float) / q_model) ** 2
        val = np.full(x.shape, np.nan)
        good = np.isfinite(dp_eq) & (x > 0)
        if good.any():
            val[good] = mom.flow_force(x[good], dp_eq[good])
        out["flow_force_momentum"] = val
    return out


def plot_cd(lut, path: Path) -> Path:
    plt = pyplot()
    x_mm = lut.stroke * 1e3
    ok = _ok(lut)
    cols = _colours(lut.shape[1])
    fig, ax = plt.subplots(figsize=(7, 4.6), constrained_layout=True)
    cd = lut.tables["cd"]
    for j, dp in enumerate(lut.pressure_drop):
        y = np.where(ok[:, j], cd[:, j], np.nan)
        ax.plot(x_mm, y, "o-", color=cols[j], label=f"CFD Δp = {dp / 1e5:.4g} bar")
        _mark_failed(ax, x_mm, ~ok[:, j], cols[j])
    cd_seed = float(lut.valve["forces"]["discharge_coefficient"])
    ax.axhline(cd_seed, color="0.4", ls="--", lw=1.2, label=f"analytic model Cd = {cd_seed:g}")
    _failed_legend(ax, lut)
    extra = mark_flags(ax, lut, x_mm, cd, ok)
    ax.set_xlabel("stroke x [mm]")
    ax.set_ylabel(f"discharge coefficient Cd [-]  (referred to A(x) = {_ref_area(lut)})")
    ax.set_xlim(0, x_mm[-1] * 1.05)
    ax.grid(alpha=0.3)
    ax.legend(handles=ax.get_legend_handles_labels()[0] + extra, fontsize=8, loc="best")
    ax.set_title(f"Cd against stroke — {_title(lut)}", fontsize=10)
    return save_figure(fig, path)


def plot_force(lut, path: Path, formula=None) -> Path:
    """Axial force and flow force against stroke, with the seed formulas of ``formula`` (see
    :func:`seed_curves`; None: the CFD values only)."""
    plt = pyplot()
    from matplotlib.lines import Line2D

    cfg = lut.valve
    x = lut.stroke
    x_mm = x * 1e3
    ok = _ok(lut)
    cols = _colours(lut.shape[1])
    xf = np.linspace(0.0, x[-1] * 1.05, 120)
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(12, 6.2), constrained_layout=True)
    a_seat = Valve.from_config(cfg).seat_area
    theta_lbl = _seed_theta_label(formula(cfg)) if formula is not None else ""
    cd_seed = float(cfg["forces"]["discharge_coefficient"])
    for j, dp in enumerate(lut.pressure_drop):
        c = cols[j]
        fa = np.where(ok[:, j], lut.tables["force_axial"][:, j], np.nan)
        ff = np.where(ok[:, j], lut.tables["flow_force"][:, j], np.nan)
        q = np.where(ok[:, j], lut.tables["flow_rate"][:, j], np.nan)
        a1.plot(x_mm, fa, "o-", color=c)
        if formula is not None:
            fine = seed_curves(cfg, xf, dp, formula=formula)
            a1.plot(xf * 1e3, fine["force"], "--", color=c, lw=1.2)
        a1.plot([0.0], [dp * a_seat], "s", color=c, ms=5, mfc="none")
        _mark_failed(a1, x_mm, ~ok[:, j], c)
        a2.plot(x_mm, ff, "o-", color=c)
        if formula is not None:
            at_pts = seed_curves(cfg, x, dp, q_cfd=q, formula=formula)
            a2.plot(xf * 1e3, fine["flow_force_eq4"], "--", color=c, lw=1.2)
            a2.plot(x_mm, at_pts["flow_force_momentum"], ":", marker="^", ms=4, color=c, lw=1.5)
        _mark_failed(a2, x_mm, ~ok[:, j], c)
    dp_handles = [Line2D([], [], color=cols[j], lw=3, label=f"Δp = {dp / 1e5:.4g} bar")
                  for j, dp in enumerate(lut.pressure_drop)]
    src1 = [Line2D([], [], color="0.2", marker="o", label="CFD (LUT)"),
            Line2D([], [], color="0.2", ls="--", label=f"seed eqs. (3)+(4), Cd = {cd_seed:g}, θ = {theta_lbl}"),
            Line2D([], [], color="0.2", marker="s", ls="none", mfc="none", label="closed seat Δp·A_seat")]
    src2 = [Line2D([], [], color="0.2", marker="o", label="CFD: Δp·A_seat − F"),
            Line2D([], [], color="0.2", ls="--", label=f"seed eq. (4) 2·Cd·Δp·cosθ·A(x)"),
            Line2D([], [], color="0.2", ls=":", marker="^", ms=4, label="momentum form ρQ²cosθ/(Cd·A), CFD Q")]
    if formula is None:  # no seed curves drawn: no seed entries
        del src1[1], src2[1:]
    if (~lut.converged).any():
        src1.append(Line2D([], [], color="0.3", marker="x", ls="none", mew=2, label="failed/missing"))
    src1 += mark_flags(a1, lut, x_mm, lut.tables["force_axial"], ok)
    src2 += mark_flags(a2, lut, x_mm, lut.tables["flow_force"], ok)
    for a, src in ((a1, src1), (a2, src2)):
        a.legend(handles=dp_handles + src, fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.13), ncol=2,
                 frameon=False)
    a1.set_ylabel("axial fluid force on the poppet F [N]  (+ opens)")
    a1.set_title("axial force", fontsize=10)
    a2.set_ylabel("flow force F_flow = Δp·A_seat − F [N]")
    a2.set_title(f"flow force (seed: Cd = {cd_seed:g}, θ = {theta_lbl}, A(x) = {_ref_area(lut)})" if formula is not None
                 else "flow force", fontsize=10)
    ff_all = lut.tables["flow_force"][ok]
    ff_min = float(np.nanmin(ff_all)) if np.isfinite(ff_all).any() else 0.0
    a1.set_ylim(bottom=0)
    if ff_min < 0:  # CFD flow force can be negative (closing force above dp A_seat) at small strokes
        a2.set_ylim(bottom=1.15 * ff_min)
        a2.axhline(0.0, color="0.3", lw=0.8)
    else:
        a2.set_ylim(bottom=0)
    for a in (a1, a2):
        a.set_xlabel("stroke x [mm]")
        a.set_xlim(-0.02 * x_mm[-1], x_mm[-1] * 1.05)
        a.grid(alpha=0.3)
    fig.suptitle(f"Forces against stroke — {_title(lut)}", fontsize=11)
    return save_figure(fig, path)


def plot_jet_angle(lut, path: Path, formula=None) -> Path:
    """Jet angle against stroke, with the von Mises fit of ``formula`` (the seed model, see
    :func:`seed_curves`; None: without the fit)."""
    plt = pyplot()
    cfg = lut.valve
    x_mm = lut.stroke * 1e3
    ok = _ok(lut)
    cols = _colours(lut.shape[1])
    fig, ax = plt.subplots(figsize=(7, 4.6), constrained_layout=True)
    th = lut.tables["jet_angle"]
    for j, dp in enumerate(lut.pressure_drop):
        ax.plot(x_mm, np.where(ok[:, j], th[:, j], np.nan), "o-", color=cols[j], label=f"CFD Δp = {dp / 1e5:.4g} bar")
        _mark_failed(ax, x_mm, ~ok[:, j], cols[j])
    ax.axhline(VON_MISES_DEG, color="tab:red", ls="--", lw=1.2, label="von Mises 69° (sharp edge, large opening)")
    xf = np.linspace(0.0, lut.stroke[-1] * 1.05, 120)
    cone = cfg["geometry"].get("kind", "cone") == "cone"
    if formula is not None and cone:
        vm = formula(cfg, jet_angle_deg="von_mises")
        ax.plot(xf * 1e3, np.degrees(vm.theta(xf)), ":", color="tab:red", lw=1.5,
                label=f"von Mises fit (Simscape), clearance {vm.clearance * 1e6:g} µm")
    elif formula is not None:  # von Mises' fit is a cone's: the family's own throat-normal angle instead
        vm = formula(cfg, jet_angle_deg="geometry")
        xg = xf[xf > 0]
        ax.plot(xg * 1e3, np.degrees(vm.theta(xg)), ":", color="tab:red", lw=1.5,
                label=f"{cfg['geometry']['kind']} geometry (throat normal)")
    beta = float(cfg["geometry"]["cone_half_angle_deg"])
    if cone:
        ax.axhline(beta, color="0.5", ls="-.", lw=1, label=f"cone half angle β = {beta:g}°")
    _failed_legend(ax, lut)
    extra = mark_flags(ax, lut, x_mm, th, ok)
    ax.set_xlabel("stroke x [mm]")
    ax.set_ylabel("jet angle to the axis θ [°]")
    ax.set_xlim(0, x_mm[-1] * 1.05)
    vals = th[ok & np.isfinite(th)]
    lo = min([beta, VON_MISES_DEG] + ([float(vals.min())] if vals.size else []))
    hi = max([beta, VON_MISES_DEG] + ([float(vals.max())] if vals.size else []))
    ax.set_ylim(max(0.0, lo - 10), min(90.0, hi + 10))
    ax.grid(alpha=0.3)
    ax.legend(handles=ax.get_legend_handles_labels()[0] + extra, fontsize=8, loc="best")
    ax.set_title(f"Jet angle at the gap exit — {_title(lut)}", fontsize=10)
    return save_figure(fig, path)


def plot_uncertainty(lut, path: Path) -> Path:
    plt = pyplot()
    from matplotlib.colors import BoundaryNorm, ListedColormap
    from matplotlib.patches import Patch


    ns, nd = lut.shape
    x_mm = lut.stroke * 1e3
    dp_bar = lut.pressure_drop / 1e5
    status = lut.tables.get("status")
    if status is None:
        status = np.where(lut.converged, STATUS_CODES["converged"], STATUS_CODES["failed"])
    fig, ax_d = plt.subplot_mosaic([["status", "cd", "force"], ["note", "budget_cd", "budget_force"]],
                                   figsize=(14, 8.6), constrained_layout=True,
                                   gridspec_kw={"height_ratios": [1.0, 0.85]})
    axes = [ax_d["status"], ax_d["cd"], ax_d["force"]]

    def frame(ax, title):
        ax.set_xticks(range(nd), [f"{v:.4g}" for v in dp_bar])
        ax.set_yticks(range(ns), [f"{v:.4g}" for v in x_mm])
        ax.set_xlabel("pressure drop Δp [bar]")
        ax.set_ylabel("stroke x [mm]")
        ax.set_title(title, fontsize=10)
        for i, j in np.argwhere(~lut.converged):
            ax.plot(j, i, "x", color="red", ms=18, mew=2.5)

    names = ["converged", "averaged", "failed", "missing"]
    colours = ["#4daf4a", "#a6d96a", "#e41a1c", "#bdbdbd"]
    cmap = ListedColormap(colours)
    norm = BoundaryNorm(np.arange(-0.5, 4.5), cmap.N)
    codes = np.vectorize(lambda c: c if c in (0, 1, 2, 3) else 3)(np.asarray(status, dtype=int))
    ax = axes[0]
    ax.imshow(codes, origin="lower", cmap=cmap, norm=norm, aspect="auto")
    it = lut.tables.get("iterations")
    if it is not None:
        for i in range(ns):
            for j in range(nd):
                if it[i, j] >= 0:
                    ax.text(j, i, f"{int(it[i, j])}", ha="center", va="center", fontsize=8)
    frame(ax, "status (numbers: solver iterations)")
    ax.legend(handles=[Patch(color=c, label=n) for c, n in zip(colours, names)], fontsize=7.5,
              loc="upper left", bbox_to_anchor=(1.0, 1.0))
    for ax, name, title in ((axes[1], "uncertainty_cd", "relative uncertainty of Cd [%]"),
                            (axes[2], "uncertainty_force", "relative uncertainty of the axial force [%]")):
        a = lut.tables.get(name)
        if a is None:
            a = np.full((ns, nd), np.nan)
        pct = np.where(lut.converged, a * 100.0, np.nan)
        finite = pct[np.isfinite(pct)]
        vmax = 1.25 * float(finite.max()) if finite.size and finite.max() > 0 else 1.0
        im = ax.imshow(pct, origin="lower", cmap="magma_r", vmin=0.0, vmax=vmax, aspect="auto")
        for i in range(ns):
            for j in range(nd):
                if np.isfinite(pct[i, j]):
                    ax.text(j, i, f"{pct[i, j]:.2g}", ha="center", va="center", fontsize=8,
                            color="white" if pct[i, j] > 0.55 * vmax else "black")
        fig.colorbar(im, ax=ax, label="[%]", shrink=0.9)
        frame(ax, title)
    _plot_budget(lut, ax_d["budget_cd"], ax_d["budget_force"], ax_d["note"])
    fig.suptitle(f"Convergence and uncertainty — {_title(lut)}; red ×: failed/missing point", fontsize=11)
    return save_figure(fig, path)


def _plot_budget(lut, ax_cd, ax_force, ax_note) -> None:
    """The uncertainty budget (valvelut.pipeline.lut.uncertainty_budget) against stroke: each term's median over
    the pressure drops of the converged points, and the total's."""
    x_mm = lut.stroke * 1e3
    handles: dict[str, object] = {}
    for ax, q, title in ((ax_cd, "cd", "budget of the Cd uncertainty"), (ax_force, "force", "budget of the force uncertainty")):
        name = f"uncertainty_{q}"
        if name not in lut.tables:
            ax.set_axis_off()
            continue
        budget = uncertainty_budget(lut, q)

        def med(a):
            a = np.where(lut.converged, a, np.nan)
            return np.array([np.nanmedian(r) if np.isfinite(r).any() else np.nan for r in a]) * 100.0

        handles["total"] = ax.plot(x_mm, med(lut.tables[name]), "k-", lw=2.2, label="total")[0]
        for k, term in enumerate(UNCERTAINTY_TERMS):
            v = med(budget[term])
            if np.nanmax(v, initial=0.0) > 0:
                handles[term] = ax.plot(x_mm, v, "o-", ms=3.5, lw=1.2, color=f"C{k}", label=term)[0]
        ax.set_xlabel("stroke x [mm]")
        ax.set_ylabel("relative standard uncertainty [%] (median over Δp)")
        ax.set_ylim(bottom=0.0)
        ax.set_title(title, fontsize=10)
        ax.grid(alpha=0.3)
    ax_note.set_axis_off()
    if handles:
        ax_note.legend(handles=[handles[k] for k in ("total", *UNCERTAINTY_TERMS) if k in handles], loc="center", fontsize=9, title="terms, added in quadrature")
        ax_note.text(0.5, 0.05, "iterative: sem of the mean; mesh: max(GCI/2, finer-mesh difference);\n"
                     "imbalance: |in-out|/in/sqrt3 (Cd); start path: path/2;\nmodel form: "
                     "(steady model vs transient laminar)/sqrt3", ha="center", va="bottom", fontsize=7.5,
                     transform=ax_note.transAxes)


def plot_lut(lut, out_dir: str | Path, formula=None) -> list[Path]:
    """Write the figures of :data:`FIGURES` for ``lut`` (from ``valvelut.lutfile.read``) into ``out_dir``;
    ``formula``: the seed model drawn next to the table (:func:`seed_curves`; ``valvelut inspect --plot``
    passes ``valvelut.lumped.forces.AnalyticForceModel``), None for the table alone."""
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise ConfigError(f"--plot {out_dir}: exists and is not a folder")
    out_dir.mkdir(parents=True, exist_ok=True)
    return [plot_cd(lut, out_dir / "cd.png"), plot_force(lut, out_dir / "force.png", formula),
            plot_jet_angle(lut, out_dir / "jet_angle.png", formula), plot_uncertainty(lut, out_dir / "uncertainty.png")]
