"""Valve files: loading, checking, ``--set`` overrides, the CFD hash, writing.

A valve definition is a TOML file (``cases/*.toml``) with sections; every
parameter is declared once with its default, unit, bounds and meaning in
``valvelut.schema`` (re-exported here: ``config.SCHEMA``).  Loading fills in defaults, checks every value, and refuses unknown keys, so
the rest of the code can rely on ``cfg["spring"]["stiffness"]`` being a finite
float in N/m.

All quantities are SI (angles in degrees where the key ends with ``_deg``).
Pressures are gauge [Pa] unless the key says ``absolute``.
"""
from __future__ import annotations

import copy
import hashlib
import json
import math
import tomllib
from pathlib import Path
from typing import Any

from . import contourfile, envelope, parts, paths, studyfiles, units
from .errors import ConfigError
from .io import atomic_write
from .schema import CFD_SECTIONS, LA, SCHEMA, VALVE_FORMAT, B, C, F, I, L, P, Param, S, bounds_text, describe  # noqa: F401 - the declaration lives in valvelut.schema; config re-exports it
from .studyfiles import UNCERTAINTY_FILES  # noqa: F401 - part of this API
from .studyfiles import check as check_study_files  # noqa: F401 - part of this API
from .valve import Valve

REFERENCE_VALVE = paths.reference_valve()
REFERENCE_LUT = paths.reference_lut()

# Valve-file format (key valve.format_version; a file without it is format 1).  A change that an
# older file cannot be read under (a key renamed, a unit changed) raises VALVE_FORMAT by one; a format no
# longer read moves VALVE_FORMAT_OLDEST up and gets a line in VALVE_FORMAT_UPGRADES saying how to
# bring such a file to VALVE_FORMAT.
VALVE_FORMAT_OLDEST = 1  # the oldest format it still reads
VALVE_FORMAT_UPGRADES: dict[int, str] = {}  # retired format -> how to upgrade a file of it (none yet)




def _check_value(section: str, key: str, p: Param, value: Any) -> Any:
    name = f"{section}.{key}"
    if p.kind == S:
        if not isinstance(value, str):
            raise ConfigError(f"{name}: expected text, got {value!r}")
        return value
    if p.kind == C:
        if value not in p.choices:
            raise ConfigError(f"{name}: {value!r} is not one of {', '.join(p.choices)}")
        return value
    if p.kind == B:
        if not isinstance(value, bool):
            raise ConfigError(f"{name}: expected true/false, got {value!r}")
        return value
    if p.kind == P:
        return _check_points(name, value)
    if p.kind in (L, LA):
        if section == "sweep" and isinstance(value, (list, tuple)) and len(value) == 0:
            return []  # derived from [envelope] (valvelut.envelope.derive_sweep)
        if not isinstance(value, (list, tuple)) or len(value) == 0:
            raise ConfigError(f"{name}: expected a non-empty list of numbers, got {value!r}")
        out = [_check_number(f"{name}[{i}]", p, v) for i, v in enumerate(value)]
        if p.kind == L and any(b <= a for a, b in zip(out, out[1:])):
            raise ConfigError(f"{name}: values must be strictly increasing, got {out}")
        return out
    return _check_number(name, p, value)


def _check_points(name: str, value: Any) -> list[list[float]]:
    """A contour: [[r, z], ...] of finite numbers [m] (empty = not given)."""
    if not isinstance(value, (list, tuple)):
        raise ConfigError(f"{name}: expected a list of [r, z] points, got {value!r}")
    out = []
    for i, pt in enumerate(value):
        if not isinstance(pt, (list, tuple)) or len(pt) != 2:
            raise ConfigError(f"{name}[{i}]: expected an [r, z] pair, got {pt!r}")
        r, z = (_check_number(f"{name}[{i}]", Param(0.0, "m", ""), v) for v in pt)
        if r < 0:
            raise ConfigError(f"{name}[{i}]: r must be >= 0 m, got {r!r}")
        out.append([float(r), float(z)])
    return out


