"""Free-streamline (Kirchhoff-Helmholtz, von Mises) jets: plane, ideal, weightless fluid.

A jet leaves the fluid region between two straight walls A and B, separating at their edges. Far
upstream the fluid is at rest (an infinite vessel); on the free streamlines the speed is the jet
speed U (constant pressure).  The jet settles at an angle ``theta`` to the flow direction along
wall A and has the width Cc * |AB| (Cc: contraction coefficient).

Geometry, measured from the flow direction along wall A as it reaches its edge A:

* ``wall_angle`` (beta): the flow along wall B reaches its edge B in the direction -beta
  (turned clockwise by beta from wall A's);
* ``orifice_angle`` (lambda): the direction of the orifice line from A to B.

Solution (Kirchhoff's hodograph method: Gurevich, *Theory of jets in ideal fluids*, 1965, the seed
paper's ref. [3]; Encyclopaedia Britannica, 11th ed., 1911, "Hydromechanics", secs. 39-41). The hodograph zeta = dw/dz = (u - i v)/U fills the
sector |zeta| < 1, 0 < arg zeta < beta: wall A is the radius arg zeta = 0, wall B the radius
arg zeta = beta, the two free streamlines the arc, the jet the point e^(i theta) on it and the
vessel's far field zeta = 0.  ``s = zeta^(pi/beta)`` maps the sector on the upper unit half
disc and ``t = -(s + 1/s)/2`` that on the upper half plane, where the complex potential of the
flow q = U * (jet width) is w = -(q/pi) log(t - t_j), t_j = -cos(pi theta / beta).  Then
z_B - z_A = integral of dw / zeta from s = 1 (edge A) to s = -1 (edge B), along a path inside the
half disc; its direction fixes theta (= lambda), its length the contraction Cc = q / (U |z_B - z_A|).

Known answers (tests/core/test_reference_values.py, docs/reference_values.md):

* slot in a plane wall (beta = pi, lambda = 0): theta = 90 deg, Cc = pi / (pi + 2) = 0.611
  (Helmholtz 1868, Kirchhoff 1869; Lamb, *Hydrodynamics* (6th ed., 1932), ch. IV);
* Borda's re-entrant mouthpiece (beta = 2 pi): Cc = 1/2;
* a corner orifice, wall B at right angles to wall A and the orifice in line with wall A
  (beta = pi/2, lambda = 0): theta = 68.9 deg from wall A, the jet angle of von Mises (1917) for a
  spool port with no radial clearance (Merritt, *Hydraulic Control Systems*, 1967) and of a flat
  disc over a sharp seat bore, whose jet separates from both edges;
* a spool port with radial clearance c (beta = pi/2, lambda = atan(c / x)): theta from 21 deg
  (x -> 0) to 69 deg (x >> c), the curve that MathWorks' Spool Orifice Flow Force block fits with
  0.3663 + 0.8373 (1 - exp(-x / (1.848 c))) rad;
* a flat disc whose rim overhangs the bore by c >> x: the jet runs along the disc (90 deg) with the
  width pi/(pi+2) x, half of a plane slot of width 2x.

For axisymmetric valves the plane result holds where the opening is small against the seat radius.
Only numpy is used (panelled Gauss-Legendre quadrature, bisection).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import ConfigError

SLOT_CONTRACTION = math.pi / (math.pi + 2.0)  # Helmholtz / Kirchhoff slot in an infinite plane wall
DISC_GUIDED_OVERHANG = 5.0  # disc_jet: rim overhang / opening beyond which the jet runs along the disc
_CUT = 0.5  # the path in the s half disc: 1 -> 1 + c e^(3i pi/4) -> -1 + c e^(i pi/4) -> -1


def _path(points_per_panel: int = 24) -> tuple[np.ndarray, np.ndarray]:
    """Quadrature nodes s and weights ds on the path from edge A (s = 1) to edge B (s = -1): three
    straight segments leaving the edges at 45 deg to both the wall and the arc, panelled Gauss-Legendre
    graded geometrically towards the edges, where a jet close to a wall's direction puts the
    integrand's poles (on the arc) near the path's end."""
    x, w = np.polynomial.legendre.leggauss(points_per_panel)
    graded = np.array([0.0, *(10.0 ** -k for k in range(9, 0, -1)), 0.3, 0.6, 1.0])
    even = np.linspace(0.0, 1.0, 5)
    a, b = 1.0 + _CUT * np.exp(0.75j * math.pi), -1.0 + _CUT * np.exp(0.25j * math.pi)
    nodes, weights = [], []
    for start, stop, breaks in ((1.0 + 0j, a, graded), (a, b, even), (-1.0 + 0j, b, graded)):
        lo, hi = breaks[:-1, None], breaks[1:, None]
        v, dv = ((lo + hi) / 2 + (hi - lo) / 2 * x).ravel(), ((hi - lo) / 2 * w).ravel()
        sign = -1.0 if start == -1.0 else 1.0  # the last segment is walked from b to -1
        nodes.append(start + v * (stop - start))
        weights.append(sign * dv * (stop - start))
    return np.concatenate(nodes), np.concatenate(weights)


_S, _DS = _path()
# jet angles tried when bracketing, as fractions of beta: graded towards both walls' directions
_TRIALS = np.concatenate([10.0 ** -np.arange(6.0, 1.0, -1.0), np.linspace(0.02, 0.98, 49),
                          1.0 - 10.0 ** -np.arange(2.0, 7.0)])


@dataclass(frozen=True)
class Jet:
    """A free-streamline jet: ``angle`` [rad] from the flow direction along wall A, ``contraction``
    Cc = jet width / orifice width [-]."""

    angle: float
    contraction: float

    @property
    def angle_deg(self) -> float:
        return math.degrees(self.angle)


def orifice_chord(wall_angle: float, jet_angle: float) -> complex:
    """z_B - z_A for a jet of unit width and unit speed (plane, x along wall A's flow direction)."""
    beta, theta = float(wall_angle), float(jet_angle)
    s, ds = _S, _DS
    dt = -(1.0 - 1.0 / s ** 2) / 2.0
    u = theta / beta
    # t - t_jet, t = -(s + 1/s)/2, t_jet = -cos(pi u), without cancellation near the edge the jet is close to
    if u > 0.5:
        t_minus_jet = -(s + 1.0) ** 2 / (2.0 * s) + 2.0 * math.cos(math.pi * u / 2.0) ** 2
    else:
        t_minus_jet = -(s - 1.0) ** 2 / (2.0 * s) - 2.0 * math.sin(math.pi * u / 2.0) ** 2
    dw = -(1.0 / math.pi) * dt / t_minus_jet
    zeta = s ** (beta / math.pi)  # principal branch: arg s in (0, pi) -> arg zeta in (0, beta)
    return complex(np.sum(dw / zeta * ds))


def jet_between_walls(wall_angle: float, orifice_angle: float) -> Jet:
    """The jet between walls whose edge flows differ by ``wall_angle`` (0 < beta <= 2 pi) through an
    orifice line at ``orifice_angle`` from wall A's flow direction (both rad; see the module doc)."""
    beta, lam = float(wall_angle), float(orifice_angle)
    if not 0.0 < beta <= 2.0 * math.pi:
        raise ConfigError(f"wall_angle {beta!r} rad: must be in (0, 2 pi]")

    def mismatch(theta: float) -> float:  # direction of AB against lambda, wrapped to (-pi, pi]
        return float(np.angle(orifice_chord(beta, theta) * complex(math.cos(lam), -math.sin(lam))))

    grid = beta * _TRIALS
    vals = [mismatch(th) for th in grid]
    for k in range(len(grid) - 1):
        lo, hi, f_lo, f_hi = grid[k], grid[k + 1], vals[k], vals[k + 1]
        if f_lo == 0.0 or (f_lo > 0) != (f_hi > 0) and abs(f_lo - f_hi) < math.pi:
            break
    else:
        raise ConfigError(f"no free-streamline jet for wall_angle {beta:g} rad, orifice_angle {lam:g} rad")
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        f_mid = mismatch(mid)
        if (f_mid > 0) == (f_lo > 0):
            lo, f_lo = mid, f_mid
        else:
            hi = mid
    theta = float(0.5 * (lo + hi))
    return Jet(angle=theta, contraction=1.0 / abs(orifice_chord(beta, theta)))


def symmetric_orifice(half_angle: float) -> Jet:
    """Orifice between two walls converging symmetrically on the jet axis; ``half_angle`` [rad] is the
    angle between each wall's flow direction and the jet: pi/2 a slot in a plane wall, pi Borda's
    mouthpiece.  ``angle`` of the result is the jet's from wall A (= half_angle)."""
    delta = float(half_angle)
    return jet_between_walls(2.0 * delta, math.pi / 2.0 - delta)


def corner_orifice() -> Jet:
    """Orifice in line with wall A, closed by wall B at right angles (a flat disc over a sharp seat
    bore, a spool port with no radial clearance): the jet angle from wall A is von Mises' 69 deg."""
    return jet_between_walls(math.pi / 2.0, 0.0)


def spool_port_jet(opening: float, clearance: float) -> Jet:
    """Jet through a spool port (von Mises' problem; Merritt 1967): the sleeve's port edge A and the
    land's corner B, the land's face at right angles to the sleeve bore and the land's surface
    ``clearance`` inside the bore; ``opening`` along the axis [m].  ``angle``: from the spool axis,
    21.4 deg at no opening, 45 deg at opening = clearance (the problem is then symmetric), 68.9 deg
    for opening >> clearance."""
    x, c = float(opening), float(clearance)
    if x < 0.0 or c < 0.0 or x + c <= 0.0:
        raise ConfigError(f"spool port: opening {x!r} m and clearance {c!r} m must be >= 0, not both 0")
    return jet_between_walls(math.pi / 2.0, math.atan2(c, x))


def disc_jet(opening: float, overhang: float = 0.0) -> Jet:
    """Jet from a flat disc at ``opening`` [m] over a sharp seat bore (plane theory, opening << seat
    diameter): it separates from the seat edge A and from the disc's rim B, ``overhang`` [m] outside
    the bore (0: the rim over the edge).  ``angle``: from the valve axis, von Mises' 68.9 deg without
    overhang, towards 90 deg (radial) as the overhang grows against the opening; the jet's width
    (``contraction`` * sqrt(x^2 + c^2)) tends to pi/(pi+2) x, half of a plane slot of width 2x.  Beyond
    an overhang of DISC_GUIDED_OVERHANG openings that limit is returned (the angle is then within
    1e-4 deg of 90 deg and the width within 1e-7 of the limit)."""
    x, c = float(opening), float(overhang)
    if x <= 0.0 or c < 0.0:
        raise ConfigError(f"flat disc: opening {x!r} m must be > 0 and overhang {c!r} m >= 0")
    if c > DISC_GUIDED_OVERHANG * x:  # the jet runs along the disc: the limit (a half slot)
        return Jet(angle=math.pi / 2.0, contraction=SLOT_CONTRACTION * x / math.hypot(x, c))
    return jet_between_walls(math.pi / 2.0, -math.atan2(c, x))


def cone_on_sharp_seat_cd(cone_half_angle: float) -> float:
    """Ideal-fluid Cd of a cone (half angle beta from the axis) on a sharp seat, referred to A = pi d x.

    The jet separates from the seat edge and stays on the cone: the flow between the seat bore and
    the cone is half of a symmetric orifice of half angle beta (the cone is its centre streamline),
    the gap normal to the cone is h = x sin(beta), so Q = Cc(beta) pi d h U and
    Cd = Cc(beta) sin(beta) (plane theory: to first order in h / d).
    """
    beta = float(cone_half_angle)
    if not 0.0 < beta < math.pi / 2.0:
        raise ConfigError(f"cone half angle {math.degrees(beta):g} deg: must be in (0, 90) deg")
    return symmetric_orifice(beta).contraction * math.sin(beta)
