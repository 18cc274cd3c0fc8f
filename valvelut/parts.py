"""The parts a valve network is built from, and their parameters (``PART_KINDS``).

A valve file describes a network as named top-level tables with a ``kind`` (any name that is not a
section of ``valvelut.schema.SCHEMA``)::

    [diaphragm]                      # a moving part
    kind = "moving"
    mass = 0.05
    stroke_max = 1.5e-3
    [diaphragm.spring]               # sub-tables group the keys: diaphragm.spring.stiffness
    stiffness = 2.0e4
    preload = 600.0
    [diaphragm.pressures]            # node = area [m2]: that node's pressure pushes + (opening) on
    sense = 3.0e-4                   # the area (negative: pushes -); the node's volume grows by area * v
    [sensing_orifice]                # a link
    kind = "orifice"
    from = "branch"
    to = "pilot"
    part = "diaphragm"               # variable area pi d x of the part's stroke (else ``area``)

Every value is SI; the keys, units, defaults and bounds of each kind are declared below once and
shown by ``valvelut config --schema``.  ``valvelut.config`` checks the tables (``resolve_parts``) and
``valvelut.lumped.network`` builds the model from them.  Parameters are named by part:
``--set diaphragm.spring.stiffness=2.2e4``.  A valve file without parts is the relief valve of the
standard sections (its network is built from [poppet], [spring], [hydraulics], ...; docs/networks.md).
"""
from __future__ import annotations

import copy
from typing import Any

from .errors import ConfigError
from .schema import B, C, F, Param, S, bounds_text

