"""The declaration of every valve parameter: default, unit, bounds, meaning (``SCHEMA``).

``valvelut.config`` loads and checks valve files against it (and re-exports these names); ``describe``
is what ``valvelut config --schema`` prints.  Units: SI throughout (angles in degrees where the key
ends with ``_deg``); pressures are gauge [Pa] unless the unit says absolute.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from . import units

VALVE_FORMAT = 1  # the format this code writes, and the newest it reads (valvelut.config: the upgrade table)


@dataclass(frozen=True)
class Param:
    default: Any
    unit: str
    doc: str
    lo: float | None = None  # inclusive lower bound
    hi: float | None = None  # inclusive upper bound
    positive: bool = False  # strictly > 0
    kind: str = "float"  # float | int | str | bool | floats | choice | points
    choices: tuple = field(default_factory=tuple)
    kinds: tuple = field(default_factory=tuple)  # geometry keys: the geometry.kind values that use it (empty: all)


F, I, S, B, L, C, P, LA = "float", "int", "str", "bool", "floats", "choice", "points", "floats_any"  # noqa: E741 - kind codes of the table below

SCHEMA: dict[str, dict[str, Param]] = {
    "valve": {
        "name": Param("valve", "", "short name, used for result folders", kind=S),
        "description": Param("", "", "free text", kind=S),
        "format_version": Param(VALVE_FORMAT, "-", "valve-file format (a file without it is format 1); a file of a "
                                "newer format than this valvelut reads is refused (upgrade valvelut), one of a retired "
                                "format too (the message says how to upgrade the file)", lo=1, kind=I),
    },
    "fluid": {
        "density": Param(900.0, "kg/m3", "oil density", positive=True),
        "viscosity": Param(25e-6, "m2/s", "kinematic viscosity", positive=True),
        "bulk_modulus": Param(1.5e9, "Pa", "effective bulk modulus (lowered by entrained air)", positive=True),
        "vapour_pressure": Param(5e3, "Pa (absolute)", "vapour pressure, for the cavitation flag", lo=0.0),
        "atmospheric_pressure": Param(101325.0, "Pa (absolute)", "ambient pressure that gauge pressures refer to", positive=True),
        "air_fraction": Param(0.0, "-", "entrained (undissolved) air volume fraction at atmospheric pressure; lowers the effective bulk modulus (isothermal)", lo=0.0, hi=0.5),
        "viscosity_drift": Param(0.0, "-", "ln of the viscosity at the last measured row over the first: an oil "
                                 "temperature that drifts during a test, linear in the rows' order in the file "
                                 "(fluid.viscosity at the first; the closed loop's effect viscosity_drift)",
                                 lo=-3.0, hi=3.0),
    },
    "geometry": {
        # the family (docs/geometry_families.md); keys marked with kinds belong to those families only
        "kind": Param("cone", "", "geometry family: cone | multislope (N conical slopes, seed b's control element) | "
                      "ball | disc (flat disc, nozzle-flapper) | contour (the user's own poppet and body contours)",
                      kind=C, choices=("cone", "multislope", "ball", "disc", "contour")),
        "seat_diameter": Param(16e-3, "m", "inlet bore diameter d at the seat (the sharp seat edge); the cone's Cd is "
                               "referred to A(x) = pi d x", positive=True),
        "cone_half_angle_deg": Param(45.0, "deg", "poppet cone half angle, measured from the axis", lo=5.0, hi=85.0,
                                     kinds=("cone",)),
        "poppet_diameter": Param(22e-3, "m", "diameter of the cone base / poppet body / disc (multislope: a flat "
                                 "shoulder continues to it beyond the last slope)", positive=True,
                                 kinds=("cone", "multislope", "disc")),
        "slope_angles_deg": Param([60.0, 30.0, 60.0], "deg", "multislope: half angle of each slope (from the axis), "
                                  "from the tip outward", kind=LA, lo=1.0, hi=90.0, kinds=("multislope",)),
        "slope_lengths": Param([1.5e-3, 2.0e-3, 1.5e-3], "m", "multislope: axial length of each slope, from the tip "
                               "outward", kind=LA, positive=True, kinds=("multislope",)),
        "tip_diameter": Param(0.0, "m", "multislope: diameter of the flat tip where the first slope starts (0 = pointed)",
                              lo=0.0, kinds=("multislope",)),
        "ball_diameter": Param(20e-3, "m", "ball: ball diameter", positive=True, kinds=("ball",)),
        "poppet_contour": Param([], "m", "contour: the poppet's face as [[r, z], ...] points from the axis (or stem) "
                                "outward, at any height (it is lowered onto the body)", kind=P, kinds=("contour",)),
        "seat_contour": Param([], "m", "contour: the body as [[r, z], ...] points from the bore wall (first point: "
                              "r = bore radius) over the seat outward (extended down to the inlet plane and out to "
                              "the chamber wall)", kind=P, kinds=("contour",)),
        "poppet_contour_file": Param("", "", "contour: CSV (columns r, z with a unit: r_mm, z_mm or r_m, z_m; or plain "
                                     "r, z with geometry.contour_unit) or DXF (LINE/LWPOLYLINE/POLYLINE/ARC/SPLINE, "
                                     "x = r, y = z, units from $INSUNITS or geometry.contour_unit) holding the poppet "
                                     "face; relative to the valve file; read into poppet_contour", kind=S, kinds=("contour",)),
        "seat_contour_file": Param("", "", "contour: the same for the body contour (read into seat_contour)", kind=S,
                                   kinds=("contour",)),
        "contour_unit": Param("", "", "contour files: the length unit of files that do not declare one (m | mm | um | in); "
                              "a file without declared units is refused unless this is set", kind=C,
                              choices=("", "m", "mm", "um", "in"), kinds=("contour",)),
        "seat_type": Param("sharp", "", "seat: sharp (edge) | chamfer (a conical seat: seat_chamfer_width, "
                           "seat_chamfer_angle_deg) | land (a raised flat annulus: seat_land_width, seat_land_height)",
                           kind=C, choices=("sharp", "chamfer", "land"), kinds=("cone", "multislope", "ball", "disc")),
        "seat_chamfer_width": Param(0.0, "m", "chamfer: radial width of the conical seat face", lo=0.0, kinds=("cone", "multislope", "ball", "disc")),
        "seat_chamfer_angle_deg": Param(45.0, "deg", "chamfer: half angle of the conical seat face from the axis",
                                        lo=5.0, hi=85.0, kinds=("cone", "multislope", "ball", "disc")),
        "seat_land_width": Param(0.0, "m", "land: radial width of the flat seat land", lo=0.0, kinds=("cone", "multislope", "ball", "disc")),
        "seat_land_height": Param(1e-3, "m", "land: height of the land above the chamber floor", positive=True,
                                  kinds=("cone", "multislope", "ball", "disc")),
        "nose_length": Param(0.0, "m", "poppet nose: a cylinder (bore diameter - 2 nose_clearance) reaching this far "
                             "below the contact line at closure; the main flow starts when it clears the bore "
                             "(stroke > nose_length), before that the clearance leaks (0 = no nose)", lo=0.0,
                             kinds=("cone", "multislope", "disc", "contour")),
        "nose_clearance": Param(0.0, "m", "poppet nose: radial clearance between nose and bore", lo=0.0,
                                kinds=("cone", "multislope", "disc", "contour")),
        "stem_diameter": Param(0.0, "m", "balancing stem through the inlet (0 = plain poppet)", lo=0.0),
        "chamber_diameter": Param(32e-3, "m", "outlet chamber diameter", positive=True),
        "inlet_length": Param(16e-3, "m", "inlet bore length upstream of the seat plane", positive=True),
        "chamber_length": Param(20e-3, "m", "outlet chamber length above the seat plane", positive=True),
    },
    "poppet": {
        "mass": Param(0.01, "kg", "moving mass (poppet + 1/3 spring)", positive=True),
        "stroke_min": Param(0.0, "m", "seat stop", lo=0.0),
        "stroke_max": Param(1.0e-3, "m", "upper stop (max stroke)", positive=True),
        "restitution": Param(0.0, "-", "coefficient of restitution at the stops", lo=0.0, hi=1.0),
    },
    "spring": {
        "stiffness": Param(9150.0, "N/m", "spring rate k", lo=0.0),
        "preload": Param(150.0, "N", "spring force at x = 0", lo=0.0),
    },
    "damping": {
        "viscous": Param(50.0, "N s/m", "viscous damping coefficient c", lo=0.0),
    },
    "friction": {
        "static": Param(0.0, "N", "static (breakaway) dry friction FS; the steady up/down branches use it (breakaway curves)", lo=0.0),
        "dynamic": Param(0.0, "N", "dynamic (sliding) dry friction FD (transients only; <= friction.static)", lo=0.0),
    },
    "outlet": {
        "pressure": Param(0.0, "Pa (gauge)", "outlet/tank pressure", lo=-1e5),
        "line_resistance": Param(0.0, "Pa s2/m6", "outlet line: back pressure = line_resistance * Q^2 (effect back_pressure)", lo=0.0),
    },
    "hydraulics": {
        "volume": Param(1e-5, "m3", "oil volume upstream of the seat (capacity)", positive=True),
        "leakage_area": Param(1e-9, "m2", "leak area at the closed seat", lo=0.0),
        "leak_coefficient": Param(0.0, "m3/(s Pa)", "laminar bypass flow = leak_coefficient * (p_in - p_out) (effect leakage)", lo=0.0),
        "leak_discharge_coefficient": Param(0.61, "-", "discharge coefficient of the closed-seat leak area (orifice law)", positive=True),
    },
    "forces": {
        "discharge_coefficient": Param(0.61, "-", "analytic force model: constant Cd referred to the family's reference area "
                                       "(a cone: A(x) = pi d x, seed eq. 1)", positive=True, hi=1.0),
        "jet_angle_deg": Param(69.0, "deg", "analytic force model: constant jet angle to the axis (seed eqs. 4-5)", lo=0.0, hi=90.0),
        "jet_angle_model": Param("constant", "", "analytic force model: constant (forces.jet_angle_deg) | von_mises (Simscape fit "
                                 "of the jet angle vs opening, cones) | geometry (the family's jet angle: normal to the "
                                 "throat; 69 deg for a flat disc, docs/geometry_families.md)", kind=C,
                                 choices=("constant", "von_mises", "geometry")),
        "clearance": Param(1e-5, "m", "radial clearance c of the von Mises jet-angle fit alpha = 0.3663 + 0.8373 (1 - exp(-h / (1.848 c)))", positive=True),
        "switch_stroke": Param(0.2e-3, "m", "stroke where the flow force switches from seed eq. (4) to the momentum form", lo=0.0),
    },
    "uncertainty": {
        "mesh_study": Param("", "", "mesh-study JSON (valvelut study mesh) on this valve's mesh family: the GCI of the table's "
                            "mesh (mesh.refinement) goes into the LUT's per-point uncertainty; relative to the valve file; "
                            "empty = the iterative uncertainty only", kind=S),
        "path_study": Param("", "", "path-study JSON (valvelut study path) of this valve's table: where a point solved "
                            "from rest differs from the table's value (two steady states), the difference goes into "
                            "the LUT's per-point uncertainty; relative to the valve file; empty = none", kind=S),
        "fine_mesh_study": Param("", "", "mesh-study JSON with meshes finer than the table's (valvelut study mesh, e.g. "
                                 "refinements 4 / 2.83 / 2): the table mesh's difference from the finest mesh is a "
                                 "floor of the mesh uncertainty, max(GCI/2, |difference|), between the studied "
                                 "strokes; relative to the valve file; empty = none", kind=S),
        "model_study": Param("", "", "transient-study JSON (valvelut study transient, or several merged with valvelut "
                             "study merge) on the table's mesh: the steady model's difference from the laminar time "
                             "mean, interpolated in log gap Re, goes into the LUT's per-point uncertainty as a "
                             "rectangular half-width; relative to the valve file; empty = none", kind=S),
    },
    "sensor": {
        "stroke_offset": Param(0.0, "m", "reported stroke = true stroke + stroke_offset (effect stroke_offset)", lo=-1e-3, hi=1e-3),
        "stroke_gain": Param(1.0, "-", "reported stroke = stroke_gain x true stroke + stroke_offset (effect "
                             "stroke_gain)", lo=0.5, hi=2.0),
        "pressure_gain": Param(1.0, "-", "reported inlet pressure = pressure_gain x true + pressure_zero (the "
                               "transducer's gain error; effect pressure_gain)", lo=0.5, hi=2.0),
        "pressure_zero": Param(0.0, "Pa", "the pressure transducer's zero error (effect pressure_zero)",
                               lo=-1e7, hi=1e7),
        "flow_gain": Param(1.0, "-", "reported flow = flow_gain x true flow + flow_zero (the flow meter's gain "
                           "error; effect flow_gain)", lo=0.5, hi=2.0),
        "flow_zero": Param(0.0, "m3/s", "the flow meter's zero error (effect flow_zero)", lo=-1e-2, hi=1e-2),
        "pressure_lag": Param(0.0, "s", "time constant of the pressure reading's first-order lag (transducer and "
                              "anti-alias filter): time series only (effect pressure_lag)", lo=0.0, hi=0.1),
        "stroke_lag": Param(0.0, "s", "time constant of the stroke reading's first-order lag: time series only "
                            "(effect stroke_lag)", lo=0.0, hi=0.1),
        "stroke_skew": Param(0.0, "s", "the stroke channel is logged this much later than the pressure channel: "
                             "reported x(t) = x(t - stroke_skew); time series only (effect channel_skew)",
                             lo=-0.01, hi=0.01),
    },
    "sweep": {
        "strokes": Param([0.1e-3, 0.25e-3, 0.4e-3, 0.55e-3, 0.7e-3, 0.85e-3], "m", "poppet strokes of the CFD table; "
                         "[] = derived from [envelope] (geometric from the smallest resolvable stroke to "
                         "poppet.stroke_max, valvelut.envelope)", kind=L),
        "pressure_drops": Param([6e5, 9e5, 12e5, 15e5], "Pa", "pressure drops inlet-outlet of the CFD table; [] = derived "
                                "from [envelope] (geometric over the equivalent drops of every oil of the viscosity "
                                "range from envelope.min_open_pressure / margin to envelope.max_inlet_pressure x "
                                "margin, valvelut.envelope)", kind=L),
    },
    "network": {
        # a valve built from parts (valvelut.parts, docs/networks.md); empty keys: the relief valve of the sections above
        "inlet": Param("", "", "network: the source part the commands drive (a pressure part: --p-bar, a flow_source: "
                       "--q-lpm)", kind=S),
        "outlet": Param("", "", "network: the node whose pressure is the regulated output (p_out)", kind=S),
        "command": Param("", "", "network: the pressure part a hysteresis test sweeps (the command pressure)", kind=S),
        "friction_part": Param("", "", "network: the moving part whose friction the hysteresis and stability analyses "
                               "vary (empty: the first moving part)", kind=S),
        "load": Param("", "", "network: the fixed orifice a flow sweep opens and closes (the regulation characteristic "
                      "against flow); its flow is the output flow of the input transient", kind=S),
        "leakage": Param("", "", "network: the link whose flow is the leakage flow (a drain) of the input transient",
                         kind=S),
    },
    "envelope": {
        # the valve's working envelope; an empty sweep list is derived from it (valvelut.envelope)
        "rated_flow": Param(0.0, "m3/s", "rated (nominal) flow of the valve; 0 = no envelope stated", lo=0.0, hi=1.0),
        "max_inlet_pressure": Param(0.0, "Pa (gauge)", "highest inlet pressure the valve sees, transient overshoots "
                                    "included (outlet at 0 gauge: the highest pressure drop); 0 = not stated", lo=0.0, hi=1e9),
        "min_open_pressure": Param(0.0, "Pa (gauge)", "lowest inlet pressure at which the poppet is off the seat at the "
                                   "first CFD stroke (about the cracking pressure); 0 = not stated", lo=0.0, hi=1e9),
        "viscosity_min": Param(0.0, "m2/s", "lowest kinematic viscosity of the oils the valve meets (hottest, thinnest "
                               "oil); 0 = not stated", lo=0.0, hi=1e-2),
        "viscosity_max": Param(0.0, "m2/s", "highest kinematic viscosity of the oils the valve meets (coldest, thickest "
                               "oil); 0 = not stated", lo=0.0, hi=1e-2),
        "temperature": Param("", "", "free text: the oils and temperatures the viscosity range stands for "
                             "(e.g. ISO VG 32-46, 30-60 degC)", kind=S),
        "pressure_margin": Param(1.3, "-", "factor on max_inlet_pressure (and divisor of min_open_pressure) for "
                                 "overshoots and undershoots the envelope does not state", lo=1.0, hi=3.0),
        "min_cell_size": Param(2.5e-6, "m", "smallest cell the mesh may put across the gap: the first derived stroke "
                               "is the smallest whose gap holds mesh.cells_across_gap x mesh.refinement of them",
                               positive=True, hi=1e-3),
        "n_strokes": Param(8, "-", "number of derived strokes", lo=2, hi=40, kind=I),
        "n_pressure_drops": Param(6, "-", "number of derived pressure drops", lo=2, hi=40, kind=I),
    },
    "mesh": {
        "cells_across_gap": Param(10, "-", "cells across the gap at the smallest stroke (>= 10)", lo=4, kind=I),
        "refinement": Param(1.0, "-", "global refinement factor (mesh study)", positive=True),
        "chamber_scale": Param(1.0, "-", "factor on the chamber cell counts (blocks 4-5: radial, block 5: axial) on top of "
                               "mesh.refinement; < 1 coarsens the chamber, where the GCI of Cd and force is not decided, "
                               "and keeps the gap resolution", positive=True, hi=4.0),
        "wedge_angle_deg": Param(5.0, "deg", "wedge opening angle", lo=0.5, hi=10.0),
    },
    "solver": {
        "turbulence": Param("auto", "", "laminar | kOmegaSST | auto (by gap Reynolds number)", kind=C,
                            choices=("auto", "laminar", "kOmegaSST")),
        "re_turbulent": Param(2000.0, "-", "gap Reynolds number 2Q/(pi d nu) above which auto picks kOmegaSST", positive=True),
        "stop_rule": Param("mean", "", "mean: stop when the running mean of flow, dp and force is known to solver.sem_tolerance "
                           "(oscillating cases; valvelut.pipeline.study.run_case) | window: stop when the max-min spread over "
                           "solver.window falls below solver.tolerance (valvelut.pipeline.solve)", kind=C, choices=("mean", "window")),
        "initial_fields": Param("previous_dp", "", "previous_dp: each case after the first pressure drop of a stroke starts "
                                "from the previous one's solution scaled to its dp (the workflow chains the pressure drops "
                                "of a stroke; 3-5x fewer iterations) | neighbours: the same, and the first pressure drop of "
                                "a stroke starts from the previous (smaller) stroke's, copied cell by cell, where the two "
                                "strokes are within solver.neighbour_stroke_ratio | rest: every case from rest with the "
                                "inlet ramp",
                                kind=C, choices=("previous_dp", "neighbours", "rest")),
        "neighbour_stroke_ratio": Param(1.35, "-", "initial_fields = neighbours: largest stroke ratio x_i / x_(i-1) at which "
                                        "stroke i starts from stroke i-1 (measured on the reference valve: 1.22-1.27 cut "
                                        "the iterations 4-5x, 1.75 (0.1 -> 0.175 mm) made them 3x more)", lo=1.0),
        "coarse_start": Param(0.0, "-", "a case with no solution to start from (the first pressure drop of a stroke) "
                              "first runs on the same stroke's mesh at mesh.refinement times this factor (0.5: a "
                              "quarter of the cells) and starts from that solution interpolated (valvelut.pipeline.start); "
                              "0 = from rest", lo=0.0, hi=1.0),
        "sem_tolerance": Param(1e-3, "-", "relative standard error of the mean (autocorrelation-corrected) at which the mean rule stops", positive=True),
        "sem_tolerance_started": Param(0.0, "-", "stop_rule = mean: the sem_tolerance of a case started from another "
                                       "solution (scaled, mapped, morphed), 0 = solver.sem_tolerance; replayed on the 40 "
                                       "recorded cases of the reference sweep, 1.5e-3 stops them after 31 % fewer "
                                       "iterations with means within 0.17 % of those at 1e-3 (a cold start's slow "
                                       "transient needs the tighter one)", lo=0.0, hi=0.05),
        "max_iterations": Param(3000, "-", "iteration limit per case", lo=10, kind=I),
        "min_iterations": Param(100, "-", "iterations before convergence is judged", lo=1, kind=I),
        "min_iterations_started": Param(100, "-", "stop_rule = mean: iterations before convergence is judged in a case "
                                        "started from another solution (scaled, mapped, morphed: no pressure ramp, "
                                        "no cold-start transient, which min_iterations guards against); replayed on "
                                        "the reference sweep, 100 stopped chained cases 40-110 iterations earlier "
                                        "within 0.09 % of their means at 200", lo=1, kind=I),
        "window": Param(100, "-", "iterations in the settling window", lo=5, kind=I),
        "tolerance": Param(1e-3, "-", "relative spread of flow and force over the window to call a case settled", positive=True),
        "max_spread": Param(0.05, "-", "relative spread above which an unsettled case is marked failed", positive=True),
        "processes": Param(1, "-", "MPI ranks per case", lo=1, kind=I),
        "relax_U": Param(0.9, "-", "SIMPLEC under-relaxation factor of the U equation", positive=True, hi=2.0),
        "relax_p": Param(1.0, "-", "SIMPLEC relaxation factor of the p field", positive=True, hi=2.0),
        "relax_turbulence": Param(0.7, "-", "under-relaxation factor of the k and omega equations", positive=True, hi=2.0),
        "turbulence_intensity": Param(0.05, "-", "kOmegaSST inlet turbulence intensity", positive=True, hi=1.0),
        "turbulence_length_fraction": Param(0.07, "-", "kOmegaSST inlet mixing length as a fraction of seat_diameter", positive=True, hi=1.0),
        "ramp_iterations": Param(50, "-", "iterations over which the inlet pressure ramps from 1 % to dp (a sudden start from rest blows up SIMPLEC into a spurious state); 0 = no ramp", lo=0, kind=I),
        "p_relative_tolerance": Param(0.05, "-", "relTol of the GAMG pressure solve per SIMPLEC iteration (the case template's value)", positive=True, hi=0.9),
        "non_orthogonal_correctors": Param(1, "-", "SIMPLE nNonOrthogonalCorrectors (the blockMesh valve wedge has ~43 deg non-orthogonality)", lo=0, hi=5, kind=I),
        "timeout": Param(0.0, "s", "wall-clock limit per case: a case still running then is stopped (writeNow) and judged on its last window like one at max_iterations; 0 = none", lo=0.0),
        "max_imbalance": Param(0.5, "-", "relative flow imbalance |in-out|/in that, still growing over a window past min_iterations, marks divergence", positive=True),
    },
}

# Sections whose values change the CFD results (a change elsewhere reruns no CFD).
CFD_SECTIONS = ("fluid", "geometry", "sweep", "mesh", "solver")


def describe() -> list[dict]:
    """Schema as rows (for docs and `valvelut config --schema`): key, default, unit, doc, and the bounds
    :func:`resolve` enforces (``lo``/``hi``, None = none; ``lo_open``: strictly greater, for the keys that
    must be > 0; ``bounds`` as text, each element of a list), ``kind``, ``choices``, the geometry families
    a key belongs to (``kinds``) and the ``typical`` range outside which a bare ``--set`` value is warned
    about (valvelut.units)."""
    return [
        {"key": f"{s}.{k}", "default": p.default, "unit": p.unit, "doc": p.doc, "kind": p.kind,
         "lo": 0.0 if p.positive and p.lo is None else p.lo, "lo_open": p.positive and (p.lo is None or p.lo <= 0),
         "hi": p.hi, "hi_open": False, "bounds": bounds_text(p), "choices": list(p.choices), "kinds": list(p.kinds),
         "typical": list(units.typical(f"{s}.{k}", p.unit) or []) or None}
        for s, params in SCHEMA.items()
        for k, p in params.items()
    ]


def bounds_text(p: Param) -> str:
    """The bounds :func:`resolve` enforces on a value of ``p``, as text: "> 0", ">= -100000", "[0, 0.5]",
    "(0, 1]", "one of: ..."; "" when there are none."""
    if p.kind == C:
        return "one of: " + ", ".join(repr(c) for c in p.choices)
    lo_open = p.positive and (p.lo is None or p.lo <= 0)
    lo = 0.0 if lo_open else p.lo
    if lo is None and p.hi is None:
        return ""
    if p.hi is None:
        return f"{'>' if lo_open else '>='} {lo:g}"
    if lo is None:
        return f"<= {p.hi:g}"
    return f"{'(' if lo_open else '['}{lo:g}, {p.hi:g}]"
