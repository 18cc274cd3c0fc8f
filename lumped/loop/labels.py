"""Formatting shared by the loop's prose, console and Markdown summaries."""
from __future__ import annotations

import math


def open_note(pu: dict) -> str:
    """Note on an interval whose end leaves the CFD table (see :func:`valvelut.lumped.loop.fit.param_intervals`)."""
    sides = pu.get("open") or []
    if not sides:
        return ""
    return (f"; open {' and '.join(sides)}: there the model leaves the CFD table and stops responding, so the data "
            f"do not bound the size on that side")


def pct(v, digits: int = 3) -> str:
    """A percentage for a message, or n/a (e.g. x figures of data without a stroke column)."""
    return "n/a" if v is None or not math.isfinite(v) else f"{v:.{digits}f}"


def fmt_ms(v) -> str:
    return "none" if v is None else f"{v:.3g} ms"


def size_label(e, cfg0, vals) -> str:
    """The fitted size of effect ``e`` in words, against the declared value."""
    parts = []
    for p in e.params:
        v = vals[p.key]
        d = p.declared(cfg0)
        if e.name == "viscosity":
            parts.append(f"nu = {v * 1e6:.4g} cSt (declared {d * 1e6:.4g} cSt)")
        elif e.name == "entrained_air":
            parts.append(f"B_eff = {v / 1e9:.4g} GPa (declared {d / 1e9:.4g} GPa)")
        elif e.name == "stroke_offset":
            parts.append(f"stroke offset {v * 1e3:+.4f} mm")
        elif e.name == "back_pressure":
            parts.append(f"line resistance {v:.4g} Pa s2/m6 ({v * (60e-3 / 60) ** 2 / 1e5:.4g} bar at 60 l/min)")
        elif e.name == "leakage":
            parts.append(f"leak coefficient {v:.4g} m3/(s Pa) ({v * 1e6 * 6e4:.4g} l/min at 10 bar)")
        elif e.name == "preload_error":
            parts.append(f"preload {v:.4g} N (declared {d:.4g} N, {v - d:+.3g} N)")
        elif e.name == "spring_rate":
            parts.append(f"spring rate {v:.5g} N/m (declared {d:.5g} N/m, x {v / d:.3g})")
        elif e.name == "dry_friction":
            parts.append(f"friction {v:.4g} N")
        elif e.name == "damping":
            parts.append(f"damping {v:.4g} N s/m (declared {d:.4g})")
        elif e.name == "viscosity_drift":
            parts.append(f"viscosity x {math.exp(v):.4g} from the first row to the last (drift {v:+.4g})")
        elif e.unit_label:  # in the effect's own unit (ms, bar, l/min, ...)
            f = e.label_factor
            parts.append(f"{p.key} = {v * f:.4g} {e.unit_label} (declared {d * f:.4g} {e.unit_label})")
        elif p.unit == "-" and d != 0:  # a gain
            parts.append(f"{p.key} = {v:.5g} (declared {d:.5g}, {100 * (v / d - 1):+.2f} %)")
        else:
            parts.append(f"{p.key} = {v:.6g} {p.unit}")
    return ", ".join(parts)
