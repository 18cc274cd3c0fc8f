"""The valve's flow path: every quantity derived from its geometry, in one place, for every family.

:meth:`Valve.from_config` returns the family of ``geometry.kind`` (docs/geometry_families.md):

==============  =================================================================================
``cone``        :class:`ConeValve`: a cone of any half angle (the seed PRV), with a stem and a nose
``multislope``  :class:`MultiSlopeValve`: N conical slopes with their lengths (seed b's control element)
``ball``        :class:`BallValve`: a ball on a sharp or conical (chamfered) seat
``disc``        :class:`DiscValve`: a flat disc, usually on a seat land (nozzle-flapper)
``contour``     :class:`ContourValve`: the user's own poppet face and body contours
==============  =================================================================================

Seat options for every family (``geometry.seat_type``): a sharp edge, a chamfer (width, angle) or a
raised land (width, height). Poppet options: a stem through the inlet, a cylindrical nose that enters
the bore (overlap length, radial clearance).

Each family gives only the poppet's face; the rest follows from the two contours
(:mod:`valvelut.contours`), with closed forms where they exist (a cone or a ball on a sharp edge):

=====================  ==============================================  ======
quantity               definition                                      unit
=====================  ==============================================  ======
``closure``            lift that puts the face on the body, contact    m
                       radii (the innermost is the contact line)
``seat_area``          pi (r_c^2 - r_stem^2): the area inside the       m2
                       contact line, what the inlet pressure acts on
                       when the valve is closed
``flow_area(x)``       A_min(x): smallest frustum area between body     m2
                       and poppet (the seed's incomplete cone)
``reference_area(x)``  the area Cd is referred to, stored with the     m2
                       LUT (``reference_definition``): pi d_c x for
                       the cone (seed eq. 1), A_min(x) otherwise
``gap(x)``             width of the throat                              m
``jet_angle(x)``       flow direction at the throat, from the axis      rad
``gap_reynolds(q,nu)`` 2 Q / (pi d_c nu)                                -
``cd(q, x, dp, rho)``  Q / (A_ref(x) sqrt(2 dp / rho))                  -
``domain(x)``          the fluid's (r, z) boundary for the mesher
=====================  ==============================================  ======

The wedge scale (:func:`wedge_scale`) turns integrals over the CFD wedge into 360 deg values.
"""
from __future__ import annotations

import math
from bisect import bisect_right
from functools import cached_property
from typing import TYPE_CHECKING, Any

from . import lazy

if TYPE_CHECKING:
    import numpy as np
else:
    np = lazy.module("numpy")  # imported on first use: the CLI's light paths stay light

from . import contours
from .domain import FlowDomain
from .errors import ConfigError, DataFileError

AREA_NODES = 121  # strokes at which a family without closed forms tabulates its reference area
_AREA_CACHE: dict[tuple, tuple] = {}
KINDS = ("cone", "multislope", "ball", "disc", "contour")
SEAT_TYPES = ("sharp", "chamfer", "land")


def _fmt(v: float) -> str:
    return f"{v:.6g}"


