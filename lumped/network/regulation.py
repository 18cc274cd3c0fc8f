"""What a pressure regulator built as a network is judged by (seed b): its regulation characteristic,
the hysteresis test, the friction-stability trade-off and an input-pressure transient.

    sweep_inlet(net, pressures, branch=None) -> [NetSteady]   the steady state at each inlet pressure
        (continuation: each point starts from the one before); rows with the regulated output
    sweep_flow(net, flows, load, p_in) -> [NetSteady]   the output against the delivered flow at a fixed
        inlet pressure: the ``load`` link's area is scaled until it passes each flow
    command_circuit(cfg) -> cfg   the hysteresis circuit of seed b's Fig. 4: the command node
        ([network] command) becomes a tank whose pressure the test sets, cut from the valve's own sense line
    hysteresis(net, command, output, p_lo, p_hi, rate, part) -> Hysteresis   the command pressure swept from
        its steady value up to p_hi, down to p_lo and back at ``rate`` [Pa/s]; the loop of the output
        against the command, its width in command pressure at mid output, and the law 2 F_s / A_eff
    tracking(branch_sweeps) -> the tracking error band of the output between the up and down branches

A_eff, the sensing element's effective area, is the derivative of the pressure force on the friction
part with respect to the command pressure at a fixed stroke: for a diaphragm pi (D^2 + D d + d^2)/12
(``model.diaphragm_area``), for a piston its area.  At a fixed output (the same strokes of every part),
the part's balance on the up and down branches differs only by the friction, +F and -F, so the command
pressures differ by 2 F / A_eff: the hysteresis width law.
"""
from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field

import numpy as np

from valvelut.errors import CaseFailedError, ConfigError

from ..inputs import PiecewiseLinear
from . import hybrid, steady


def sweep_inlet(net, pressures, branch=None, inlet: str | None = None) -> list:
    """Steady states at each inlet pressure [Pa] (continuation); ``inlet``: the pressure part (default
    [network] inlet)."""
    inlet = inlet or net.spec["inlet"]
    out, guess = [], None
    for p in pressures:
        net.set_signal(inlet, float(p))
        st = steady.solve(net, branch=branch, guess=guess)
        if st.status == "not_converged" and guess is not None:
            st = steady.solve(net, branch=branch)
        out.append(st)
        guess = st.y if st.status != "not_converged" else guess
    return out


def sweep_flow(net, flows, load: str, p_in: float, branch=None, inlet: str | None = None) -> list:
    """Steady states delivering each flow [m3/s] through the link ``load`` at inlet pressure p_in [Pa]."""
    inlet = inlet or net.spec["inlet"]
    lk = next((lk for lk in net.links if lk.name == load), None)
    if lk is None or not hasattr(lk, "area0") or lk.part is not None:
        raise ConfigError(f"load {load!r}: not a fixed orifice of this network (a flow sweep scales its area)")
    a0 = lk.area0
    net.set_signal(inlet, float(p_in))
    j = net.links.index(lk)
    rows, guess = [], None
    try:
        for q in flows:
            state = {"y": guess}

            def delivered(log_s):
                lk.area0 = a0 * math.exp(log_s)
                st = steady.solve(net, branch=branch, guess=state["y"])
                if st.status == "not_converged":
                    st = steady.solve(net, branch=branch)
                if st.status == "not_converged":
                    raise CaseFailedError(f"flow sweep: {st.reason} at {q * 6e4:g} l/min")
                state["st"], state["y"] = st, st.y
                return float(net.flows(st.y, net.pressures(0.0, st.y))[j])

            # the delivered flow grows about in proportion to the load area: fixed point, then secant in log(area)
            s0 = math.log(lk.area0 / a0) if guess is not None else 0.0
            q0 = delivered(s0)
            s1 = s0 + math.log(q / q0) if q0 > 0 else s0 + 1.0
            for _ in range(40):
                q1 = delivered(s1)
                if abs(q1 - q) <= 1e-9 * q:
                    break
                if abs(s1) > 12:
                    raise CaseFailedError(f"flow sweep: no load area of {load} passes {q * 6e4:g} l/min at "
                                          f"{p_in / 1e5:g} bar inlet (the valve saturates)")
                slope = (math.log(q1) - math.log(q0)) / (s1 - s0) if q1 > 0 and q0 > 0 and s1 != s0 else 1.0
                s0, q0 = s1, q1
                s1 = s1 + (math.log(q) - math.log(max(q1, 1e-30))) / (slope if abs(slope) > 1e-3 else 1e-3)
            else:
                raise CaseFailedError(f"flow sweep: the load area for {q * 6e4:g} l/min did not converge")
            st = state["st"]
            st.out["load_area"] = lk.area0
            rows.append(st)
            guess = st.y
    finally:
        lk.area0 = a0
    return rows