# sub-table -> key -> Param, per kind; "" is the part's own table
PART_KINDS: dict[str, dict[str, dict[str, Param]]] = {
    "node": {"": {
        "volume": Param(1e-6, "m3", "liquid volume of the node (its capacity V / B_eff); 0 makes it an algebraic "
                        "junction (mass balance solved at every instant)", lo=0.0),
        "bulk_modulus": Param(0.0, "Pa", "bulk modulus of the liquid here (0 = fluid.bulk_modulus, lowered by "
                              "fluid.air_fraction)", lo=0.0),
        "wall_compliance": Param(0.0, "m3/Pa", "extra volume per pascal of a flexible wall (a hose, a diaphragm "
                                 "cavity), added to V / B_eff", lo=0.0),
        "pressure0": Param(float("nan"), "Pa (gauge)", "initial pressure of transients (nan = the steady state)",
                           kind=F),
    }},
    "pressure": {"": {
        "pressure": Param(0.0, "Pa (gauge)", "imposed pressure (a tank, the supply); the command's input "
                          "pressure replaces it at the network's inlet or command node", lo=-1e5),
    }},
    "flow_source": {"": {
        "into": Param("", "", "the node the flow enters", kind=S),
        "flow": Param(0.0, "m3/s", "imposed volume flow (the command's --q-lpm replaces it at the inlet)"),
    }},
    "moving": {
        "": {
            "mass": Param(0.01, "kg", "moving mass (+ 1/3 of its springs)", positive=True),
            "stroke_min": Param(0.0, "m", "lower stop", lo=0.0),
            "stroke_max": Param(1e-3, "m", "upper stop", positive=True),
            "restitution": Param(0.0, "-", "coefficient of restitution at the stops", lo=0.0, hi=1.0),
            "diaphragm_diameter": Param(0.0, "m", "diaphragm: clamped (outer) diameter D; with "
                                        "diaphragm_centre_diameter d its effective area is "
                                        "A_eff = pi (D^2 + D d + d^2) / 12 (0 = no diaphragm)", lo=0.0),
            "diaphragm_centre_diameter": Param(0.0, "m", "diaphragm: diameter d of its rigid centre", lo=0.0),
            "diaphragm_front": Param("", "", "diaphragm: the node whose pressure pushes + on A_eff", kind=S),
            "diaphragm_back": Param("", "", "diaphragm: the node whose pressure pushes - on A_eff (empty: the "
                                    "atmosphere, gauge 0)", kind=S),
            "diaphragm_stiffness": Param(0.0, "N/m", "diaphragm: its own membrane stiffness (adds to the spring)",
                                         lo=0.0),
        },
        "spring": {
            "stiffness": Param(0.0, "N/m", "spring rate k", lo=0.0),
            "preload": Param(0.0, "N", "spring force at the lower stop x = 0 (+ pushes - , closing); the set "
                             "point of an adjusting spring", kind=F),
        },
        "damping": {"viscous": Param(0.0, "N s/m", "viscous damping coefficient c", lo=0.0)},
        "friction": {
            "static": Param(0.0, "N", "static (breakaway) dry friction F_s (Borello stick/slip)", lo=0.0),
            "dynamic": Param(0.0, "N", "dynamic (sliding) dry friction F_d <= F_s", lo=0.0),
        },
        "pressures": {},  # node name -> area [m2] (free keys, checked against the nodes)
        "force": {"constant": Param(0.0, "N", "a constant external force (+ opens)", kind=F)},
    },
    "orifice": {"": {
        "from": Param("", "", "upstream node (a flow from -> to is positive; reverse flow is the same law, odd in dp)",
                      kind=S),
        "to": Param("", "", "downstream node", kind=S),
        "discharge_coefficient": Param(0.61, "-", "Cd of the orifice law Q = Cd A sqrt(2 dp / rho)", positive=True,
                                       hi=1.0),
        "area": Param(0.0, "m2", "fixed flow area (an orifice, a filter's equivalent area)", lo=0.0),
        "part": Param("", "", "moving part whose stroke x opens the orifice: A = area + pi diameter x_open, "
                      "x_open = clip(x - overlap, 0, stroke) (or stroke_max - x with opens = \"down\")", kind=S),
        "diameter": Param(0.0, "m", "diameter of the variable orifice (with part)", lo=0.0),
        "overlap": Param(0.0, "m", "stroke before the variable orifice opens", lo=0.0),
        "opens": Param("up", "", "with part: up (x opens it) | down (x closes it)", kind=C, choices=("up", "down")),
        "jet_angle_deg": Param(69.0, "deg", "with part: jet angle of the momentum flow force "
                               "rho Q^2 cos(theta) / (Cd A) on the part (closes it)", lo=0.0, hi=90.0),
        "flow_force": Param(False, "", "with part: apply that steady flow force to the part", kind=B),
        "leak_coefficient": Param(0.0, "m3/(s Pa)", "a laminar bypass K dp in parallel", lo=0.0),
    }},
    "lut_orifice": {"": {
        "from": Param("", "", "upstream node (the table's inlet side)", kind=S),
        "to": Param("", "", "downstream node (the table's outlet side)", kind=S),
        "part": Param("", "", "moving part whose stroke is the table's stroke; the table's force acts on it (+ opens)",
                      kind=S),
        "lut": Param("", "", "HDF5 LUT of this valve's geometry (relative to the valve file; empty = the valve's own "
                     "table, --lut)", kind=S),
        "reverse": Param("mirror", "", "rule for dp < 0: mirror (Q(-dp) = -Q(dp), the force of |dp| reversed, the "
                         "table's geometry run backwards as a stated approximation) | block (no reverse flow: a "
                         "check valve, Q = 0 and no force for dp < 0)", kind=C, choices=("mirror", "block")),
        "leakage_area": Param(0.0, "m2", "leak area at the closed seat (orifice law with Cd 0.61)", lo=0.0),
        "transient_flow_force": Param(False, "", "add the transient flow force -rho L dQ/dt on the part", kind=B),
        "damping_length": Param(0.0, "m", "the damping length L of the transient flow force", lo=0.0),
    }},
    "pipe": {"": {
        "from": Param("", "", "upstream node", kind=S),
        "to": Param("", "", "downstream node", kind=S),
        "length": Param(1.0, "m", "pipe length L", positive=True),
        "diameter": Param(0.01, "m", "inner diameter d", positive=True),
        "roughness": Param(0.0, "m", "wall roughness (Haaland; 0 = smooth: Blasius beyond laminar)", lo=0.0),
        "local_loss": Param(0.0, "-", "sum of local loss coefficients zeta (Idelchik): dp = zeta rho v^2 / 2", lo=0.0),
        "segments": Param(1, "-", "lumped segments N (inertia + friction each; N - 1 inner capacity nodes, half "
                          "a segment's volume added to each end node): N >= 10 per quarter wave resolves water "
                          "hammer", lo=1, kind="int"),
        "wall_compliance": Param(0.0, "1/Pa", "wall compliance per unit volume d/(E e) of a flexible pipe "
                                 "(1/B_eff = 1/B + this)", lo=0.0),
    }},
    "laminar_gap": {"": {
        "from": Param("", "", "upstream node", kind=S),
        "to": Param("", "", "downstream node", kind=S),
        "diameter": Param(0.01, "m", "gap mean diameter d", positive=True),
        "clearance": Param(10e-6, "m", "radial clearance h", positive=True),
        "length": Param(0.01, "m", "gap length l: Q = pi d h^3 dp / (12 mu l)", positive=True),
    }},
}

