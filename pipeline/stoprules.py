"""Stop rules of a steady run, judged on the monitored integrals: the window rule (``judge``,
``final_verdict``: settled max-min spreads over ``solver.window`` iterations, divergence checks) and the
running-mean rule (``judge_mean_drift``: small standard error of the mean of the stationary part and
no drift between its halves).  :mod:`valvelut.pipeline.runner` runs a case under either.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from valvelut.pipeline.stats import drift, series_stats, window_spreads


FORCE_LIMIT_FACTOR = 100.0  # |F| above this * dp * chamber cross-section is divergence
PRESSURE_LIMIT_FACTOR = 1000.0  # |p| above this * (dp + |p_out|) is divergence
FINAL_IMBALANCE = 0.05  # |in-out|/in of the window means above this fails a settled/averaged case


@dataclass
class Verdict:
    action: str  # continue | stop (settled) | fail
    status: str = "running"
    reason: str = ""
    spreads: dict = field(default_factory=dict)


@dataclass
class Limits:
    min_iterations: int
    window: int
    tolerance: float
    max_spread: float
    max_imbalance: float = 0.5
    ramp: int = 0  # iterations of the inlet pressure ramp (nothing is judged settled before ramp + window)
    force_limit: float = float("inf")  # N in the wedge's own units (unscaled)
    pressure_limit: float = float("inf")  # kinematic

    @classmethod
    def from_cfg(cls, cfg: dict, case: dict | None = None) -> "Limits":
        s = cfg["solver"]
        lim = cls(int(s["min_iterations"]), int(s["window"]), float(s["tolerance"]), float(s["max_spread"]),
                  float(s["max_imbalance"]), int(s["ramp_iterations"]))
        if case:
            dp = case["pressure_drop"]
            rc = cfg["geometry"]["chamber_diameter"] / 2
            lim.force_limit = FORCE_LIMIT_FACTOR * dp * math.pi * rc ** 2 / case.get("wedge_scale", 1.0)
            lim.pressure_limit = PRESSURE_LIMIT_FACTOR * (dp + abs(case.get("outlet_pressure", 0.0))) / case["density"]
        return lim


def judge(s: dict[str, np.ndarray], lim: Limits) -> Verdict:
    """Verdict on a running case from its iteration-aligned series (see the module docstring)."""
    if not s or len(s.get("iteration", [])) == 0:
        return Verdict("continue")
    it = s["iteration"]
    for name, v in s.items():
        if name == "iteration":
            continue
        bad = ~np.isfinite(v)
        if bad.any():
            i = int(np.argmax(bad))
            return Verdict("fail", "failed", f"non-finite {name} at iteration {it[i]:g} (diverged)")
    f_abs = np.abs(s["force_z"])
    if f_abs.max() > lim.force_limit:
        i = int(np.argmax(f_abs > lim.force_limit))
        return Verdict("fail", "failed", f"absurd poppet force {s['force_z'][i]:.3g} N (wedge) at iteration "
                                         f"{it[i]:g} > limit {lim.force_limit:.3g} N (diverged)")
    for name in ("p_min", "p_max"):
        if name in s and np.abs(s[name]).max() > lim.pressure_limit:
            i = int(np.argmax(np.abs(s[name]) > lim.pressure_limit))
            return Verdict("fail", "failed", f"absurd pressure {name}={s[name][i]:.3g} m2/s2 at iteration "
                                             f"{it[i]:g} (diverged)")
    n = len(it)
    if it[-1] >= max(lim.min_iterations, lim.ramp + lim.window) and n >= lim.window:
        w = slice(-lim.window, None)
        with np.errstate(divide="ignore", invalid="ignore"):
            imb = np.abs((s["flow_in"][w] - s["flow_out"][w]) / s["flow_in"][w])
        if np.all(imb > lim.max_imbalance) and imb[-1] > imb[0]:
            return Verdict("fail", "failed", f"flow imbalance {imb[-1]:.3g} growing at iteration {it[-1]:g} "
                                             f"(diverged)")
        sp = window_spreads(s, lim.window)
        if max(sp["flow"], sp["dp"], sp["force"]) < lim.tolerance:
            return Verdict("stop", "converged", "", sp)
        return Verdict("continue", "running", "", sp)
    return Verdict("continue")


def final_verdict(s: dict[str, np.ndarray], lim: Limits) -> Verdict:
    """Verdict when the iteration budget is used up (no divergence found)."""
    v = judge(s, lim)
    if v.action in ("fail", "stop"):
        return v
    if not s or len(s["iteration"]) < lim.window:
        n = len(s["iteration"]) if s else 0
        return Verdict("fail", "failed", f"only {n} iterations written (< window {lim.window})")
    sp = window_spreads(s, lim.window)
    worst = max(sp["flow"], sp["dp"], sp["force"])
    if worst < lim.tolerance:
        return Verdict("stop", "converged", "", sp)
    if worst < lim.max_spread:
        return Verdict("stop", "averaged", f"not settled; window-averaged (max spread {worst:.3g})", sp)
    return Verdict("fail", "failed", f"did not settle: max spread {worst:.3g} over the last {lim.window} "
                                     f"iterations >= solver.max_spread {lim.max_spread:g}", sp)


@dataclass
class MeanLimits:
    """Stop rule on the running mean: past ``min_iterations`` (and the ramp), when the relative
    standard error of the mean of flow, dp and force over the stationary part (MSER-5) is below
    ``sem_tolerance`` with at least ``min_samples`` effective samples (n / tau)."""
    min_iterations: int = 200
    sem_tolerance: float = 1e-3
    skip: int = 50  # the pressure ramp
    min_samples: float = 10.0
    min_window: int = 100
    drift_factor: float = 1.0  # halves of the stationary part must agree within this * sem_tolerance


def judge_mean(s: dict, lim: MeanLimits) -> tuple[str, dict]:
    """('stop' | 'continue', stats) for the running mean rule (see :class:`MeanLimits`)."""
    if not s or len(s.get("iteration", [])) < max(lim.min_iterations, lim.skip + lim.min_window):
        return "continue", {}
    if s["iteration"][-1] < lim.min_iterations:
        return "continue", {}
    st = series_stats(s, lim.skip)
    ok = True
    for k in ("flow", "dp", "force"):
        v = st[k]
        if not (v["rel_sem"] < lim.sem_tolerance and v["n"] >= lim.min_window
                and v["n"] / max(v["tau"], 1.0) >= lim.min_samples):
            ok = False
    return ("stop" if ok else "continue"), st


def judge_mean_drift(s: dict, lim: "MeanLimits") -> tuple[str, dict]:
    """:func:`judge_mean` plus the drift test: the two halves of the stationary part of flow, dp and
    force must agree within ``lim.drift_factor`` * sem_tolerance (relative)."""
    action, st = judge_mean(s, lim)
    if action != "stop":
        return action, st
    dp = s["p_in"] - s["p_out"]
    for k, v in (("flow", s["flow_in"]), ("dp", dp), ("force", s["force_z"])):
        dr = drift(v, lim.skip)
        st[k]["rel_drift"] = dr["rel_drift"]
        if not dr["rel_drift"] < lim.drift_factor * lim.sem_tolerance:
            return "continue", st
    return "stop", st


def mean_limits(cfg: dict, case: dict | None = None) -> MeanLimits:
    """The mean rule's limits for a case (``case.json``): a case started from another solution
    (``initial_fields`` kind other than rest) has no pressure ramp to skip and is judged from
    ``solver.min_iterations_started`` with ``solver.sem_tolerance_started`` (when > 0); a cold start
    skips the ramp and waits ``solver.min_iterations``, judged with ``solver.sem_tolerance``."""
    s = cfg["solver"]
    st = cfg.get("study", {})
    started = bool(case) and (case.get("initial_fields") or {}).get("kind", "rest") != "rest"
    tol = float(s.get("sem_tolerance", st.get("sem_tolerance", 1e-3)))
    if started and float(s.get("sem_tolerance_started") or 0.0) > 0.0:
        tol = float(s["sem_tolerance_started"])
    return MeanLimits(min_iterations=int(s.get("min_iterations_started", s["min_iterations"]) if started
                                         else s["min_iterations"]),
                      sem_tolerance=tol,
                      skip=1 if started else max(int(s["ramp_iterations"]), 1),
                      min_window=int(st.get("min_window", 100)))


def replay(s: dict, lim: MeanLimits, every: int = 10) -> dict:
    """Where the mean rule would have stopped a recorded series (tuning without OpenFOAM): the
    iteration, and the means of flow, dp and force it would have reported, versus the full series."""
    n = len(s["iteration"])
    stop = None
    for m in range(every, n + 1, every):
        sub = {k: v[:m] for k, v in s.items()}
        action, st = judge_mean_drift(sub, lim)
        if action == "stop":
            stop = m
            break
    full = series_stats(s, lim.skip)
    out = {"stop": stop, "n": n, "full": {k: full[k]["mean"] for k in ("flow", "dp", "force")}}
    if stop:
        st = series_stats({k: v[:stop] for k, v in s.items()}, lim.skip)
        out["stopped"] = {k: st[k]["mean"] for k in ("flow", "dp", "force")}
        out["error"] = {k: out["stopped"][k] / out["full"][k] - 1 for k in ("flow", "force")}
    return out
