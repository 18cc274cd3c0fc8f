"""The closed loop on a network valve: which part's parameter explains a residual (issue 23).

    candidates(net, data) -> (cands, excluded)   generated from the network itself (below)
    run(net, data, accuracy, names=None) -> NetLoop   baseline, screening, fits, selection: the report dict

The model is the network's steady state (``steady.solve``) at every measured row's inputs, each row started from
the state of the row before in its branch (continuation), later evaluations from the same row's last state; every
measured column (``netdata``) is predicted.  Residuals are weighted by the instrument accuracy (``--accuracy``,
relative: sigma = accuracy * max(|measured|, 5 % of the column's largest |value|)); errors are reported per column
in % of that reading and in the column's unit, RMS and max.

Candidates, one parameter each, of the named parts of this valve file (key ``part.sub.key``, ``--set`` names):

    moving part   <part>.friction.static (static = dynamic: F_s and F_d set together), when the data carry up/down
                  branches of that part (a steady point off a branch does not feel friction);
                  <part>.spring.preload; <part>.spring.stiffness (with a spring); damping: never (steady)
    orifice       <link>.area (fixed area: a clogged filter, a worn orifice) and <link>.discharge_coefficient
                  (only their product acts: the two are indistinguishable, the area is listed first); an orifice
                  opened by a part: its discharge_coefficient
    pipe          <pipe>.local_loss;  laminar_gap: <gap>.clearance
    lut_orifice   none: the part kind has no force or flow scale key (the CFD table is taken as it is)
    leak          leak_<node>.area: a new orifice (Cd 0.61) from each node (not a pipe's inner one) to the tank of
                  the lowest pressure, its area fitted from 0

Each is screened by a one-step linearised fit (one evaluation of the model); the best ``FULL_FITS`` of them (all
of them the user named with ``--candidates``) are fitted in full: 1-D bounded least squares
(``scipy.optimize.least_squares``) on the weighted residual.  Ranked by chi^2 after the fit; the best is claimed
when it lowers chi^2 by more than ``thresholds.SELECT_MARGIN`` and, if it leaves a residual above the noise,
removes ``EXPLAINED_MIN`` of the excess; a runner-up within ``AMBIGUOUS`` is named as indistinguishable.
"""
from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field

import numpy as np

from valvelut import parts as parts_decl
from valvelut.errors import CaseFailedError, ValveLutError

from ..loop import thresholds as th
from . import steady
from .model import Network

FULL_FITS = 4
MAX_STEP = 0.5  # the screening's linearised step is limited to this in the fitted variable
FAIL = 1e3  # weighted residual of a row whose steady state was not found (keeps a fit away from it)
LEAK_CD = 0.61


@dataclass
class Candidate:
    key: str
    unit: str
    value0: float
    lo: float
    hi: float
    what: str
    ref: float = 1.0  # the fitted variable is value / ref

    @property
    def log(self) -> bool:
        """A positive scale (area, Cd, stiffness, clearance): fitted in s = ln(value / ref)."""
        return self.lo > 0

    def to_s(self, v: float) -> float:
        return math.log(v / self.ref) if self.log else v / self.ref

    def to_v(self, s: float) -> float:
        return self.ref * math.exp(s) if self.log else s * self.ref

    @property
    def leak_node(self) -> str | None:
        return self.key[5:-5] if self.key.startswith("leak_") and self.key.endswith(".area") else None


@dataclass
class NetLoop:
    report: dict
    pred0: np.ndarray
    pred1: np.ndarray
    data: object = None
    cfg_final: dict = field(default_factory=dict)


# ------------------------------------------------------------------ candidates

def tank(net) -> str:
    """The pressure part of the lowest pressure (where a leak goes)."""
    if not net.boundaries:
        raise ValveLutError("a leak needs a tank: this network has no pressure part")
    return min((net.node_names[k] for k in net.boundaries), key=lambda n: net.signals[n](0.0))


def friction_parts(net) -> list[str]:
    """The parts the data's direction is the branch of ([network] friction_part, else every part with friction)."""
    fp = net.spec.get("friction_part", "")
    if fp in net.part_names:
        return [fp]
    return [p.name for p in net.parts if not p.frictionless]


