"""Build a valve's network: its own parts, or the relief valve of the standard sections as parts.

    relief_parts(cfg, inlet="flow") -> the parts table of the relief valve of [poppet], [spring], [damping],
        [friction], [hydraulics], [outlet] (the names the relief valve always had):
            supply (flow_source into inlet) -> inlet (node: hydraulics.volume) -> seat (lut_orifice, part
            poppet; + the closed seat's leak and the bypass: leak, an orifice) -> outlet (pressure
            outlet.pressure; with outlet.line_resistance a junction port and a quadratic line);
            inlet="pressure": the inlet is a pressure part (an imposed inlet pressure), without supply
    network(cfg, model, tables=None, relief_inlet="flow") -> Network   (model: the force model of the valve's own
        table, used by every lut_orifice without its own ``lut`` file; ``tables``: loader of a named table file;
        ``relief_inlet``: relief_parts' ``inlet`` for a valve file without parts)
    is_network(cfg) -> bool                     the valve file describes its own parts
"""
from __future__ import annotations

import copy
import math

from valvelut import parts as parts_decl
from valvelut.errors import ConfigError

from ..forces import adapt
from .model import Network


def is_network(cfg: dict) -> bool:
    return bool(cfg.get("parts"))


def _defaults(kind: str) -> dict:
    out = {"kind": kind}
    for sub, params in parts_decl.PART_KINDS[kind].items():
        target = out if sub == "" else out.setdefault(sub, {})
        for k, p in params.items():
            target[k] = copy.deepcopy(p.default)
    return out


def relief_parts(cfg: dict, inlet: str = "flow") -> dict:
    """The relief valve of the standard sections as network parts (see module doc)."""
    if inlet not in ("flow", "pressure"):
        raise ConfigError(f"relief_parts: inlet must be flow or pressure, got {inlet!r}")
    pop, sp, h, o = cfg["poppet"], cfg["spring"], cfg["hydraulics"], cfg["outlet"]
    poppet = _defaults("moving")
    poppet.update(mass=pop["mass"], stroke_min=pop["stroke_min"], stroke_max=pop["stroke_max"],
                  restitution=pop["restitution"])
    poppet["spring"].update(stiffness=sp["stiffness"], preload=sp["preload"])
    poppet["damping"]["viscous"] = cfg["damping"]["viscous"]
    poppet["friction"].update(static=cfg["friction"]["static"], dynamic=cfg["friction"]["dynamic"])
    outlet = _defaults("pressure")
    outlet["pressure"] = o["pressure"]
    down = "outlet"
    if inlet == "pressure":
        out = {"poppet": poppet, "inlet": _defaults("pressure"), "outlet": outlet}
    else:
        node = _defaults("node")
        node["volume"] = h["volume"]
        supply = _defaults("flow_source")
        supply["into"] = "inlet"
        out = {"poppet": poppet, "supply": supply, "inlet": node, "outlet": outlet}
    if o["line_resistance"] > 0:  # back pressure R Q|Q|: an orifice of Cd A sqrt(2/rho) = 1/sqrt(R)
        port = _defaults("node")
        port["volume"] = 0.0
        line = _defaults("orifice")
        cd = 1.0
        line.update({"from": "port", "to": "outlet", "discharge_coefficient": cd,
                     "area": 1.0 / (cd * math.sqrt(2.0 * o["line_resistance"] / cfg["fluid"]["density"]))})
        out.update(port=port, line=line)
        down = "port"
    seat = _defaults("lut_orifice")
    seat.update({"from": "inlet", "to": down, "part": "poppet"})
    out["seat"] = seat
    if h["leakage_area"] > 0 or h["leak_coefficient"] > 0:
        leak = _defaults("orifice")
        leak.update({"from": "inlet", "to": down, "discharge_coefficient": h["leak_discharge_coefficient"],
                     "area": h["leakage_area"], "leak_coefficient": h["leak_coefficient"]})
        if leak["area"] <= 0:
            leak["area"] = 0.0
        out["leak"] = leak
    return out


def network(cfg: dict, model=None, load_table=None, relief_inlet: str = "flow") -> Network:
    """The network of ``cfg`` (its own parts, else the relief valve's), with the force models of its tables."""
    c = cfg
    if not is_network(cfg):
        c = dict(cfg)
        c["parts"] = relief_parts(cfg, relief_inlet)
        c["network"] = dict(cfg["network"], inlet="supply" if relief_inlet == "flow" else "inlet", outlet="inlet",
                            friction_part="poppet")
    models = {}
    for name, p in c["parts"].items():
        if p["kind"] != "lut_orifice":
            continue
        if p["lut"]:
            if load_table is None:
                raise ConfigError(f"{name}.lut = {p['lut']!r}: no table loader given")
            models[name] = adapt(load_table(p["lut"]), cfg)
        elif model is not None:
            models[name] = adapt(model, cfg)
        else:
            raise ConfigError(f"{name}: a lut_orifice needs a table: give {name}.lut or --lut")
    net = Network(c, models)
    net.spec = c["network"]
    return net
