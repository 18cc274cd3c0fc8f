"""Stability of the valve: linearised eigenvalues and a friction x damping map from transients.

Public API (stable)::

    linearise(cfg, model, q, direction="up") -> dict
        steady point at inlet flow q [m3/s]; ``jacobian`` (3x3, state x [m], v [m/s], p [Pa]) of
        the sliding model with the friction force held constant (the valve's network,
        ``valvelut.lumped.network.steady.jacobian``: the one linearisation of every network); ``eigenvalues`` [1/s];
        ``stable`` (max real part < 0); ``frequency_hz`` and ``damping_ratio`` of the least
        damped complex pair (or None).
    critical_damping(cfg, model, q) -> c [N s/m] below which the linearised valve is unstable
        (0.0 if stable without damping).
    classify(tr, t_from) -> "stable" | "oscillating" | "chattering"
    stability_map(cfg, model, q, frictions, dampings, t_end=0.04) -> dict
        for every friction F (FS = FD = F) and damping c: a transient from the steady up-branch
        point, disturbed by a 1 ms flow pulse of +20 %, classified on its last 40 %:
        ``chattering`` = the poppet hits the seat, ``oscillating`` = a sustained oscillation
        (stroke range > 1 um with >= 4 reversals) without seat impacts, else ``stable``
        (settled or stuck).  A cell whose run reaches ``max_events`` (default 20,000) before t_end, or
        whose events pile up at one instant (``transient.EventCascadeError``), is ``chattering`` too:
        no cell aborts the map.  ``classes[i][j]`` for frictions[i], dampings[j]; ``clamped[i][j]`` the
        LUT queries clamped in that cell's run (``--clamp``).
    loop_widths(cfg, model, q_nom, frictions, damping, q_hi, q_lo, t_ramp) -> dict
        the thrust-regulator up-down test for each friction: loop width in inlet pressure at
        equal stroke (mid of the common range) vs the prediction 2 F / A_eff, and the class of
        the sweep (oscillating if it oscillates anywhere on the sweep; chattering, with width NaN, if
        it reaches ``max_events`` or an event cascade).

Finding reproduced (seed b): less friction narrows the loop (width = 2F/A_eff) until, with too
little friction and damping below ``critical_damping``, the valve oscillates (chatters at low
flow where the oscillation reaches the seat).
"""
from __future__ import annotations

import numpy as np

from valvelut import config as vconfig

from . import inputs, steady, transient
from .forces import adapt
from .network import build
from .network import steady as netsteady


def linearise(cfg: dict, model, q: float, direction: str = "up") -> dict:
    model = adapt(model, cfg)
    pt = steady.solve(cfg, model, q, direction)
    net = build.network(cfg, model)  # the relief valve as a network: its one linearisation
    net.set_signal("supply", float(q))
    y0 = np.array([pt.x, 0.0, pt.p])
    h = np.array([1e-7 * max(pt.x, 1e-5), 1e-6, 1e-7 * max(abs(pt.p), 1e4)])
    # friction held constant (the slide sign of the branch); on the seat the stroke is differenced upwards only
    jac, _ = netsteady.jacobian(net, y0, steps=h, one_sided=(0,) if pt.status == "closed" else (),
                                signs=[1.0 if direction == "up" else -1.0])
    ev = np.linalg.eigvals(jac)
    cplx = [e for e in ev if abs(e.imag) > 1e-9 * abs(e)]
    least = max(cplx, key=lambda e: e.real) if cplx else None
    return {"point": pt, "jacobian": jac, "eigenvalues": ev, "stable": bool(np.max(ev.real) < 0),
            "frequency_hz": None if least is None else abs(least.imag) / (2 * np.pi),
            "damping_ratio": None if least is None else -least.real / abs(least)}


def critical_damping(cfg: dict, model, q: float, c_max: float = 1e4) -> float:
    """Viscous damping [N s/m] at which the least damped linear mode crosses the imaginary axis."""

    def unstable(c):
        return not linearise(vconfig.apply_overrides(cfg, {"damping.viscous": c}), model, q)["stable"]

    if not unstable(0.0):
        return 0.0
    if unstable(c_max):
        return float("inf")
    lo, hi = 0.0, c_max
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if unstable(mid) else (lo, mid)
        if hi - lo < 1e-6 * max(hi, 1e-3):
            break
    return 0.5 * (lo + hi)


def classify(tr, t_from: float) -> str:
    tail = tr.t >= t_from
    kinds = [e["kind"] for e in tr.events if e["t"] >= t_from]
    if any(k in ("impact_lo", "rest_lo", "release_lo") for k in kinds):
        return "chattering"
    xr = float(np.ptp(tr.x[tail])) if np.any(tail) else 0.0
    if xr > 1e-6 and reversals(tr, t_from) >= 4:
        return "oscillating"
    return "stable"


def reversals(tr, t_from: float = 0.0) -> int:
    """Number of velocity reversals (sign changes of v, |v| > 1e-6 m/s) after t_from."""
    v = tr.v[(tr.t >= t_from) & (np.abs(tr.v) > 1e-6)]
    return int(np.count_nonzero(np.diff(np.sign(v)) != 0))


