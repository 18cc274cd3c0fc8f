"""Library of physical effects the closed loop can add to the lumped model.

An effect is *not* a correction term: it is a named set of **declared model parameters**
(``valvelut.config.SCHEMA`` keys) with bounds, a prior, the modes in which the data can identify
it, and the residual signature it produces. Applying an effect means writing those parameters
into the valve config; the model itself (``valvelut.lumped.steady`` / ``valvelut.lumped.transient``, owned by the
lumped-model code) honours them. So a fitted effect is a real part of the model: the valve file
written by ``valvelut loop --write-valve`` carries it, and ``valvelut simulate`` uses it.

| effect | parameters | physics |
|---|---|---|
| dry_friction | friction.static = friction.dynamic = F | Coulomb friction of the poppet guide: the force balance differs by +-F between the opening (up) and closing (down) branch, a loop of width 2F/A_eff in p (seed b).  The steady branches are breakaway curves (``valvelut.lumped.balance.branch_friction``: +-friction.static); the effect sets static = dynamic, so its one F is both the breakaway and the sliding force |
| back_pressure | outlet.line_resistance R | the outlet line/tank return is not at 0 bar: p_out = R Q^2 (turbulent line), so the inlet pressure rises with Q^2 |
| stroke_offset | sensor.stroke_offset s | the stroke sensor (seed a: screw turns x pitch) is not zeroed where flow starts: reported x = true x + s |
| preload_error | spring.preload F0 | the spring preload (set by a screw) is not the declared one: cracking pressure and the whole characteristic shift |
| spring_rate | spring.stiffness k | the spring's rate is not the declared one (tolerance of a wound spring, another spring fitted): the spring force k x grows faster or slower with the stroke (seed a's model: k = 9150 N/m) |
| leakage | hydraulics.leak_coefficient c | laminar bypass past the seat/guide: Q_leak = c (p_in - p_out), the seat passes Q - Q_leak |
| viscosity | fluid.viscosity nu | oil at another temperature: Cd changes through the gap Reynolds number 2Q/(pi d nu) of the LUT |
| entrained_air | fluid.bulk_modulus B | air in the oil lowers the effective bulk modulus: the upstream capacity V/B grows, the pressure builds up slower after a flow step (seed a, Fig. 13) |
| damping | damping.viscous c | viscous damping of the poppet (squeeze film, dashpot) other than declared: overshoot and decay of a step response (seed a, Table 1) |
| pressure_gain, pressure_zero | sensor.pressure_gain g, sensor.pressure_zero z | the pressure transducer's span and zero errors: reported p = g p + z |
| flow_gain, flow_zero | sensor.flow_gain g, sensor.flow_zero z | the flow meter's K-factor and zero errors: reported Q = g Q + z |
| stroke_gain | sensor.stroke_gain g | the stroke sensor's sensitivity: reported x = g x + s |
| viscosity_drift | fluid.viscosity_drift d | the oil's temperature drifts during the test: nu = nu0 exp(d s) along the rows' order |
| pressure_lag | sensor.pressure_lag tau | the pressure transducer and anti-alias filter: reported p through 1/(1 + s tau) (time series; prior 0.2 ms) |
| stroke_lag | sensor.stroke_lag tau | the stroke sensor's first-order lag (time series; prior 0.2 ms) |
| channel_skew | sensor.stroke_skew s | the stroke channel logged s later than the pressure channel (time series; prior 0.2 ms) |

Parameters are fitted in scaled coordinates ``u`` (``value = declared + scale*u`` for additive
parameters, ``value = declared * exp(scale*u)`` for log parameters); the prior is a Gaussian in
``u`` around 0 (= the declared value) with standard deviation ``prior_sd``, wide enough to matter
only when the data cannot decide.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from valvelut import config as vconfig
from valvelut.errors import ConfigError

MODES = ("spring", "held-stroke", "time")


@dataclass(frozen=True)
class EffectParam:
    key: str  # "section.name" in valvelut.config.SCHEMA
    unit: str
    transform: str = "add"  # "add": declared + scale*u ; "log": declared * exp(scale*u)
    lo: float | None = None  # absolute bounds of the physical value (SI)
    hi: float | None = None
    prior_sd: float = 10.0  # prior standard deviation in u
    also: tuple = ()  # further config keys set to the same value (e.g. friction.dynamic)

    def section_name(self):
        s, _, n = self.key.partition(".")
        return s, n

    def declared(self, cfg: dict) -> float:
        s, n = self.section_name()
        return float(cfg[s][n])


@dataclass(frozen=True)
class Effect:
    name: str
    params: tuple
    modes: tuple  # modes in which the data can identify it
    needs_branches: bool = False
    signature: str = ""
    physics: str = ""
    unit_label: str = ""  # how to print the size, e.g. "mm"
    label_factor: float = 1.0
    confounded: str = ""  # what else the data cannot tell it from (said in the reason when it is selected)

    @property
    def keys(self) -> list[str]:
        return [p.key for p in self.params]

    def scales(self, cfg: dict, ctx: dict) -> np.ndarray:
        """Typical sizes (one unit of u) from the data context, see :func:`scale_context`."""
        return np.array([_scale(self.name, p, cfg, ctx) for p in self.params])

    def values(self, cfg: dict, u, ctx: dict) -> dict:
        """Physical parameter values {config key: value} for scaled coordinates ``u``."""
        u = np.atleast_1d(np.asarray(u, float))
        sc = self.scales(cfg, ctx)
        out = {}
        for p, ui, si in zip(self.params, u, sc):
            base = p.declared(cfg)
            if p.transform == "log":
                v = base * float(np.exp(si * ui))
            else:
                v = base + si * ui
            if p.lo is not None:
                v = max(v, p.lo)
            if p.hi is not None:
                v = min(v, p.hi)
            out[p.key] = v
            for k in p.also:
                out[k] = v
        return out

    def bounds_u(self, cfg: dict, ctx: dict) -> tuple[np.ndarray, np.ndarray]:
        """Bounds in u equivalent to the physical bounds (and at most +-200 units)."""
        sc = self.scales(cfg, ctx)
        lo, hi = [], []
        for p, si in zip(self.params, sc):
            base = p.declared(cfg)
            if p.transform == "log":
                a = np.log(p.lo / base) / si if p.lo else -200.0
                b = np.log(p.hi / base) / si if p.hi else 200.0
            else:
                a = (p.lo - base) / si if p.lo is not None else -200.0
                b = (p.hi - base) / si if p.hi is not None else 200.0
            lo.append(max(a, -200.0))
            hi.append(min(b, 200.0))
        return np.array(lo), np.array(hi)

    def apply(self, cfg: dict, u, ctx: dict) -> dict:
        """A new resolved config with the effect's parameters at ``u``."""
        vals = self.values(cfg, u, ctx)
        if "friction.static" in vals and "friction.dynamic" not in vals:
            vals["friction.dynamic"] = min(vals["friction.static"], cfg["friction"]["dynamic"])
        return vconfig.apply_overrides(cfg, vals, f"effect {self.name}")

    def prior_sd(self) -> np.ndarray:
        return np.array([p.prior_sd for p in self.params])

    def identifiable(self, mode: str, has_branches: bool) -> tuple[bool, str]:
        if mode not in self.modes:
            if self.modes == ("time",):
                return False, ("changes only the transient (hydraulic capacity / poppet damping): static data carry "
                               "no information on it")
            why = {
                "held-stroke": "acts on the spring/poppet force balance, but in held-stroke (orifice) data the "
                               "stroke is imposed by a spacer, so no spring force enters the prediction",
                "spring": "changes only the transient, and static data carry no information on it",
                "time": "a static effect: identify it from static data (a step response is used for the "
                        "hydraulic capacity and the damping)",
            }[mode]
            return False, why
        if self.needs_branches and not has_branches:
            return False, ("needs both branches of a loop (direction up and down): on a single branch a dry "
                           "friction force is indistinguishable from a preload error")
        return True, ""

    def describe_change(self, cfg0: dict, vals: dict) -> dict:
        """Change of every parameter against the declared model: {key: {declared, fitted, change}}."""
        out = {}
        for p in self.params:
            d = p.declared(cfg0)
            v = vals[p.key]
            out[p.key] = {"declared": d, "fitted": v, "change": v - d,
                          "ratio": (v / d) if d else None, "unit": p.unit}
        return out


