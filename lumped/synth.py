"""Synthetic measured data: the declared model plus one effect (or any parameter change) plus noise.

The "true" valve is the declared config with the effect's parameter(s) set to ``size`` (and any
``truth_set`` changes, e.g. a parameter change outside the effect library); the lumped model
(``valvelut.lumped.steady`` / ``valvelut.lumped.transient``) computes what the bench would see, and every reading
(Q, p, x) gets independent Gaussian noise of relative standard deviation ``noise`` (default 0.2 %,
the instrument accuracy of seed b).

Modes: ``spring`` (the poppet on its spring; optional up and down branches), ``held-stroke`` (seed
a's bench: the stroke is set by a screw, rising with the flow from ``x_lo`` to ``x_hi``), ``time``
(a flow step, sampled in time).  :func:`held_strokes`: the strokes a held-stroke bench would set.
"""
from __future__ import annotations

import math

import numpy as np

from valvelut import config as vconfig
from valvelut.errors import ValveLutError
from valvelut.valve import Valve

from . import effects as fx
from . import forces, steady
from .balance import Poppet
from .forces import AnalyticForceModel, LutForceModel
from .instruments import at_test_point, reported_flow, reported_pressure, test_order
from .measured import LPM, Measured
from .timeseries import simulate_signal, step_input


def true_config(cfg: dict, effect: str | None = None, size: float | None = None, truth_set=()) -> dict:
    """The declared config with the effect's parameter(s) at ``size`` and the ``truth_set`` changes."""
    vals = {}
    if effect:
        if effect not in fx.LIBRARY:
            raise ValveLutError(f"--effect: unknown effect {effect!r} (known: {', '.join(fx.LIBRARY)})")
        if size is None:
            raise ValveLutError(f"--effect {effect}: give its size with --size (SI value of "
                                f"{fx.LIBRARY[effect].params[0].key})")
        for p in fx.LIBRARY[effect].params:
            vals[p.key] = float(size)
            for k in p.also:
                vals[k] = float(size)
    out = vconfig.apply_overrides(cfg, vals, "synthetic truth") if vals else cfg
    if truth_set:
        out = vconfig.apply_overrides(out, truth_set if isinstance(truth_set, dict) else list(truth_set),
                                      "--truth-set")
    return out


def generate(cfg: dict, model, effect: str | None = None, size: float | None = None, truth_set=(),
             mode: str = "spring", q=None, n: int = 50, branches: bool = False, noise: float = 0.002,
             seed: int = 0, q_range=(10.0, 65.0), x_lo: float = 0.2e-3, x_hi: float = 0.8e-3,
             time_opts: dict | None = None, x_held=None):
    """(Measured, truth): synthetic data set and what was put in.  Held-stroke data: the true strokes
    ``x_held`` [m] (one per flow), default evenly from ``x_lo`` to ``x_hi``."""
    truth_cfg = true_config(cfg, effect, size, truth_set)
    rng = np.random.default_rng(seed)
    if q is None:
        q = np.linspace(q_range[0], q_range[1], n) * LPM
    q = np.asarray(q, float)
    truth = {"effect": effect, "size": size, "truth_set": truth_set if isinstance(truth_set, dict) else list(truth_set),
             "noise": noise, "seed": seed, "mode": mode, "n": int(len(q))}
    if effect:
        truth["key"] = fx.LIBRARY[effect].params[0].key
    direction = None
    t = None
    if mode == "spring":
        if branches:
            qu = q[::2]
            qd = q[1::2][::-1]
            up = steady.characteristic(truth_cfg, model, qu, direction="up")
            dn = steady.characteristic(truth_cfg, model, qd, direction="down")
            qt = np.concatenate([qu, qd])
            p = np.concatenate([up.p, dn.p])
            x = np.concatenate([up.x_sensor, dn.x_sensor])
            direction = np.array(["up"] * len(qu) + ["down"] * len(qd), dtype=object)
        else:
            ch = steady.characteristic(truth_cfg, model, q, direction="up")
            qt, p, x = q, ch.p, ch.x_sensor
    elif mode == "held-stroke":
        qt = q
        if x_held is None:
            xt = np.linspace(x_lo, x_hi, len(q))
        else:
            xt = np.asarray(x_held, float) * np.ones(len(q))
            if xt.shape != q.shape or not np.all(np.isfinite(xt) & (xt > 0)):
                raise ValveLutError(f"synthetic held-stroke data: {xt.size} strokes for {q.size} flows, or a stroke "
                                    "that is not a finite number > 0")
        p = np.atleast_1d(steady.orifice_pressure(truth_cfg, model, q, xt))
        x = Poppet.from_config(truth_cfg).sensor(xt)
    elif mode == "time":
        t, qt, q_true = step_input(**(time_opts or {}))
        # the true inlet flow is the step itself, at any time between two readings (not the loop's
        # reconstruction from the readings): the loop must find when it happened (its input_timing)
        p, x = simulate_signal(truth_cfg, model, t, q_true, rtol=1e-7)
        x = np.maximum(x, 0.0)
    else:
        raise ValveLutError(f"synthetic mode {mode!r} is not spring, held-stroke or time")
    if mode != "time" and truth_cfg["fluid"]["viscosity_drift"] != 0.0:  # each row at its own oil viscosity
        s_ = test_order(np.arange(len(qt)))
        d_ = direction if direction is not None else ["up"] * len(qt)
        for i in range(len(qt)):
            ci = at_test_point(truth_cfg, float(s_[i]))
            if mode == "spring":
                ch = steady.characteristic(ci, model, qt[i:i + 1], direction=d_[i])
                p[i], x[i] = float(ch.p[0]), float(ch.x_sensor[0])
            else:
                p[i] = float(np.atleast_1d(steady.orifice_pressure(ci, model, qt[i:i + 1], xt[i:i + 1]))[0])
    if mode != "time" and np.any(x <= 0):
        raise ValveLutError("synthetic data: the valve is closed at some flows (x <= 0); raise the flows")
    # what the bench's instruments read (valvelut.lumped.instruments; the time series' pressure has it already)
    qt = reported_flow(truth_cfg, np.asarray(qt, float))
    if mode != "time":
        p = reported_pressure(truth_cfg, p)
    truth["n"] = int(len(qt))
    e = rng.standard_normal((3, len(qt))) * noise
    data = Measured(q=qt * (1 + e[0]), p=p * (1 + e[1]), x=x * (1 + e[2]), direction=direction, t=t,
                    source=f"synthetic({effect or 'none'})")
    return data, truth