class Valve:
    """The flow-path geometry of an axisymmetric poppet valve (SI: m, rad); see the module doc.

    Built with :meth:`from_config`, which returns the family's subclass. The family gives the
    poppet's face (:meth:`face`, in its own frame); the body contour, the closed position, the
    contact line, the throat, the areas and the fluid domain follow from the two contours here,
    for every family alike.
    """

    kind = "generic"
    reference_definition = "A_min(x): smallest frustum area between body and poppet (valvelut.contours.throat)"

    def __init__(self, g: dict, stroke_max: float = 1e-3) -> None:
        self.g = g
        self.stroke_max = float(stroke_max)
        self.seat_diameter = float(g["seat_diameter"])  # the bore at the seat
        self.stem_diameter = float(g["stem_diameter"])
        self.poppet_diameter = float(g["poppet_diameter"])
        self.chamber_diameter = float(g["chamber_diameter"])
        self.inlet_length = float(g["inlet_length"])
        self.chamber_length = float(g["chamber_length"])
        self.cone_half_angle = math.radians(float(g["cone_half_angle_deg"]))
        self.seat_type = g["seat_type"]
        self.nose_length = float(g["nose_length"])
        self.nose_clearance = float(g["nose_clearance"])
        self.validate()

    @classmethod
    def from_config(cls, cfg: dict) -> Valve:
        """The valve of a resolved config (only its ``geometry`` section is read), of its family."""
        g = cfg["geometry"]
        return FAMILIES[g["kind"]](g, float(cfg["poppet"]["stroke_max"]) if "poppet" in cfg else 1e-3)

    # ------------------------------------------------------------------ contours
    @property
    def seat_radius(self) -> float:
        return self.seat_diameter / 2

    @property
    def stem_radius(self) -> float:
        return self.stem_diameter / 2

    @property
    def poppet_radius(self) -> float:
        return float(self.face_points[-1, 0])

    @property
    def chamber_radius(self) -> float:
        return self.chamber_diameter / 2

    def face(self) -> np.ndarray:  # pragma: no cover - every family defines it
        """The poppet's wetted face in its own frame, from the axis (or stem) outward: (n, 2) [m]."""
        raise NotImplementedError

    def body_contour(self) -> np.ndarray:
        """Bore wall from the inlet plane, over the seat, out to the chamber wall (valve frame)."""
        g, rb, rc, lin = self.g, self.seat_radius, self.chamber_radius, self.inlet_length
        if self.seat_type == "chamfer":
            w, a = float(g["seat_chamfer_width"]), math.radians(float(g["seat_chamfer_angle_deg"]))
            return np.array([(rb, -lin), (rb, -w / math.tan(a)), (rb + w, 0.0), (rc, 0.0)])
        if self.seat_type == "land":
            w, hl = float(g["seat_land_width"]), float(g["seat_land_height"])
            return np.array([(rb, -lin), (rb, 0.0), (rb + w, 0.0), (rb + w, -hl), (rc, -hl)])
        return np.array([(rb, -lin), (rb, 0.0), (rc, 0.0)])

    @cached_property
    def body(self) -> np.ndarray:
        return contours.as_points(self.body_contour())

    @cached_property
    def face_points(self) -> np.ndarray:
        return contours.as_points(self.face())

    @cached_property
    def closure(self) -> tuple[float, np.ndarray]:
        """(lift, contact radii): the face sits at face + (0, lift) when closed."""
        s, rc = contours.closing_lift(self.body, self.face_points)
        return -s, rc

    @property
    def contact_radius(self) -> float:
        """Radius of the contact line at closure [m]: the innermost radius where the poppet touches
        the body (for a seat land, its inner edge: the closed valve seals there)."""
        return float(self.closure[1].min())

    @property
    def contact_diameter(self) -> float:
        return 2.0 * self.contact_radius

    def poppet_contour(self, x: float) -> np.ndarray:
        """The poppet's wetted contour at stroke ``x`` (valve frame): stem from the inlet plane (if
        any), nose (if any), face, and its side up to the outlet plane."""
        f = self.face_points + (0.0, self.closure[0] + float(x))
        f = self.with_nose(f, float(x))
        pts = [f]
        if self.stem_radius > 0:
            pts.insert(0, np.array([(self.stem_radius, -self.inlet_length)]))
        pts.append(np.array([(f[-1, 0], self.chamber_length)]))
        return contours.as_points(np.vstack(pts))

    def with_nose(self, f: np.ndarray, x: float) -> np.ndarray:
        """The face with a cylindrical nose of radius bore - nose_clearance reaching nose_length below
        the contact point at closure (nothing if nose_length = 0)."""
        if self.nose_length <= 0:
            return f
        rn = self.seat_radius - self.nose_clearance
        z_bottom = self.contact_z + x - self.nose_length
        z_face = float(np.interp(rn, f[:, 0], f[:, 1]))
        outer = f[f[:, 0] > rn]
        return np.vstack([[(f[0, 0], z_bottom), (rn, z_bottom), (rn, z_face)], outer])

    @property
    def contact_z(self) -> float:
        """Height of the contact line at closure [m] (0 on a sharp edge or a land)."""
        return float(np.interp(self.contact_radius, self.face_points[:, 0], self.face_points[:, 1])) + self.closure[0]

    # --------------------------------------------------------------------- areas
    @property
    def seat_area(self) -> float:
        """A_seat = pi (r_c^2 - r_stem^2) [m2]: the area inside the contact line that the inlet
        pressure acts on when the valve is closed."""
        return math.pi * (self.contact_radius ** 2 - self.stem_radius ** 2)

    @property
    def inlet_area(self) -> float:
        """Cross-section of the inlet bore [m2] (an annulus with a stem)."""
        return math.pi / 4.0 * (self.seat_diameter ** 2 - self.stem_diameter ** 2)

    def throat(self, x: float) -> tuple[float, np.ndarray, np.ndarray]:
        """(area, body point, poppet point) of the narrowest passage at stroke ``x`` > 0."""
        return contours.throat(self.body, self.poppet_contour(x))

    def flow_area(self, x: Any) -> Any:
        """A_min(x) [m2]: the smallest frustum area between body and poppet (scalar or array)."""
        if isinstance(x, (int, float)):
            return self.throat(float(x))[0] if x > 0 else 0.0
        return np.array([self.flow_area(float(v)) for v in np.ravel(x)]).reshape(np.shape(x))

    def reference_area(self, x: Any) -> Any:
        """The area Cd is referred to [m2] (:attr:`reference_definition`): A_min(x), tabulated at
        :data:`AREA_NODES` strokes over [0, 1.5 stroke_max] (the nose's clearing stroke among them) and
        linear between them (the lumped model asks for it at every step); exact beyond."""
        if isinstance(x, (int, float)):  # the scalar path on floats (the transient asks at every step)
            xl, al = self._area_lists
            if not (0 <= x <= xl[-1]):
                return self.flow_area(float(x))
            j = min(bisect_right(xl, x), len(xl) - 1) - 1
            slope = (al[j + 1] - al[j]) / (xl[j + 1] - xl[j])
            return slope * (x - xl[j]) + al[j]
        xs, a = self.area_nodes
        x = np.asarray(x, dtype=float)
        out = np.interp(x, xs, a)
        far = (x < 0) | (x > xs[-1])
        if np.any(far):
            out[far] = self.flow_area(x[far])
        return out

    def clearance_resistance(self, x: float, mu: float) -> float:
        """Laminar resistance [Pa s/m3] of the nose's annular clearance while it is in the bore (x <
        nose_length): 12 mu l / (pi d_m c^3), l = nose_length - x the engaged length, d_m = bore - c, mu
        the dynamic viscosity [Pa s]; concentric (an eccentric nose passes up to 2.5 times more: White,
        Viscous Fluid Flow, section 3-2); 0 without a nose or once it has cleared."""
        engaged = self.nose_length - x
        if self.nose_length <= 0 or engaged <= 0:
            return 0.0
        c = self.nose_clearance
        return 12.0 * mu * engaged / (math.pi * (self.seat_diameter - c) * c ** 3)

    def reference_area_at(self, x: float) -> float:
        """The reference area at one stroke [m2], computed (not tabulated)."""
        return float(self.flow_area(float(x)))

    @cached_property
    def _area_lists(self) -> tuple[list, list]:
        xs, a = self.area_nodes
        return [float(v) for v in xs], [float(v) for v in a]

    @cached_property
    def area_nodes(self) -> tuple[np.ndarray, np.ndarray]:
        key = (type(self).__name__, repr(sorted(self.g.items())), self.stroke_max)
        if key not in _AREA_CACHE:
            top = 1.5 * self.stroke_max
            xs = np.unique(np.concatenate([np.linspace(0.0, top, AREA_NODES),
                                           [self.nose_length] if 0 < self.nose_length < top else []]))
            _AREA_CACHE[key] = (xs, np.array([self.reference_area_at(float(v)) for v in xs]))
        return _AREA_CACHE[key]

    def gap(self, x: Any) -> Any:
        """Width of the throat [m]."""
        if isinstance(x, (int, float)):
            if x <= 0:
                return 0.0
            _, a, b = self.throat(float(x))
            return math.dist(a, b)
        return np.array([self.gap(float(v)) for v in np.ravel(x)]).reshape(np.shape(x))

    def gap_area(self, x: Any) -> Any:
        """Frustum area of the throat [m2] (= :meth:`flow_area`)."""
        return self.flow_area(x)

    def throat_normal(self, x: float) -> tuple[float, float]:
        """Unit vector (t_r, t_z) normal to the throat segment, pointing downstream (+z, or +r for a
        throat along the axis)."""
        _, a, b = self.throat(float(x))
        t = b - a
        n = np.array([t[1], -t[0]]) / math.hypot(t[0], t[1])
        if n[1] < 0 or (abs(n[1]) < 1e-15 and n[0] < 0):
            n = -n
        return float(n[0]), float(n[1])

    def jet_angle(self, x: float) -> float:
        """Angle [rad] between the axis and the flow leaving the throat: normal to the throat segment
        (the jet follows the poppet's surface there)."""
        tr, tz = self.throat_normal(x)
        return float(math.atan2(abs(tr), tz))

    # ----------------------------------------------------------------- flow laws
    def gap_reynolds(self, q: Any, nu: float) -> Any:
        """Gap Reynolds number 2 Q / (pi d_c nu) [-] (Q [m3/s], nu [m2/s])."""
        return 2.0 * _arr(q) / (math.pi * self.contact_diameter * nu)

    def orifice_flow(self, cd: Any, x: Any, dp: Any, rho: float) -> Any:
        """Q = Cd A(x) sqrt(2 dp / rho) [m3/s] (dp [Pa] >= 0)."""
        return _arr(cd) * self.reference_area(x) * np.sqrt(2.0 * np.maximum(_arr(dp), 0.0) / rho)

    def cd(self, q: Any, x: Any, dp: Any, rho: float) -> Any:
        """Cd = Q / (A(x) sqrt(2 dp / rho)) [-] (dp [Pa] > 0)."""
        return _arr(q) / (self.reference_area(x) * np.sqrt(2.0 * _arr(dp) / rho))

    # ------------------------------------------------------------------- domain
    def domain(self, x: float) -> FlowDomain:
        """The fluid's (r, z) boundary at stroke ``x`` > 0, for the mesher."""
        if not x > 0:
            raise ConfigError(f"stroke {_fmt(x)} m: must be > 0 for CFD (the gap is closed)")
        body, pop = self.body, self.poppet_contour(x)
        rc, lch, lin = self.chamber_radius, self.chamber_length, self.inlet_length
        inner = (self.stem_radius, -lin) if self.stem_radius > 0 else (0.0, -lin)
        segs: list[tuple[str, tuple]] = [("inlet", (inner, tuple(body[0]))),
                                         ("seat", tuple(map(tuple, body))),
                                         ("chamber", (tuple(body[-1]), (rc, lch))),
                                         ("outlet", ((rc, lch), tuple(pop[-1])))]
        down = tuple(map(tuple, pop[::-1]))
        if self.stem_radius > 0:
            segs.append(("poppet", down))
        else:
            segs += [("poppet", down), ("axis", (down[-1], inner))]
        _, a, b = self.throat(x)
        return FlowDomain(segments=tuple(segs), throat=(tuple(a), tuple(b)), stroke=float(x))

    # --------------------------------------------------------------- validation
    def validate(self) -> None:
        """ConfigError (one line naming the key and value) unless the valve is buildable."""
        g = self.g
        for key in ("seat_diameter", "chamber_diameter", "inlet_length", "chamber_length"):
            if not float(g[key]) > 0:
                raise ConfigError(f"geometry.{key}: must be > 0, got {_fmt(g[key])}")
        if self.stem_diameter >= self.seat_diameter:
            raise ConfigError(f"geometry.stem_diameter ({_fmt(self.stem_diameter)} m) must be below "
                              f"geometry.seat_diameter ({_fmt(self.seat_diameter)} m)")
        self.validate_seat()
        self.validate_face()
        lift, rcs = self.closure
        if not math.isfinite(lift) or len(rcs) == 0:
            raise ConfigError(f"geometry: the poppet cannot close on its seat: its face never reaches the body "
                              f"(poppet radius {_fmt(self.poppet_radius * 1e3)} mm, bore radius "
                              f"{_fmt(self.seat_radius * 1e3)} mm)")
        if self.contact_radius <= self.stem_radius:
            raise ConfigError(f"geometry.stem_diameter {_fmt(self.stem_diameter)} m: the contact line lies on the stem")
        if self.poppet_radius >= self.chamber_radius:
            raise ConfigError(f"geometry.chamber_diameter {_fmt(self.chamber_diameter)} m is too small: must exceed "
                              f"the poppet's diameter {_fmt(2 * self.poppet_radius)} m")
        self.validate_nose()
        low = float(self.poppet_contour(0.0)[:, 1].min()) if self.stem_radius == 0 else \
            float(self.with_nose(self.face_points + (0.0, lift), 0.0)[:, 1].min())
        if low <= -self.inlet_length:
            raise ConfigError(f"geometry.inlet_length {_fmt(self.inlet_length)} m is too short: the closed poppet "
                              f"reaches z={_fmt(low)} m (at or below the inlet plane)")
        top = float(self.face_points[:, 1].max()) + lift
        if top >= self.chamber_length:
            raise ConfigError(f"geometry.chamber_length {_fmt(self.chamber_length)} m is too short: the closed "
                              f"poppet's face reaches z={_fmt(top)} m")
        if contours.overlap_area(self.body, self.poppet_contour(0.0)) > 1e-12 * self.seat_diameter ** 2:
            raise ConfigError("geometry: the closed poppet cuts into the valve body (contours intersect)")

    def validate_seat(self) -> None:
        g = self.g
        if self.seat_type == "chamfer":
            w, a = float(g["seat_chamfer_width"]), float(g["seat_chamfer_angle_deg"])
            if not w > 0:
                raise ConfigError(f"geometry.seat_chamfer_width: must be > 0 for seat_type = chamfer, got {_fmt(w)}")
            if w / math.tan(math.radians(a)) >= self.inlet_length:
                raise ConfigError(f"geometry.seat_chamfer_angle_deg {_fmt(a)}: the chamfer is deeper than "
                                  f"geometry.inlet_length {_fmt(self.inlet_length)} m")
            if self.seat_radius + w >= self.chamber_radius:
                raise ConfigError(f"geometry.seat_chamfer_width {_fmt(w)} m reaches the chamber wall")
        elif self.seat_type == "land":
            w, hl = float(g["seat_land_width"]), float(g["seat_land_height"])
            if not w > 0:
                raise ConfigError(f"geometry.seat_land_width: must be > 0 for seat_type = land, got {_fmt(w)}")
            if not hl > 0:
                raise ConfigError(f"geometry.seat_land_height: must be > 0 for seat_type = land, got {_fmt(hl)}")
            if self.seat_radius + w >= self.chamber_radius:
                raise ConfigError(f"geometry.seat_land_width {_fmt(w)} m reaches the chamber wall")

    def validate_face(self) -> None:
        """Family-specific checks of the face's keys (before the contours are used)."""

    def validate_nose(self) -> None:
        if self.nose_length <= 0:
            return
        c = self.nose_clearance
        if not 0 < c < self.seat_radius - self.stem_radius:
            raise ConfigError(f"geometry.nose_clearance {_fmt(c)} m: must be in (0, bore radius - stem radius) "
                              f"with geometry.nose_length > 0")
        rn = self.seat_radius - c
        f = self.face_points + (0.0, self.closure[0])
        z_face = float(np.interp(rn, f[:, 0], f[:, 1]))
        if self.contact_z - self.nose_length >= z_face:
            raise ConfigError(f"geometry.nose_length {_fmt(self.nose_length)} m is too short: the nose does not "
                              f"reach below the poppet's face (needs > {_fmt(self.contact_z - z_face)} m)")