def scale_context(q, p, x) -> dict:
    """Data-based typical sizes used to scale the effect parameters."""
    q = np.asarray(q, float)
    p = np.asarray(p, float)
    x = np.asarray(x, float)
    pos = lambda a, fb: float(np.median(a[a > 0])) if np.any(a > 0) else fb  # noqa: E731
    return {"q_max": float(np.max(q)) if len(q) and np.max(q) > 0 else 1e-4,
            "q_med": pos(q, 1e-4), "p_med": pos(p, 1e6), "x_med": pos(x, 1e-4)}


def _scale(name: str, p: EffectParam, cfg: dict, ctx: dict) -> float:
    """One unit of u: about 1 % of the data's level (0.1 for log parameters)."""
    if p.transform == "log":
        return 0.1
    if p.key == "outlet.line_resistance":
        return 0.01 * ctx["p_med"] / ctx["q_max"] ** 2
    if p.key == "sensor.stroke_offset":
        return 0.01 * ctx["x_med"]
    if p.key == "spring.preload":
        return max(0.01 * p.declared(cfg), 0.1)
    if p.key == "hydraulics.leak_coefficient":
        return 0.01 * ctx["q_med"] / ctx["p_med"]
    if p.key == "friction.static":
        return max(0.005 * cfg["spring"]["preload"], 0.05)
    if p.key == "damping.viscous":
        return max(0.1 * p.declared(cfg), 1.0)
    if p.key == "fluid.viscosity_drift":
        return 0.1  # a 10 % change of the viscosity over the test
    if p.key in ("sensor.pressure_gain", "sensor.flow_gain", "sensor.stroke_gain"):
        return 0.01  # 1 %
    if p.key == "sensor.pressure_zero":
        return 0.01 * ctx["p_med"]
    if p.key == "sensor.flow_zero":
        return 0.01 * ctx["q_med"]
    if p.key in ("sensor.pressure_lag", "sensor.stroke_lag", "sensor.stroke_skew"):
        return 5e-5  # 50 us: a reading interval of a fast logger
    return max(abs(p.declared(cfg)) * 0.01, 1e-12)