def _check_number(name: str, p: Param, value: Any) -> float | int:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f"{name}: expected a number, got {value!r}")
    try:
        v = float(value)
    except OverflowError:  # a TOML integer beyond the float range
        raise ConfigError(f"{name}: must be finite, got an integer of {len(str(abs(value)))} digits") from None
    if not math.isfinite(v):
        raise ConfigError(f"{name}: must be finite, got {value!r}")
    if p.kind == I:
        if v != int(v):
            raise ConfigError(f"{name}: expected an integer, got {value!r}")
        v = int(v)
    if p.positive and v <= 0:
        raise ConfigError(f"{name}: must be > 0 [{p.unit}], got {value!r}")
    if p.lo is not None and v < p.lo:
        raise ConfigError(f"{name}: must be >= {p.lo:g} [{p.unit}], got {value!r}")
    if p.hi is not None and v > p.hi:
        raise ConfigError(f"{name}: must be <= {p.hi:g} [{p.unit}], got {value!r}")
    return v


def defaults() -> dict:
    return {s: {k: copy.deepcopy(p.default) for k, p in params.items()} for s, params in SCHEMA.items()}


def resolve(raw: dict, source: str = "valve definition") -> dict:
    """Defaults + ``raw``, every value checked; unknown sections/keys are errors."""
    if not isinstance(raw, dict):
        raise ConfigError(f"{source}: expected a table of sections, got {type(raw).__name__}")
    check_format(raw, source)
    if isinstance(raw.get("parts"), dict):  # a resolved config (a LUT's valve definition): its parts as tables
        raw = {**{k: v for k, v in raw.items() if k != "parts"},
               **{n: {k: v for k, v in p.items() if not (isinstance(v, float) and v != v)} for n, p in raw["parts"].items()}}
    cfg = defaults()
    part_tables = {s: v for s, v in raw.items() if s not in SCHEMA and isinstance(v, dict) and "kind" in v}
    for section, values in raw.items():
        if section in part_tables:
            continue
        if section not in SCHEMA:
            raise ConfigError(f"{source}: unknown section [{section}] (known: {', '.join(SCHEMA)}; a part of a "
                              f"network is a table with a kind: {parts.kinds_text()})")
        if not isinstance(values, dict):
            raise ConfigError(f"{source}: [{section}] must be a table, got {values!r}")
        if "kind" in values and "kind" not in SCHEMA[section]:  # a part named like a section of the schema
            raise ConfigError(f"{source}: [{section}] is a section of the valve file, not a part: give the part of "
                              f"kind {values['kind']!r} another name")
        for key, value in values.items():
            if key not in SCHEMA[section]:
                raise ConfigError(f"{source}: unknown key {section}.{key}")
            cfg[section][key] = _check_value(section, key, SCHEMA[section][key], value)
    cfg["parts"] = parts.resolve_parts(part_tables, source, _check_value)
    parts.check_network(cfg["network"], cfg["parts"], source)
    _check_geometry(cfg, source, raw)
    envelope.check(cfg, source)
    envelope.derive_sweep(cfg, envelope.gap_of(cfg), source)
    _check_consistency(cfg, source)
    return cfg


def check_format(raw: dict, source: str = "valve definition") -> int:
    """The valve-file format of ``raw`` (valve.format_version, 1 when absent), checked before any other key
    so that a file of a newer format is refused as such and not for a key this code does not know."""
    valve = raw.get("valve")
    if not isinstance(valve, dict) or "format_version" not in valve:
        return 1
    v = int(_check_number("valve.format_version", SCHEMA["valve"]["format_version"], valve["format_version"]))
    if v > VALVE_FORMAT:
        raise ConfigError(f"{source}: valve.format_version = {v} is newer than this valvelut reads "
                          f"(formats {VALVE_FORMAT_OLDEST}..{VALVE_FORMAT}): upgrade valvelut "
                          f"(pip install --upgrade valvelut) to read it")
    if v < VALVE_FORMAT_OLDEST:
        how = VALVE_FORMAT_UPGRADES.get(v, f"change it as docs/architecture.md (valve-file formats) says for each "
                                           f"format up to {VALVE_FORMAT}, then set format_version = {VALVE_FORMAT}")
        raise ConfigError(f"{source}: valve.format_version = {v} is no longer supported (this valvelut reads "
                          f"formats {VALVE_FORMAT_OLDEST}..{VALVE_FORMAT}); upgrade the file: {how}")
    return v


