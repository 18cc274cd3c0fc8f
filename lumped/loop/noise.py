"""Noise level of the residuals: instrument accuracy propagated through the model, pooled with the
scatter of the data about a smooth curve, plus the LUT's own Cd uncertainty."""
from __future__ import annotations

import copy
import math

import numpy as np

from .. import hydraulics, steady
from ..balance import Poppet
from ..measured import Measured
from ..timeseries import flow_input, simulate_time
from .problem import Problem
from .thresholds import DATA_NOISE_MIN, INSTRUMENT_VAR

H_SENS = 1e-3  # relative step of the sensitivities to the measured inputs


def diff_noise(y: np.ndarray, s: np.ndarray) -> tuple[float, int]:
    """Difference-based noise estimate of y sampled at s (Gasser, Sroka, Jennen-Steinmetz 1986).

    Pseudo-residuals e_i = a y_{i-1} + b y_{i+1} - y_i (a, b the linear-interpolation weights),
    normalised by sqrt(a^2 + b^2 + 1), remove any smooth trend; their mean square, after dropping
    outliers beyond 4 robust (MAD) standard deviations (kinks, steps), estimates sigma^2.
    Returns (sigma, number of pseudo-residuals used).
    """
    if len(y) < 3:
        return math.nan, 0
    e = []
    for i in range(1, len(y) - 1):
        h = s[i + 1] - s[i - 1]
        a = (s[i + 1] - s[i]) / h if h > 0 else 0.5
        b = 1.0 - a
        e.append((a * y[i - 1] + b * y[i + 1] - y[i]) / math.sqrt(a * a + b * b + 1.0))
    e = np.asarray(e)
    mad = 1.4826 * float(np.median(np.abs(e - np.median(e))))
    keep = np.abs(e) <= 4.0 * mad if mad > 0 else np.ones(len(e), bool)
    if np.count_nonzero(keep) < 2:
        return mad, len(e)
    return float(np.sqrt(np.mean(e[keep] ** 2))), int(np.count_nonzero(keep))


def scaled_q(data: Measured, f: float) -> Measured:
    """The data with every flow reading scaled by ``f``."""
    d = copy.copy(data)
    d.q = data.q * f
    return d


def instrument_noise(prob: Problem, cfg: dict, p0: np.ndarray, x0: np.ndarray):
    """(sigma_p, sigma_x, sensitivities, (in_p, in_x)): the instrument accuracy propagated through the
    model's sensitivities to the measured inputs; time series: with the rebuilt flow history's own
    error ``in_p``, ``in_x`` (None in the static modes)."""
    a = prob.accuracy
    data = prob.data
    h = H_SENS
    if prob.mode == "held-stroke":
        xt = np.maximum(Poppet.from_config(cfg).true_stroke(data.x), 1e-9)
        pq = np.atleast_1d(steady.orifice_pressure(cfg, prob.model, data.q * (1 + h), xt))
        px = np.atleast_1d(steady.orifice_pressure(cfg, prob.model, data.q, xt * (1 + h)))
        s_pq = (pq / p0 - 1) / h
        s_px = (px / p0 - 1) / h * (data.x / xt)
        sig_p = a * np.sqrt(1 + s_pq ** 2 + s_px ** 2)
        # inverted stroke: x depends on q and p through the same relation: dlnx = -(s_pq dlnq + dlnp)/s_px
        sig_x = a * np.sqrt(1 + (1 + s_pq ** 2) / np.maximum(s_px ** 2, 1e-6))
        return sig_p, sig_x, {"dlnp_dlnq": s_pq, "dlnp_dlnx": s_px}, (None, None)
    if prob.mode == "spring":
        pq, xq = Problem(data=scaled_q(data, 1 + h), model=prob.model, mode="spring", cfg0=cfg).predict(cfg)
        s_pq = (pq / p0 - 1) / h
        s_xq = (xq / x0 - 1) / h
        sig_p = a * np.sqrt(1 + s_pq ** 2)
        sig_x = a * np.sqrt(1 + s_xq ** 2)
        return sig_p, sig_x, {"dlnp_dlnq": s_pq, "dlnx_dlnq": s_xq}, (None, None)
    # time series: the reading accuracy of the outputs, plus the flow history's own error
    # propagated through the dynamics: the input is rebuilt from the flow readings (knot values
    # averaged over the readings of each segment, relative error ~ a / sqrt(readings per knot));
    # where the response is fast (a step's first pressure swings, an impact) a tiny input error
    # moves p and x by much more than their reading accuracy
    _, n_knots = flow_input(data, prob.input_phases)
    h_in = a / math.sqrt(max(data.n / max(n_knots, 1), 1.0))
    pq, xq = simulate_time(cfg, prob.model, scaled_q(data, 1 + h), phases=prob.input_phases)
    s_pq = (pq / p0 - 1) / h
    s_xq = (xq / np.where(x0 > 0, x0, np.nan) - 1) / h
    s_xq = np.nan_to_num(s_xq, nan=0.0)
    in_p, in_x = h_in * s_pq, h_in * s_xq
    sig_p = np.sqrt(2.0 * a * a + in_p ** 2)
    sig_x = np.sqrt(2.0 * a * a + in_x ** 2)
    return sig_p, sig_x, {"dlnp_dlnq": s_pq, "dlnx_dlnq": s_xq, "input_rel_error": np.array([h_in])}, (in_p, in_x)


