"""Does a CFD table cover the oil of a valve's envelope?  (``valvelut.envelope`` derives the table.)

A table computed for the oil nu_lut, rho_lut is read for another oil at the equivalent pressure drop
dp' = dp (rho_lut / rho) (nu_lut / nu)^2 (``valvelut.lumped.forces``, ``LutForceModel``).  A table
whose pressure drops were derived from its valve's envelope promises that every drop of the envelope
(``envelope.min_open_pressure / pressure_margin`` .. ``max_inlet_pressure * pressure_margin``) maps
into it for every oil of the envelope's viscosity range.  :func:`check_fluid` holds a command to that
before it runs: the oil of the command's valve (``fluid.viscosity``, e.g. ``--set
fluid.viscosity=...``) must lie in the viscosities the table covers over those drops, or the command
refuses (``OutOfTableError``, one line naming the viscosity, the range and what to do); with
``--clamp`` it warns on stderr and the queries outside are clamped, counted and marked.  Tables listed
by hand (not derived) are held only at each query.
"""
from __future__ import annotations

import sys

from valvelut import envelope
from valvelut.errors import OutOfTableError
from valvelut.valve import REBUILD


def covered_viscosities(cfg: dict, model) -> tuple[float, float, float, float] | None:
    """(nu_lo, nu_hi, p_lo, p_hi): the viscosities [m2/s] of the oils whose drops p_lo..p_hi [Pa] (the
    envelope's, with its margin) the table of ``model`` covers; None when there is nothing to check
    (no table, no envelope stated, or a table whose drops are not the envelope's derivation: the
    table's own envelope, or the command's valve's when the table's valve states none)."""
    lut_cfg = getattr(model, "valve", None)
    if not isinstance(lut_cfg, dict) or not envelope.stated(cfg):
        return None
    if not envelope.stated(lut_cfg):  # a table written before its valve stated an envelope: the command's
        lut_cfg = {**lut_cfg, "envelope": cfg["envelope"]}
    if "pressure_drops" not in envelope.derived_lists(lut_cfg):
        return None
    env = cfg["envelope"]
    p_lo = env["min_open_pressure"] / env["pressure_margin"]
    p_hi = env["max_inlet_pressure"] * env["pressure_margin"]
    rho_ratio = model.density_lut / cfg["fluid"]["density"]
    lo, hi = envelope.coverage(model.dp_range, model.viscosity_lut, rho_ratio, p_lo, p_hi)
    return lo, hi, p_lo, p_hi


def check_fluid(cfg: dict, model, clamp: bool = False) -> None:
    """Refuse (or, with ``clamp``, warn about) an oil outside the table's coverage (module doc)."""
    cov = covered_viscosities(cfg, model)
    if cov is None:
        return
    lo, hi, p_lo, p_hi = cov
    nu = cfg["fluid"]["viscosity"]
    if lo * (1 - 1e-9) <= nu <= hi * (1 + 1e-9):
        return
    p0, p1 = model.dp_range
    msg = (f"fluid.viscosity {nu:g} m2/s ({nu * 1e6:.4g} cSt) is outside the oils this table covers over the "
           f"envelope's {p_lo / 1e5:.3g}..{p_hi / 1e5:.3g} bar: {lo * 1e6:.3g}..{hi * 1e6:.3g} cSt (table "
           f"{p0 / 1e5:g}..{p1 / 1e5:g} bar at {model.viscosity_lut * 1e6:.4g} cSt); widen "
           f"envelope.viscosity_min/viscosity_max in the valve file to cover it (with sweep.pressure_drops = [] the "
           f"drops are derived from them) and {REBUILD} (or --lut auto); or use --model analytic, or --clamp")
    if not clamp:
        raise OutOfTableError(msg)
    print(f"valvelut: warning: {msg}", file=sys.stderr)