def reynolds_table_model(cfg: dict, cd_scale: float = 1.0, clamp: bool = False):
    """A small LutForceModel built from analytic arrays with a Reynolds-dependent Cd.

    For tests and benchmarks until the CFD table exists: Cd = cd_scale (0.72 - 0.2 exp(-Re_h/400))
    with the gap Reynolds number Re_h = x sqrt(2 dp/rho)/nu (so the viscosity effect acts through the
    table's equivalent-pressure mapping), the force from the analytic seed model. Strokes
    0.02..1 mm, pressure drops 1..40 bar (geometric), 12 x 12 points.
    """
    am = AnalyticForceModel(cfg)
    xs = np.linspace(0.02e-3, 1.0e-3, 12)
    ps = np.geomspace(1e5, 40e5, 12)
    X, P = np.meshgrid(xs, ps, indexing="ij")
    reh = X * np.sqrt(2 * P / cfg["fluid"]["density"]) / cfg["fluid"]["viscosity"]
    cd = cd_scale * (0.72 - 0.2 * np.exp(-reh / 400.0))
    return LutForceModel.from_arrays(xs, ps, cd, am.force(X, P), cfg, clamp=clamp)


def held_strokes(cfg: dict, model, q) -> np.ndarray:
    """Strokes [m] a held-stroke bench would set for the flows ``q``: the screw turned so that the
    pressure rises evenly with the flow across the model's range (a CFD table's pressure drops, from 30 %
    inside its ends; the analytic model: 0.5-1.5 x the cracking pressure), like the seed bench's
    8.4-13.6 bar, each within what the flow can give between the smallest and largest stroke.  Not
    the spring's equilibria (data on those could not be told from spring data)."""
    from scipy.optimize import brentq

    q = np.atleast_1d(np.asarray(q, float))
    rng = getattr(model, "dp_range", None)
    p_out = cfg["outlet"]["pressure"]
    if rng and all(math.isfinite(v) and v > 0 for v in rng):
        # the table is read at the pressure drop of equal Reynolds number for this valve's oil
        adapted = forces.adapt(model, cfg)
        f = adapted.dp_scale() if hasattr(adapted, "dp_scale") else 1.0
        lo, hi = rng[0] * 1.3 / f + p_out, rng[1] * 0.85 / f + p_out
        x_lo, x_hi = model.x_range
    else:
        pc = cfg["spring"]["preload"] / Valve.from_config(cfg).seat_area
        lo, hi = 0.5 * pc + p_out, 1.5 * pc + p_out
        x_lo, x_hi = 0.05 * cfg["poppet"]["stroke_max"], cfg["poppet"]["stroke_max"]
    def p_at(qi, x):
        return float(steady.orifice_pressure(cfg, model, qi, x))

    out = []
    with forces.clamping(model, "quiet"):  # the bounds may lie outside the table; the chosen points do not
        for i, qi in enumerate(q):
            frac = i / (q.size - 1) if q.size > 1 else 0.5
            p_min, p_max = p_at(qi, x_hi), p_at(qi, x_lo)
            pt = min(max(lo + frac * (hi - lo), p_min * 1.01, lo), p_max * 0.99, hi)
            if not (p_min < pt < p_max):
                raise ValveLutError(
                    f"synthetic held-stroke data: {qi / LPM:.4g} l/min gives {p_min / 1e5:.4g}-{p_max / 1e5:.4g} bar "
                    f"between strokes {x_lo * 1e3:g} and {x_hi * 1e3:g} mm, outside the model's {lo / 1e5:.4g}-"
                    f"{hi / 1e5:.4g} bar; give the strokes with --x-mm")
            out.append(brentq(lambda x: p_at(qi, x) - pt, x_lo, x_hi, xtol=1e-12))
    return np.array(out)