def data_scatter(prob: Problem, p0: np.ndarray, x0: np.ndarray) -> dict:
    """Scatter of the p and x residuals about a smooth curve (relative; None with too few points per
    branch) and the number of pseudo-residuals behind each (``p_n``, ``x_n``)."""
    data = prob.data
    ep, ex = prob.rel_errors(p0, x0)
    est = {}
    for name, e in (("p", ep), ("x", ex)):
        vals, ns = [], []
        if name == "x" and not data.has_x:
            est["x"], est["x_n"] = None, 0
            continue
        if prob.mode == "time":
            groups = [np.arange(data.n)]
            coord = data.t
        else:
            groups = [sel for _, sel in prob.branches]
            coord = data.q
        for sel in groups:
            if len(sel) >= DATA_NOISE_MIN:
                order = sel[np.argsort(coord[sel], kind="stable")]
                v, nn = diff_noise(e[order], coord[order])
                if nn and math.isfinite(v):
                    vals.append(v * v * nn)
                    ns.append(nn)
        est[name] = math.sqrt(sum(vals) / sum(ns)) if ns else None
        est[name + "_n"] = int(sum(ns))
    return est


def pool_with_data(prob: Problem, out: dict, est: dict, sig_p, sig_x, n_pseudo: int, inputs):
    """(sigma_p, sigma_x) of the instruments pooled with the data's scatter ``est``; sets
    ``out["data_weight"]``."""
    # the scatter of the data and the propagated instrument accuracy are two estimates of the
    # same noise: pooled with weights 1 / their relative variances (difference-based estimator:
    # 2 35/18 / n; the instrument figure: INSTRUMENT_VAR), so that a data set of a dozen or two
    # points, whose scatter is itself uncertain by tens of percent, does not replace the
    # instrument's figure outright; with many points the data dominate.  A degenerate estimate
    # (noise-free synthetic data) is held at 1/10 of the instrument figure.  Time series: the
    # rebuilt input's propagated error is the model's, not in the data's scatter: added after.
    a = prob.accuracy
    n = prob.data.n
    v_d = 2.0 * 35.0 / 18.0 / max(n_pseudo, 1)
    w_d = (1.0 / v_d) / (1.0 / v_d + 1.0 / INSTRUMENT_VAR)
    out["data_weight"] = w_d
    if prob.mode == "time":
        sig_p = np.full(n, a * math.sqrt(2.0))
        sig_x = np.full(n, a * math.sqrt(2.0))

    def pool(sig, e):
        e2 = max(e, 0.1 * float(np.min(sig))) ** 2
        return np.sqrt(w_d * e2 + (1.0 - w_d) * sig ** 2)

    sig_p = pool(sig_p, est["p"])
    if est["x"] is not None:
        sig_x = pool(sig_x, est["x"])
    if prob.mode == "time":
        in_p, in_x = inputs
        sig_p = np.sqrt(sig_p ** 2 + in_p ** 2)
        sig_x = np.sqrt(sig_x ** 2 + in_x ** 2)
    return sig_p, sig_x


def add_table_uncertainty(prob: Problem, cfg: dict, out: dict, sig_p, sig_x):
    """(sigma_p, sigma_x) with the LUT's own Cd uncertainty added (unchanged without one); records
    it in ``out``."""
    u_cd = model_uncertainty(prob, cfg) if prob.model_uncertainty else None
    if u_cd is None:
        return sig_p, sig_x
    # the table's own (smooth) uncertainty adds to the random scatter: Cd enters p as 1/Cd^2
    # at a held stroke and the stroke as 1/Cd on the spring
    if prob.mode == "held-stroke":
        sig_p = np.sqrt(sig_p ** 2 + (2.0 * u_cd) ** 2)
    sig_x = np.sqrt(sig_x ** 2 + u_cd ** 2)
    out["model_cd_pct"] = 100 * float(np.sqrt(np.mean(u_cd ** 2)))
    out["rel_var"] = max(out["rel_var"], INSTRUMENT_VAR)  # the table's uncertainty is itself an estimate
    out["source"] += " + LUT uncertainty"
    out["explanation"] += ("; plus the LUT's own relative uncertainty of Cd at the data (rms "
                           f"{out['model_cd_pct']:.2f} %: the table's uncertainty budget, iterative, mesh, start path and model form)")
    return sig_p, sig_x


