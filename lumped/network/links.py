"""The links of a valve network: the laws of the flow through a part of the valve.

Every link carries a volume flow q [m3/s] from its ``from`` node to its ``to`` node (negative:
reverse flow) and is smooth through dp = 0: the orifice laws use the regularised square root
``valvelut.lumped.forces.sqrt_reg`` (dp / (dp^2 + dp_t^2)^(1/4), dp_t = 10 Pa), so that dQ/d(dp)
is finite at dp = 0.  Algebraic links give q(dp, x); a pipe is an inertial link whose flow is a
state: (rho l / A) dq/dt = dp - dp_friction(q).

    Orifice        q = Cd A(x) sqrt(2/rho) sqrt_reg(dp) + K dp;  A(x) = area + pi d x_open
                   (x_open = clip(x - overlap, 0, stroke) or stroke_max - x), optional momentum flow force
                   rho q^2 cos(theta) / (Cd A) closing the part (seed a eq. (4)/(5) momentum form)
    LutOrifice     the CFD table of the part's geometry: q = model.flow(x, dp) + leak, force model.force(x, dp)
                   (+ opens, relative to the downstream pressure); reverse flow: ``mirror`` (odd in dp) or
                   ``block`` (a check valve); optional transient flow force -rho L dq/dt
    LaminarGap     q = pi d h^3 dp / (12 mu l)        (mu = rho nu; an annular clearance)
    PipeSegment    rho l/A dq/dt = dp - (lambda l/d + zeta) rho q|q| / (2 A^2), lambda = 64/Re (laminar) or
                   Blasius 0.316 Re^-0.25 / Haaland (turbulent), joined smoothly (the larger of the two)
"""
from __future__ import annotations

import math

from ..forces import DP_REG


def sqrt_reg1(dp: float) -> float:
    """Scalar signed regularised square root (the same law as forces.sqrt_reg)."""
    return dp / math.sqrt(math.sqrt(dp * dp + DP_REG * DP_REG))


class Link:
    """Base: a flow from node ``a`` to node ``b`` (indices into the network's pressure vector)."""

    inertial = False
    part = None  # index of the moving part whose stroke the link depends on (None: none)
    force_on_part = False

    def __init__(self, name: str, a: int, b: int):
        self.name, self.a, self.b = name, a, b

    def flow(self, dp: float, x: float) -> float:  # pragma: no cover - abstract
        raise NotImplementedError

    def force(self, dp: float, x: float, q: float) -> float:
        """Fluid force of this link on its part [N] (+ opens)."""
        return 0.0


class Orifice(Link):
    def __init__(self, name, a, b, spec: dict, rho: float, part: int | None, stroke_max: float = 0.0):
        super().__init__(name, a, b)
        self.cd = spec["discharge_coefficient"]
        self.area0 = spec["area"]
        self.d = spec["diameter"]
        self.overlap = spec["overlap"]
        self.down = spec["opens"] == "down"
        self.stroke_max = stroke_max
        self.kbyp = spec["leak_coefficient"]
        self.k = self.cd * math.sqrt(2.0 / rho)
        self.rho = rho
        self.part = part
        self.cos = math.cos(math.radians(spec["jet_angle_deg"]))
        self.force_on_part = bool(spec["flow_force"]) and part is not None

    @property
    def kc(self) -> float:
        """A fixed orifice's constant Cd A sqrt(2/rho), rounded as the relief valve's seat leak
        (``hydraulics.leak_constant``), from the current constants (a flow sweep scales ``area0``)."""
        return self.cd * self.area0 * math.sqrt(2.0 / self.rho)

    def area(self, x: float) -> float:
        if self.part is None:
            return self.area0
        xo = (self.stroke_max - x) if self.down else (x - self.overlap)
        return self.area0 + math.pi * self.d * min(max(xo, 0.0), self.stroke_max)

    def flow(self, dp, x):
        if self.part is None:  # (Cd A sqrt(2/rho) dp) / root: the relief valve's seat-leak rounding (Hydraulics.leak)
            return self.kc * dp / math.sqrt(math.sqrt(dp * dp + DP_REG * DP_REG)) + self.kbyp * dp
        return self.k * self.area(x) * sqrt_reg1(dp) + self.kbyp * dp

    def force(self, dp, x, q):
        if not self.force_on_part:
            return 0.0
        a = self.area(x)
        if a <= 0.0:
            return 0.0
        qo = q - self.kbyp * dp
        return -self.rho * qo * qo * self.cos / (self.cd * a)  # the jet's momentum closes the part