LIBRARY: dict[str, Effect] = {}


def _add(e: Effect) -> None:
    LIBRARY[e.name] = e


_add(Effect(
    name="dry_friction",
    params=(EffectParam("friction.static", "N", lo=0.0, hi=500.0, prior_sd=200.0, also=("friction.dynamic",)),),
    modes=("spring",), needs_branches=True, unit_label="N",
    signature="branch-dependent: the up branch lies above the model and the down branch below it by about "
              "+-F/A_eff in pressure (a hysteresis loop of width 2F/A_eff, seed b); single-branch data show it only "
              "as a preload shift",
    physics="Coulomb friction of the poppet guide opposes the motion: opening needs F more, closing F less "
            "(friction.static = friction.dynamic = F)"))
_add(Effect(
    name="back_pressure",
    params=(EffectParam("outlet.line_resistance", "Pa s2/m6", lo=0.0, prior_sd=1000.0),),
    modes=("spring", "held-stroke"), unit_label="bar/(l/min)^2", label_factor=1e-5 / 6e4 ** 2,
    signature="inlet pressure above the model by an amount growing with Q^2 (zero at no flow); in spring mode the "
              "stroke is nearly unchanged",
    physics="the outlet line to the tank has a turbulent resistance: the valve's outlet sits at R Q^2 above the "
            "tank, which adds to the measured inlet gauge pressure"))
