"""Force models of the poppet: the CFD look-up table or the seed paper's formulas.

Public API (stable; used by ``valvelut.lumped.steady``, ``.hydraulics``, ``.pseudo``, ``.transient``,
``valvelut.lumped.loop``)::

    model.flow(x, dp)            -> Q  [m3/s]  flow through the seat (no leak, no bypass)
    model.force(x, dp)           -> F  [N]     net axial fluid force on the poppet, + opens,
                                               relative to the outlet pressure
    model.area_effective(x, dp)  -> dF/d(dp) at fixed x [m2]
    model.coefficients(x, dp)    -> (cd, cf)   Cd referred to A(x) = pi d x and the force
                                               coefficient cf = F / (dp * A_seat)
    model.partials(x, dp)        -> (Q, F, dQ/dx, dQ/ddp, dF/dx, dF/ddp)
    model.x_range, model.dp_range     tabulated ranges (tuples, m and Pa)
    model.clamp (bool), model.clamped (int: number of clamped query points so far)
    model.seat_area [m2], model.seat_diameter [m], model.density [kg/m3], model.viscosity [m2/s]
    model.geometry               the valve.Valve of the flow path (seat area, A(x) = pi d x)
    model.with_fluid(density=None, viscosity=None) -> a copy for another oil (see below)
    adapt(model, cfg)            -> the model for the fluid of ``cfg`` (steady, pseudo, transient call it)

All functions are vectorised (numpy broadcasting); x [m] >= 0, dp [Pa] = p_in - p_out.
``flow`` is odd in dp (reverse flow for dp < 0) and uses a regularised square root
dp / (dp^2 + dp_t^2)^(1/4) with dp_t = 10 Pa so that dQ/d(dp) stays finite at dp = 0 (relative
change at 1 bar: 2.5e-9).  ``force`` uses |dp| in the coefficients.

Implementations
---------------
:class:`LutForceModel` interpolates **Cd and cf** (smooth, bicubic spline through the grid
points - exact on data linear in x and dp, linear when an axis has two points), never Q and F
directly.  ``LutForceModel.from_arrays(stroke, dp, cd, force, cfg_of_lut)`` is the core
constructor; ``LutForceModel(lut)`` wraps a ``valvelut.pipeline.lut.Lut``.  Its scalar queries
(``qf1``, ``coeffs1``: what the solvers ask per step) read the same spline from one flat bicubic
coefficient tuple per cell (``valvelut.lumped.spline``; ``LutForceModel.query_path``).

* A query outside the table raises :class:`~valvelut.errors.OutOfTableError` naming the value,
  the range and what to do (re-run the sweep with a wider range, which keys; ``--model analytic``;
  ``--clamp``), unless ``clamp=True``: then the coefficients are taken at the nearest table edge
  and every clamped point is counted in ``model.clamped`` (callers report it and mark the rows).
* **Near-closed law.** Strokes between the seat (x = 0) and the first tabulated stroke x_1 are not
  an extrapolation of the table but a stated law joined to its first row (``model.source(x)`` is
  ``law`` there, ``cfd`` from x_1 on; queries counted in ``model.seat_band``), for any dp:

  - Cd = Cd_inf s / sqrt(1 + s^2) with s = s_1 (x / x_1) sqrt(dp' / dp_a): at small gap Reynolds
    numbers the laminar-orifice law Cd = delta sqrt(Re) (Merritt 1967, section 3.4; with
    Re = Cd R, R ~ x sqrt(dp) / nu, it reads Cd = delta^2 R, linear in x), at large ones a constant
    Cd_inf.  s_1 and Cd_inf are fitted at each dp to the first row's value and slope dCd/dx at x_1
    (continuous value and slope; s_1 = sqrt(1/m - 1) for its log-slope m = x_1 Cd'/Cd in (0, 1)).
    Where the row's slope fits no such law (m <= 0 or >= 1), delta = 0.2 (Merritt, after Wuest)
    on the row's R = 2 x_1 sqrt(2 dp'/rho) / nu sets s_1, and only the value is continuous.
    dp_a is dp' clipped into the table: beyond the table's drops the law carries the row on in
    sqrt(dp) (the law's Reynolds dependence).
  - Force: cf = 1 at the closed seat (F = dp A_seat, the pressure inside the seat's contact line),
    and the flow-force part 1 - cf ~ Cd x (the jet momentum, seed eq. 4) times
    (1 + a t (1 - t)), t = x/x_1, with a fitted (bounded to +-2) so that value and slope join the
    first row.
  - The seat's own leakage at closure is the hydraulic model's (``hydraulics.leakage_area``,
    ``leak_discharge_coefficient``: ``valvelut.lumped.hydraulics``), on top of this seat flow.
  - The law's ~95 % band is +-``U_LAW`` (20 %) of Cd and of 1 - cf at the seat, falling linearly
    to 0 at x_1 (an assumed width, not a measured one: no CFD below x_1 checks the law);
    ``law_perturbation = (sc, sf)`` applies it (``steady.characteristic_band``).

  ``seat_extension=False`` makes strokes below x_1 out-of-table instead.
* Another oil (``with_fluid``/``adapt``): at the same stroke, Cd and cf are functions of the gap
  Reynolds number Re ~ sqrt(dp/rho) x / nu, so they are looked up at the **equivalent pressure
  drop** dp' = dp * (rho_lut/rho) * (nu_lut/nu)^2 (for equal densities dp' = dp (nu_lut/nu)^2)
  and applied with the real dp and rho.  This is how the ``viscosity`` effect acts; dp' must
  lie in the table (or is clamped/counted).

:class:`AnalyticForceModel` is the seed paper's direct model: eq. (1)-(2) Q = Cd pi d x
sqrt(2 dp/rho); eq. (3) F = dp A_seat - F_flow; small strokes (x < switch_stroke) eq. (4)
F_flow = 2 Cd dp cos(theta) A(x); larger strokes the momentum form rho Q^2 cos(theta)/(Cd A(x)),
which equals eq. (4) when Q obeys eq. (1), so the two branches join at the switch.  The printed
eq. (5) rho Cd^2 Q^2 cos(theta)/A(x) (= 2 Cd^4 A dp cos(theta), a jump at the switch) is
available with ``seed_eq5=True`` for comparison only.  The jet angle theta is constant
(``forces.jet_angle_deg``) or the von Mises fit used by Simscape,
theta = 0.3663 + 0.8373 (1 - exp(-h / (1.848 c))) rad, h = x sin(beta) the gap normal to the cone,
c = ``forces.clearance``.  Its Cd is constant, so the oil viscosity does not act on it (only the LUT
model maps viscosity, see above); the density acts through eq. (1).
"""
from __future__ import annotations