def _check_geometry(cfg: dict, source: str, raw: dict | None = None) -> None:
    """The geometry family's keys and the valve it describes (valvelut.valve.Valve validates it)."""
    g = cfg["geometry"]
    for key, value in g.items():  # a key of another family, set: refused (its value would be ignored)
        p = SCHEMA["geometry"][key]
        if p.kinds and g["kind"] not in p.kinds and value != p.default:
            raise ConfigError(f"{source}: geometry.{key} is not a key of geometry.kind = {g['kind']} "
                              f"(it belongs to {', '.join(p.kinds)})")
    if cfg["poppet"]["stroke_max"] <= cfg["poppet"]["stroke_min"]:
        raise ConfigError(f"{source}: poppet.stroke_max must exceed poppet.stroke_min")
    try:
        Valve.from_config(cfg)
    except ConfigError as exc:
        raise ConfigError(f"{source}: {exc}") from None


# The finest cell a mesh may put across the gap at the sweep's smallest stroke: below it the gmsh mesher's
# cell estimate passes its 250,000-cell limit on the examples (a 0.5 um film under a disc's land was
# refused there, docs/meshing.md), and blockMesh's grading from such cells to the chamber's overflows
# (tests/pipeline/test_mesh.py). envelope.min_cell_size (2.5 um) is the derived sweep's own, more careful, start.
MIN_RESOLVABLE_CELL = 0.2e-6  # m


def _check_resolvable(cfg: dict, source: str) -> None:
    """The smallest stroke of the sweep must leave a gap the mesh can resolve with
    mesh.cells_across_gap x mesh.refinement cells of at least :data:`MIN_RESOLVABLE_CELL`."""
    strokes = cfg["sweep"]["strokes"]
    if not strokes or min(strokes) <= 0:
        return
    x = min(strokes)
    h = float(envelope.gap_of(cfg)(x))
    n = envelope.cells_across(cfg)
    if h / n < MIN_RESOLVABLE_CELL:
        raise ConfigError(f"{source}: sweep.strokes value {x:g} m leaves a gap of {h:.3g} m that the mesh cannot "
                          f"resolve: {n} cells across it (mesh.cells_across_gap x mesh.refinement) would be "
                          f"{h / n:.2g} m, below {MIN_RESOLVABLE_CELL:g} m; start the sweep at a larger stroke or "
                          f"lower mesh.cells_across_gap")


def _check_consistency(cfg: dict, source: str) -> None:
    pop = cfg["poppet"]
    _check_resolvable(cfg, source)
    if pop["stroke_max"] <= pop["stroke_min"]:
        raise ConfigError(f"{source}: poppet.stroke_max must exceed poppet.stroke_min")
    for x in cfg["sweep"]["strokes"]:
        if x <= 0 or x > pop["stroke_max"]:
            raise ConfigError(f"{source}: sweep.strokes value {x:g} m is outside (0, poppet.stroke_max={pop['stroke_max']:g}]"
                              + (" (the gap would be closed or negative)" if x <= 0 else ""))
    for dp in cfg["sweep"]["pressure_drops"]:
        if dp <= 0:
            raise ConfigError(f"{source}: sweep.pressure_drops value {dp:g} Pa must be > 0")
    if cfg["friction"]["dynamic"] > cfg["friction"]["static"]:
        raise ConfigError(f"{source}: friction.dynamic ({cfg['friction']['dynamic']:g} N) must not exceed "
                          f"friction.static ({cfg['friction']['static']:g} N)")


def load_raw(path: str | Path) -> dict:
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{path}: valve file not found")
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: malformed valve file ({exc})") from None
    except RecursionError:  # tomllib recurses into nested arrays/tables
        raise ConfigError(f"{path}: malformed valve file (arrays or tables nested too deeply)") from None


def load(path: str | Path | None = None, overrides: list[str] | dict | None = None) -> dict:
    """Load and validate a valve file (default: the reference valve), with ``--set`` overrides."""
    path = Path(path) if path else REFERENCE_VALVE
    if overrides and not isinstance(overrides, dict):
        for item in overrides:  # an unknown or malformed --set item is refused before the file is read
            parse_set(item)
    raw = load_raw(path)
    read_contour_files(raw, path)
    try:
        cfg = resolve(raw, str(path))
    except ConfigError as exc:  # name the file in every message about its values
        msg = str(exc)
        raise ConfigError(msg if msg.startswith(str(path)) else f"{path}: {msg}") from None
    if overrides:
        cfg = apply_overrides(cfg, overrides, f"{path} with --set")
    for h in units.implausible(raw, SCHEMA):  # a bare number that looks like another unit: warned
        units.warn(f"{path}: {h} (valve files are SI)")
    studyfiles.resolve(cfg, path)  # checked only where a LUT is built (studyfiles.check)
    return cfg