_add(Effect(
    name="stroke_offset",
    params=(EffectParam("sensor.stroke_offset", "m", lo=-1e-3, hi=1e-3, prior_sd=100.0),),
    modes=("spring", "held-stroke"), unit_label="mm", label_factor=1e3,
    signature="a constant stroke difference in mm: the relative x error falls like 1/x with flow; in held-stroke "
              "mode the predicted pressure error is largest at the smallest stroke (dp ~ 1/(x - s)^2)",
    physics="the stroke reading is not zeroed at the stroke where flow starts (seat contact, screw pitch count "
            "from a wrong zero): reported x = true x + s"))
_add(Effect(
    name="preload_error",
    params=(EffectParam("spring.preload", "N", lo=0.0, prior_sd=100.0),),
    modes=("spring",), unit_label="N",
    signature="pressure shifted by about dF0/A_seat at every flow (nearly constant relative p error), stroke shifted "
              "the other way by a small amount",
    physics="the spring preload (screw setting) differs from the declared one, which moves the cracking pressure"))
_add(Effect(
    name="spring_rate",
    params=(EffectParam("spring.stiffness", "N/m", transform="log", lo=1.0, hi=1e8, prior_sd=20.0),),
    modes=("spring",), unit_label="N/m",
    signature="pressure error growing with the stroke (dk x / A_seat, zero at cracking) and a stroke that grows "
              "slower (stiffer) or faster with the flow than the model's; a preload error shifts both at every flow",
    physics="the spring rate differs from the declared one (tolerance of a wound spring, another spring fitted, "
            "coils in contact): the spring force k x grows faster or slower with the stroke, the preload unchanged"))
_add(Effect(
    name="leakage",
    params=(EffectParam("hydraulics.leak_coefficient", "m3/(s Pa)", lo=0.0, prior_sd=1000.0),),
    modes=("spring", "held-stroke"), unit_label="(l/min)/bar", label_factor=6e4 * 1e5,
    signature="the seat passes less than the metered flow: stroke (spring mode) or pressure (held-stroke) below the "
              "model, relatively most at small flow where the bypass c dp is a larger share of Q",
    physics="laminar flow bypassing the seat through the guide clearance or a damaged seat, growing linearly with "
            "the pressure difference"))
_add(Effect(
    name="viscosity",
    params=(EffectParam("fluid.viscosity", "m2/s", transform="log", lo=1e-6, hi=1e-3, prior_sd=20.0),),
    modes=("spring", "held-stroke"), unit_label="cSt", label_factor=1e6,
    signature="error follows the Cd(Re) slope of the table: it changes with flow through the gap Reynolds number, "
              "most at small flow (low Re); no effect where Cd does not depend on Re",
    physics="oil at another temperature than declared: the gap Reynolds number 2Q/(pi d nu) and so Cd and the "
            "flow force change"))
_add(Effect(
    name="entrained_air",
    params=(EffectParam("fluid.bulk_modulus", "Pa", transform="log", lo=1e6, hi=5e9, prior_sd=40.0),),
    modes=("time",), unit_label="GPa", label_factor=1e-9,
    signature="after a flow step the pressure rises slower than the model (capacity V/B larger) and the poppet "
              "oscillation, if any, is slower; the static end points are unchanged",
    physics="entrained air bubbles lower the effective bulk modulus of the oil upstream of the seat (seed a, "
            "'1st order hydraulic capacity')"))
_add(Effect(
    name="damping",
    params=(EffectParam("damping.viscous", "N s/m", lo=0.0, hi=1e5, prior_sd=1000.0),),
    modes=("time",), unit_label="N s/m",
    signature="after a flow step the overshoot and decay of stroke and pressure differ from the model; static end "
              "points unchanged",
    physics="viscous damping of the poppet (oil film in the guide, squeeze film, dashpot) differs from declared"))