def candidates(net, data) -> tuple[list, list]:
    """(candidates, excluded [{effect, reason}]) of ``net`` (see module doc)."""
    specs = net.cfg["parts"]
    cands, excl = [], []
    fparts = friction_parts(net)
    for name, p in specs.items():
        kind = p["kind"]
        if kind == "moving":
            f0, pre, k = p["friction"]["static"], p["spring"]["preload"], p["spring"]["stiffness"]
            force = abs(pre) + k * p["stroke_max"] + 1.0
            key = f"{name}.friction.static"
            if not data.has_branches:
                excl.append({"effect": key, "reason": "no up/down branches in the data (a direction column or rows "
                                                      "that rise and fall): a steady point does not feel friction"})
            elif name not in fparts:
                excl.append({"effect": key, "reason": f"the data's direction is the branch of {', '.join(fparts)} "
                                                      "([network] friction_part)"})
            else:
                cands.append(Candidate(key, "N", f0, 0.0, max(4.0 * f0, 0.1 * force), "dry friction (static = dynamic)",
                                       ref=max(f0, 0.01 * force)))
            span = 0.5 * abs(pre) if pre else 0.5 * force
            cands.append(Candidate(f"{name}.spring.preload", "N", pre, pre - span, pre + span, "spring preload",
                                   ref=abs(pre) or force))
            if k > 0:
                cands.append(Candidate(f"{name}.spring.stiffness", "N/m", k, 0.2 * k, 5.0 * k, "spring rate", ref=k))
            excl.append({"effect": f"{name}.damping.viscous", "reason": "damping does not act on a steady state"})
        elif kind == "orifice":
            if not p["part"] and p["area"] > 0:
                a = p["area"]
                cands.append(Candidate(f"{name}.area", "m2", a, 0.02 * a, 5.0 * a, "flow area (clogged / worn)", ref=a))
            cd = p["discharge_coefficient"]
            cands.append(Candidate(f"{name}.discharge_coefficient", "-", cd, 0.05, 1.0, "discharge coefficient", ref=cd))
        elif kind == "pipe":
            z = p["local_loss"]
            cands.append(Candidate(f"{name}.local_loss", "-", z, 0.0, max(10.0 * z, 20.0), "local losses",
                                   ref=max(z, 1.0)))
        elif kind == "laminar_gap":
            h = p["clearance"]
            cands.append(Candidate(f"{name}.clearance", "m", h, 0.3 * h, 3.0 * h, "gap clearance", ref=h))
        elif kind == "lut_orifice":
            excl.append({"effect": f"{name} (lut_orifice)", "reason": "no force or flow scale key in a lut_orifice: "
                                                                     "its CFD table is taken as it is"})
    if net.boundaries:
        amax = max([p["area"] for p in specs.values() if p["kind"] == "orifice"] + [1e-6])
        sink = tank(net)
        for k, n in enumerate(net.node_names):
            if net.node_kind[k] != "boundary" and "." not in n:
                cands.append(Candidate(f"leak_{n}.area", "m2", 0.0, 0.0, amax, f"a leak from {n} to {sink}",
                                       ref=0.01 * amax))
    return cands, excl


def pick(cands: list, names: list[str] | None, excluded: list) -> list:
    """The candidates ``names`` (``--candidates``; None: all); an unknown or excluded name is one line."""
    if names is None:
        return cands
    by = {c.key: c for c in cands}
    ex = {e["effect"]: e["reason"] for e in excluded}
    out = []
    for n in names:
        key = n[:-len(".dynamic")] + ".static" if n.endswith(".friction.dynamic") else n
        key = key + ".static" if key.endswith(".friction") else key
        if key in by:
            out.append(by[key])
        elif key in ex:
            raise ValveLutError(f"--candidates {n}: not a candidate here: {ex[key]}")
        else:
            raise ValveLutError(f"--candidates {n}: not a candidate parameter of this network; candidates: "
                                f"{', '.join(by)}")
    return out