LINK_KINDS = ("orifice", "lut_orifice", "pipe", "laminar_gap")
NODE_KINDS = ("node", "pressure", "flow_source")


def kinds_text() -> str:
    return ", ".join(PART_KINDS)


def resolve_parts(raw_parts: dict[str, dict], source: str, check_value) -> dict[str, dict]:
    """Each part table with its kind's defaults filled in and every value checked by ``check_value(section,
    key, param, value)`` (config's value rules; ``valvelut.config.resolve`` passes them)."""
    out: dict[str, dict] = {}
    for name, table in raw_parts.items():
        if not isinstance(table, dict):
            raise ConfigError(f"{source}: [{name}] must be a table, got {table!r}")
        kind = table.get("kind")
        if kind not in PART_KINDS:
            raise ConfigError(f"{source}: [{name}] has kind {kind!r}; a part's kind is one of {kinds_text()}")
        decl = PART_KINDS[kind]
        part: dict[str, Any] = {"kind": kind}
        for sub, params in decl.items():
            target = part if sub == "" else part.setdefault(sub, {})
            for k, p in params.items():
                target[k] = copy.deepcopy(p.default)
        for key, value in table.items():
            if key == "kind":
                continue
            if isinstance(value, dict) and key in decl and key != "":
                subdecl = decl[key]
                for k, v in value.items():
                    if key == "pressures":
                        part[key][k] = check_value(f"{name}.{key}", k, Param(0.0, "m2", "area"), v)
                        continue
                    if k not in subdecl:
                        raise ConfigError(f"{source}: unknown key {name}.{key}.{k} (a {kind} part has "
                                          f"{', '.join(f'{key}.' + s for s in subdecl) or 'no keys there'})")
                    part[key][k] = check_value(f"{name}.{key}", k, subdecl[k], v)
            elif key in decl[""]:
                part[key] = check_value(name, key, decl[""][key], value)
            else:
                known = [k for k in decl[""]] + [f"{s}.*" for s in decl if s]
                raise ConfigError(f"{source}: unknown key {name}.{key} (a {kind} part has {', '.join(known)})")
        out[name] = part
    check_references(out, source)
    return out