_add(Effect(
    name="pressure_gain",
    params=(EffectParam("sensor.pressure_gain", "-", lo=0.5, hi=2.0, prior_sd=5.0),),
    modes=("spring", "held-stroke"), unit_label="",
    signature="every pressure reading off by the same fraction (a constant relative p error at every flow), the "
              "stroke unchanged: a preload error shifts p by a constant amount and moves the stroke",
    physics="the pressure transducer's gain (span) is not its calibration's: reported p = g p (prior 5 % "
            "standard deviation)"))
_add(Effect(
    name="pressure_zero",
    params=(EffectParam("sensor.pressure_zero", "Pa", lo=-1e7, hi=1e7, prior_sd=20.0),),
    modes=("spring", "held-stroke"), unit_label="bar", label_factor=1e-5,
    signature="every pressure reading off by the same amount, the stroke unchanged (a preload error moves the "
              "stroke too; a back pressure grows with Q^2)",
    physics="the pressure transducer's zero is off (not zeroed at atmospheric, temperature drift of the bridge): "
            "reported p = p + z (prior 20 % of the median pressure)"))
_add(Effect(
    name="flow_gain",
    params=(EffectParam("sensor.flow_gain", "-", lo=0.5, hi=2.0, prior_sd=5.0),),
    modes=("spring", "held-stroke"), unit_label="",
    signature="the valve behaves as if every flow were off by the same fraction: p and x follow the model's "
              "characteristic at Q / g (on a spring the stroke moves most, held: dp ~ Q^2 by 2 (g - 1))",
    physics="the flow meter's gain (K-factor) is not its calibration's, e.g. for another oil viscosity: "
            "reported Q = g Q (prior 5 % standard deviation)",
    confounded="a flow meter gain g cannot be told from a discharge coefficient of the table off by the factor g "
               "(exactly with a held stroke, Q = Cd A sqrt(2 dp / rho); on the spring nearly, through the flow "
               "force): check the meter against a reference, or the table against a calibrated orifice, before "
               "taking either"))
_add(Effect(
    name="flow_zero",
    params=(EffectParam("sensor.flow_zero", "m3/s", lo=-1e-2, hi=1e-2, prior_sd=20.0),),
    modes=("spring", "held-stroke"), unit_label="l/min", label_factor=6e4,
    signature="the valve behaves as if every flow were off by the same amount: relatively largest at the "
              "smallest flow (like a leak, but of either sign and independent of the pressure)",
    physics="the flow meter's zero is off: reported Q = Q + z (prior 20 % of the median flow)"))
_add(Effect(
    name="stroke_gain",
    params=(EffectParam("sensor.stroke_gain", "-", lo=0.5, hi=2.0, prior_sd=5.0),),
    modes=("spring", "held-stroke"), unit_label="",
    signature="every stroke reading off by the same fraction (a constant relative x error), where an offset's "
              "relative error falls like 1/x",
    physics="the stroke sensor's gain (LVDT sensitivity, screw pitch) is not the declared one: reported x = g x + s "
            "(prior 5 % standard deviation)"))
_add(Effect(
    name="viscosity_drift",
    params=(EffectParam("fluid.viscosity_drift", "-", lo=-3.0, hi=3.0, prior_sd=10.0),),
    modes=("spring", "held-stroke"), unit_label="",
    signature="the error follows the order in which the rows were measured, not the flow: the first rows agree "
              "with the declared oil, later ones drift through the table's Cd(Re) (up and down branches at the "
              "same flow differ)",
    physics="the oil warms (or cools) during the test, so its viscosity changes from row to row: "
            "nu = nu0 exp(d s), s from 0 at the first row in the file to 1 at the last (prior: a factor e)"))