import contextlib
import copy
import math
from pathlib import Path
from typing import Protocol, runtime_checkable

import numpy as np

from valvelut import paths
from valvelut.errors import DataFileError, OutOfTableError, ValveLutError
from valvelut.tables import FileTables
from valvelut.valve import Valve

from .coverage import check_fluid
from .nearclosed import MERRITT_DELTA, U_LAW, near_closed, series_flow  # noqa: F401 - MERRITT_DELTA, U_LAW: part of this API
from .spline import CellPair, TensorSpline  # noqa: F401 - TensorSpline: part of this API (valvelut.api uses it)

DP_REG = 10.0  # Pa, regularisation of sqrt(dp) at dp -> 0
WIDEN_X = ("re-run the sweep (`valvelut run --valve FILE --lut NEW.h5`, OpenFOAM) with strokes up to poppet.stroke_max (sweep.strokes = [] derives them from [envelope]), "
           "or use --model analytic, or --clamp")
WIDEN_DP = ("re-run the sweep (`valvelut run --valve FILE --lut NEW.h5`, OpenFOAM) with a wider dp range (envelope.max_inlet_pressure, min_open_pressure, "
            "viscosity_min/max with sweep.pressure_drops = [], or list sweep.pressure_drops), or use --model analytic, "
            "or --clamp")


def sqrt_reg(dp):
    """Signed, regularised square root: dp / (dp^2 + DP_REG^2)^(1/4) [Pa^0.5]."""
    dp = np.asarray(dp, dtype=float)
    return dp / (dp * dp + DP_REG * DP_REG) ** 0.25


@runtime_checkable
class ForceModel(Protocol):
    """What the steady and dynamic solvers need from a force model (see module doc)."""

    x_range: tuple
    dp_range: tuple
    clamp: bool
    clamped: int
    seat_area: float
    seat_diameter: float
    density: float
    viscosity: float

    def flow(self, x, dp, clamp=None): ...

    def force(self, x, dp, clamp=None): ...

    def area_effective(self, x, dp): ...


class _Counts:
    """Query counters shared by a model and its copies for other oils (:meth:`_Base.with_fluid`)."""

    __slots__ = ("clamped", "seat_band")

    def __init__(self):
        self.clamped = 0
        self.seat_band = 0

    def __getstate__(self):
        return (self.clamped, self.seat_band)

    def __setstate__(self, state):
        self.clamped, self.seat_band = state