def _pulse(q, t0=0.002, width=1e-3, amp=0.2):
    return inputs.PiecewiseLinear([t0, t0, t0 + width, t0 + width], [q, q * (1 + amp), q * (1 + amp), q])


def _run_cell(cf, model, t_end, max_events, **kw):
    """A map/sweep transient that never aborts on chattering: None when events pile up at one instant
    (``transient.EventCascadeError``), else the Transient (``truncated`` after ``max_events`` events)."""
    try:
        return transient.simulate(cf, model, t_end, max_events=max_events, stop_at_max_events=True, **kw)
    except transient.EventCascadeError:
        return None


def stability_map(cfg: dict, model, q: float, frictions, dampings, t_end: float = 0.04, rtol: float = 1e-6,
                  max_events: int = 20000) -> dict:
    classes, clamped, law = [], [], []
    for f in frictions:
        row, crow, lrow = [], [], []
        for c in dampings:
            cf = vconfig.apply_overrides(cfg, {"friction.static": float(f), "friction.dynamic": float(f),
                                               "damping.viscous": float(c)})
            tr = _run_cell(cf, model, t_end, max_events, q_in=_pulse(q), rtol=rtol)
            # max_events before the end, or an event cascade: the poppet hits its seat (or sticks and slips)
            # faster than the run resolves
            row.append("chattering" if tr is None or tr.truncated else classify(tr, 0.6 * t_end))
            crow.append(0 if tr is None else int(tr.clamped))
            lrow.append(0.0 if tr is None else float(np.mean(np.asarray(tr.columns()["source"]) == "law")))
        classes.append(row)
        clamped.append(crow)
        law.append(lrow)
    lin = [linearise(vconfig.apply_overrides(cfg, {"damping.viscous": float(c)}), model, q) for c in dampings]
    return {"q": q, "friction": [float(f) for f in frictions], "damping": [float(c) for c in dampings],
            "classes": classes, "clamped": clamped, "law_fraction": law, "linear_stable": [d["stable"] for d in lin],
            "critical_damping": critical_damping(cfg, model, q)}


def loop_width(tr, cmd, x_at: float | None = None):
    """Pressure width of an up-down loop at equal stroke: p_up(x) - p_down(x) [Pa], and x used."""
    t1, t2 = cmd.times[1], cmd.times[2]
    up = ((tr.t > cmd.times[0]) & (tr.t < t1)) | (tr.t > t2)  # rising command: first and last legs
    dn = (tr.t > t1) & (tr.t < t2)
    xu, pu = tr.x[up], tr.p[up]
    xd, pd = tr.x[dn], tr.p[dn]
    lo = max(np.min(xu[xu > 0], initial=np.inf) if np.any(xu > 0) else np.inf, np.min(xd[xd > 0], initial=np.inf))
    hi = min(np.max(xu), np.max(xd))
    if x_at is not None and not (lo <= x_at <= hi):
        raise ValueError(f"loop_width: stroke {x_at * 1e3:g} mm not on both branches ({lo * 1e3:g}..{hi * 1e3:g} mm)")
    if x_at is None:
        x_at = 0.5 * (lo + hi)
    iu = np.argsort(xu)
    idn = np.argsort(xd)
    return float(np.interp(x_at, xu[iu], pu[iu]) - np.interp(x_at, xd[idn], pd[idn])), float(x_at)


def loop_widths(cfg: dict, model, q_nom: float, frictions, damping: float, q_hi: float, q_lo: float,
                t_ramp: float = 1.0, rtol: float = 1e-7, max_events: int = 200000) -> dict:
    cmd = inputs.updown(q_nom, q_hi, q_lo, t_ramp)
    out = {"friction": [], "width_pa": [], "predicted_pa": [], "x_at": [], "classes": [], "damping": float(damping)}
    for f in frictions:
        cf = vconfig.apply_overrides(cfg, {"friction.static": float(f), "friction.dynamic": float(f),
                                           "damping.viscous": float(damping)})
        tr = _run_cell(cf, model, cmd.times[-1], max_events, q_in=cmd, rtol=rtol)
        if tr is None or tr.truncated:  # chatters: no loop to measure (width NaN)
            out["friction"].append(float(f))
            out["width_pa"].append(float("nan"))
            out["predicted_pa"].append(float("nan"))
            out["x_at"].append(float("nan"))
            out["classes"].append("chattering")
            out.setdefault("clamped", []).append(0 if tr is None else int(tr.clamped))
            continue
        w, xa = loop_width(tr, cmd)
        pm = float(np.interp(xa, np.sort(tr.x), tr.p[np.argsort(tr.x)]))
        a_eff = float(adapt(model, cf).area_effective(xa, pm - cf["outlet"]["pressure"]))
        n_rev = reversals(tr)
        cls = "chattering" if tr.count("impact_lo") > 2 else ("oscillating" if n_rev > 20 else "stable")
        out["friction"].append(float(f))
        out["width_pa"].append(w)
        out["predicted_pa"].append(2 * f / a_eff)
        out["x_at"].append(xa)
        out["classes"].append(cls)
        out.setdefault("clamped", []).append(int(tr.clamped))
    return out