class LutOrifice(Link):
    """The CFD table of a moving part's flow path (``valvelut.lumped.forces`` model)."""

    force_on_part = True

    def __init__(self, name, a, b, spec: dict, model, part: int, rho: float):
        super().__init__(name, a, b)
        self.model = model
        self.qf1 = model.qf1
        self.part = part
        self.block = spec["reverse"] == "block"
        self.cleak = 0.61 * spec["leakage_area"] * math.sqrt(2.0 / rho)
        self.seat_area = model.seat_area
        self.tff = bool(spec["transient_flow_force"])
        self.rho_l = rho * spec["damping_length"]

    def qf(self, dp: float, x: float) -> tuple[float, float]:
        """(seat flow, force) at drop dp and stroke x (reverse-flow rule applied)."""
        if x < 0.0:
            x = 0.0
        if dp >= 0.0:
            return self.qf1(x, dp, "quiet")
        if self.block:
            return 0.0, 0.0
        q, f = self.qf1(x, -dp, "quiet")
        return -q, -f

    def flow(self, dp, x):
        return self.qf(dp, x)[0] + self.cleak * sqrt_reg1(dp)

    def force(self, dp, x, q):
        return self.qf(dp, x)[1]


class LaminarGap(Link):
    def __init__(self, name, a, b, spec: dict, mu: float):
        super().__init__(name, a, b)
        self.g = math.pi * spec["diameter"] * spec["clearance"] ** 3 / (12.0 * mu * spec["length"])

    def flow(self, dp, x):
        return self.g * dp


class PipeSegment(Link):
    """One lumped segment of a pipe: inertia rho l / A and wall friction; its flow is a state."""

    inertial = True

    def __init__(self, name, a, b, length: float, d: float, zeta: float, roughness: float, rho: float, nu: float):
        super().__init__(name, a, b)
        self.area = math.pi * d * d / 4.0
        self.inertance = rho * length / self.area  # Pa s2/m3
        self.d, self.l_d, self.zeta, self.rough = d, length / d, zeta, roughness
        self.rho, self.nu = rho, nu
        self.k_dyn = rho / (2.0 * self.area * self.area)  # dp = k_dyn * (lambda l/d + zeta) q|q|
        self.r_lam = 128.0 * rho * nu * length / (math.pi * d ** 4)  # Hagen-Poiseuille dp / q

    def friction_dp(self, q: float) -> float:
        """Pressure loss [Pa] of the segment at flow q (odd in q)."""
        re = abs(q) * self.d / (self.area * self.nu)
        if re < 1e-9:
            return self.r_lam * q
        lam_l = 64.0 / re
        if self.rough > 0.0:
            lam_t = (-1.8 * math.log10((self.rough / self.d / 3.7) ** 1.11 + 6.9 / re)) ** -2
        else:
            lam_t = 0.3164 * re ** -0.25
        lam = max(lam_l, lam_t)  # laminar below Re ~ 1190 (where they cross), turbulent above
        return self.k_dyn * (lam * self.l_d + self.zeta) * q * abs(q)

    def flow(self, dp, x):  # the steady flow of the segment at drop dp (steady solver)
        if dp == 0.0:
            return 0.0
        from scipy.optimize import brentq  # scipy.optimize is heavy: imported where a steady pipe is solved

        hi = max(abs(dp) / self.r_lam, 1e-12)
        s = 1.0 if dp > 0 else -1.0
        return s * brentq(lambda q: self.friction_dp(q) - abs(dp), 0.0, hi, xtol=1e-16, rtol=1e-14)


def pipe_segments(name: str, spec: dict, a: int, b: int, new_node, rho: float, nu: float) -> list[PipeSegment]:
    """The pipe ``name`` split into N segments; ``new_node(label, volume, extra_compliance)`` adds an inner
    capacity node between two segments and returns its index (half a segment's volume at each end belongs to
    the end nodes: ``model.Network`` adds it to each capacity end node's volume, so that the network holds all
    of A L whatever N; without it a closed end of small volume put c/4L too high by about 1/(2N))."""
    n = int(spec["segments"])
    d, length = spec["diameter"], spec["length"]
    seg = length / n
    vol = math.pi * d * d / 4.0 * seg
    idx = [a] + [new_node(f"{name}.{i}", vol, vol * spec["wall_compliance"]) for i in range(1, n)] + [b]
    zeta = spec["local_loss"] / n
    return [PipeSegment(f"{name}[{i}]" if n > 1 else name, idx[i], idx[i + 1], seg, d, zeta, spec["roughness"], rho, nu)
            for i in range(n)]


def wave_speed(bulk: float, rho: float, wall_compliance: float = 0.0) -> float:
    """Pressure-wave speed c = sqrt(B_eff / rho), 1/B_eff = 1/B + wall compliance per volume [m/s]."""
    return math.sqrt(1.0 / (rho * (1.0 / bulk + wall_compliance)))




def flow_rate_of_change(lk, x: float, dp: float, v: float, dpdt) -> float:
    """dq/dt of a link's flow along the motion of its part (x' = v) and the nodes' pressure rates ``dpdt``
    (None: the motion only), by central differences: the transient flow force -rho L dq/dt."""
    hx = 1e-7 * max(abs(x), 1e-4)
    dq = (lk.flow(dp, x + hx) - lk.flow(dp, max(x - hx, 0.0))) / (x + hx - max(x - hx, 0.0)) * v
    if dpdt is not None:
        hp = 1e-6 * max(abs(dp), 1e4)
        dq += (lk.flow(dp + hp, x) - lk.flow(dp - hp, x)) / (2 * hp) * (dpdt[lk.a] - dpdt[lk.b])
    return dq