def _counts(model) -> _Counts:
    c = model.__dict__.get("_counts")
    if c is None:
        c = model.__dict__["_counts"] = _Counts()
    return c


class _Base:
    """Shared helpers: flow/force from coefficients, numerical partials, fluid change.

    ``clamped`` / ``seat_band`` count queries outside the table / in the seat band below its first
    stroke.  A model for another oil (:meth:`with_fluid`, what :func:`adapt` returns) is a shallow
    copy that shares these counters with the model it was made from, so the caller's model counts
    every clamp, whichever copy made it.
    """

    seat_area: float
    seat_diameter: float
    geometry: Valve  # the flow path: seat area, Cd reference area A(x) = pi d x
    density: float
    viscosity: float
    clamp: bool = False

    clamped = property(lambda self: _counts(self).clamped,
                       lambda self, v: setattr(_counts(self), "clamped", int(v)))
    seat_band = property(lambda self: _counts(self).seat_band,
                         lambda self, v: setattr(_counts(self), "seat_band", int(v)))

    def coefficients(self, x, dp, clamp=None):  # pragma: no cover - abstract
        raise NotImplementedError

    def flow(self, x, dp, clamp=None):
        """Seat flow Q [m3/s] at stroke x [m] and pressure drop dp [Pa] (odd in dp)."""
        x = np.asarray(x, dtype=float)
        cd, _ = self.coefficients(x, dp, clamp)
        # Cd A(x) sqrt(2/rho) sqrt_reg(dp), A(x) the family's reference area (Valve.reference_area)
        return cd * self.geometry.reference_area(x) * math.sqrt(2.0 / self.density) * sqrt_reg(dp)

    def force(self, x, dp, clamp=None):
        """Net axial fluid force F [N] (+ opens) = cf * dp * A_seat."""
        _, cf = self.coefficients(x, dp, clamp)
        return cf * np.asarray(dp, dtype=float) * self.seat_area

    def qf1(self, x: float, dp: float, clamp=None) -> tuple[float, float]:
        """Scalar fast path: (Q [m3/s], F [N]) at stroke x and drop dp (same as flow/force)."""
        cd, cf = self.coeffs1(x, dp, clamp)
        q = cd * self.geometry.reference_area(x) * math.sqrt(2.0 / self.density) * dp / math.sqrt(
            math.sqrt(dp * dp + DP_REG * DP_REG))
        return q, cf * dp * self.seat_area

    def coeffs1(self, x: float, dp: float, clamp=None) -> tuple[float, float]:
        """Scalar (cd, cf); default: the vectorised path."""
        return self.coefficients(float(x), float(dp), clamp)

    def check(self, x, dp, clamp=None) -> None:
        """The checks and counts of :meth:`coefficients` (raise outside the model's range); default: it."""
        self.coefficients(x, dp, clamp)

    def partials(self, x, dp, clamp="quiet"):
        """(Q, F, dQ/dx, dQ/ddp, dF/dx, dF/ddp) by central differences (scalar or array)."""
        x = np.asarray(x, dtype=float)
        dp = np.asarray(dp, dtype=float)
        hx = 1e-7 * np.maximum(np.abs(x), 1e-4)
        hp = 1e-6 * np.maximum(np.abs(dp), 1e4)
        xm = np.maximum(x - hx, 0.0)
        xp = x + hx
        q = self.flow(x, dp, clamp)
        f = self.force(x, dp, clamp)
        dqdx = (self.flow(xp, dp, clamp) - self.flow(xm, dp, clamp)) / (xp - xm)
        dfdx = (self.force(xp, dp, clamp) - self.force(xm, dp, clamp)) / (xp - xm)
        dqdp = (self.flow(x, dp + hp, clamp) - self.flow(x, dp - hp, clamp)) / (2 * hp)
        dfdp = (self.force(x, dp + hp, clamp) - self.force(x, dp - hp, clamp)) / (2 * hp)
        return q, f, dqdx, dqdp, dfdx, dfdp

    def area_effective(self, x, dp):
        """Effective area dF/d(dp) at fixed stroke [m2]."""
        return self.partials(x, dp)[5]

    def with_fluid(self, density: float | None = None, viscosity: float | None = None):
        """Copy of the model for another oil (see module doc for the Reynolds mapping)."""
        m = copy.copy(self)
        if density is not None:
            m.density = float(density)
        if viscosity is not None:
            m.viscosity = float(viscosity)
        return m