def check_references(parts: dict[str, dict], source: str) -> None:
    """Every node, part and link a part names exists and has the right kind (one line naming the key)."""
    nodes = {n for n, p in parts.items() if p["kind"] in ("node", "pressure")}
    moving = {n for n, p in parts.items() if p["kind"] == "moving"}

    def need(name: str, key: str, value: str, among: set, what: str, optional: bool = False) -> None:
        if (value or not optional) and value not in among:
            raise ConfigError(f"{source}: {name}.{key} = {value!r} is not a {what} of this valve "
                              f"(its {what}s: {', '.join(sorted(among)) or 'none'})")

    for name, p in parts.items():
        kind = p["kind"]
        if kind in LINK_KINDS:
            need(name, "from", p["from"], nodes, "node")
            need(name, "to", p["to"], nodes, "node")
            if p["from"] == p["to"]:
                raise ConfigError(f"{source}: {name} joins node {p['from']!r} to itself")
            if "part" in p:
                need(name, "part", p["part"], moving, "moving part", optional=kind != "lut_orifice")
            if kind == "orifice" and p["part"] and p["diameter"] <= 0:
                raise ConfigError(f"{source}: {name}.diameter must be > 0 for a variable orifice (part = {p['part']!r})")
            if kind == "orifice" and not p["part"] and p["area"] <= 0 and p["leak_coefficient"] <= 0:
                raise ConfigError(f"{source}: {name}.area must be > 0 (a fixed orifice)")
        elif kind == "flow_source":
            need(name, "into", p["into"], nodes, "node")
        elif kind == "moving":
            for node in p["pressures"]:
                need(name, "pressures", node, nodes, "node")
            need(name, "diaphragm_front", p["diaphragm_front"], nodes, "node", optional=True)
            need(name, "diaphragm_back", p["diaphragm_back"], nodes, "node", optional=True)
            if p["stroke_max"] <= p["stroke_min"]:
                raise ConfigError(f"{source}: {name}.stroke_max must exceed {name}.stroke_min")
            if p["friction"]["dynamic"] > p["friction"]["static"]:
                raise ConfigError(f"{source}: {name}.friction.dynamic must be <= {name}.friction.static")


def check_network(network: dict, parts: dict[str, dict], source: str) -> None:
    """The [network] keys name parts of the right kind (one line naming the key)."""
    if not parts:
        return
    want = {"inlet": ("pressure", "flow_source"), "outlet": ("node", "pressure"), "command": ("node", "pressure"),
            "friction_part": ("moving",), "load": ("orifice",),
            "leakage": ("orifice", "lut_orifice", "pipe", "laminar_gap")}
    for key, kinds in want.items():
        name = network.get(key, "")
        if name and (name not in parts or parts[name]["kind"] not in kinds):
            among = sorted(n for n, p in parts.items() if p["kind"] in kinds)
            raise ConfigError(f"{source}: network.{key} = {name!r} is not a {' or '.join(kinds)} part of this valve "
                              f"(those: {', '.join(among) or 'none'})")


def param_of(kind: str, path: list[str]) -> Param | None:
    """The declaration of ``name.sub.key`` inside a part of ``kind`` (path = [sub, key] or [key])."""
    decl = PART_KINDS.get(kind, {})
    if len(path) == 1:
        return decl.get("", {}).get(path[0])
    if len(path) == 2:
        if path[0] == "pressures" and "pressures" in decl:
            return Param(0.0, "m2", "area on which that node's pressure pushes")
        return decl.get(path[0], {}).get(path[1])
    return None


def describe_parts() -> list[dict]:
    """Rows of every part kind's keys, for ``valvelut config --schema`` (key = <part>.<sub>.<key>)."""
    rows: list[dict[str, Any]] = []
    for kind, decl in PART_KINDS.items():
        rows.append({"key": f"<{kind}>.kind", "default": kind, "unit": "", "kind": "str",
                     "doc": f"a part of kind {kind}", "bounds": "", "part_kind": kind})
        for sub, params in decl.items():
            if sub == "pressures":
                rows.append({"key": f"<{kind}>.pressures.<node>", "default": None, "unit": "m2", "kind": "float",
                             "doc": "area on which the node's pressure pushes + (negative: -); the node's volume grows "
                                    "by area * v", "bounds": "", "part_kind": kind})
            for k, p in params.items():
                rows.append({"key": f"<{kind}>." + (f"{sub}.{k}" if sub else k), "default": p.default,
                             "unit": p.unit, "doc": p.doc, "kind": p.kind, "bounds": bounds_text(p),
                             "choices": list(p.choices), "part_kind": kind})
    return rows