def command_circuit(cfg: dict) -> dict:
    """The hysteresis circuit: the command node becomes a tank (a pressure part) that the test drives, and the
    links that joined it to the valve's own nodes (its sense line) are cut; links to tanks stay."""
    cmd = cfg["network"]["command"]
    parts = cfg["parts"]
    if not cmd or cmd not in parts:
        raise ConfigError("the hysteresis test needs [network] command: the node or pressure part the sense element "
                          "reads (the command pressure)")
    c = copy.deepcopy(cfg)
    ps = c["parts"]
    tanks = {n for n, p in ps.items() if p["kind"] == "pressure"}
    ps[cmd] = {"kind": "pressure", "pressure": 0.0}
    for n in [n for n, p in ps.items() if p["kind"] in ("orifice", "pipe", "laminar_gap", "lut_orifice")]:
        ends = {ps[n]["from"], ps[n]["to"]}
        if cmd in ends and not (ends - {cmd}) <= tanks:
            del ps[n]
    return c


def effective_area(net, part: str, node: str) -> float:
    """A_eff [m2]: d(pressure force on ``part``)/d(pressure of ``node``) at a fixed state (see module doc)."""
    i, k = net.part_index(part), net.index(node)
    return float(sum(a for kk, a in net.parts[i].areas if kk == k))


@dataclass
class Hysteresis:
    t: np.ndarray
    command: np.ndarray  # Pa
    output: np.ndarray  # Pa
    up: np.ndarray  # bool per sample: the command rising
    width: float  # measured loop width in command pressure at mid output [Pa]
    expected: float  # 2 F_s / A_eff [Pa]
    a_eff: float
    friction: float
    rate: float
    mid_output: float
    transient: object = None
    rows: list = field(default_factory=list)


def hysteresis(net, command: str, output: str, part: str, p_lo: float, p_hi: float, rate: float,
               p_start: float | None = None, dt_out: float | None = None, method: str = "Radau") -> Hysteresis:
    """The hysteresis test (see module doc) on the command circuit ``net`` (``command_circuit``): the command
    from p_start up to p_hi, down to p_lo and up to p_hi again (both ends should saturate the valve)."""
    y0_net = net
    p0 = p_start if p_start is not None else 0.5 * (p_lo + p_hi)
    y0_net.set_signal(command, p0)
    st = steady.solve(y0_net)
    if st.status == "not_converged":
        raise CaseFailedError(f"hysteresis: no steady state at the command pressure {p0 / 1e5:g} bar ({st.reason})")
    t1 = (p_hi - p0) / rate
    t2 = t1 + (p_hi - p_lo) / rate
    t3 = t2 + (p_hi - p_lo) / rate
    sig = PiecewiseLinear([0.0, t1, t2, t3], [p0, p_hi, p_lo, p_hi])
    net.set_signal(command, sig)
    dt = dt_out or (p_hi - p_lo) / rate / 2000.0
    tr = hybrid.simulate(net, t3, st.y, dt_out=dt, max_events=500000, method=method)
    cmd = np.array([sig(t) for t in tr.t])
    out = tr.out[f"p_{output}"]
    up = (tr.t <= t1) | (tr.t >= t2)
    a_eff = effective_area(net, part, command)
    fs = net.parts[net.part_index(part)].law.static_friction
    width, mid = loop_width(cmd, out, tr.t, t1, t2)
    return Hysteresis(t=tr.t, command=cmd, output=out, up=up, width=width, expected=2.0 * fs / abs(a_eff),
                      a_eff=a_eff, friction=fs, rate=rate, mid_output=mid, transient=tr)


def loop_width(cmd, out, t, t1, t2) -> tuple[float, float]:
    """(width, level): the loop's width in command at the output level halfway between the ends of the down
    sweep's regulating range (the two branches read at the same output, by linear interpolation)."""
    dn = (t >= t1) & (t <= t2)
    up = t >= t2  # the second rise (after the loop has formed)
    od, cd = out[dn], cmd[dn]
    ou, cu = out[up], cmd[up]
    level = 0.5 * (float(np.max(od)) + float(np.min(od)))

    def at(o, c):
        s = np.flatnonzero((o[:-1] - level) * (o[1:] - level) <= 0)
        if s.size == 0:
            return math.nan
        k = s[0]
        f = (level - o[k]) / (o[k + 1] - o[k]) if o[k + 1] != o[k] else 0.0
        return float(c[k] + f * (c[k + 1] - c[k]))

    return abs(at(ou, cu) - at(od, cd)), level


def tracking(up_rows, down_rows, output: str) -> dict:
    """The tracking error band of the output: its spread between the up and down branches and its range over the
    regulating points (status open)."""
    vals_u = np.array([r.out[f"p_{output}"] for r in up_rows if r.status == "open"])
    vals_d = np.array([r.out[f"p_{output}"] for r in down_rows if r.status == "open"])
    n = min(vals_u.size, vals_d.size)
    band = float(np.max(np.abs(vals_u[:n] - vals_d[:n]))) if n else math.nan
    allv = np.concatenate([vals_u, vals_d])
    return {"band": band, "spread": float(np.ptp(allv)) if allv.size else math.nan}