@contextlib.contextmanager
def clamping(model, setting=True):
    """Run a block with ``model.clamp`` set to ``setting`` (True: clamp and count, "quiet": clamp
    without counting) and give the model back with the setting it had (models without one: no-op)."""
    saved = getattr(model, "clamp", None)
    if saved is not None:
        model.clamp = setting
    try:
        yield model
    finally:
        if saved is not None:
            model.clamp = saved


def adapt(model, cfg: dict):
    """Return ``model`` for the fluid of ``cfg`` (density, kinematic viscosity)."""
    fl = cfg["fluid"]
    if (abs(fl["density"] - model.density) > 1e-12 * model.density
            or abs(fl["viscosity"] - model.viscosity) > 1e-12 * model.viscosity):
        return model.with_fluid(fl["density"], fl["viscosity"])
    return model


class LutForceModel(_Base):
    """Force model interpolating a CFD table (see module doc).

    ``LutForceModel(lut, clamp=False, method="cubic")`` with ``lut`` from ``valvelut.pipeline.lut.read``.

    ``query_path`` selects how the scalar queries (``qf1``, ``coeffs1``: the transient, steady and
    pseudo-dynamic solvers) evaluate the spline, all the same interpolant: ``"cells"`` (default) one flat
    bicubic coefficient tuple per cell (``valvelut.lumped.spline.CellPair``, ~1 us), ``"loop"`` the
    per-point loop over the nested cell lists (``TensorSpline.ev1``, the path before), ``"vector"`` the
    array path :meth:`coefficients` for one point (~0.3 ms).  ``bench/bench_lumped.py`` runs them side by side.
    """

    query_path = "cells"

    def __init__(self, lut, clamp: bool = False, method: str = "cubic", seat_extension: bool = True):
        other = LutForceModel.from_arrays(lut.axes["stroke"], lut.axes["pressure_drop"], lut.tables["cd"],
                                          lut.tables["force_axial"], lut.valve, clamp=clamp, method=method,
                                          seat_extension=seat_extension)
        self.__dict__.update(other.__dict__)
        self.lut = lut

    @classmethod
    def from_arrays(cls, stroke, dp, cd, force, cfg_of_lut: dict, clamp: bool = False, method: str = "cubic",
                    seat_extension: bool = True) -> "LutForceModel":
        """Core constructor.

        stroke [m] (n_s,), dp [Pa] (n_dp,) strictly increasing; cd [-] and force [N, + opens] on
        the grid (n_s, n_dp); ``cfg_of_lut`` is the resolved config of the CFD valve (geometry and
        fluid the table was computed for).
        """
        self = cls.__new__(cls)
        xs = np.asarray(stroke, dtype=float)
        ps = np.asarray(dp, dtype=float)
        cd = np.asarray(cd, dtype=float)
        force = np.asarray(force, dtype=float)
        if xs.ndim != 1 or ps.ndim != 1 or cd.shape != (xs.size, ps.size) or force.shape != cd.shape:
            raise ValveLutError(f"LUT: tables must be shaped (n_stroke, n_dp) = ({xs.size}, {ps.size}), "
                                f"got cd {cd.shape}, force {force.shape}")
        if xs.size < 2 or ps.size < 2 or np.any(np.diff(xs) <= 0) or np.any(np.diff(ps) <= 0):
            raise ValveLutError("LUT: stroke and pressure_drop axes need >= 2 strictly increasing values")
        if xs[0] <= 0 or ps[0] <= 0:
            raise ValveLutError(f"LUT: axes must be > 0 (stroke from {xs[0]:g} m, dp from {ps[0]:g} Pa)")
        if not (np.all(np.isfinite(cd)) and np.all(np.isfinite(force))):
            raise ValveLutError("LUT: cd/force tables hold non-finite values (failed points not filled)")
        if method not in ("cubic", "linear"):
            raise ValveLutError(f"LUT interpolation method {method!r} is not cubic or linear")
        self.valve = cfg_of_lut
        self.geometry = Valve.from_config(cfg_of_lut)
        self.seat_diameter = self.geometry.seat_diameter
        self.seat_area = self.geometry.seat_area
        self.density = self.density_lut = float(cfg_of_lut["fluid"]["density"])
        self.viscosity = self.viscosity_lut = float(cfg_of_lut["fluid"]["viscosity"])
        cf = force / (ps[None, :] * self.seat_area)
        k = 3 if method == "cubic" else 1
        self._cd = TensorSpline(xs, ps, cd, k)
        self._cf = TensorSpline(xs, ps, cf, k)
        self._cells = CellPair(self._cd, self._cf)  # the scalar fast path (query_path "cells")
        self.stroke_axis, self.dp_axis = xs, ps
        self.x_range = (float(xs[0]), float(xs[-1]))
        self.dp_range = (float(ps[0]), float(ps[-1]))
        self.clamp = bool(clamp)
        self.clamped = 0
        self.seat_band = 0
        self.seat_extension = bool(seat_extension)
        self.method = method
        self.law_perturbation = (0.0, 0.0)  # (sc, sf): the law's band, +-U_LAW (steady.characteristic_band)
        return self

    def dp_scale(self) -> float:
        """Factor dp' / dp of the equivalent pressure drop the table is read at (module doc)."""
        return (self.density_lut / self.density) * (self.viscosity_lut / self.viscosity) ** 2

    _dp_scale = dp_scale  # old name, still used by valvelut.lumped.loop (to be pointed at dp_scale)

    def qf1(self, x: float, dp: float, clamp=None) -> tuple[float, float]:
        """Scalar (Q [m3/s], F [N]) at stroke x and drop dp: :meth:`_Base.qf1` on the per-cell tables."""
        if self.query_path != "cells":
            return super().qf1(x, dp, clamp)
        x, dp = float(x), float(dp)
        cd, cf = self.coeffs1(x, dp, clamp)
        q = cd * self.geometry.reference_area(x) * math.sqrt(2.0 / self.density) * dp / math.sqrt(
            math.sqrt(dp * dp + 100.0))  # 100.0 = DP_REG ** 2, as _Base.qf1 computes it
        return q, cf * dp * self.seat_area

    def coeffs1(self, x: float, dp: float, clamp=None) -> tuple[float, float]:
        """Scalar fast path of :meth:`coefficients` (same checks, clamping and counting), on the tables of
        ``query_path`` (class doc)."""
        path = self.query_path
        if path == "vector":
            return self.coefficients(float(x), float(dp), clamp)
        if path == "cells":  # numpy scalars (the integrator's states) would make every operation below 3x dearer
            x, dp = float(x), float(dp)
        clamp = self.clamp if clamp is None else clamp
        dpa = dp if dp >= 0 else -dp
        dpl = dpa * self.dp_scale()
        x0, x1 = self.x_range
        p0, p1 = self.dp_range
        lo = 0.0 if self.seat_extension else x0
        if (x < lo * (1 - 1e-12) or x > x1 * (1 + 1e-12)
                or (x >= x0 and dpa > 0 and (dpl < p0 * (1 - 1e-12) or dpl > p1 * (1 + 1e-12)))):
            if not clamp:
                return self.coefficients(x, dp, clamp)  # raises with the full message
            if clamp != "quiet":
                self.clamped += 1
        if x < x0:
            if clamp != "quiet":
                self.seat_band += 1
            if path == "cells":
                return near_closed(self, 0.0 if 0.0 > x else x, dpl)  # near_closed1(max(x, 0), dp'), one call less
            return self.near_closed1(max(x, 0.0), dpl)
        xq = x1 if x > x1 else x
        pq = p0 if dpl < p0 else (p1 if dpl > p1 else dpl)
        if path == "cells":
            return self._cells.ev(xq, pq)
        return self._cd.ev1(xq, pq), self._cf.ev1(xq, pq)

    # ------------------------------------------------------------ near-closed law (x < first CFD stroke)
    def first_row1(self, dpl: float) -> tuple[float, float, float, float, float]:
        """(pa, cd1, m_cd, cf1, k_f) of the first CFD row at the anchor drop pa (dp' clipped into the
        table): value and log-slope x dCd/dx / Cd of Cd, and of 1 - cf, at x1 (one-sided difference)."""
        x0 = self.x_range[0]
        p0, p1 = self.dp_range
        pa = p0 if dpl < p0 else (p1 if dpl > p1 else dpl)
        if self.query_path == "cells":
            cd1, dcd, cf1, dcf = self._cells.edge1(pa)
        else:
            cd1, dcd = self._cd.edge1(pa)
            cf1, dcf = self._cf.edge1(pa)
        m = dcd * x0 / cd1
        g1 = 1.0 - cf1
        k = -dcf * x0 / g1 if abs(g1) > 1e-9 else 1.0 + m
        return pa, cd1, m, cf1, k

    def near_closed1(self, x: float, dpl: float) -> tuple[float, float]:
        """(cd, cf) of the near-closed law at 0 <= x < x1 and equivalent drop dp' (module doc, "Near-closed
        law"; :func:`valvelut.lumped.nearclosed.near_closed`)."""
        return near_closed(self, x, dpl)

    def query_masks(self, x, dp):
        """(x, |dp|, dp', bad_x, bad_p) of a query broadcast to one shape: bad_x where x lies above the
        last stroke (or below the first with ``seat_extension=False``), bad_p where, from the first stroke
        on, the equivalent drop dp' lies outside the dp axis (the near-closed law takes any dp)."""
        x = np.asarray(x, dtype=float)
        dpa = np.abs(np.asarray(dp, dtype=float))
        x, dpa = np.broadcast_arrays(x, dpa)
        dpl = dpa * self.dp_scale()
        x0, x1 = self.x_range
        p0, p1 = self.dp_range
        lo = 0.0 if self.seat_extension else x0
        bad_x = (x < lo * (1 - 1e-12)) | (x > x1 * (1 + 1e-12))
        bad_p = ((dpl < p0 * (1 - 1e-12)) | (dpl > p1 * (1 + 1e-12))) & (x >= x0) & (dpa > 0)
        return x, dpa, dpl, bad_x, bad_p

    def outside(self, x, dp) -> np.ndarray:
        """True where a query (x, dp) at the model's fluid lies outside the table (would raise, or be
        clamped): :meth:`query_masks`."""
        _, _, _, bad_x, bad_p = self.query_masks(x, dp)
        return bad_x | bad_p

    def source(self, x) -> np.ndarray | str:
        """``law`` where stroke x lies below the first CFD stroke (the near-closed law), else ``cfd``."""
        out = np.where(np.asarray(x, dtype=float) < self.x_range[0], "law", "cfd")
        return str(out) if out.ndim == 0 else out

    def check(self, x, dp, clamp=None) -> None:
        """What :meth:`coefficients` checks and counts (OutOfTableError or a counted clamp; the seat band)."""
        self._checked(*self.query_masks(x, dp), self.clamp if clamp is None else clamp)

    def _checked(self, x, dpa, dpl, bad_x, bad_p, clamp) -> np.ndarray:
        """Raise or count the queries outside the table, count the seat band; the band's mask (x < x1)."""
        x0, x1 = self.x_range
        nbad = int(np.count_nonzero(bad_x | bad_p))
        if nbad:
            if not clamp:
                p0, p1 = self.dp_range
                lo = 0.0 if self.seat_extension else x0
                i = int(np.flatnonzero((bad_x | bad_p).ravel())[0])
                xi, pi_ = float(x.ravel()[i]), float(dpl.ravel()[i])
                if bad_x.ravel()[i]:
                    raise OutOfTableError(f"LUT query: stroke {xi * 1e3:.6g} mm outside the table range "
                                          f"{lo * 1e3:g}..{x1 * 1e3:g} mm; {WIDEN_X}")
                extra = "" if abs(self.dp_scale() - 1) < 1e-12 else \
                    f" (equivalent dp at the LUT's viscosity/density, actual dp {dpa.ravel()[i] / 1e5:.6g} bar)"
                raise OutOfTableError(f"LUT query: pressure drop {pi_ / 1e5:.6g} bar{extra} outside the table "
                                      f"range {p0 / 1e5:g}..{p1 / 1e5:g} bar at stroke {xi * 1e3:.6g} mm; {WIDEN_DP}")
            if clamp != "quiet":
                self.clamped += nbad
        band = x < x0  # the near-closed law: any dp
        if clamp != "quiet":
            self.seat_band += int(np.count_nonzero(band))
        return band

    def coefficients(self, x, dp, clamp=None):
        """(cd, cf) at stroke x [m] and pressure drop dp [Pa] (looked up at dp' of module doc)."""
        clamp = self.clamp if clamp is None else clamp
        x, dpa, dpl, bad_x, bad_p = self.query_masks(x, dp)
        band = self._checked(x, dpa, dpl, bad_x, bad_p, clamp)
        x0, x1 = self.x_range
        p0, p1 = self.dp_range
        xq = np.clip(x, x0, x1)
        pq = np.clip(dpl, p0, p1)
        cd = self._cd.ev(xq.ravel(), pq.ravel()).reshape(x.shape)
        cf = self._cf.ev(xq.ravel(), pq.ravel()).reshape(x.shape)
        if np.any(band):
            cd, cf = np.array(cd, dtype=float), np.array(cf, dtype=float)
            sel = band.ravel()
            law = [self.near_closed1(max(xi, 0.0), pi) for xi, pi in
                   zip(x.ravel()[sel].tolist(), dpl.ravel()[sel].tolist())]  # floats: the scalar law's fast path
            cd.reshape(-1)[sel] = [c for c, _ in law]
            cf.reshape(-1)[sel] = [f for _, f in law]
        if cd.ndim == 0:
            return float(cd), float(cf)
        return cd, cf