def with_value(cfg: dict, cand: Candidate, value: float, sink: str) -> dict:
    """A copy of the resolved config with the candidate's parameter at ``value`` (a leak: a new orifice part)."""
    c = dict(cfg)
    c["parts"] = ps = copy.deepcopy(cfg["parts"])
    node = cand.leak_node
    if node is not None:
        leak = {"kind": "orifice"}
        for k, prm in parts_decl.PART_KINDS["orifice"][""].items():
            leak[k] = copy.deepcopy(prm.default)
        leak.update({"from": node, "to": sink, "area": float(value), "discharge_coefficient": LEAK_CD})
        ps[f"leak_{node}"] = leak
        return c
    part, *sub, key = cand.key.split(".")
    tgt = ps[part]
    for s in sub:
        tgt = tgt[s]
    tgt[key] = float(value)
    if sub == ["friction"]:
        tgt["dynamic"] = float(value)
    return c


# ------------------------------------------------------------------ the model at the data

class Model:
    """The network's predictions of the measured columns, per parameter set (see module doc)."""

    def __init__(self, net, data, accuracy: float):
        self.net, self.data, self.acc = net, data, accuracy
        self.models = {lk.name: lk.model for lk in net.links if hasattr(lk, "model")}
        self.sink = tank(net) if net.boundaries else ""
        self.meas = np.column_stack([c.values for c in data.measured])
        floor = th.TS_FLOOR * np.max(np.abs(self.meas), axis=0)
        floor = np.where(floor > 0, floor, [c.scale for c in data.measured])
        self.ref = np.maximum(np.abs(self.meas), floor)  # the reading a percent refers to
        self.sigma = accuracy * self.ref
        fparts = set(friction_parts(net))
        self.branches = [[d if (n in fparts and d != "none") else "none" for n in net.part_names]
                         for d in data.direction]
        self.guess: list = [None] * data.n
        self.pred0 = None  # the declared model's predictions (set by run)
        self.outs: list = []  # the named outputs of the last prediction's converged rows
        self.evals = 0

    def network(self, cfg: dict) -> Network:
        n = Network(cfg, self.models)
        n.spec = self.net.spec
        return n

    def predict(self, cfg: dict, guesses=None, keep: bool = False):
        """(predictions n x m [SI], states, statuses) of the config ``cfg`` (rows NaN where not found)."""
        net = self.network(cfg)
        d = self.data
        guesses = guesses or self.guess
        out = np.full(self.meas.shape, np.nan)
        ys, status, prev = [], [], None
        self.outs = []
        self.evals += 1
        for i in range(d.n):
            for c in d.inputs:
                net.set_signal(c.target, float(c.values[i]))
            g = guesses[i] if guesses[i] is not None else prev
            if i and d.direction[i] != d.direction[i - 1] and guesses[i] is None:
                g = None
            try:
                st = steady.solve(net, branch=self.branches[i], guess=g)
                if st.status == "not_converged" and g is not None:
                    st = steady.solve(net, branch=self.branches[i])
            except CaseFailedError as exc:
                st = steady.NetSteady(y=np.full(net.size, np.nan), out={}, at=[], status="failed", reason=str(exc))
            status.append(st.status)
            if st.status in ("open", "saturated"):
                out[i] = [st.out[c.key] for c in d.measured]
                self.outs.append(st.out)
                prev = st.y
                ys.append(st.y)
            else:
                ys.append(guesses[i])
        if keep:
            self.guess = ys
        return out, ys, status

    def weighted(self, pred) -> np.ndarray:
        r = (pred - self.meas) / self.sigma
        return np.where(np.isfinite(r), r, FAIL).ravel()

    def errors(self, pred) -> dict:
        """Per column and overall: RMS and max error in % of the reading and in the column's unit."""
        e = (pred - self.meas)
        pct = 100.0 * e / self.ref
        cols = {}
        for j, c in enumerate(self.data.measured):
            ok = np.all(np.isfinite(e[:, j]))
            cols[c.name] = {"rms_pct": float(np.sqrt(np.mean(pct[:, j] ** 2))) if ok else None,
                            "max_pct": float(np.max(np.abs(pct[:, j]))) if ok else None,
                            f"rms_{c.unit}": float(np.sqrt(np.mean(e[:, j] ** 2))) / c.scale if ok else None,
                            f"max_{c.unit}": float(np.max(np.abs(e[:, j]))) / c.scale if ok else None}
        ok = bool(np.all(np.isfinite(pct)))
        return {"rms_pct": float(np.sqrt(np.mean(pct ** 2))) if ok else None,
                "max_pct": float(np.max(np.abs(pct))) if ok else None, "columns": cols}


