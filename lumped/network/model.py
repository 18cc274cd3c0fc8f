"""A valve network assembled from its parts: state layout, right-hand side, outputs.

State vector y (SI): for each moving part, in file order, its stroke x [m] and velocity v [m/s];
then the gauge pressure p [Pa] of each capacity node (volume > 0, pipe inner nodes included); then
the flow q [m3/s] of each inertial link (pipe segment).  Pressure parts are boundaries (a signal of
time), nodes of volume 0 are algebraic junctions (their mass balance is solved at each evaluation).

    moving part i:  m x'' = h_i - F_fric,i ,  h_i = sum_n A_in p_n + A_eff (p_front - p_back) + F_links
                                                   + F_const - (F0 + k x) - c v        (balance.Poppet laws)
    capacity node:  C(p) p' = sum q_in - sum q_out - sum_i A_in v_i,  C = V / B_eff(p) + wall compliance
    pipe segment:   (rho l / A) q' = p_a - p_b - dp_friction(q)

Friction and stops are the hybrid integrator's (``valvelut.lumped.network.hybrid``): ``rhs(modes)``
gives the right-hand side with each part sliding (sign s: friction -F_d s) or at rest (x' = v' = 0).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from valvelut.errors import CaseFailedError, ConfigError

from ..balance import Poppet
from ..hydraulics import node_capacity
from ..inputs import Constant
from .fast import Compiled
from .links import LaminarGap, LutOrifice, Orifice, flow_rate_of_change, pipe_segments


@dataclass
class Part:
    """A moving part: its laws (``balance.Poppet``), the areas pressures act on, the links that push it."""

    name: str
    law: Poppet
    areas: list = field(default_factory=list)  # (node index, area [m2]) incl. a diaphragm's +-A_eff
    f_const: float = 0.0
    a_eff: float = 0.0  # the diaphragm's effective area [m2] (0: none)
    displaced: list = field(default_factory=list)  # (node index, area): volume only (a table's seat area)

    @property
    def frictionless(self) -> bool:
        return self.law.static_friction == 0.0 and self.law.dynamic_friction == 0.0


def diaphragm_area(d_outer: float, d_centre: float) -> float:
    """Effective area of a clamped diaphragm with a rigid centre: pi (D^2 + D d + d^2) / 12 [m2]
    (the force on the centre per unit pressure difference; d = D gives the piston area pi D^2/4)."""
    return math.pi * (d_outer * d_outer + d_outer * d_centre + d_centre * d_centre) / 12.0


class Network:
    """The assembled network (see module doc).  ``models``: the force model of each ``lut_orifice``
    link by name (``valvelut.lumped.forces``), adapted to the valve's fluid by the caller.

    ``evaluate`` / ``rhs`` / ``active`` / ``outputs`` run the compiled fast path
    (``valvelut.lumped.network.fast``; ``evaluate``, ``rhs`` and ``outputs`` see a part's or link's constants
    changed since, ``active`` after the next of those or ``recompile``);
    ``fast = False`` (on the instance) gives the straightforward reference path (``evaluate_reference``,
    ``rhs_reference``) they equal to round-off."""

    fast = True

    def __init__(self, cfg: dict, models: dict | None = None):
        self.cfg = cfg
        fl = cfg["fluid"]
        self.rho, self.nu = fl["density"], fl["viscosity"]
        specs = cfg["parts"]
        models = models or {}
        self.part_names = [n for n, p in specs.items() if p["kind"] == "moving"]
        self.parts = [self._part(n, specs[n]) for n in self.part_names]
        pidx = {n: i for i, n in enumerate(self.part_names)}
        # nodes: boundaries (pressure parts), capacities, junctions; pipes add inner capacity nodes
        self.node_names: list[str] = []
        self.node_kind: list[str] = []  # "boundary" | "cap" | "junction"
        self.node_vol: list[float] = []
        self.node_bulk: list[float] = []
        self.node_wall: list[float] = []
        self.signals: dict[str, object] = {}
        for n, p in specs.items():
            if p["kind"] == "pressure":
                self._add_node(n, "boundary")
                self.signals[n] = Constant(p["pressure"])
            elif p["kind"] == "node":
                self._add_node(n, "cap" if p["volume"] > 0 else "junction", p["volume"], p["bulk_modulus"],
                               p["wall_compliance"])
        nidx = {n: i for i, n in enumerate(self.node_names)}
        self.sources = []  # (name, node index)
        for n, p in specs.items():
            if p["kind"] == "flow_source":
                self.sources.append((n, nidx[p["into"]]))
                self.signals[n] = Constant(p["flow"])
        self.links = []
        for n, p in specs.items():
            kind = p["kind"]
            if kind not in ("orifice", "lut_orifice", "pipe", "laminar_gap"):
                continue
            a, b = nidx[p["from"]], nidx[p["to"]]
            part = pidx.get(p.get("part", ""))
            if kind == "orifice":
                smax = self.parts[part].law.stroke_max if part is not None else 0.0
                self.links.append(Orifice(n, a, b, p, self.rho, part, smax))
            elif kind == "lut_orifice":
                if n not in models:
                    raise ConfigError(f"{n}: no table for this lut_orifice (give {n}.lut or --lut)")
                lk = LutOrifice(n, a, b, p, models[n], part, self.rho)
                self.links.append(lk)
                # opening lifts the part off the upstream node: its volume grows by A_seat v (volume only: the
                # table's force already holds the pressure on the seat)
                self.parts[part].displaced.append((a, lk.seat_area))
            elif kind == "laminar_gap":
                self.links.append(LaminarGap(n, a, b, p, self.rho * self.nu))
            else:
                self.links += pipe_segments(n, p, a, b, self._inner_node, self.rho, self.nu)
                half = math.pi * p["diameter"] ** 2 / 8.0 * p["length"] / p["segments"]
                for end in (a, b):  # half a segment of the pipe's own volume A L is held by each end node
                    if self.node_kind[end] == "cap":
                        self.node_vol[end] += half
                        self.node_wall[end] += half * p["wall_compliance"]
        for i, (n, p) in enumerate((n, specs[n]) for n in self.part_names):
            prt = self.parts[i]
            for node, area in p["pressures"].items():
                prt.areas.append((nidx[node], area))
            if p["diaphragm_diameter"] > 0:
                prt.a_eff = diaphragm_area(p["diaphragm_diameter"], p["diaphragm_centre_diameter"])
                if p["diaphragm_front"]:
                    prt.areas.append((nidx[p["diaphragm_front"]], prt.a_eff))
                if p["diaphragm_back"]:
                    prt.areas.append((nidx[p["diaphragm_back"]], -prt.a_eff))
        self._layout()

    # ---- assembly -------------------------------------------------------------------------------
    def _part(self, name: str, p: dict) -> Part:
        law = Poppet(preload=p["spring"]["preload"], stiffness=p["spring"]["stiffness"] + p["diaphragm_stiffness"],
                     mass=p["mass"], damping=p["damping"]["viscous"], static_friction=p["friction"]["static"],
                     dynamic_friction=p["friction"]["dynamic"], stroke_min=p["stroke_min"], stroke_max=p["stroke_max"],
                     restitution=p["restitution"], stroke_offset=0.0)
        return Part(name, law, [], p["force"]["constant"])

    def _add_node(self, name, kind, vol=0.0, bulk=0.0, wall=0.0):
        self.node_names.append(name)
        self.node_kind.append(kind)
        self.node_vol.append(vol)
        self.node_bulk.append(bulk if bulk > 0 else self.cfg["fluid"]["bulk_modulus"])
        self.node_wall.append(wall)
        return len(self.node_names) - 1

    def _inner_node(self, name, vol, wall):
        return self._add_node(name, "cap", vol, 0.0, wall)

    def _layout(self):
        n = len(self.parts)
        self.n_parts = n
        self.cap_nodes = [i for i, k in enumerate(self.node_kind) if k == "cap"]
        self.junctions = [i for i, k in enumerate(self.node_kind) if k == "junction"]
        self.boundaries = [i for i, k in enumerate(self.node_kind) if k == "boundary"]
        self.inertial = [j for j, lk in enumerate(self.links) if lk.inertial]
        self.algebraic = [j for j, lk in enumerate(self.links) if not lk.inertial]
        self.ip0 = 2 * n
        self.iq0 = self.ip0 + len(self.cap_nodes)
        self.size = self.iq0 + len(self.inertial)
        fl = self.cfg["fluid"]
        self.air = (fl["air_fraction"], fl["atmospheric_pressure"])
        self._pj = np.zeros(len(self.junctions))  # last junction pressures (Newton start)
        self.nfev = 0
        self._compiled = None
        for i, lk in enumerate(self.links):
            for end in (lk.a, lk.b):
                if self.node_kind[end] == "junction" and lk.inertial:
                    raise ConfigError(f"{lk.name}: a pipe cannot end at a junction of volume 0 "
                                      f"({self.node_names[end]}): give that node a volume")

    def index(self, node: str) -> int:
        try:
            return self.node_names.index(node)
        except ValueError:
            raise ConfigError(f"no node {node!r} in this network (nodes: {', '.join(self.node_names)})") from None

    def part_index(self, part: str) -> int:
        try:
            return self.part_names.index(part)
        except ValueError:
            raise ConfigError(f"no moving part {part!r} in this network (parts: {', '.join(self.part_names)})") from None

    def set_signal(self, name: str, signal) -> None:
        """Drive the pressure part or flow source ``name`` by ``signal(t)`` (a number: constant)."""
        if name not in self.signals:
            raise ConfigError(f"{name!r} is not a pressure part or flow source of this network "
                              f"(those: {', '.join(self.signals)})")
        self.signals[name] = Constant(float(signal)) if isinstance(signal, (int, float)) else signal
        self._compiled = None  # the fast path writes constant signals as literals: rebuilt at the next use

    def recompile(self) -> Compiled:
        """Rebuild the fast path's copy of the constants (``valvelut.lumped.network.fast``); an unchanged
        copy keeps the code generated for it."""
        new = Compiled(self)
        if self._compiled is None or self._compiled.spec != new.spec:
            self._compiled = new
        return self._compiled

    def __getstate__(self):  # the generated code is not pickled: it is rebuilt at the first evaluation
        state = self.__dict__.copy()
        state["_compiled"] = None
        return state

    def compiled(self) -> Compiled:
        return self._compiled if self._compiled is not None else self.recompile()

    def breakpoints(self) -> list[float]:
        return sorted({b for s in self.signals.values() for b in getattr(s, "breakpoints", [])})

    # ---- evaluation -----------------------------------------------------------------------------
    def capacity(self, k: int, p: float) -> float:
        """C = V / B_eff(p) + wall compliance [m3/Pa] of node k."""
        return node_capacity(self.node_vol[k], self.node_bulk[k], self.air[0], self.air[1], p) + self.node_wall[k]

    def pressures(self, t: float, y) -> np.ndarray:
        """Every node's pressure at (t, y): boundaries from their signals, capacities from y, junctions solved."""
        P = np.empty(len(self.node_names))
        for k in self.boundaries:
            P[k] = self.signals[self.node_names[k]](t)
        for j, k in enumerate(self.cap_nodes):
            P[k] = y[self.ip0 + j]
        if self.junctions:
            self._solve_junctions(t, y, P)
        return P

    def flows(self, y, P) -> np.ndarray:
        """Every link's flow [m3/s] (a -> b positive) at pressures P."""
        Q = np.empty(len(self.links))
        for j, lk in enumerate(self.links):
            if lk.inertial:
                Q[j] = y[self.iq0 + self.inertial.index(j)]
            else:
                x = y[2 * lk.part] if lk.part is not None else 0.0
                Q[j] = lk.flow(P[lk.a] - P[lk.b], x)
        return Q

    def net_inflow(self, t, y, P, Q) -> np.ndarray:
        """Volume inflow of each node [m3/s]: sources, links and the parts' displaced volume (in this order: the
        relief valve's sum Q_in - Q_seat - Q_leak - A_seat v, to the last bit)."""
        r = np.zeros(len(self.node_names))
        for name, k in self.sources:
            r[k] += self.signals[name](t)
        for j, lk in enumerate(self.links):
            r[lk.a] -= Q[j]
            r[lk.b] += Q[j]
        for i, prt in enumerate(self.parts):
            v = y[2 * i + 1]
            if v != 0.0:
                for k, area in prt.areas:
                    r[k] -= area * v
                for k, area in prt.displaced:
                    r[k] -= area * v
        return r

    def _solve_junctions(self, t, y, P):
        js = self.junctions
        pj = self._pj.copy()

        def resid(pv):
            P[js] = pv
            return self.net_inflow(t, y, P, self.flows(y, P))[js]

        r = resid(pj)
        scale = 1e-12 + float(np.max(np.abs(self.flows(y, P)))) if self.links else 1.0
        for _ in range(100):
            if np.max(np.abs(r)) <= 1e-13 * scale:
                break
            jac = np.empty((len(js), len(js)))
            for c in range(len(js)):
                h = 1e-6 * max(abs(pj[c]), 1e3)
                pp = pj.copy()
                pp[c] += h
                jac[:, c] = (resid(pp) - r) / h
            try:
                step = np.linalg.solve(jac, -r)
            except np.linalg.LinAlgError:
                raise CaseFailedError(f"network: the junction mass balance is singular at t = {t:.6g} s "
                                      "(a junction with no flowing link)") from None
            lam = 1.0
            for _ in range(30):
                r_new = resid(pj + lam * step)
                if np.max(np.abs(r_new)) < np.max(np.abs(r)) or lam < 1e-6:
                    break
                lam *= 0.5
            pj = pj + lam * step
            r = r_new
        P[js] = pj
        self._pj = pj

    def forces(self, t, y, P, Q, dpdt=None) -> np.ndarray:
        """Active force h_i [N] of every part: all but friction and stop reactions (+ opens)."""
        h = np.empty(self.n_parts)
        for i, prt in enumerate(self.parts):
            f = prt.f_const
            for k, area in prt.areas:
                f += area * P[k]
            h[i] = f
        for j, lk in enumerate(self.links):
            if lk.force_on_part and lk.part is not None:
                i = lk.part
                x = y[2 * i]
                dp = P[lk.a] - P[lk.b]
                h[i] += lk.force(dp, x, Q[j])
                if getattr(lk, "tff", False) and lk.rho_l > 0.0:
                    h[i] -= lk.rho_l * flow_rate_of_change(lk, x, dp, y[2 * i + 1], dpdt)
        for i, prt in enumerate(self.parts):
            law = prt.law
            h[i] = law.active(h[i], y[2 * i], y[2 * i + 1])
        return h

    def evaluate(self, t, y):
        """(P, Q, dp/dt of every node, h) at (t, y) (numpy arrays)."""
        if not self.fast:
            return self.evaluate_reference(t, y)
        return tuple(np.array(v) for v in self.recompile().evaluate(t, np.asarray(y, dtype=float).tolist()))

    def evaluate_reference(self, t, y):
        """``evaluate`` the straightforward way: pressures -> flows -> net_inflow -> forces."""
        P = self.pressures(t, y)
        Q = self.flows(y, P)
        r = self.net_inflow(t, y, P, Q)
        dpdt = np.zeros(len(self.node_names))
        for k in self.cap_nodes:
            dpdt[k] = r[k] / self.capacity(k, P[k])
        h = self.forces(t, y, P, Q, dpdt)
        return P, Q, dpdt, h

    def rhs(self, signs):
        """f(t, y) with part i sliding in direction signs[i] (+1/-1; friction -F_d s) or at rest (0)."""
        if not self.fast:
            return self.rhs_reference(signs)
        return self.recompile().rhs(signs)

    def segment_rhs(self, signs):
        """``rhs`` on the constants as compiled now (no new copy of them): what the hybrid integrator
        takes for each segment (``hybrid.simulate`` recompiles once at its start)."""
        return self.compiled().rhs(signs) if self.fast else self.rhs_reference(signs)

    def rhs_reference(self, signs):
        """``rhs`` over ``evaluate_reference``."""
        signs = list(signs)
        parts = self.parts

        def fun(t, y):
            self.nfev += 1
            y = np.array(y, dtype=float)
            for i, s in enumerate(signs):
                if s == 0:
                    y[2 * i + 1] = 0.0
            P, Q, dpdt, h = self.evaluate_reference(t, y)
            out = np.empty(self.size)
            for i, s in enumerate(signs):
                if s == 0:
                    out[2 * i] = out[2 * i + 1] = 0.0
                else:
                    law = parts[i].law
                    out[2 * i] = y[2 * i + 1]
                    out[2 * i + 1] = (h[i] - s * law.dynamic_friction) / law.mass
            for j, k in enumerate(self.cap_nodes):
                out[self.ip0 + j] = dpdt[k]
            for j, li in enumerate(self.inertial):
                lk = self.links[li]
                out[self.iq0 + j] = (P[lk.a] - P[lk.b] - lk.friction_dp(y[self.iq0 + j])) / lk.inertance
            return out

        return fun

    def active(self, t, y, i: int) -> float:
        """Active force h_i [N] of part i at (t, y) (the hybrid integrator's events: the constants as of the
        last ``rhs`` / ``evaluate`` / ``outputs`` / ``recompile``; ``hybrid.simulate`` recompiles at its start)."""
        if not self.fast:
            return float(self.evaluate_reference(t, np.asarray(y, dtype=float))[3][i])
        return float(self.compiled().evaluate(t, np.asarray(y, dtype=float).tolist())[3][i])

    def outputs(self, t, y) -> dict:
        """Named outputs at one state: p_<node>, q_<link>, x_/v_/h_<part> (SI)."""
        if self.fast:
            return self.recompile().outputs(t, y)
        P, Q, _, h = self.evaluate(t, y)
        out = {f"p_{n}": P[k] for k, n in enumerate(self.node_names) if "." not in n}
        out.update({f"q_{lk.name}": Q[j] for j, lk in enumerate(self.links)})
        for name, _ in self.sources:
            out[f"q_{name}"] = self.signals[name](t)
        for i, n in enumerate(self.part_names):
            out[f"x_{n}"], out[f"v_{n}"], out[f"h_{n}"] = y[2 * i], y[2 * i + 1], h[i]
        return out

    def boundary_flow(self, t, y, node: str) -> float:
        """Net flow [m3/s] out of the network into boundary ``node`` (a tank) or, negative, from a supply."""
        k = self.index(node)
        P = self.pressures(t, y)
        Q = self.flows(y, P)
        return float(self.net_inflow(t, y, P, Q)[k])

    def state_names(self) -> list[str]:
        names = []
        for n in self.part_names:
            names += [f"x_{n}", f"v_{n}"]
        names += [f"p_{self.node_names[k]}" for k in self.cap_nodes]
        names += [f"q_{self.links[j].name}" for j in self.inertial]
        return names
