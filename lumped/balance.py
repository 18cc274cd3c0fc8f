"""Force balance of the poppet: the one home of the spring law, the mass law and the branch friction.

Public API (stable)::

    Poppet.from_config(cfg) -> Poppet     mechanical constants of the resolved config (SI)
    poppet.spring(x)        -> F0 + k x [N]             spring force (preload + stiffness), + closes
    poppet.active(f, x, v)  -> f - F0 - k x - c v [N]   active force h: all but friction and stops
    poppet.acceleration(f, x, v, friction) -> (h - friction) / m [m/s2]   mass law
    poppet.sensor(x), poppet.true_stroke(x_sensor)   reported stroke gain x + sensor.stroke_offset
    branch_friction(cfg, direction, kind="breakaway") -> +-friction.static [N] (+ pushes closed: the
                                         up branch; kind="sliding": +-friction.dynamic)
    SteadyPoint                          a steady operating point (``valvelut.lumped.steady``,
                                         ``valvelut.lumped.pseudo``)

Units: x [m] true stroke (poppet.stroke_min .. poppet.stroke_max are the stops), v [m/s],
f the fluid force of the force model (``valvelut.lumped.forces``, + opens) [N].  The poppet:

    m x'' = f - (F0 + k x) - c v - F_fric

with F0 = spring.preload, k = spring.stiffness, m = poppet.mass, c = damping.viscous and the
friction F_fric from ``valvelut.lumped.friction`` (transients) or the constant branch friction
(steady branches, pseudo-dynamic scheme).  The steady branches are the *breakaway* curves: the
pressure at which a poppet at rest at stroke x starts to move, so the branch friction is the static
friction friction.static (+F_s on the up branch, -F_s on the down branch).  A slow flow sweep of the
transient sticks and slips between these curves (the sawtooth's peaks touch them); with
friction.static = friction.dynamic the two definitions coincide.  Every value comes from the resolved config
(``valvelut.config`` fills every default).  The formulas are written once here; the two forms
f - (F0 + k x) (steady balance) and f - F0 - k x - c v (dynamic active force) are kept as they
were so that the results do not change in the last bit.
"""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Poppet:
    """Mechanical constants of the poppet (SI) and its force laws (see module doc)."""

    preload: float  # N, spring.preload
    stiffness: float  # N/m, spring.stiffness
    mass: float  # kg, poppet.mass
    damping: float  # N s/m, damping.viscous
    static_friction: float  # N, friction.static
    dynamic_friction: float  # N, friction.dynamic
    stroke_min: float  # m, poppet.stroke_min (the seat)
    stroke_max: float  # m, poppet.stroke_max (the upper stop)
    restitution: float  # -, poppet.restitution
    stroke_offset: float  # m, sensor.stroke_offset (reported stroke = gain x + offset)
    stroke_gain: float = 1.0  # -, sensor.stroke_gain

    @classmethod
    def from_config(cls, cfg: dict) -> "Poppet":
        sp, pop, fr = cfg["spring"], cfg["poppet"], cfg["friction"]
        return cls(preload=sp["preload"], stiffness=sp["stiffness"], mass=pop["mass"],
                   damping=cfg["damping"]["viscous"], static_friction=fr["static"], dynamic_friction=fr["dynamic"],
                   stroke_min=pop["stroke_min"], stroke_max=pop["stroke_max"], restitution=pop["restitution"],
                   stroke_offset=cfg["sensor"]["stroke_offset"], stroke_gain=cfg["sensor"]["stroke_gain"])

    def spring(self, x):
        """Spring force F0 + k x [N] at stroke x [m] (+ closes; scalar or array)."""
        return self.preload + self.stiffness * x

    def active(self, f: float, x: float, v: float) -> float:
        """Active force h = f - F0 - k x - c v [N]: everything but friction and stop reactions."""
        return f - self.preload - self.stiffness * x - self.damping * v

    def acceleration(self, f: float, x: float, v: float, friction: float) -> float:
        """Mass law: (f - F0 - k x - c v - friction) / m [m/s2] (friction + pushes closed)."""
        return (f - self.preload - self.stiffness * x - self.damping * v - friction) / self.mass

    def sensor(self, x):
        """Reported stroke sensor.stroke_gain x + sensor.stroke_offset [m]."""
        if self.stroke_gain == 1.0:
            return x + self.stroke_offset
        return self.stroke_gain * x + self.stroke_offset

    def true_stroke(self, x_sensor):
        """True stroke (x_sensor - sensor.stroke_offset) / sensor.stroke_gain [m] of a reported stroke."""
        if self.stroke_gain == 1.0:
            return x_sensor - self.stroke_offset
        return (x_sensor - self.stroke_offset) / self.stroke_gain


BRANCH_FRICTION_KINDS = ("breakaway", "sliding")


def branch_friction(cfg: dict, direction: str, kind: str = "breakaway") -> float:
    """Friction force on the steady branch [N], + pushes closed (up branch), - on the down branch.

    ``kind="breakaway"`` (the definition of the steady branches): friction.static, the force a
    poppet at rest must overcome to start moving.  ``kind="sliding"``: friction.dynamic, the force
    on a poppet that keeps sliding (no steady caller uses it; kept for analyses of the slip phase).
    """
    if kind not in BRANCH_FRICTION_KINDS:
        raise ValueError(f"branch_friction: kind {kind!r} is not breakaway or sliding")
    key = "static" if kind == "breakaway" else "dynamic"
    return (1.0 if direction == "up" else -1.0) * cfg["friction"][key]


@dataclass
class SteadyPoint:
    q: float  # m3/s inlet flow
    x: float  # m true stroke
    p: float  # Pa gauge inlet pressure
    dp: float  # Pa, p - p_out
    status: str  # open | closed | saturated | not_converged | failed
    p_out: float = 0.0  # Pa gauge outlet pressure (incl. back pressure)
    x_sensor: float = 0.0  # m, reported stroke = x + sensor.stroke_offset
    direction: str = "up"
    method: str = "direct"
    residual: float = 0.0  # N
    reason: str = ""  # why the point is not_converged / failed (empty when it is fine)