_add(Effect(
    name="pressure_lag",
    params=(EffectParam("sensor.pressure_lag", "s", lo=0.0, hi=0.01, prior_sd=4.0),),
    modes=("time",), unit_label="ms", label_factor=1e3,
    signature="the measured pressure lags the model after a flow step and its fast swings (the ringing) are smaller "
              "and later by about the time constant, the slow response and the static levels unchanged",
    physics="the pressure transducer and the data logger's anti-alias filter do not follow the pressure at once: "
            "a first-order lag of time constant tau (a prior of 0.2 ms standard deviation: transducers and "
            "kHz anti-alias filters)"))
_add(Effect(
    name="stroke_lag",
    params=(EffectParam("sensor.stroke_lag", "s", lo=0.0, hi=0.01, prior_sd=4.0),),
    modes=("time",), unit_label="ms", label_factor=1e3,
    signature="the measured stroke lags the model and its overshoot is smaller, the pressure unchanged",
    physics="the stroke sensor (LVDT demodulator, filter) responds with a first-order lag of time constant tau "
            "(prior 0.2 ms standard deviation)"))
_add(Effect(
    name="channel_skew",
    params=(EffectParam("sensor.stroke_skew", "s", lo=-2e-3, hi=2e-3, prior_sd=4.0),),
    modes=("time",), unit_label="ms", label_factor=1e3,
    signature="the stroke trace is shifted in time against the pressure trace by a constant delay: its errors "
              "follow the stroke's slope, the pressure unchanged",
    physics="the stroke and pressure channels are not sampled at the same instant (multiplexed logger, filters of "
            "different delay): reported x(t) = x(t - skew) (prior 0.2 ms standard deviation)"))

STATIC_EFFECTS = ("dry_friction", "back_pressure", "stroke_offset", "preload_error", "spring_rate", "leakage",
                  "viscosity")
TIME_EFFECTS = ("entrained_air", "damping")
SENSOR_TIME_EFFECTS = ("pressure_lag", "stroke_lag", "channel_skew")  # the instruments' dynamics (nuisances)
INSTRUMENT_EFFECTS = ("pressure_gain", "pressure_zero", "flow_gain", "flow_zero", "stroke_gain",
                      "viscosity_drift")  # the bench's static errors (candidates with --instruments)


STROKE_ONLY = ("stroke_offset", "stroke_gain", "stroke_lag", "channel_skew")  # effects on the stroke reading alone: invisible without a stroke column


INSTRUMENTS_NOTE = ("an error of the bench's instruments, a candidate with --instruments (off by default: in static "
                    "data it cannot be told from the valve's own effects, e.g. a pressure zero from a preload error "
                    "on p-Q data, a flow meter gain from a Cd scale of the table)")


def candidates(mode: str, has_branches: bool, names=None, has_x: bool = True,
               instruments: bool = False) -> tuple[list[Effect], list[dict]]:
    """Effects the data of this mode can identify, and the excluded ones with the reason.  The static
    instrument errors (:data:`INSTRUMENT_EFFECTS`) are candidates only with ``instruments`` or by name."""
    given = bool(names)
    names = list(names) if names else list(LIBRARY)
    ok, excluded = [], []
    for n in names:
        if n not in LIBRARY:
            raise ConfigError(f"--effects: unknown effect {n!r} (known: {', '.join(LIBRARY)})")
        e = LIBRARY[n]
        if n in INSTRUMENT_EFFECTS and not (instruments or given):
            excluded.append({"effect": n, "reason": INSTRUMENTS_NOTE})
            continue
        good, why = e.identifiable(mode, has_branches)
        if good and not has_x and n in STROKE_ONLY:
            good, why = False, ("changes only the stroke reading, and the data have no stroke column (x_mm): "
                                "a p-Q characteristic carries no information on it")
        if good:
            ok.append(e)
        else:
            excluded.append({"effect": n, "reason": why})
    return ok, excluded