def estimate_noise(prob: Problem, cfg: dict, p0: np.ndarray, x0: np.ndarray) -> dict:
    """Noise level of the p and x residuals (relative), from the instruments and from the data."""
    a = prob.accuracy
    data = prob.data
    sig_p, sig_x, sens, inputs = instrument_noise(prob, cfg, p0, x0)
    est = data_scatter(prob, p0, x0)
    out = {"accuracy": a, "instrument_p_pct": 100 * float(np.sqrt(np.mean(sig_p ** 2))),
           "instrument_x_pct": 100 * float(np.sqrt(np.mean(sig_x ** 2))),
           "data_p_pct": None if est["p"] is None else 100 * est["p"],
           "data_x_pct": None if est["x"] is None else 100 * est["x"],
           "source": "data" if est["p"] is not None else "instrument",
           "sensitivities": {k: ([float(v) for v in np.atleast_1d(s)] if data.n <= 100 else
                                 {"mean": float(np.mean(s)), "min": float(np.min(s)), "max": float(np.max(s))})
                             for k, s in sens.items()}}
    n_pseudo = est["p_n"] + (est["x_n"] if "x" in prob.fit_outputs else 0)
    if est["p"] is not None:
        sig_p, sig_x = pool_with_data(prob, out, est, sig_p, sig_x, n_pseudo, inputs)
    # difference-based estimator: efficiency about 18/35 of a known-mean variance estimate; pooled
    # with the instrument figure, the relative variance of the pooled noise level
    out["rel_var"] = (1.0 / (1.0 / (2.0 * 35.0 / 18.0 / n_pseudo) + 1.0 / INSTRUMENT_VAR)
                      if (est["p"] is not None and n_pseudo) else INSTRUMENT_VAR)
    out["explanation"] = (
        f"instrument accuracy {100 * a:g} % of reading on Q, p and x, propagated through the model's sensitivities"
        + ("; pooled with the scatter of the residuals about a smooth curve (difference-based, robust, "
           f"estimated from {est['p_n']} points; weight {out.get('data_weight', 0):.2f} by the two estimates' "
           "relative variances)" if est["p"] is not None else
           f"; too few points per branch (< {DATA_NOISE_MIN}) to estimate the scatter from the data"))
    sig_p, sig_x = add_table_uncertainty(prob, cfg, out, sig_p, sig_x)
    out["sigma_p"] = sig_p
    out["sigma_x"] = sig_x
    out["p_pct"] = 100 * float(np.sqrt(np.mean(sig_p ** 2)))
    # no stroke reading: no x noise (the x residuals are not fitted; sigma_x stays for the model's own use)
    out["x_pct"] = 100 * float(np.sqrt(np.mean(sig_x ** 2))) if data.has_x else None
    return out


def model_uncertainty(prob: Problem, cfg: dict):
    """Relative standard uncertainty of the LUT's Cd at the measured points (None without a LUT)."""
    from scipy.interpolate import RegularGridInterpolator

    lut = getattr(prob.model, "lut", None)
    tables = getattr(lut, "tables", None) or {}
    if "uncertainty_cd" not in tables:
        return None
    u = np.array(tables["uncertainty_cd"], float)
    if not np.any(np.isfinite(u)):
        return None
    u = np.where(np.isfinite(u), u, np.nanmax(u))
    xs, ps = np.asarray(lut.axes["stroke"], float), np.asarray(lut.axes["pressure_drop"], float)
    d = prob.data
    x_rep = d.x if d.has_x else prob.predict(cfg)[1]  # no stroke reading: where the model puts the poppet
    xt = np.clip(np.nan_to_num(Poppet.from_config(cfg).true_stroke(x_rep), nan=xs[0]), xs[0], xs[-1])
    dp = np.clip(d.p - np.asarray(hydraulics.outlet_pressure(cfg, d.q), float), ps[0], ps[-1])
    return RegularGridInterpolator((xs, ps), u)(np.column_stack([xt, dp]))
