"""Mode detection: ``spring``, ``held-stroke`` or ``time`` (see the package doc)."""
from __future__ import annotations

import numpy as np

from valvelut.errors import ValveLutError

from .. import hydraulics
from ..balance import Poppet
from ..forces import adapt
from ..measured import Measured


def detect_mode(data: Measured, cfg: dict, model) -> tuple[str, str]:
    """(mode, reason): ``time`` / ``held-stroke`` / ``spring`` (see module doc)."""
    if data.is_time_series:
        return "time", "the file has a t_s column (time series)"
    if not data.has_x:
        return "spring", ("the file has no stroke column (x_mm): a pressure-flow characteristic of the valve on its "
                          "spring, fitted on p alone")
    m = adapt(model, cfg)
    pop = Poppet.from_config(cfg)
    xt = np.maximum(pop.true_stroke(data.x), 0.0)
    dp = np.maximum(data.p - hydraulics.outlet_pressure(cfg, data.q), 1.0)
    f = np.asarray(m.force(xt, dp, "quiet"), float)
    k = pop.stiffness
    fs = pop.spring(xt)
    spreads = []
    for b in ("up", "down"):
        sel = data.directions() == b
        if np.count_nonzero(sel) >= 2:
            spreads.append((float(np.ptp(f[sel])), float(k * np.ptp(xt[sel]))))
    if not spreads:
        return "spring", "a single point: assumed to float on the spring"
    df = max(s[0] for s in spreads)
    ds = max(s[1] for s in spreads)
    return classify_forces(df, ds, float(np.mean(fs)), k)


def classify_forces(df: float, ds: float, fs_mean: float, k: float) -> tuple[str, str]:
    """(mode, reason) from the change of the fluid force ``df`` the measured (x, p) imply and of the
    spring force ``ds`` over the same strokes [N] (largest over the branches).  A held stroke when the
    fluid force changes far more than the spring's could (> 3 ds + 5 % of the mean spring force, the
    criterion since the start); otherwise the data are fitted on the spring, and the reason says how
    the two changes compare: equal within half of ds + 5 % of the mean spring force is a spring
    equilibrium, anything else is said to be neither (never called consistent)."""
    tol = 3.0 * ds + 0.05 * fs_mean
    if df > tol:
        return "held-stroke", (f"the fluid force implied by the measured strokes and pressures changes by {df:.1f} N "
                               f"over the data, the spring force only by {ds:.1f} N (k = {k:g} N/m): no spring "
                               f"equilibrium, the stroke was held (orifice mode: p from Q and x, no spring)")
    band = 0.5 * ds + 0.05 * fs_mean
    head = f"the fluid force implied by the data changes by {df:.1f} N, the spring force by {ds:.1f} N"
    if abs(df - ds) <= band:
        return "spring", f"{head}: consistent with a spring equilibrium (equal within {band:.1f} N)"
    if df < ds:
        return "spring", (f"{head}: the fluid force changes far less than a spring equilibrium needs (the strokes "
                          f"change more than the forces allow: check the stroke's unit and zero), nor far more, as a "
                          f"held stroke would; fitted on the spring")
    return "spring", (f"{head}: more than a spring equilibrium gives (by {df - ds:.1f} N, band {band:.1f} N), too little "
                      f"for a held stroke (> {tol:.1f} N); fitted on the spring")


def resolve_mode(data: Measured, cfg: dict, model, mode: str) -> tuple[str, str]:
    """(mode, reason) for the ``--mode`` given: detected for ``auto``, else checked against the data."""
    if data.n < 2:
        raise ValveLutError(f"{data.source}: {data.n} data row(s); the closed loop needs at least 2 (and more to tell "
                            f"an effect from noise)")
    if mode == "auto":
        return detect_mode(data, cfg, model)
    if mode == "time" and not data.is_time_series:
        raise ValveLutError(f"{data.source}: --mode time needs a t_s column")
    if mode != "time" and data.is_time_series:
        raise ValveLutError(f"{data.source}: the file has a t_s column (a time series); use --mode time or auto")
    if mode == "held-stroke" and not data.has_x:
        raise ValveLutError(f"{data.source}: --mode held-stroke needs the stroke column x_mm (the stroke is the "
                            f"input of an orifice point)")
    return mode, "given by --mode"
