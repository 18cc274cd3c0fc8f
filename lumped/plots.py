"""PNG plots of lumped-model results (matplotlib imported inside the functions, Agg backend).

``transient(tr, path, title="")``: stroke, velocity, pressures and flows vs time.
``loop(tr, path, title="")``: inlet pressure vs inlet flow (hysteresis loop of a sweep).
``stability_map(result, path)``: classification map over friction and damping + loop widths.
``characteristic(rows, path, title="")``: steady p(Q) and x(Q) of ``simulate`` rows (CLI units); points whose
table cell carries a LUT flag (column ``flags``: cavitation, averaged, not_converged; ``valvelut.flags``)
get a hollow marker and a legend entry.
All write atomically (temporary file + os.replace).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from valvelut.io import atomic_path


def _fig():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path):
    with atomic_path(path) as tmp:  # temp file + os.replace (valvelut/io.py)
        fig.savefig(tmp, dpi=110, bbox_inches="tight")


def transient(tr, path, title: str = "") -> None:
    plt = _fig()
    fig, ax = plt.subplots(4, 1, figsize=(8, 9), sharex=True)
    t = tr.t * 1e3
    ax[0].plot(t, tr.x_sensor * 1e3, lw=1)
    ax[0].set_ylabel("x [mm]")
    for e in tr.events:
        if e["kind"].startswith("impact"):
            ax[0].axvline(e["t"] * 1e3, color="r", lw=0.3, alpha=0.5)
    _mark_rows(ax, t, tr)
    ax[1].plot(t, tr.v, lw=1)
    ax[1].set_ylabel("v [m/s]")
    ax[2].plot(t, tr.p / 1e5, lw=1, label="inlet")
    ax[2].plot(t, tr.p_out / 1e5, lw=1, label="outlet")
    ax[2].set_ylabel("p [bar]")
    ax[2].legend(loc="best", fontsize=8)
    ax[3].plot(t, tr.q_in * 6e4, lw=1, label="in")
    ax[3].plot(t, tr.q_seat * 6e4, lw=1, label="seat")
    ax[3].plot(t, tr.q_leak * 6e4, lw=1, label="leak+bypass")
    ax[3].set_ylabel("Q [l/min]")
    ax[3].set_xlabel("t [ms]")
    ax[3].legend(loc="best", fontsize=8)
    for a in ax:
        a.grid(alpha=0.3)
    ax[0].set_title(title or f"transient: {len(tr.events)} events, {tr.count('impact_lo')} seat impacts")
    _save(fig, path)
    plt.close(fig)


def _mark_rows(ax, t, tr) -> None:
    """Mark the rows from outside the CFD points: the near-closed law (grey band on the stroke axis) and
    clamped LUT queries (red crosses on stroke and pressure)."""
    cols = tr.columns()
    law = np.asarray(cols["source"]) == "law"
    clamped = np.asarray(cols["clamped"]) > 0
    if np.any(law):
        ax[0].fill_between(t, 0, 1, where=law, transform=ax[0].get_xaxis_transform(), color="0.85", lw=0,
                           label="near-closed law (below the first CFD stroke)")
    if np.any(clamped):
        ax[0].plot(t[clamped], tr.x_sensor[clamped] * 1e3, "rx", ms=3, label=f"clamped ({int(clamped.sum())} rows)")
        ax[2].plot(t[clamped], tr.p[clamped] / 1e5, "rx", ms=3, label="clamped")
    if np.any(law) or np.any(clamped):
        ax[0].legend(loc="best", fontsize=7)


def loop(tr, path, title: str = "") -> None:
    plt = _fig()
    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    ax[0].plot(tr.q_in * 6e4, tr.p / 1e5, lw=1)
    ax[0].set_xlabel("Q_in [l/min]")
    ax[0].set_ylabel("p_in [bar]")
    ax[1].plot(tr.p / 1e5, tr.x_sensor * 1e3, lw=1)
    clamped = np.asarray(tr.columns()["clamped"]) > 0
    if np.any(clamped):
        for a, xv, yv in ((ax[0], tr.q_in * 6e4, tr.p / 1e5), (ax[1], tr.p / 1e5, tr.x_sensor * 1e3)):
            a.plot(xv[clamped], yv[clamped], "rx", ms=3, label=f"clamped ({int(clamped.sum())} rows)")
            a.legend(loc="best", fontsize=7)
    ax[1].set_xlabel("p_in [bar]")
    ax[1].set_ylabel("x [mm]")
    for a in ax:
        a.grid(alpha=0.3)
    fig.suptitle(title or "up-down sweep")
    _save(fig, path)
    plt.close(fig)


def stability_map(res: dict, path) -> None:
    plt = _fig()
    codes = {"stable": 0, "oscillating": 1, "chattering": 2}
    fr = np.asarray(res["friction"])
    dm = np.asarray(res["damping"])
    z = np.array([[codes[c] for c in row] for row in res["classes"]])  # (n_friction, n_damping)
    fig, ax = plt.subplots(1, 2 if res.get("loop_width") else 1, figsize=(11, 4.5), squeeze=False)
    from matplotlib.colors import ListedColormap

    cmap = ListedColormap(["#4caf50", "#ff9800", "#d32f2f"])
    a = ax[0, 0]
    a.pcolormesh(np.arange(dm.size + 1), np.arange(fr.size + 1), z, cmap=cmap, vmin=-0.5, vmax=2.5)
    a.set_xticks(np.arange(dm.size) + 0.5, [f"{d:g}" for d in dm], rotation=45)
    a.set_yticks(np.arange(fr.size) + 0.5, [f"{f:g}" for f in fr])
    a.set_xlabel("damping c [N s/m]")
    a.set_ylabel("friction FS = FD [N]")
    for i in range(fr.size):
        for j in range(dm.size):
            n = (res.get("clamped") or [[0] * dm.size] * fr.size)[i][j]
            lawf = (res.get("law_fraction") or [[0.0] * dm.size] * fr.size)[i][j]
            mark = (f"\nclamped {n}" if n else "") + ("\nlaw" if lawf > 0 else "")
            a.text(j + 0.5, i + 0.5, res["classes"][i][j][:4] + mark, ha="center", va="center", fontsize=6,
                   color="r" if n else "k")
    a.set_title(f"Q = {res['q'] * 6e4:g} l/min: green stable, orange oscillating, red chattering"
                + ("\n'law': rows below the first CFD stroke (near-closed law)" if np.any(res.get("law_fraction") or 0)
                   else ""), fontsize=9)
    if res.get("loop_width"):
        b = ax[0, 1]
        lw = res["loop_width"]
        b.plot(lw["friction"], np.asarray(lw["width_pa"]) / 1e5, "o-", label="simulated loop")
        b.plot(lw["friction"], np.asarray(lw["predicted_pa"]) / 1e5, "k--", label="2 F / A_eff")
        for f, c in zip(lw["friction"], lw["classes"]):
            if c != "stable":
                b.annotate(c, (f, 0), fontsize=7, color="r")
        b.set_xlabel("friction F [N]")
        b.set_ylabel("loop width [bar]")
        b.set_title(f"hysteresis loop width, c = {lw['damping']:g} N s/m")
        b.legend(fontsize=8)
        b.grid(alpha=0.3)
    _save(fig, path)
    plt.close(fig)


FLAG_MARKERS = {"cavitation": ("o", 11), "averaged": ("s", 12), "not_converged": ("D", 12)}


def flagged_rows(rows: list[dict]) -> dict[str, np.ndarray]:
    """{flag: bool per row} from the rows' ``flags`` column (``;``-joined names)."""
    sets = [set(str(r.get("flags", "")).split(";")) - {""} for r in rows]
    return {name: np.array([name in s for s in sets]) for name in sorted(set().union(*sets))}


def characteristic(rows: list[dict], path, title: str = "") -> None:
    plt = _fig()
    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    q = np.array([float(r["q_lpm"]) for r in rows])
    cols = {"p": np.array([float(r["p_bar"]) for r in rows]), "x": np.array([float(r["x_mm"]) for r in rows])}
    for a, key, label in ((ax[0], "p", "p_in [bar]"), (ax[1], "x", "x [mm] (sensor)")):
        a.plot(q, cols[key], "o-", ms=4, lw=1, label="steady point")
        for name, sel in flagged_rows(rows).items():
            mk, ms = FLAG_MARKERS.get(name, ("o", 11))
            a.plot(q[sel], cols[key][sel], mk, ms=ms, mfc="none", mec="0.15", mew=1.3, ls="none",
                   label=f"{name} in its LUT cell ({int(sel.sum())} of {len(rows)} points)")
        a.set_xlabel("Q_in [l/min]")
        a.set_ylabel(label)
        a.grid(alpha=0.3)
        a.legend(loc="best", fontsize=7)
    fig.suptitle(title or f"steady characteristic ({rows[0]['direction']} branch, {rows[0]['method']})" if rows
                 else "steady characteristic")
    _save(fig, path)
    plt.close(fig)