# ------------------------------------------------------------------ fits

def screen(model: Model, cfg: dict, cand: Candidate, r0: np.ndarray) -> dict:
    """The one-step linearised fit in the fitted variable s (``Candidate.to_s``): chi^2 predicted and the value
    of the step, limited to +-``MAX_STEP`` in s (one model evaluation; kept as the fit's first secant)."""
    s0 = cand.to_s(cand.value0)
    s1 = s0 + 0.01 if cand.to_v(s0 + 0.01) <= cand.hi else s0 - 0.01
    pred, _, _ = model.predict(with_value(cfg, cand, cand.to_v(s1), model.sink))
    r1 = model.weighted(pred)
    jac = (r1 - r0) / (s1 - s0)
    jj = float(jac @ jac)
    out = {"chi2_lin": math.inf, "value_lin": cand.value0, "secant": {s0: (r0, model.pred0), s1: (r1, pred)}}
    if not np.all(np.isfinite(jac)) or jj == 0.0 or np.any(np.abs(r1) >= FAIL):
        return out
    step = float(np.clip(-float(jac @ r0) / jj, -MAX_STEP, MAX_STEP))
    out.update(chi2_lin=float(r0 @ r0) - float(jac @ r0) ** 2 / jj,
               value_lin=float(np.clip(cand.to_v(s0 + step), cand.lo, cand.hi)))
    return out


def fit(model: Model, cfg: dict, cand: Candidate, start: float, secant: dict) -> dict:
    """1-D bounded least squares (``scipy.optimize.least_squares``, trf) of the candidate's variable s on the
    weighted residual; its Jacobian is the secant through the nearest point evaluated before (the screening's
    two points to begin with): one model evaluation per iteration."""
    from scipy.optimize import least_squares

    guesses = list(model.guess)
    lo, hi = cand.to_s(cand.lo), cand.to_s(cand.hi)
    s0 = float(np.clip(cand.to_s(start), lo + 1e-9 * (hi - lo), hi - 1e-9 * (hi - lo)))
    cache = dict(secant)

    def fun(s):
        s = float(s[0])
        if s not in cache:
            pred, ys, _ = model.predict(with_value(cfg, cand, cand.to_v(s), model.sink), guesses)
            for i, y in enumerate(ys):
                if y is not None:
                    guesses[i] = y
            cache[s] = (model.weighted(pred), pred)
        return cache[s][0]

    def jac(s):
        s = float(s[0])
        other = min((t for t in cache if t != s), key=lambda t: abs(t - s))
        return ((fun([s]) - cache[other][0]) / (s - other))[:, None]

    sol = least_squares(fun, [s0], jac=jac, bounds=([lo], [hi]), xtol=1e-10, ftol=1e-12, gtol=1e-12, max_nfev=40)
    s_best = float(sol.x[0])
    r, pred = fun([s_best]), cache[s_best][1]
    value = cand.to_v(s_best)
    chi2 = float(r @ r)
    jj = float(sol.jac[:, 0] @ sol.jac[:, 0])
    dvds = value if cand.log else cand.ref
    sd = math.sqrt(max(1.0, chi2 / max(r.size - 1, 1)) / jj) * abs(dvds) if jj > 0 else math.inf
    at_bound = bool(abs(s_best - lo) < 1e-6 * (hi - lo) or abs(s_best - hi) < 1e-6 * (hi - lo))
    return {"value": value, "chi2": chi2, "sd": sd, "at_bound": at_bound, "nfev": int(sol.nfev), "pred": pred,
            "failed_rows": int(np.count_nonzero(np.abs(r) >= FAIL))}


# ------------------------------------------------------------------ the loop

def _fmt(v: float, unit: str) -> str:
    return f"{v:.4g} {unit}" if unit not in ("-", "") else f"{v:.4g}"


def _row(cand: Candidate, sc: dict, ft: dict | None, model: Model, chi2_0: float, pred=None) -> dict:
    row = {"effect": cand.key, "what": cand.what, "unit": cand.unit, "value0": cand.value0,
           "bounds": [cand.lo, cand.hi], "chi2_linearised": sc["chi2_lin"], "fitted": ft is not None}
    if ft is not None:
        row.update(value=ft["value"], sd=ft["sd"], at_bound=ft["at_bound"], chi2=ft["chi2"],
                   delta_chi2=chi2_0 - ft["chi2"], nfev=ft["nfev"], failed_rows=ft["failed_rows"])
        if pred is not None:
            err = model.errors(pred)
            row.update(rms_pct=err["rms_pct"], max_pct=err["max_pct"], columns=err["columns"])
    return row