class ConeValve(Valve):
    """``geometry.kind = "cone"``: a cone of half angle beta (from the axis) up to ``poppet_diameter``.

    On a sharp seat without a nose the areas are closed-form (the seed's case): the gap normal to the
    cone h = x sin(beta), its frustum pi (R_s + r_G) h, and Cd is referred to pi d x (seed eq. 1).
    With a chamfer or a land, Cd is referred to pi d_c x (d_c the contact diameter); with a nose, to
    the flow area A_min(x) (pi d x means nothing while the nose is in the bore).
    """

    kind = "cone"

    @property
    def reference_definition(self) -> str:  # type: ignore[override]
        if self.nose_length > 0:
            return Valve.reference_definition
        return "pi*d_c*x: d_c the contact diameter (seat_diameter on a sharp edge; seed eq. 1)"

    @property
    def sharp(self) -> bool:
        return self.seat_type == "sharp" and self.nose_length <= 0

    def validate_face(self) -> None:
        if self.poppet_diameter <= self.seat_diameter:
            raise ConfigError(f"geometry.poppet_diameter ({_fmt(self.poppet_diameter)} m) must exceed "
                              f"geometry.seat_diameter ({_fmt(self.seat_diameter)} m): the poppet would intersect the seat (it cannot close on it)")

    def face(self) -> np.ndarray:
        t = math.tan(self.cone_half_angle)
        r0, rp = self.stem_radius, self.poppet_diameter / 2
        return np.array([(r0, r0 / t), (rp, rp / t)])

    @property
    def seat_area(self) -> float:
        if self.seat_type == "sharp":
            return math.pi / 4.0 * (self.seat_diameter ** 2 - self.stem_diameter ** 2)
        return super().seat_area

    def reference_area_at(self, x: float) -> float:
        return float(self.reference_area(float(x))) if self.nose_length <= 0 else super().reference_area_at(x)

    def reference_area(self, x: Any) -> Any:
        if self.nose_length > 0:
            return super().reference_area(x)
        d = self.seat_diameter if self.seat_type == "sharp" else self.contact_diameter
        return math.pi * d * _arr(x)

    def gap(self, x: Any) -> Any:
        if self.sharp:
            return _arr(x) * math.sin(self.cone_half_angle)
        return super().gap(x)

    def flow_area(self, x: Any) -> Any:
        """On a sharp edge: pi (R_s + r_G) h with r_G = R_s - h cos(beta) while G lies on the cone."""
        if self.sharp:
            h = self.gap(x)
            return math.pi * h * (2 * self.seat_radius - h * math.cos(self.cone_half_angle))
        return super().flow_area(x)

    def jet_angle(self, x: float) -> float:
        return self.cone_half_angle if self.sharp else super().jet_angle(x)

    def throat_normal(self, x: float) -> tuple[float, float]:
        if self.sharp:
            return math.sin(self.cone_half_angle), math.cos(self.cone_half_angle)
        return super().throat_normal(x)

    def throat(self, x: float):
        """On a sharp edge: the normal from the seat edge S to the cone (foot G), as blockMesh meshes it."""
        if not self.sharp:
            return super().throat(x)
        h, b = float(self.gap(x)), self.cone_half_angle
        s = np.array([self.seat_radius, 0.0])
        return float(self.flow_area(float(x))), s, s + h * np.array([-math.cos(b), math.sin(b)])