class AnalyticForceModel(_Base):
    """Seed paper's direct force model, eqs. (1)-(5) (see module doc).

    ``AnalyticForceModel(cfg, cd=None, jet_angle_deg=None, switch_stroke=None, seed_eq5=False)``;
    ``jet_angle_deg`` is a number or ``"von_mises"``; defaults come from ``cfg["forces"]``.
    """

    def __init__(self, cfg: dict, cd: float | None = None, jet_angle_deg=None, switch_stroke: float | None = None,
                 seed_eq5: bool = False, clamp: bool = False):
        fc = cfg["forces"]
        self.cd = float(fc["discharge_coefficient"] if cd is None else cd)
        if jet_angle_deg is None:
            jet_angle_deg = fc["jet_angle_model"] if fc["jet_angle_model"] != "constant" else fc["jet_angle_deg"]
        self.geometry = Valve.from_config(cfg)
        if isinstance(jet_angle_deg, str):
            if jet_angle_deg not in ("von_mises", "geometry"):
                raise ValveLutError(f"jet angle {jet_angle_deg!r}: expected degrees, 'von_mises' or 'geometry'")
            if jet_angle_deg == "von_mises" and self.geometry.kind != "cone":
                raise ValveLutError(f"forces.jet_angle_model = von_mises is a fit for cones, the valve is a "
                                    f"{self.geometry.kind}: use constant or geometry")
            self.jet_angle = jet_angle_deg
        else:
            self.jet_angle = math.radians(float(jet_angle_deg))
        if self.jet_angle == "geometry":  # the family's jet angle, tabulated on the reference-area nodes
            xs = self.geometry.area_nodes[0][1:]
            self._theta_nodes = (xs, np.array([self.geometry.jet_angle(float(v)) for v in xs]))
        self.clearance = float(fc["clearance"])
        self.sin_beta = math.sin(math.radians(cfg["geometry"]["cone_half_angle_deg"]))
        self.switch_stroke = float(fc["switch_stroke"] if switch_stroke is None else switch_stroke)
        self.seed_eq5 = bool(seed_eq5)
        self.seat_diameter = self.geometry.seat_diameter
        self.seat_area = self.geometry.seat_area
        self.density = float(cfg["fluid"]["density"])
        self.viscosity = float(cfg["fluid"]["viscosity"])
        self.x_range = (0.0, math.inf)
        self.dp_range = (0.0, math.inf)
        self.clamp = clamp
        self.clamped = 0
        self._cos_const = None if isinstance(self.jet_angle, str) else math.cos(self.jet_angle)
        self._g4 = 2.0 * self.cd / self.seat_area
        self._g5 = 2.0 * self.cd ** 4 / self.seat_area

    def theta(self, x):
        """Jet angle to the axis [rad] at stroke x [m]."""
        x = np.asarray(x, dtype=float)
        if self.jet_angle == "von_mises":
            h = x * self.sin_beta
            return 0.3663 + 0.8373 * (1.0 - np.exp(-h / (1.848 * self.clearance)))
        if self.jet_angle == "geometry":
            return np.interp(x, *self._theta_nodes)
        return np.full_like(x, self.jet_angle)

    def coeffs1(self, x: float, dp: float, clamp=None) -> tuple[float, float]:
        """Scalar fast path of :meth:`coefficients`."""
        if x < 0:
            return self.coefficients(x, dp, clamp)  # raises
        if self.jet_angle == "von_mises":
            ct = math.cos(0.3663 + 0.8373 * (1.0 - math.exp(-x * self.sin_beta / (1.848 * self.clearance))))
        elif self.jet_angle == "geometry":
            ct = math.cos(float(np.interp(x, *self._theta_nodes)))
        else:
            ct = self._cos_const
        # eq. (4) == momentum form: F_flow / (dp A_seat) = 2 Cd cos(theta) A(x) / A_seat
        g = self._g4 if (x < self.switch_stroke or not self.seed_eq5) else self._g5
        if x < self.geometry.nose_length:  # the nose in the bore: the clearance in series (nose_ratio)
            r = self.nose_ratio(x, dp)
            return self.cd * r, 1.0 - g * ct * self.geometry.reference_area(x) * r * r
        return self.cd, 1.0 - g * ct * self.geometry.reference_area(x)

    def nose_ratio(self, x: float, dp: float) -> float:
        """Cd_eff / Cd while a nose is in the bore (x < nose_length): the orifice (Cd, A(x)) in series with
        the nose's laminar clearance (``valvelut.lumped.nearclosed.series_flow``); 1 once it has cleared.
        The flow force scales with its square (the jet's momentum, rho Q^2 / (Cd A))."""
        area = self.geometry.reference_area(x)
        dpa = abs(dp)
        if dpa <= 0.0 or area <= 0.0:
            return 1.0
        r = self.geometry.clearance_resistance(x, self.density * self.viscosity)
        q = series_flow(r, self.cd, area, dpa, self.density)
        return q / (self.cd * area * math.sqrt(2.0 * dpa / self.density))

    def coefficients(self, x, dp, clamp=None):
        x = np.asarray(x, dtype=float)
        dp = np.asarray(dp, dtype=float)
        x, dp = np.broadcast_arrays(x, dp)
        if np.any(x < 0):
            raise OutOfTableError(f"stroke {float(np.min(x)) * 1e3:.6g} mm is below the seat (0 mm)")
        cd = np.full(x.shape, self.cd)
        area = self.geometry.reference_area(x)
        ct = np.cos(self.theta(x))
        dpa = np.abs(dp)
        small = 2.0 * self.cd * dpa * ct * area  # eq. (4)
        q = self.cd * area * math.sqrt(2.0 / self.density) * np.sqrt(dpa)  # eq. (1)
        with np.errstate(divide="ignore", invalid="ignore"):
            if self.seed_eq5:
                large = self.density * self.cd ** 2 * q * q * ct / area  # eq. (5) as printed
            else:
                large = self.density * q * q * ct / (self.cd * area)  # momentum form
        ffl = np.where(x < self.switch_stroke, small, np.where(area > 0, large, 0.0))
        with np.errstate(divide="ignore", invalid="ignore"):
            cf = np.where(dpa > 0, 1.0 - ffl / np.where(dpa > 0, dpa * self.seat_area, 1.0),
                          1.0 - 2.0 * self.cd * ct * area / self.seat_area)
        nosed = x < self.geometry.nose_length
        if np.any(nosed):
            cd, cf = np.array(cd, dtype=float), np.array(cf, dtype=float)
            sel = nosed.ravel()
            r = np.array([self.nose_ratio(xi, pi) for xi, pi in zip(x.ravel()[sel].tolist(), dp.ravel()[sel].tolist())])
            cd.reshape(-1)[sel] *= r
            cf.reshape(-1)[sel] = 1.0 - (1.0 - cf.reshape(-1)[sel]) * r * r
        if cd.ndim == 0:
            return float(cd), float(cf)
        return cd, cf

    def flow_force(self, x, dp):
        """Flow force F_flow [N] (eqs. 4/5), so that force = dp A_seat - F_flow (eq. 3)."""
        return np.asarray(dp, dtype=float) * self.seat_area - self.force(x, dp)