def _decide(rows: list, chi2_0: float, n_res: int) -> tuple:
    """(selected row or None, reason, runner-up row, ambiguous names, best_partial)."""
    fitted = sorted((r for r in rows if r["fitted"] and not r["failed_rows"]), key=lambda r: r["chi2"])
    if not fitted:
        return None, "no candidate could be fitted (every one left rows without a steady state)", None, [], None
    tie = fitted[0]["chi2"] * (1 + 1e-6) + 1e-6  # the same fit (Cd and area of one orifice): the first generated
    best = min((r for r in fitted if r["chi2"] <= tie), key=lambda r: r["generated"])
    fitted.remove(best)
    fitted.insert(0, best)
    runner = fitted[1] if len(fitted) > 1 else None
    amb = [r["effect"] for r in fitted[1:] if r["chi2"] - best["chi2"] < th.AMBIGUOUS]
    base_norm = math.sqrt(chi2_0 / max(n_res, 1))
    if best["delta_chi2"] <= th.SELECT_MARGIN:
        if base_norm < th.NOISE_MIN:
            why = (f"no candidate lowers chi^2 by more than {th.SELECT_MARGIN:g} (best {best['effect']}: "
                   f"{best['delta_chi2']:.3g}); the declared model explains the data within the noise")
        else:
            why = (f"no candidate lowers chi^2 by more than {th.SELECT_MARGIN:g} (best {best['effect']}: "
                   f"{best['delta_chi2']:.3g} of {chi2_0:.4g}): no single named parameter explains it")
        return None, why, runner, [], None
    excess = chi2_0 - n_res
    fin_norm = math.sqrt(best["chi2"] / max(n_res - 1, 1))
    share = (chi2_0 - best["chi2"]) / excess if excess > 0 else 1.0
    if fin_norm > th.NOISE_MIN and share < th.EXPLAINED_MIN:
        return None, (f"the best candidate, {best['effect']}, removes only {100 * share:.1f} % of the residual above "
                      f"the noise (needed {100 * th.EXPLAINED_MIN:g} %): no single named parameter explains it"), \
            runner, amb, best["effect"]
    why = (f"{best['effect']} lowers chi^2 from {chi2_0:.4g} to {best['chi2']:.4g} "
           f"(normalised RMS {base_norm:.3g} -> {fin_norm:.3g})")
    if amb:
        why += f"; indistinguishable on these data from {', '.join(amb)}"
    return best, why, runner, amb, None


