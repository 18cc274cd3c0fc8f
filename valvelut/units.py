"""Units at the edge: ``--set`` values with a unit, and bare numbers that look like another unit.

Inside valvelut every value is SI in the unit its key declares in ``valvelut.config.SCHEMA``
(``Param.unit``: ``"Pa (gauge)"``, ``"m2/s"``, ``"N/m"``, ...).  At the edge a value may carry a unit:

- :func:`parse_value` reads ``--set`` text such as ``2bar``, ``46cSt``, ``21.3mm``, ``9.15N/mm``,
  ``0.9g/cm^3`` or ``20l/min`` with pint and converts it to the key's SI unit; a unit of the wrong
  dimension is a one-line :class:`~valvelut.errors.ConfigError` naming the key, the given unit and
  the expected one.  A bare number is taken as SI, as before.
- :func:`hint` flags a bare number far outside the usual range of its key (:func:`typical`, by the
  key's SI unit with a few keys of their own) and names the common engineering unit that brings it
  into range ("did you mean 2 bar?"); the caller warns (:func:`warn`) or adds it to its error.

Gauge and absolute: a pressure unit converts by its factor only (1 bar = 1e5 Pa, 1 psi = 6894.76 Pa),
never with an atmospheric offset.  A key keeps the meaning its schema unit states: ``outlet.pressure``
is gauge, so ``2bar`` is 2 bar gauge; ``fluid.vapour_pressure`` is absolute, so ``0.05bar`` is 0.05 bar
absolute.  Temperatures with an offset (``20degC``) convert to kelvin as pint defines them.

pint is heavy (about 0.5 s to build its registry): it is imported, and the registry built, only when a
value carries a unit or a bare value is out of range, so ``valvelut --help`` and plain loads stay light.
"""
from __future__ import annotations

import math
import re
import sys
from typing import Any

from .errors import ConfigError

_REGISTRY: list[Any] = []  # the one pint registry, built on first use

# names of the quantities a schema unit stands for (messages: "bar is a pressure, ... is a force [N]")
QUANTITIES = {
    "pressure": "Pa", "force": "N", "length": "m", "mass": "kg", "time": "s", "area": "m**2", "volume": "m**3",
    "kinematic viscosity": "m**2/s", "density": "kg/m**3", "volume flow": "m**3/s", "velocity": "m/s",
    "spring rate (force per length)": "N/m", "damping coefficient (force per velocity)": "N*s/m",
    "flow resistance": "Pa*s**2/m**6", "leak conductance": "m**3/(s*Pa)", "temperature": "K",
    "dimensionless number (or angle)": "dimensionless",
}

# The usual range of a bare value [SI], by the key's SI unit (schema unit without its annotation) ...
TYPICAL_BY_UNIT = {
    "Pa": (1e3, 1e8),  # 10 mbar .. 1000 bar
    "m": (1e-6, 1.0),  # a valve's diameters and lengths
    "m2/s": (1e-7, 1e-2),  # 0.1 .. 10,000 cSt
    "kg/m3": (500.0, 2500.0),  # liquids
    "N/m": (10.0, 1e8),  # 0.01 .. 100,000 N/mm
    "m3/s": (1e-7, 0.1),  # 0.006 .. 6000 l/min
    "m3": (1e-9, 0.1),  # 1 mm3 .. 100 l
}
# ... and by key where a key's quantity has a range of its own
TYPICAL_BY_KEY = {
    "fluid.bulk_modulus": (1e7, 1e11),
    "fluid.vapour_pressure": (1e-3, 1e6),
    "fluid.atmospheric_pressure": (5e4, 2e5),
    **{k: (1e-6, 0.05) for k in ("poppet.stroke_min", "poppet.stroke_max", "sweep.strokes", "forces.switch_stroke")},
    **{k: (1e-8, 1e-3) for k in ("geometry.nose_clearance", "forces.clearance", "sensor.stroke_offset",
                                 "envelope.min_cell_size")},
}
# the engineering units tried, in this order, for a bare value out of range
CANDIDATES = {
    "Pa": ("bar", "MPa", "kPa", "GPa"),
    "m": ("mm", "um"),
    "m2/s": ("cSt",),
    "kg/m3": ("g/cm^3",),
    "N/m": ("N/mm",),
    "m3/s": ("l/min",),
    "m3": ("cm^3", "l"),
}

_NUMBER = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*(.*?)\s*$")


def registry():
    """The pint unit registry (built once, on first use)."""
    if not _REGISTRY:
        import pint  # heavy: only when a unit is read

        _REGISTRY.append(pint.UnitRegistry())
    return _REGISTRY[0]


def si_name(unit: str) -> str:
    """A schema unit string without its annotation: ``"Pa (gauge)"`` -> ``"Pa"``, ``"-"`` -> ``""``."""
    base = re.sub(r"\s*\((absolute|gauge)\)\s*$", "", unit).strip()
    return "" if base in ("-", "") else base


def pint_unit(unit: str) -> str:
    """A schema unit string as pint reads it: ``"kg/m3"`` -> ``"kg/m**3"``, ``"N s/m"`` -> ``"N*s/m"``,
    ``"deg"`` -> ``"degree"``, ``"-"`` -> ``"dimensionless"``."""
    base = si_name(unit)
    if not base:
        return "dimensionless"
    if base == "deg":
        return "degree"
    base = re.sub(r"([A-Za-z])(\d+)", r"\1**\2", base)
    return re.sub(r"\s+", "*", base)


