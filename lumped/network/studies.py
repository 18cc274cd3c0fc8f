"""The regulator studies of seed b on any network with a friction part and a command node.

    Regulator(cfg, model)                         the valve, its network factory and its nominal state
    .command_range(steps)                        the command pressures between the two saturations
    .tradeoff(frictions, p_values, kick, t_run)  friction -> tracking error band and oscillation
    .stability_map(frictions, dampings, ...)     friction x damping -> oscillates / stable (transients)
    .threshold(method, ...)                      the oscillation threshold: "orbits", "transients", "harmonic"
    .input_transient(t_end, profile)             seed b's Fig. 6-8: output pressure, output and leakage flow

All values SI.  The friction part is [network] friction_part (its static = dynamic friction is what the
studies vary), the command node [network] command, the output node [network] outlet, the output flow the
[network] load link, the leakage flow the [network] leakage link.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from valvelut import config
from valvelut.errors import CaseFailedError, ConfigError

from ..inputs import PiecewiseLinear
from . import build, cycles, harmonic, hybrid, regulation, steady

# seed b's Fig. 6 (normalised input pressure against normalised time), read off the figure: a rise to 1.2 of
# the nominal and a settling to 1; times as fractions of the run
FIG6_PROFILE = ((0.0, 0.55), (0.08, 0.9), (0.15, 1.2), (0.3, 1.05), (0.45, 1.0), (1.0, 1.0))


@dataclass
class TradeoffRow:
    friction: float
    band: float  # tracking error band of the output between the up and down branches [Pa]
    oscillates: bool
    amplitude: float  # late stroke amplitude of the friction part after the kick [m]


class Regulator:
    """A network valve with a friction part (see module doc)."""

    def __init__(self, cfg: dict, model=None, load_table=None):
        if not build.is_network(cfg):
            raise ConfigError("the regulator studies need a valve built from parts ([network], moving parts)")
        self.cfg, self.model, self.load_table = cfg, model, load_table
        nw = cfg["network"]
        net = self.net()
        self.part = nw["friction_part"] or net.part_names[0]
        self.inlet, self.output, self.command = nw["inlet"], nw["outlet"], nw["command"]
        self.load, self.leakage = nw["load"], nw.get("leakage", "")
        if not self.inlet or cfg["parts"][self.inlet]["kind"] != "pressure":
            raise ConfigError("the regulator studies need [network] inlet: a pressure part (the input pressure)")
        self.p_nominal = cfg["parts"][self.inlet]["pressure"]
        law = net.parts[net.part_index(self.part)].law
        self.friction = law.static_friction
        self.damping = law.damping
        self.nominal = steady.solve(net)
        if self.nominal.status == "not_converged":
            raise CaseFailedError(f"regulator: no steady state at the nominal input ({self.nominal.reason})")

    def net(self, overrides: dict | None = None, cfg: dict | None = None):
        c = cfg or self.cfg
        if overrides:
            c = config.apply_overrides(c, overrides)
        return build.network(c, self.model, self.load_table)

    def with_friction(self, f: float, extra: dict | None = None):
        over = {f"{self.part}.friction.static": f, f"{self.part}.friction.dynamic": f, **(extra or {})}
        return self.net(over)

    # ---- steady ---------------------------------------------------------------------------------
    def characteristic(self, pressures, branch_of_part: str = "none"):
        net = self.net()
        branch = [branch_of_part if n == self.part else "none" for n in net.part_names]
        return regulation.sweep_inlet(net, pressures, branch=branch)

    def characteristic_flow(self, flows, p_in: float | None = None):
        if not self.load:
            raise ConfigError("a flow sweep needs [network] load: the fixed orifice it opens (the load)")
        return regulation.sweep_flow(self.net(), flows, self.load, p_in if p_in is not None else self.p_nominal)

    def command_circuit(self):
        return self.net(cfg=regulation.command_circuit(self.cfg))

    def command_range(self, lo: float, hi: float, steps: int = 41) -> tuple[float, float]:
        """(p_lo, p_hi): command pressures just beyond the two saturations (a part at a stop at each end)."""
        net = self.command_circuit()
        ps = np.linspace(lo, hi, steps)
        free = []
        guess = None
        for p in ps:
            net.set_signal(self.command, float(p))
            st = steady.solve(net, guess=guess)
            guess = st.y
            free.append(st.status == "open")
        idx = np.flatnonzero(free)
        if idx.size == 0:
            raise CaseFailedError(f"hysteresis: the valve does not regulate between {lo / 1e5:g} and {hi / 1e5:g} bar "
                                  "of command pressure")
        i0, i1 = max(idx[0] - 1, 0), min(idx[-1] + 1, steps - 1)
        if i0 == idx[0] or i1 == idx[-1]:
            raise CaseFailedError(f"hysteresis: no saturation at one end of {lo / 1e5:g}-{hi / 1e5:g} bar of command "
                                  "pressure: widen the range")
        return float(ps[i0]), float(ps[i1])

    def hysteresis(self, rate: float, p_lo: float, p_hi: float):
        net = self.command_circuit()
        p0 = self.nominal.out[f"p_{self.command}"]
        return regulation.hysteresis(net, self.command, self.output, self.part, p_lo, p_hi, rate, p_start=p0)

    def tracking_band(self, f: float, pressures) -> float:
        net = self.with_friction(f)
        rows = {}
        for b in ("up", "down"):
            branch = [b if n == self.part else "none" for n in net.part_names]
            rows[b] = regulation.sweep_inlet(net, pressures, branch=branch)
        return regulation.tracking(rows["up"], rows["down"], self.output)["band"]

    # ---- oscillation ----------------------------------------------------------------------------
    def kick(self) -> float:
        """The disturbance of the transients: the friction part displaced by a quarter of its free travel."""
        net = self.net()
        i = net.part_index(self.part)
        law = net.parts[i].law
        x0 = self.nominal.y[2 * i]
        return 0.25 * min(x0 - law.stroke_min, law.stroke_max - x0)

    def oscillates(self, f: float, t_run: float, extra: dict | None = None) -> tuple[bool, float]:
        return cycles.oscillates(self.with_friction(f, extra), self.part, self.nominal.y, self.kick(), t_run)

    def tradeoff(self, frictions, pressures, t_run: float) -> list[TradeoffRow]:
        rows = []
        for f in frictions:
            osc, amp = self.oscillates(f, t_run)
            rows.append(TradeoffRow(f, self.tracking_band(f, pressures), osc, amp))
        return rows

    def stability_map(self, frictions, dampings, t_run: float) -> np.ndarray:
        """oscillates[i, j] at frictions[i], dampings[j] (the friction part's viscous damping)."""
        out = np.zeros((len(frictions), len(dampings)), dtype=bool)
        for j, c in enumerate(dampings):
            extra = {f"{self.part}.damping.viscous": c}
            for i, f in enumerate(frictions):
                out[i, j] = self.oscillates(f, t_run, extra)[0]
        return out

    def linear(self):
        """(eigenvalue of largest real part, its frequency [rad/s]) of the frictionless linearisation."""
        net = self.with_friction(0.0)
        ev = steady.eigen(net, self.nominal.y, at=self.nominal.at)
        e = ev[np.argmax(ev.real)]
        return e, abs(e.imag)

    def threshold(self, method: str, f_lo: float, f_hi: float, t_run: float, rel_tol: float = 0.02,
                  amplitudes=None):
        """F* by "orbits" (Poincare shooting), "transients" (bisection) or "harmonic" (describing function)."""
        def factory(over):
            return self.net(over)

        if method == "orbits":
            return cycles.threshold_orbits(factory, self.part, self.nominal.y, f_lo, f_hi, self.kick(), t_run, rel_tol)
        if method == "transients":
            return cycles.threshold_transients(factory, self.part, self.nominal.y, f_lo, f_hi, self.kick(), t_run,
                                               rel_tol)
        if method == "harmonic":
            e, w = self.linear()
            if e.real <= 0:
                raise CaseFailedError(f"harmonic balance: the frictionless linearisation is stable (largest real part "
                                      f"{e.real:.3g} 1/s): no dry-friction threshold")
            if amplitudes is None:
                amplitudes = self.kick() * np.array([0.05, 0.1, 0.2, 0.3, 0.45, 0.6, 0.8, 1.0])
            return harmonic.threshold(self.with_friction(0.0), self.nominal.y, self.part, amplitudes, w, settle=10)
        raise ConfigError(f"threshold method {method!r}: one of orbits, transients, harmonic")

    # ---- the input transient ---------------------------------------------------------------------
    def input_transient(self, t_end: float, profile=FIG6_PROFILE, dt_out: float | None = None, rtol: float = 1e-4):
        """Seed b's Figs. 6-8: the input pressure along ``profile`` (fractions of t_end, of the nominal pressure).
        rtol 1e-4: within 6e-5 of p_max of a 1e-8 reference on the thrust regulator (bench/bench_network.py (d))."""
        net = self.net()
        p_n = self.p_nominal
        ts = [a * t_end for a, _ in profile]
        ps = [b * p_n for _, b in profile]
        net.set_signal(self.inlet, ps[0])
        st = steady.solve(net)
        if st.status == "not_converged":
            raise CaseFailedError(f"input transient: no steady state at {ps[0] / 1e5:g} bar ({st.reason})")
        net.set_signal(self.inlet, PiecewiseLinear(ts, ps))
        tr = hybrid.simulate(net, t_end, st.y, dt_out=dt_out or t_end / 1000.0, max_events=500000, rtol=rtol)
        cols = {"t_s": tr.t, "p_in_bar": tr.out[f"p_{self.inlet}"] / 1e5, "p_out_bar": tr.out[f"p_{self.output}"] / 1e5}
        if self.load:
            cols["q_out_lpm"] = tr.out[f"q_{self.load}"] * 6e4
        if self.leakage:
            cols["q_leak_lpm"] = tr.out[f"q_{self.leakage}"] * 6e4
        cols[f"x_{self.part}_mm"] = tr.out[f"x_{self.part}"] * 1e3
        return tr, cols


def describe_threshold(th) -> str:
    if isinstance(th, harmonic.HarmonicResult):
        return f"harmonic balance: F* = {th.threshold:.4g} N at Y = {th.amplitude_at_threshold * 1e3:.4g} mm"
    return f"{th.method}: F* = {th.friction:.4g} N (between {th.bracket[0]:.4g} and {th.bracket[1]:.4g} N)"


def agreement(a: float, b: float) -> float:
    return abs(a - b) / max(abs(b), 1e-300) if math.isfinite(a) and math.isfinite(b) else math.inf
