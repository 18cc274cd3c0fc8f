"""Plots of the regulator studies (matplotlib, imported on first use): the regulation characteristic, the
hysteresis loop, the friction-stability trade-off and its map, the input transient, the harmonic balance."""
from __future__ import annotations

import numpy as np

BAR = 1e5


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path):
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    _plt().close(fig)


def characteristic(p_rows, q_rows, inlet_values, output: str, command: str, path, title: str) -> None:
    plt = _plt()
    fig, ax = plt.subplots(1, 2 if q_rows else 1, figsize=(11 if q_rows else 6, 4.2), squeeze=False)
    a = ax[0, 0]
    for key, style, lab in ((f"p_{output}", "-o", f"output {output}"), (f"p_{command}", "-s", f"command {command}")):
        ys = np.array([r.out[key] for r in p_rows]) / BAR
        a.plot(np.asarray(inlet_values) / BAR, ys, style, ms=3, label=lab)
    for v, r in zip(inlet_values, p_rows):
        if r.status != "open":
            a.plot(v / BAR, r.out[f"p_{output}"] / BAR, "x", color="crimson", ms=7)
    a.set_xlabel("inlet pressure [bar]")
    a.set_ylabel("pressure [bar]")
    a.set_title("against inlet pressure (x: a part at a stop, regulation lost)", fontsize=9)
    a.legend(fontsize=8)
    a.grid(alpha=0.3)
    if q_rows:
        b = ax[0, 1]
        q = np.array([r.out["q_delivered"] for r in q_rows]) * 6e4
        for key, style, lab in ((f"p_{output}", "-o", f"output {output}"), (f"p_{command}", "-s", f"command {command}")):
            b.plot(q, np.array([r.out[key] for r in q_rows]) / BAR, style, ms=3, label=lab)
        b.set_xlabel("delivered flow [l/min]")
        b.set_ylabel("pressure [bar]")
        b.set_title("against flow (the load opened), nominal inlet pressure", fontsize=9)
        b.legend(fontsize=8)
        b.grid(alpha=0.3)
    fig.suptitle(title, fontsize=10)
    _save(fig, path)


def hysteresis(h, path, title: str) -> None:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    ax.plot(h.command / BAR, h.output / BAR, lw=1.2)
    ax.axhline(h.mid_output / BAR, color="0.6", lw=0.8, ls="--")
    ax.set_xlabel("command pressure [bar]")
    ax.set_ylabel("output pressure [bar]")
    ax.set_title(f"{title}\nwidth {h.width / BAR:.4f} bar at mid output, 2 F_s / A_eff = {h.expected / BAR:.4f} bar "
                 f"({100 * (h.width / h.expected - 1):+.2f} %), rate {h.rate / BAR:g} bar/s", fontsize=9)
    ax.grid(alpha=0.3)
    _save(fig, path)


def tradeoff(rows, threshold: float | None, path, title: str) -> None:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    f = np.array([r.friction for r in rows])
    band = np.array([r.band for r in rows]) / BAR
    ax.plot(f, band, "-o", label="tracking error band (up - down branch)")
    ax.set_xlabel("friction of the sensing element [N]")
    ax.set_ylabel("output tracking error band [bar]")
    ax2 = ax.twinx()
    amp = np.array([r.amplitude for r in rows]) * 1e3
    osc = np.array([r.oscillates for r in rows], dtype=bool)
    ax2.plot(f, amp, "--", color="crimson", lw=0.8)
    ax2.plot(f[osc], amp[osc], "s", color="crimson", label="limit cycle: amplitude that persists")
    ax2.plot(f[~osc], amp[~osc], "s", mfc="none", color="crimson", label="no cycle: swing left at the end (decaying)")
    ax2.set_ylabel("oscillation amplitude [mm]", color="crimson")
    if threshold:
        ax.axvline(threshold, color="0.4", ls=":", lw=1)
        ax.text(threshold, ax.get_ylim()[0] + 0.9 * (ax.get_ylim()[1] - ax.get_ylim()[0]), f" F* ~ {threshold:.3g} N",
                fontsize=8, va="top")
    ax.legend(loc="center right", fontsize=8)
    ax2.legend(loc="lower center", fontsize=8)
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    _save(fig, path)


def stability_map(frictions, dampings, osc, path, title: str) -> None:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    F, C = np.meshgrid(frictions, dampings, indexing="ij")
    ax.scatter(C[osc], F[osc], marker="x", color="crimson", label="oscillates (limit cycle)")
    ax.scatter(C[~osc], F[~osc], marker="o", facecolors="none", edgecolors="seagreen", label="stable (sticks)")
    ax.set_xlabel("viscous damping of the sensing element [N s/m]")
    ax.set_ylabel("dry friction of the sensing element [N]")
    ax.set_title(title, fontsize=10)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    _save(fig, path)


def input_transient(cols: dict, path, title: str) -> None:
    plt = _plt()
    keys = [("p_in_bar", "input pressure [bar]"), ("p_out_bar", "output pressure [bar]"),
            ("q_out_lpm", "output flow [l/min]"), ("q_leak_lpm", "leakage flow [l/min]")]
    keys = [k for k in keys if k[0] in cols]
    fig, ax = plt.subplots(len(keys), 1, figsize=(7, 1.9 * len(keys) + 0.6), sharex=True)
    for a, (k, lab) in zip(ax, keys):
        a.plot(cols["t_s"], cols[k], lw=1.1)
        a.set_ylabel(lab, fontsize=8)
        a.grid(alpha=0.3)
    ax[-1].set_xlabel("time [s]")
    ax[0].set_title(title, fontsize=10)
    _save(fig, path)


def harmonic_balance(res, others: dict, path, title: str) -> None:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    ok = np.isfinite(res.frictions)
    ax.plot(res.amplitudes[ok] * 1e3, res.frictions[ok], "-o", label="harmonic balance F(Y) = pi b(Y) / 4")
    for name, f in others.items():
        ax.axhline(f, ls="--", lw=1, label=f"{name}: F* = {f:.3g} N")
    ax.set_xlabel("amplitude Y of the sensing element [mm]")
    ax.set_ylabel("friction that balances a cycle of amplitude Y [N]")
    ax.set_title(title, fontsize=10)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    _save(fig, path)