def quantity_name(dimensionality) -> str:
    """The name of a pint dimensionality ("pressure", ...), or its dimensions when it has none here."""
    ureg = registry()
    for name, unit in QUANTITIES.items():
        if ureg.Quantity(1.0, unit).dimensionality == dimensionality:
            return name
    return str(dimensionality)


def parse_value(key: str, text: str, unit: str) -> tuple[float, bool]:
    """(value in the key's SI unit, whether ``text`` was a bare number).  ``text`` is a number,
    optionally followed by a unit (``2bar``, ``2 bar``, ``46cSt``); a bare number is SI."""
    text = text.strip()
    try:
        return float(text), True
    except ValueError:
        pass
    m = _NUMBER.match(text)
    if not m or not m.group(2):
        raise ConfigError(f"--set {key}: expected a number (SI [{unit}], or with a unit, e.g. {example(unit)}), "
                          f"got {text!r}")
    number, given = float(m.group(1)), m.group(2)
    ureg = registry()
    import pint  # the registry above has imported it

    try:
        q = ureg.Quantity(number, given)
    except pint.UndefinedUnitError:
        raise ConfigError(f"--set {key}={text}: unknown unit {given!r} (expected a unit of [{unit}], "
                          f"e.g. {example(unit)})") from None
    except Exception:  # pint's parser raises several kinds (tokenizer, assertion, syntax) on malformed text
        raise ConfigError(f"--set {key}={text}: cannot read {given!r} as a unit (expected a unit of [{unit}], "
                          f"e.g. {example(unit)})") from None
    target = pint_unit(unit)
    try:
        value = float(f"{float(q.to(target).magnitude):.15g}")  # 0.9 g/cm^3 -> 900.0, not 899.9999999999999
    except pint.DimensionalityError:
        raise ConfigError(f"--set {key}={text}: {given} is {_article(quantity_name(q.dimensionality))}, {key} is "
                          f"{_article(quantity_name(ureg.Quantity(1.0, target).dimensionality))} [{unit}]") from None
    except Exception:  # e.g. an offset unit in a product (degC/s)
        raise ConfigError(f"--set {key}={text}: cannot convert {given!r} to [{unit}]") from None
    return value, False


def _article(name: str) -> str:
    return ("an " if name[:1] in "aeiou" else "a ") + name


def example(unit: str) -> str:
    """A unit the user may write for a key of SI unit ``unit`` (for messages)."""
    cands = CANDIDATES.get(si_name(unit))
    return "2" + (cands[0] if cands else si_name(unit).replace(" ", "*"))


def typical(key: str, unit: str) -> tuple[float, float] | None:
    """The usual range [SI] of a bare value of ``key`` (its magnitude; 0 is always usual), or None."""
    return TYPICAL_BY_KEY.get(key) or TYPICAL_BY_UNIT.get(si_name(unit))


def likely_unit(key: str, value: float, unit: str) -> str | None:
    """For a bare value far outside the usual range of ``key`` (:func:`typical`): the first common
    unit of the key's dimension (:data:`CANDIDATES`) that brings it into range, e.g. ``"bar"`` for
    ``outlet.pressure = 2``; None when the value is usual (or 0, or no such unit exists).  Pint is
    loaded only for a value out of range."""
    rng = typical(key, unit)
    if rng is None or isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
            or value == 0:
        return None
    lo, hi = rng
    if lo <= abs(value) <= hi:
        return None
    ureg = registry()
    target = pint_unit(unit)
    for cand in CANDIDATES.get(si_name(unit), ()):
        factor = float(ureg.Quantity(1.0, cand).to(target).magnitude)
        if lo <= abs(value) * factor <= hi:
            return cand
    return None


def hint(key: str, value: float, unit: str) -> str | None:
    """"outlet.pressure = 2 Pa: did you mean 2 bar?" for a bare value that looks like another unit
    (:func:`likely_unit`), else None."""
    cand = likely_unit(key, value, unit)
    return f"{key} = {value:g} {si_name(unit)}: did you mean {value:g} {cand}?" if cand else None


def implausible(raw: dict, schema: dict) -> list[str]:
    """The :func:`hint` of every number key of ``raw`` ({section: {key: value}}, as a valve file holds
    them) that looks like another unit (a list: its first such value); ``schema`` is
    ``valvelut.config.SCHEMA``."""
    out = []
    for section, values in raw.items():
        if not isinstance(values, dict) or not isinstance(schema.get(section), dict):
            continue
        for key, value in values.items():
            p = schema[section].get(key)
            if p is None or p.kind not in ("float", "floats", "floats_any"):
                continue
            hints = (hint(f"{section}.{key}", v, p.unit) for v in (value if isinstance(value, list) else [value]))
            out += [h for h in hints if h][:1]
    return out


def warn(msg: str) -> None:
    """A warning on stderr, one line: ``valvelut: warning: msg``."""
    print(f"valvelut: warning: {' '.join(str(msg).split())}", file=sys.stderr)