class MultiSlopeValve(Valve):
    """``geometry.kind = "multislope"``: N conical slopes from the tip outward (seed b's control
    element), slope i of half angle ``slope_angles_deg[i]`` (from the axis) over the axial length
    ``slope_lengths[i]``, from the tip diameter ``tip_diameter``; a flat shoulder continues to
    ``poppet_diameter`` if that is larger."""

    kind = "multislope"

    def validate_face(self) -> None:
        g = self.g
        angles, lengths = list(g["slope_angles_deg"]), list(g["slope_lengths"])
        if len(angles) != len(lengths):
            raise ConfigError(f"geometry.slope_lengths: {len(lengths)} values for {len(angles)} slopes "
                              f"(geometry.slope_angles_deg)")
        if float(g["tip_diameter"]) < self.stem_diameter:
            raise ConfigError(f"geometry.tip_diameter {_fmt(g['tip_diameter'])} m is below geometry.stem_diameter")
        if self.face_points[-1, 0] <= self.seat_radius:
            raise ConfigError(f"geometry.slope_lengths: the slopes end at diameter {_fmt(2 * self.face_points[-1, 0])} m, "
                              f"inside the bore (geometry.seat_diameter = {_fmt(self.seat_diameter)} m): the poppet "
                              f"cannot close on its seat")

    def face(self) -> np.ndarray:
        g = self.g
        r, z = max(float(g["tip_diameter"]) / 2, self.stem_radius), 0.0
        pts = [(self.stem_radius, 0.0)] if r > self.stem_radius else []
        pts.append((r, z))
        for a, length in zip(g["slope_angles_deg"], g["slope_lengths"]):
            r += float(length) * math.tan(math.radians(float(a)))
            z += float(length)
            pts.append((r, z))
        if self.poppet_diameter / 2 > r:
            pts.append((self.poppet_diameter / 2, z))
        return np.array(pts)

    @property
    def poppet_radius(self) -> float:
        return float(self.face_points[-1, 0])