def read_contour_files(raw: dict, path: Path) -> None:
    """geometry.*_contour_file (relative to the valve file) read into the points they stand for."""
    g = raw.get("geometry")
    if not isinstance(g, dict):
        return
    for key in ("poppet_contour", "seat_contour"):
        name = g.get(f"{key}_file")
        if not name:
            continue
        if g.get(key):
            raise ConfigError(f"{path}: give geometry.{key} or geometry.{key}_file, not both")
        unit = g.get("contour_unit", "")
        g[key] = contourfile.read(path.parent / str(name), str(unit), f"{path}: geometry.{key}_file")


def parse_set(item: str) -> tuple[str, str, Any]:
    """(section, key, value) of a ``--set KEY=VALUE`` item; a number may carry a unit (``2bar``,
    ``46cSt``: valvelut.units), converted to the key's SI unit; a bare number is SI."""
    return _parse_set(item)[:3]


def _parse_set(item: str) -> tuple[str, str, Any, list]:
    """:func:`parse_set` and the bare numbers of the item (those given without a unit)."""
    if "=" not in item:
        raise ConfigError(f"--set {item!r}: expected KEY=VALUE, e.g. spring.stiffness=9150")
    key, _, text = item.partition("=")
    key = key.strip()
    section, _, name = key.partition(".")
    found: Param | None
    if section in SCHEMA and name in SCHEMA[section]:
        found = SCHEMA[section][name]
    else:  # a part's key (diaphragm.spring.stiffness): checked against the valve's parts in apply_overrides
        found = next((q for kind in parts.PART_KINDS if (q := parts.param_of(kind, name.split("."))) is not None), None)
        if section in SCHEMA or found is None:
            raise ConfigError(f"--set: unknown key {key!r}")
    p = found
    text = text.strip()
    bare: list = []
    if p.kind in (S, C):
        value: Any = text
    elif p.kind in (L, LA):
        value = []
        for t in text.strip("[]").split(","):
            if not t.strip() and section == "sweep":
                continue
            if not t.strip():
                raise ConfigError(f"--set {key}: expected comma-separated numbers (SI [{p.unit}], or each with a "
                                  f"unit such as {units.example(p.unit)}), got {text!r}")
            try:
                v, is_bare = units.parse_value(key, t, p.unit)
            except ConfigError as exc:
                raise ConfigError(f"{exc} (item of {text!r})") from None
            value.append(v)
            bare += [v] if is_bare else []
    elif p.kind == P:
        try:
            value = json.loads(text)
        except ValueError:
            raise ConfigError(f"--set {key}: expected [[r, z], ...] points (JSON), got {text!r}") from None
    elif p.kind == B:
        if text.lower() not in ("true", "false"):
            raise ConfigError(f"--set {key}: expected true or false, got {text!r}")
        value = text.lower() == "true"
    else:
        value, is_bare = units.parse_value(key, text, p.unit)
        bare = [value] if is_bare else []
    return section, name, value, bare


def apply_overrides(cfg: dict, overrides: list[str] | dict, source: str = "--set") -> dict:
    """Return a new resolved config with ``KEY=VALUE`` strings (or a {"a.b": v} dict) applied.

    A bare number of a string item far outside its key's usual range (valvelut.units.hint) gives a
    warning naming the unit it looks like, or, when the config is refused, that hint in the error."""
    hints: list[str] = []
    if isinstance(overrides, dict):
        items = []
        for key, value in overrides.items():
            section, _, name = key.partition(".")
            if (section not in SCHEMA or name not in SCHEMA[section]) and section not in cfg.get("parts", {}):
                raise ConfigError(f"--set: unknown key {key!r}")
            items.append((section, name, value))
    else:
        parsed = [_parse_set(s) for s in overrides]
        items = [it[:3] for it in parsed]
        hints = [h for it in parsed if (h := _bare_hint(*it))]
    raw = copy.deepcopy(cfg)
    for name in envelope.derived_lists(cfg):  # a derived sweep list is derived again from the new values
        raw["sweep"][name] = []
    partsraw = raw.pop("parts", {})
    for pname, part in partsraw.items():
        raw[pname] = part
    for section, name, value in items:
        if section in SCHEMA:
            raw[section][name] = value
            continue
        part = raw.get(section)
        path = name.split(".")
        if part is None or parts.param_of(part["kind"], path) is None:
            kind = part["kind"] if part else None
            raise ConfigError(f"--set: unknown key {section}.{name!r}" if part is None else
                              f"--set: unknown key {section}.{name} (a {kind} part)")
        target = part
        for sub in path[:-1]:
            target = target.setdefault(sub, {})
        target[path[-1]] = value
    for pname in partsraw:  # defaults that are nan (not set) are left out again, as in a file
        raw[pname] = {k: v for k, v in raw[pname].items() if not (isinstance(v, float) and v != v)}
    try:
        out = resolve(raw, source)
    except ConfigError as exc:
        raise ConfigError("; ".join([str(exc), *hints])) from None
    for h in hints:
        units.warn(h)
    return out


