"""The valve's flow path: every quantity derived from its geometry, in one place.

:class:`Valve` is built from a resolved config (:func:`valvelut.config.load`) and owns the areas
and lengths that the CFD pipeline, the post-processing, the LUT and the lumped model all need:

=====================  ==============================================  ======
quantity               definition                                      unit
=====================  ==============================================  ======
``seat_area``          pi/4 (d^2 - d_stem^2): the area the inlet        m2
                       pressure acts on when the valve is closed
``reference_area(x)``  pi d x: the area Cd is referred to (seed          m2
                       paper, eq. 1), stored with the LUT
``gap(x)``             x sin(beta): the gap normal to the cone          m
``gap_area(x)``        pi (R_s + r_G) h: the frustum swept by the       m2
                       normal from the seat edge S to the cone
``gap_reynolds(q,nu)`` 2 Q / (pi d nu) = U_ref * 2x / nu with           -
                       U_ref = Q / (pi d x)
``cd(q, x, dp, rho)``  Q / (A_ref(x) sqrt(2 dp / rho))                  -
``orifice_flow``       Cd A_ref(x) sqrt(2 dp / rho)                     m3/s
=====================  ==============================================  ======

d = ``geometry.seat_diameter`` (sharp seat edge), beta = ``geometry.cone_half_angle_deg``
(from the axis), d_stem = ``geometry.stem_diameter`` (0 for a plain poppet).

The wedge scale (:func:`wedge_scale`) turns integrals over the CFD wedge into 360 deg values.
The geometry families of the next issues specialise this class: each knows its own areas.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .errors import DataFileError


@dataclass(frozen=True)
class Valve:
    """The flow-path geometry of a poppet valve (SI: m, rad)."""

    seat_diameter: float
    stem_diameter: float
    poppet_diameter: float
    chamber_diameter: float
    cone_half_angle: float  # rad, from the axis
    inlet_length: float
    chamber_length: float

    @classmethod
    def from_config(cls, cfg: dict) -> Valve:
        """The valve of a resolved config (only its ``geometry`` section is read)."""
        g = cfg["geometry"]
        return cls(seat_diameter=float(g["seat_diameter"]), stem_diameter=float(g["stem_diameter"]),
                   poppet_diameter=float(g["poppet_diameter"]), chamber_diameter=float(g["chamber_diameter"]),
                   cone_half_angle=math.radians(float(g["cone_half_angle_deg"])),
                   inlet_length=float(g["inlet_length"]), chamber_length=float(g["chamber_length"]))

    # --------------------------------------------------------------------- radii
    @property
    def seat_radius(self) -> float:
        return self.seat_diameter / 2

    @property
    def stem_radius(self) -> float:
        return self.stem_diameter / 2

    @property
    def poppet_radius(self) -> float:
        return self.poppet_diameter / 2

    @property
    def chamber_radius(self) -> float:
        return self.chamber_diameter / 2

    # --------------------------------------------------------------------- areas
    @property
    def seat_area(self) -> float:
        """A_seat = pi/4 (d^2 - d_stem^2) [m2]."""
        return math.pi / 4.0 * (self.seat_diameter ** 2 - self.stem_diameter ** 2)

    @property
    def inlet_area(self) -> float:
        """Cross-section of the inlet bore [m2] (an annulus with a stem): the seat area."""
        return self.seat_area

    def reference_area(self, x: Any) -> Any:
        """A(x) = pi d x [m2], the area Cd is referred to (x [m], scalar or array)."""
        return math.pi * self.seat_diameter * _arr(x)

    def gap(self, x: Any) -> Any:
        """Gap normal to the cone h = x sin(beta) [m]."""
        return _arr(x) * math.sin(self.cone_half_angle)

    def gap_area(self, x: Any) -> Any:
        """Frustum area of the gap line S-G [m2]: pi (R_s + r_G) h with r_G = R_s - h cos(beta)."""
        h = self.gap(x)
        return math.pi * h * (2 * self.seat_radius - h * math.cos(self.cone_half_angle))

    # ----------------------------------------------------------------- flow laws
    def gap_reynolds(self, q: Any, nu: float) -> Any:
        """Gap Reynolds number 2 Q / (pi d nu) [-] (Q [m3/s], nu [m2/s])."""
        return 2.0 * _arr(q) / (math.pi * self.seat_diameter * nu)

    def orifice_flow(self, cd: Any, x: Any, dp: Any, rho: float) -> Any:
        """Q = Cd A(x) sqrt(2 dp / rho) [m3/s] (dp [Pa] >= 0)."""
        return _arr(cd) * self.reference_area(x) * np.sqrt(2.0 * np.maximum(_arr(dp), 0.0) / rho)

    def cd(self, q: Any, x: Any, dp: Any, rho: float) -> Any:
        """Cd = Q / (A(x) sqrt(2 dp / rho)) [-] (dp [Pa] > 0)."""
        return _arr(q) / (self.reference_area(x) * np.sqrt(2.0 * _arr(dp) / rho))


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


def check_same_geometry(cfg: dict, cfg_of_lut: dict, path) -> None:
    """Refuse a table computed for another geometry than the valve's (one line naming the key)."""
    for key, val in cfg["geometry"].items():
        ref = cfg_of_lut.get("geometry", {}).get(key)
        if isinstance(val, float) and isinstance(ref, (int, float)) and abs(val - ref) > 1e-9 * max(abs(ref), 1e-12):
            raise DataFileError(f"{path}: LUT computed for geometry.{key}={ref:g}, the valve has {val:g} "
                                f"(give the valve's own table: --lut FILE, or --lut auto to compute it)")