def run(net, data, accuracy: float = th.DEFAULT_ACCURACY, names: list | None = None, log=None,
        check=None) -> NetLoop:
    """The loop on ``net`` against ``data`` (``netdata.NetMeasured``); see module doc.  ``check(outs)``: called
    with the declared model's states at the data (the CLI's table-range rule)."""
    model = Model(net, data, accuracy)
    cfg = net.cfg
    pred0, _, status = model.predict(cfg, keep=True)
    model.pred0 = pred0
    if check is not None:
        check(model.outs)
    bad = [int(data.rows[i]) for i, s in enumerate(status) if s not in ("open", "saturated")]
    if bad:
        raise CaseFailedError(f"loop: no steady state of the declared network at line(s) "
                              f"{', '.join(map(str, bad[:8]))} of {data.source}")
    r0 = model.weighted(pred0)
    chi2_0, n_res = float(r0 @ r0), int(r0.size)
    cands, excluded = candidates(net, data)
    chosen = pick(cands, names, excluded)
    scr = {}
    for c in chosen:
        scr[c.key] = screen(model, cfg, c, r0)
        if log:
            log(f"screen {c.key}: chi2 {chi2_0:.4g} -> {scr[c.key]['chi2_lin']:.4g} (linearised)")
    order = sorted(chosen, key=lambda c: scr[c.key]["chi2_lin"])
    full = order if names is not None else [c for c in order[:FULL_FITS] if math.isfinite(scr[c.key]["chi2_lin"])]
    rows, preds = [], {}
    for c in order:
        ft = None
        if c in full:
            ft = fit(model, cfg, c, scr[c.key]["value_lin"], scr[c.key]["secant"])
            preds[c.key] = ft.pop("pred")
            if log:
                log(f"fit {c.key} = {ft['value']:.6g}: chi2 {ft['chi2']:.4g} ({ft['nfev']} evaluations)")
        rows.append(_row(c, scr[c.key], ft, model, chi2_0, preds.get(c.key)))
        rows[-1]["generated"] = cands.index(c)
    rows.sort(key=lambda r: (not r["fitted"], r.get("chi2", math.inf), r["chi2_linearised"]))
    best, why, runner, amb, partial = _decide(rows, chi2_0, n_res)
    by = {c.key: c for c in chosen}
    pred1 = preds[best["effect"]] if best else pred0
    r1 = model.weighted(pred1)
    chi2_1 = float(r1 @ r1)
    e0, e1 = model.errors(pred0), model.errors(pred1)
    fin_norm = math.sqrt(chi2_1 / max(n_res - (1 if best else 0), 1))
    rep = {
        "mode": "network-steady",
        "mode_reason": f"a network valve: {data.n} steady points, {len(data.measured)} measured column(s) "
                       f"({', '.join(c.name for c in data.measured)}), input(s) {', '.join(c.name for c in data.inputs)}",
        "baseline": e0, "final": e1,
        "baseline_chi2": chi2_0, "final_chi2": chi2_1, "n_points": data.n, "n_residuals": n_res,
        "baseline_norm_rms": math.sqrt(chi2_0 / max(n_res, 1)), "final_norm_rms": fin_norm,
        "unexplained": bool(fin_norm > th.NOISE_MIN),
        "candidates": rows, "excluded": excluded,
        "candidates_generated": [c.key for c in cands], "candidates_asked": names,
        "selected": best["effect"] if best else None, "selected_reason": why,
        "selected_effects": [best["effect"]] if best else [],
        "runner_up": runner["effect"] if runner else None, "ambiguous_with": amb, "best_partial": partial,
        "final_params": {best["effect"]: best["value"]} if best else {},
        "final_params_uncertainty": ({best["effect"]: {"value": best["value"], "sd": best["sd"],
                                                       "ci95": [best["value"] - 1.96 * best["sd"],
                                                                best["value"] + 1.96 * best["sd"]],
                                                       "at_bound": best["at_bound"], "unit": best["unit"]}}
                                     if best else {}),
        "noise": {"pct": 100.0 * accuracy, "source": "instrument accuracy (--accuracy), relative to each reading"},
        "thresholds": dict(th.as_report(), ambiguous=th.AMBIGUOUS, percent_floor=th.TS_FLOOR),
        "model_evaluations": model.evals,
        "data": {"source": data.source, "notes": data.notes, "has_branches": data.has_branches,
                 "inputs": [c.name for c in data.inputs], "measured": [c.name for c in data.measured]},
        "points": points(data, pred0, pred1),
    }
    if best:
        c = by[best["effect"]]
        rep["explanation"] = (f"the residual is explained by {c.key} = {_fmt(best['value'], c.unit)} (declared "
                              f"{_fmt(c.value0, c.unit)}; error {e0['rms_pct']:.3g} % -> {e1['rms_pct']:.3g} %)")
    cfg_final = with_value(cfg, by[best["effect"]], best["value"], model.sink) if best else cfg
    return NetLoop(report=rep, pred0=pred0, pred1=pred1, data=data, cfg_final=cfg_final)


def points(data, pred0, pred1) -> list:
    """The per-point table (inputs, direction, each column measured / declared model / final model)."""
    if data.n > 500:
        return []
    out = []
    for i in range(data.n):
        row = {"row": int(data.rows[i]), "direction": data.direction[i]}
        for c in data.inputs:
            row[c.name] = float(c.values[i]) / c.scale
        for j, c in enumerate(data.measured):
            base, unit = c.name.rsplit("_", 1)
            row[c.name] = float(c.values[i]) / c.scale
            row[f"{base}_model0_{unit}"] = float(pred0[i, j]) / c.scale
            row[f"{base}_model_{unit}"] = float(pred1[i, j]) / c.scale
        out.append(row)
    return out