class BallValve(Valve):
    """``geometry.kind = "ball"``: a ball of ``ball_diameter`` on a sharp or chamfered (conical) seat,
    held by a cylindrical retainer of the ball's diameter above its equator."""

    kind = "ball"

    def validate_face(self) -> None:
        rb = float(self.g["ball_diameter"]) / 2
        if rb <= self.seat_radius:
            raise ConfigError(f"geometry.ball_diameter ({_fmt(2 * rb)} m) must exceed geometry.seat_diameter "
                              f"({_fmt(self.seat_diameter)} m): the ball would pass through the bore")
        if self.nose_length > 0:
            raise ConfigError("geometry.nose_length: a ball has no nose (set it to 0)")

    @cached_property
    def closure(self) -> tuple[float, np.ndarray]:
        """On a sharp edge in closed form: the centre sits sqrt(R^2 - R_s^2) above the seat plane."""
        if self.seat_type != "sharp":
            return super().closure
        rb = float(self.g["ball_diameter"]) / 2
        if rb <= self.seat_radius:
            return -math.inf, np.empty(0)
        return math.sqrt(rb ** 2 - self.seat_radius ** 2), np.array([self.seat_radius])

    def face(self) -> np.ndarray:
        rb = float(self.g["ball_diameter"]) / 2
        a0 = -math.pi / 2 + (math.asin(self.stem_radius / rb) if self.stem_radius else 0.0)
        pts = contours.arc((0.0, 0.0), rb, a0, 0.0)
        pts[0, 0] = self.stem_radius  # exactly on the axis (or the stem): cos(-pi/2) is 6e-17, not 0
        pts[-1, 1] = 0.0
        return pts

    def flow_area(self, x: Any) -> Any:
        """On a sharp edge S: the frustum of the segment from S toward the ball's centre C,
        h = |S C| - R_b (closed form); otherwise the contour search."""
        if self.seat_type != "sharp" or not isinstance(x, (int, float)):
            return super().flow_area(x)
        s, c, rb = self.sharp_throat(float(x))
        return float(_frustum_area(s, c))

    def sharp_throat(self, x: float):
        rb = float(self.g["ball_diameter"]) / 2
        s = np.array([self.seat_radius, 0.0])
        c = np.array([0.0, self.closure[0] + x])
        g = c + (s - c) * rb / math.dist(s, c)
        return s, g, rb

    def throat(self, x: float):
        if self.seat_type == "sharp" and x > 0:
            s, g, _ = self.sharp_throat(float(x))
            return _frustum_area(s, g), s, g
        return super().throat(x)