def _bare_hint(section: str, name: str, value: Any, bare: list) -> str | None:
    """"outlet.pressure = 2 Pa: did you mean 2 bar? ..." for the first bare number of a ``--set`` item far
    outside the key's usual range, else None."""
    if section not in SCHEMA:  # a part's key: no usual range is declared
        return None
    key, p = f"{section}.{name}", SCHEMA[section][name]
    for v in bare:
        cand = units.likely_unit(key, v, p.unit)
        if cand:
            return f"{units.hint(key, v, p.unit)} (a bare --set value is SI; give the unit: --set {key}={v:g}{cand})"
    return None


NOT_CFD = {"fluid": ("viscosity_drift",)}  # keys of the CFD sections that no CFD case reads (a test condition)


def cfd_spec(cfg: dict) -> dict:
    """The part of a config that determines CFD results: the CFD sections (without :data:`NOT_CFD`), of
    the geometry only the keys that shape this valve (:func:`geometry_spec`)."""
    def section(s: str) -> dict:
        if s == "geometry":
            return geometry_spec(cfg[s])
        drop = NOT_CFD.get(s, ())
        return {k: v for k, v in cfg[s].items() if k not in drop} if drop else cfg[s]

    return {s: section(s) for s in CFD_SECTIONS}


def geometry_spec(g: dict) -> dict:
    """The geometry keys that shape the valve: those of its kind, the seat option's keys only for that
    option, the nose's only with a nose; ``kind`` and ``seat_type`` only where they differ from the
    plain cone on a sharp edge (so a format-1 valve keeps its CFD hash and its tables)."""
    out = {}
    for key, value in g.items():
        p = SCHEMA["geometry"][key]
        if p.kinds and g["kind"] not in p.kinds:
            continue
        if key in ("kind", "seat_type") and value == p.default:
            continue
        if key.startswith("seat_chamfer_") and g["seat_type"] != "chamfer":
            continue
        if key.startswith("seat_land_") and g["seat_type"] != "land":
            continue
        if key.startswith("nose_") and not g["nose_length"] > 0:
            continue
        if key.endswith("_file") or key == "contour_unit":  # read into the points, which are kept
            continue
        out[key] = value
    return out


def cfd_hash(cfg: dict) -> str:
    text = json.dumps(cfd_spec(cfg), sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:12]


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return json.dumps(str(v))


def valve_toml(cfg: dict, header: list[str]) -> str:
    """A resolved config as valve-definition TOML (every parameter written out), ``header`` as comments."""
    lines = [f"# {h}" for h in header] + [""]
    for section, vals in cfg.items():
        if section == "parts":
            continue
        lines.append(f"[{section}]")
        for k, v in vals.items():
            lines.append(f"{k} = {_toml_value(v)}")
        lines.append("")
    for name, part in cfg.get("parts", {}).items():  # a network's parts: [name] and its sub-tables
        lines.append(f"[{name}]")
        subs = {k: v for k, v in part.items() if isinstance(v, dict)}
        lines += [f"{k} = {_toml_value(v)}" for k, v in part.items() if k not in subs
                  and not (isinstance(v, float) and v != v)]
        lines.append("")
        for sub, vals in subs.items():
            if vals:
                lines.append(f"[{name}.{sub}]")
                lines += [f"{k} = {_toml_value(v)}" for k, v in vals.items()]
                lines.append("")
    return "\n".join(lines)


def write_valve(path, cfg: dict, header: list[str]) -> None:
    """Write ``cfg`` as a valve file that loads back to the same values (checked before writing)."""
    text = valve_toml(studyfiles.relative(cfg, path), header)  # study files named relative to the file
    resolve(tomllib.loads(text), str(path))
    atomic_write(path, text)