def query_marks(model, x, dp) -> tuple[np.ndarray, np.ndarray]:
    """Per query (stroke x [m], drop dp [Pa] at the model's fluid): its ``source`` (``cfd`` inside the
    table, ``law`` below its first stroke: the near-closed law; ``analytic`` for a model without a table)
    and ``clamped`` (1 where the query lies outside the table: clamped when the model clamps).  What the
    commands write per row/point."""
    x = np.atleast_1d(np.asarray(x, dtype=float))
    if hasattr(model, "outside") and hasattr(model, "source"):
        return np.atleast_1d(model.source(x)), np.atleast_1d(model.outside(x, dp)).astype(int)
    return np.full(x.shape, "analytic"), np.zeros(x.shape, dtype=int)


def load_model(args, cfg: dict):
    """Force model for the command: the CFD table of the valve, or the analytic seed model.

    The table comes from ``args.tables`` (a :class:`valvelut.tables.TableProvider` the command line
    injects: ``--lut auto`` computes a missing table with the workflow), else from the file ``--lut``
    (default: the committed ``luts/<valve.name>.h5``, else the reference LUT), refused when it was computed for another geometry.  ``args.fill``
    (nearest / linear) fills failed CFD points along the stroke."""
    if getattr(args, "model", "lut") == "analytic":
        return AnalyticForceModel(cfg)
    tables = getattr(args, "tables", None)
    if tables is None:
        path = Path(args.lut) if args.lut else paths.committed_lut(cfg["valve"]["name"])
        if not path.is_file():
            raise DataFileError(f"{path}: LUT file not found (use --lut FILE or --model analytic)")
        tables = FileTables(path)
    lut = tables.table_for(cfg, fill=getattr(args, "fill", None))
    model = LutForceModel(lut, clamp=bool(getattr(args, "clamp", False)))
    check_fluid(cfg, model, model.clamp)  # an oil outside the envelope the table was derived for
    return model