class DiscValve(Valve):
    """``geometry.kind = "disc"``: a flat disc of ``poppet_diameter`` (a nozzle-flapper with a seat
    land). The jet leaving a sharp-edged slot separates from both edges; the free-streamline result
    (von Mises) puts it at about 69 deg from the axis."""

    kind = "disc"
    FREE_STREAMLINE_JET_DEG = 69.0

    def validate_face(self) -> None:
        if self.poppet_diameter <= self.seat_diameter:
            raise ConfigError(f"geometry.poppet_diameter ({_fmt(self.poppet_diameter)} m) must exceed "
                              f"geometry.seat_diameter ({_fmt(self.seat_diameter)} m): the disc would not close on the seat")

    def face(self) -> np.ndarray:
        return np.array([(self.stem_radius, 0.0), (self.poppet_diameter / 2, 0.0)])

    def jet_angle(self, x: float) -> float:
        return math.radians(self.FREE_STREAMLINE_JET_DEG)


class ContourValve(Valve):
    """``geometry.kind = "contour"``: the user's own poppet face and body contours (points in the
    valve file, or a CSV/DXF file read when the valve file is loaded). The body contour starts on
    the bore wall (its first point's r is the bore radius, extended down to the inlet plane) and
    ends at or inside the chamber wall; the poppet face runs from the axis (or stem) outward at any
    height: it is lowered onto the body."""

    kind = "contour"

    def __init__(self, g: dict, stroke_max: float = 1e-3) -> None:
        for which in ("seat_contour", "poppet_contour"):
            if len(g[which]) < 2:
                raise ConfigError(f"geometry.{which}: geometry.kind = contour needs two points or more "
                                  f"(or geometry.{which}_file)")
        self.user_body: np.ndarray = contours.as_points(g["seat_contour"])
        self.user_face: np.ndarray = contours.as_points(g["poppet_contour"])
        g = dict(g, seat_diameter=2 * float(self.user_body[0, 0]))
        super().__init__(g, stroke_max)

    def validate_face(self) -> None:
        contours.check_simple("geometry.seat_contour", self.user_body)
        contours.check_simple("geometry.poppet_contour", self.user_face)
        if np.any(self.user_face[:, 0] < 0) or np.any(self.user_body[:, 0] <= 0):
            raise ConfigError("geometry: contour radii must be >= 0 (poppet) and > 0 (body)")
        if self.user_body[-1, 0] > self.chamber_radius:
            raise ConfigError(f"geometry.seat_contour ends at r={_fmt(self.user_body[-1, 0])} m, beyond the "
                              f"chamber wall (geometry.chamber_diameter = {_fmt(self.chamber_diameter)} m)")

    def body_contour(self) -> np.ndarray:
        b = self.user_body
        pts = [np.array([(b[0, 0], -self.inlet_length)]), b]
        if b[-1, 0] < self.chamber_radius:
            pts.append(np.array([(self.chamber_radius, b[-1, 1])]))
        return np.vstack(pts)

    def face(self) -> np.ndarray:
        f, r0 = self.user_face, self.stem_radius
        if f[0, 0] < r0 - 1e-12:
            raise ConfigError(f"geometry.poppet_contour starts at r={_fmt(f[0, 0])} m, inside the stem "
                              f"(geometry.stem_diameter = {_fmt(self.stem_diameter)} m)")
        if f[0, 0] > r0 + 1e-12:  # closed flat to the axis (or the stem)
            return np.vstack([[(r0, f[0, 1])], f])
        return f


FAMILIES: dict[str, type[Valve]] = {"cone": ConeValve, "multislope": MultiSlopeValve, "ball": BallValve,
                                    "disc": DiscValve, "contour": ContourValve}


def _frustum_area(a, b) -> float:
    return math.pi * (float(a[0]) + float(b[0])) * math.dist(a, b)


def wedge_scale(wedge_angle_deg: float) -> float:
    """Factor from wedge integrals (flows, forces) to 360 deg.

    Wedge vertices sit at (r cos(a/2), +-r sin(a/2), z), so wedge areas are sin(a)/(2 pi) of the full
    ones: the exact factor is 2 pi / sin(a) (360/a is low by 0.13 % at 5 deg).
    """
    return 2.0 * math.pi / math.sin(math.radians(wedge_angle_deg))


def _arr(v: Any) -> Any:
    """Floats stay floats (exact scalar arithmetic), sequences become arrays."""
    if isinstance(v, (int, float)):
        return float(v)
    return np.asarray(v, dtype=float)


# how to get the table of a valve (messages: a table of another geometry, an oil or a query outside the table)
REBUILD = ("build the valve's own table: `valvelut run --valve FILE --lut NEW.h5` (OpenFOAM: minutes to "
           "hours) and pass --lut NEW.h5")


def check_same_geometry(cfg: dict, cfg_of_lut: dict, path) -> None:
    """Refuse a table computed for another geometry than the valve's (one line naming the key)."""
    for key, val in cfg["geometry"].items():
        ref = cfg_of_lut.get("geometry", {}).get(key)
        if isinstance(val, float) and isinstance(ref, (int, float)) and abs(val - ref) > 1e-9 * max(abs(ref), 1e-12):
            raise DataFileError(f"{path}: LUT computed for geometry.{key}={ref:g}, the valve has {val:g}; "
                                f"{REBUILD}, or --lut auto to compute it; or --model analytic for the paper's "
                                f"formulas")
