"""The lumped commands on a valve described as a network of parts (issue 23; ``valvelut.lumped.commands``
hands a valve file with parts here, the relief valve of the standard sections stays there).

The network is driven through its ``[network] inlet``: a ``pressure`` part takes ``--p-bar`` (bar gauge), a
``flow_source`` takes ``--q-lpm`` (l/min); the other option is refused in one line saying which to use.

    simulate(args, cfg)   steady characteristic, the inlet swept (continuation: each point starts from the
                          previous one's state); CSV columns: the input (q_<inlet>_lpm or p_<inlet>_bar), then
                          p_<node>_bar per node, q_<link>_lpm per link and flow source, x_<part>_mm per moving
                          part, direction, status (open | saturated | not_converged | failed), at_<part>
                          (free | lo | hi: resting on its lower / upper stop), reason, flags (the LUT flags of
                          the cells each table link reads, ``link:flag``; a note per flag on stderr)
    transient(args, cfg)  hybrid transient from the steady state at t = 0 (a node's pressure0 replaces its
                          steady pressure); CSV/HDF5 columns t_s, p_<node>_bar, q_<link>_lpm, x_<part>_mm,
                          v_<part>_m_s, mode_<part> (0 stick, 1 slide, 2 rest at stroke_min, 3 at stroke_max)
    stability(args, cfg)  eigenvalues of the linearisation at each steady point (``steady.eigen``), the
                          verdict stable (every real part < 0) / UNSTABLE, the least damped mode
    describe(args, cfg)   ``valvelut network``: the parts, nodes, links and state vector; --plot the picture

Units of the command line: ``valvelut.lumped.steady`` BAR, LPM, MM.  Unconverged results follow
``cliutil.settle_problems`` (exit 3, nothing written, unless --keep-partial).
"""
from __future__ import annotations

import io
import json
import sys
from pathlib import Path

import h5py
import numpy as np

from valvelut import config
from valvelut import flags as vflags
from valvelut.errors import CaseFailedError, ConfigError, OutOfTableError, ValveLutError
from valvelut.io import atomic_path, check_output_file
from valvelut.tables import FileTables

from .. import lutflags
from ..cliutil import (
    PLOT_SUFFIXES,
    PROBLEMS,
    atomic_write_text,
    check_transient_times,
    input_signal,
    parse_floats,
    rows_to_csv,
    settle_problems,
    transient_options,
)
from ..forces import LutForceModel, load_model
from ..steady import BAR, LPM, MM
from . import build, figures, hybrid
from . import steady as nsteady

OPTION = {"flow": ("--q-lpm", "q_lpm", LPM, "l/min", "a flow source", "inlet flow"),
          "pressure": ("--p-bar", "p_bar", BAR, "bar", "a pressure part", "inlet pressure, bar gauge")}
MODE_NAMES = "0 stick, 1 slide, 2 rest at stroke_min, 3 rest at stroke_max"


# ------------------------------------------------------------------ the network and its input

def load_network(args, cfg: dict):
    """The valve's network with the tables of its lut_orifice parts: a part's own ``lut`` file (relative to
    the valve file), else the valve's table (``--lut``, the committed one; ``--model analytic``)."""
    specs = cfg["parts"] if build.is_network(cfg) else None
    need_own = specs is None or any(p["kind"] == "lut_orifice" and not p["lut"] for p in specs.values())
    model = load_model(args, cfg) if need_own else None
    base = Path(args.valve).parent if getattr(args, "valve", None) else config.REFERENCE_VALVE.parent

    def load_table(name: str):
        path = Path(name) if Path(name).is_absolute() else base / name
        return LutForceModel(FileTables(path).table_for(cfg), clamp=bool(getattr(args, "clamp", False)))

    return build.network(cfg, model, load_table)


def inlet(net) -> tuple[str, str]:
    """(name, "flow" | "pressure") of the part the commands drive (``[network] inlet``)."""
    name = net.spec.get("inlet", "")
    sources = [n for n, _ in net.sources]
    pressures = [net.node_names[k] for k in net.boundaries]
    those = ", ".join(sources + pressures) or "none"
    if not name:
        raise ConfigError(f"network.inlet is not set: name the pressure part (--p-bar) or flow_source (--q-lpm) the "
                          f"commands drive (this valve's: {those})")
    if name in sources:
        return name, "flow"
    if name in pressures:
        return name, "pressure"
    raise ConfigError(f"network.inlet = {name!r} is not a pressure part or flow_source of this valve (those: {those})")


def input_values(args, net, command: str) -> tuple[str, str, list[float]]:
    """(inlet name, its kind, the values of the option that fits it, in the option's unit); the other option,
    both or neither: one line saying which to use."""
    name, kind = inlet(net)
    opt, attr, _, unit, what, meaning = OPTION[kind]
    other = OPTION["pressure" if kind == "flow" else "flow"]
    given, wrong = getattr(args, attr, None), getattr(args, other[1], None)
    if wrong is not None:
        raise ValveLutError(f"{command} {other[0]}: the inlet of this network, {name!r}, is {what}: give {opt} "
                            f"({meaning}) instead")
    if given is None:
        raise ValveLutError(f"{command}: give {opt} ({meaning}): the inlet of this network, {name!r}, is {what}")
    return name, kind, parse_floats(given, opt)


def output_node(net) -> str:
    """The node whose pressure is the valve's output ([network] outlet; else the inlet's node)."""
    out = net.spec.get("outlet", "")
    if out in net.node_names:
        return out
    name, kind = inlet(net)
    return name if kind == "pressure" else net.node_names[dict(net.sources)[name]]


def node_names(net) -> list[str]:
    return [n for n in net.node_names if "." not in n]  # a pipe's inner nodes are not shown


def flow_names(net) -> list[str]:
    return [lk.name for lk in net.links] + [n for n, _ in net.sources]


# what a network valve offers instead of a relief-valve option
INSTEAD = {"--map": "valvelut regulator --map (friction x damping of [network] friction_part)",
           "--loop": "valvelut regulator --hysteresis (the command swept up and down)"}


def reject(args, command: str, options: list[tuple[str, bool]]) -> None:
    for opt, used in options:
        if used:
            instead = f"; use {INSTEAD[opt]}" if opt in INSTEAD else ""
            raise ValveLutError(f"{command} {opt}: not available on a network valve (it is the relief valve's); "
                                f"leave it out{instead}")


def outside_table(net, outs: list[dict]) -> dict:
    """{lut link: number of the states ``outs`` (named outputs) whose stroke / drop lies outside its table}
    (the network reads a table clamped to its edge there; ``valvelut.lumped.forces`` rules)."""
    found = {}
    for lk in net.links:
        m = getattr(lk, "model", None)
        if not isinstance(m, LutForceModel):
            continue  # no table (the analytic model): no range
        x0, x1 = m.x_range
        p0, p1 = m.dp_range
        lo = 0.0 if m.seat_extension else x0
        a, b, part = net.node_names[lk.a], net.node_names[lk.b], net.part_names[lk.part]
        n = 0
        for o in outs:
            x, dpa = float(o[f"x_{part}"]), abs(float(o[f"p_{a}"] - o[f"p_{b}"]))
            dpl = dpa * m.dp_scale()
            if x < lo * (1 - 1e-12) or x > x1 * (1 + 1e-12) or (x >= x0 and dpa > 0 and not p0 * (1 - 1e-12) <= dpl
                                                                <= p1 * (1 + 1e-12)):
                n += 1
        if n:
            found[lk.name] = n
    return found


def check_table(outs: list[dict], net, clamp: bool, what: str) -> None:
    """Results that read a table outside its range: refused (one line, exit 2) unless --clamp, then a warning."""
    found = outside_table(net, outs)
    if not found:
        return
    text = ", ".join(f"{k}: {n} of {len(outs)} {what}" for k, n in found.items())
    if not clamp:
        raise OutOfTableError(f"the table is read outside its range ({text}); --clamp accepts them, read at the "
                              "table's edge")
    print(f"valvelut: warning: table read outside its range, clamped to its edge ({text})", file=sys.stderr)


# ------------------------------------------------------------------ simulate

def steady_points(net, name: str, values_si: list[float], branch: list[str]) -> list:
    """The steady state at each inlet value, each started from the previous converged one (continuation);
    a point whose continued start does not converge is solved again from the default start."""
    points, guess = [], None
    for v in values_si:
        net.set_signal(name, v)
        try:
            st = nsteady.solve(net, branch=branch, guess=guess)
            if st.status == "not_converged" and guess is not None:
                again = nsteady.solve(net, branch=branch)
                st = again if again.status != "not_converged" else st
        except CaseFailedError as exc:
            st = nsteady.NetSteady(y=np.full(net.size, np.nan), out={}, at=["free"] * net.n_parts, status="failed",
                                   reason=str(exc), branch=branch)
        if st.status != "not_converged" and st.status != "failed":
            guess = st.y
        points.append(st)
    return points


def steady_row(net, name: str, kind: str, value: float, st, direction: str) -> dict:
    first = f"q_{name}_lpm" if kind == "flow" else f"p_{name}_bar"
    o = st.out
    row: dict = {first: value}
    nan = float("nan")
    for n in node_names(net):
        row.setdefault(f"p_{n}_bar", float(o.get(f"p_{n}", nan)) / BAR)
    for n in flow_names(net):
        row.setdefault(f"q_{n}_lpm", float(o.get(f"q_{n}", nan)) / LPM)
    for n in net.part_names:
        row[f"x_{n}_mm"] = float(o.get(f"x_{n}", nan)) / MM
    row["direction"], row["status"] = direction, st.status
    for n, at in zip(net.part_names, st.at):
        row[f"at_{n}"] = at
    row["reason"] = st.reason
    return row


def table_flags(net, cfg: dict, outs: list[dict]) -> tuple[list[str], list[str]]:
    """(per state the LUT flags of the cells each table link reads, as ``link:flag`` joined by ``;``; the notes
    ``valvelut: note: ...`` per link and flag) (``valvelut.lumped.lutflags``)."""
    cols, notes = [[] for _ in outs], []
    for lk in net.links:
        if getattr(lk, "model", None) is None or not outs:
            continue
        part, a, b = net.part_names[lk.part], net.node_names[lk.a], net.node_names[lk.b]
        x = [max(float(o[f"x_{part}"]), 0.0) for o in outs]
        dp = [float(o[f"p_{a}"] - o[f"p_{b}"]) for o in outs]
        hits = lutflags.model_flags(lk.model, cfg, x, dp)
        for k, f in enumerate(vflags.row_flags(hits, len(outs))):
            cols[k] += [f"{lk.name}:{name}" for name in f.split(";") if name]
        notes += [line.replace("valvelut: note: ", f"valvelut: note: {lk.name}: ", 1)
                  for line in vflags.note_lines(hits)]
    return [";".join(c) for c in cols], notes


def simulate(args, cfg: dict) -> int:
    reject(args, "simulate", [("--band", args.band), ("--method pseudo-dynamic", args.method != "direct")])
    if args.q_lpm is not None and args.q_lpm.strip() == "auto":
        raise ValveLutError("simulate --q-lpm auto: not available on a network valve; give the inlet flows")
    net = load_network(args, cfg)
    name, kind, values = input_values(args, net, "simulate")
    scale = OPTION[kind][2]
    points = steady_points(net, name, [v * scale for v in values], [args.direction] * net.n_parts)
    rows = [steady_row(net, name, kind, v, st, args.direction) for v, st in zip(values, points)]
    label = f"{'q' if kind == 'flow' else 'p'}_{name}"
    settle_problems([f"{label}={v:g} {OPTION[kind][3]}: {st.status}: {st.reason}" for v, st in zip(values, points)
                     if st.status in PROBLEMS], args.keep_partial, "point(s)")
    check_table([st.out for st in points if st.out], net, args.clamp, "steady point(s)")
    good = [k for k, st in enumerate(points) if st.out]
    flags, notes = table_flags(net, cfg, [points[k].out for k in good])
    for r in rows:
        r["flags"] = ""
    for k, f in zip(good, flags):
        rows[k]["flags"] = f
    for line in notes:
        print(line, file=sys.stderr)
    text = rows_to_csv(rows)
    if args.out:
        atomic_write_text(args.out, text)
    else:
        print(text, end="")
    if getattr(args, "plot", None):
        figures.characteristic(rows, args.plot, list(rows[0])[0], cfg["valve"]["name"])
    return 0


# ------------------------------------------------------------------ transient

def initial_state(net, t0: float = 0.0):
    """The steady state at t0 with every capacity node's finite ``pressure0`` put in (a transient's start)."""
    st = nsteady.solve(net, t=t0)
    if st.status == "not_converged":
        st = nsteady.solve(net, t=t0, guess=st.y)
    if st.status == "not_converged":
        raise CaseFailedError(f"transient: no steady state at t = {t0:g} s to start from ({st.reason})")
    y = st.y.copy()
    for j, k in enumerate(net.cap_nodes):
        p0 = net.cfg["parts"].get(net.node_names[k], {}).get("pressure0", float("nan"))
        if np.isfinite(p0):
            y[net.ip0 + j] = p0
    return y


def transient_columns(net, tr) -> dict:
    cols = {"t_s": tr.t}
    for n in node_names(net):
        cols[f"p_{n}_bar"] = tr.out[f"p_{n}"] / BAR
    for n in flow_names(net):
        cols[f"q_{n}_lpm"] = np.asarray(tr.out[f"q_{n}"], dtype=float) / LPM
    for i, n in enumerate(net.part_names):
        cols[f"x_{n}_mm"] = tr.out[f"x_{n}"] / MM
        cols[f"v_{n}_m_s"] = tr.out[f"v_{n}"]
        cols[f"mode_{n}"] = tr.modes[i].astype(int)
    return cols


UNITS = {"t": "s", "p": "bar", "q": "l min-1", "x": "mm", "v": "m s-1", "mode": "1"}


def write_columns(cols: dict, path, attrs: dict) -> None:
    """CSV (9 digits) or HDF5 (.h5/.hdf5: one dataset per column, its unit in attrs) written atomically."""
    path = Path(path)
    if path.suffix.lower() in (".h5", ".hdf5"):
        with atomic_path(path) as tmp, h5py.File(tmp, "w") as f:
            for k, v in cols.items():
                f.create_dataset(k, data=np.asarray(v)).attrs["units"] = UNITS[k.split("_")[0]]
            for k, v in attrs.items():
                f.attrs[k] = v
        return
    atomic_write_text(path, csv_text(cols))


def csv_text(cols: dict) -> str:
    buf = io.StringIO()
    buf.write(",".join(cols) + "\n")
    arrs = [np.asarray(v) for v in cols.values()]
    n = len(arrs[0]) if arrs else 0
    for i in range(n):
        buf.write(",".join(f"{a[i]:.9g}" if a.dtype.kind == "f" else str(a[i]) for a in arrs) + "\n")
    return buf.getvalue()


def transient(args, cfg: dict) -> int:
    transient_options(args)
    net = load_network(args, cfg)
    name, kind, values = input_values(args, net, "transient")
    sig = input_signal(args.input, values, OPTION[kind][2], args.t_start, args.t_ramp)
    t_end = args.t_end if args.t_end is not None else (sig.times[-1] if args.input == "sweep" else 0.1)
    check_transient_times(args, sig, t_end, args.t_end is not None)
    net.set_signal(name, sig)
    tr = hybrid.simulate(net, t_end, initial_state(net), rtol=args.rtol, dt_out=args.dt_out,
                         keep_partial=args.keep_partial, max_events=args.max_events)
    settle_problems([tr.reason] if tr.status != "complete" else [], args.keep_partial, "transient(s)")
    check_table([{k: v[j] for k, v in tr.out.items()} for j in range(tr.t.size)], net, args.clamp, "output sample(s)")
    cols = transient_columns(net, tr)
    kinds: dict = {}
    for e in tr.events:
        k = e["kind"] if net.n_parts == 1 else f"{e['part']}:{e['kind']}"
        kinds[k] = kinds.get(k, 0) + 1
    end = "" if tr.status == "complete" else f" ({tr.status}: last sample t={tr.t[-1]:.6g} s)"
    out = output_node(net)
    xs = " ".join(f"x_{n}_end={cols[f'x_{n}_mm'][-1]:.5g} mm" for n in net.part_names)
    print(f"transient {t_end:g} s{end}: {xs} p_{out}_end={cols[f'p_{out}_bar'][-1]:.5g} bar events={kinds or 'none'} "
          f"wall={tr.wall:.3f}s", file=sys.stderr)
    if args.out:
        write_columns(cols, args.out, {"input": args.input, "inlet": name, "mode_names": MODE_NAMES,
                                       "events": json.dumps([{k: (v if isinstance(v, str) else float(v))
                                                              for k, v in e.items()} for e in tr.events])})
    first = f"q_{name}_lpm" if kind == "flow" else f"p_{name}_bar"
    if args.plot:
        figures.transient(cols, tr.events, args.plot, cfg["valve"]["name"])
    if args.loop_plot:
        figures.loop(cols, first, f"p_{out}_bar", args.loop_plot, cfg["valve"]["name"])
    if not args.out:
        print(csv_text(cols), end="")
    return 0


# ------------------------------------------------------------------ stability

def least_damped(ev) -> tuple[float, float]:
    """(frequency [Hz], damping ratio) of the least damped oscillatory eigenvalue (nan, nan: none)."""
    osc = [e for e in ev if abs(e.imag) > 1e-9 * max(abs(e), 1.0)]
    if not osc:
        return float("nan"), float("nan")
    e = max(osc, key=lambda z: z.real / abs(z))
    return abs(e.imag) / (2 * np.pi), -e.real / abs(e)


def stability(args, cfg: dict) -> int:
    reject(args, "stability", [("--map", args.map), ("--loop", args.loop)])
    net = load_network(args, cfg)
    name, kind, values = input_values(args, net, "stability")
    opt = OPTION[kind]
    label = f"{'q' if kind == 'flow' else 'p'}_{name}"
    out_node = output_node(net)
    points = steady_points(net, name, [v * opt[2] for v in values], ["none"] * net.n_parts)
    lines, problems, res = [], [], {"inlet": name, "input": f"{label}_{'lpm' if kind == 'flow' else 'bar'}",
                                    "points": []}
    for v, st in zip(values, points):
        if st.status in PROBLEMS:
            problems.append(f"{label}={v:g} {opt[3]}: steady point {st.status}: {st.reason}")
            res["points"].append({"value": v, "status": st.status, "reason": st.reason})
            continue
        jac, keep = nsteady.jacobian(net, st.y, at=st.at)  # steady.eigen: the eigenvalues of this matrix
        ev = np.sort_complex(np.linalg.eigvals(jac))
        stable = bool(ev.size == 0 or np.max(ev.real) < 0)
        f, zeta = least_damped(ev)
        p_out = st.out[f"p_{out_node}"] / BAR
        xs = " ".join(f"x_{n}={st.out[f'x_{n}'] / MM:.4g} mm" + ("" if at == "free" else f" (at {at})")
                      for n, at in zip(net.part_names, st.at))
        eig = ", ".join(f"{e.real:.4g}{e.imag:+.4g}j" for e in ev)
        mode = f" f={f:.4g} Hz zeta={zeta:.3g}" if np.isfinite(f) else ""
        lines.append(f"{label}={v:g} {opt[3]} p_{out_node}={p_out:.4g} bar {xs} {'stable' if stable else 'UNSTABLE'}"
                     f"{mode} eig=[{eig}]")
        res["points"].append({"value": v, "status": st.status, "at": dict(zip(net.part_names, st.at)),
                              f"p_{out_node}_bar": p_out, "x_mm": {n: st.out[f"x_{n}"] / MM for n in net.part_names},
                              "states": [net.state_names()[k] for k in keep],
                              "eigenvalues": [[e.real, e.imag] for e in ev], "stable": stable,
                              "frequency_hz": f, "damping_ratio": zeta})
    settle_problems(problems, args.keep_partial, "operating point(s)")
    check_table([st.out for st in points if st.out], net, args.clamp, "operating point(s)")
    print("\n".join(lines))
    if args.out:
        atomic_write_text(args.out, json.dumps(res, indent=2, default=str) + "\n")
    if args.plot:
        figures.eigenvalues(res, args.plot, cfg["valve"]["name"])
    return 0


# ------------------------------------------------------------------ valvelut network

def summary(net, cfg: dict) -> str:
    """The network as text: its inlet/outlet, nodes, links, sources, moving parts and state vector."""
    spec = cfg["parts"] if build.is_network(cfg) else build.relief_parts(cfg)
    lines = [f"network of {cfg['valve']['name']}: {len(spec)} parts"
             + ("" if build.is_network(cfg) else " (the relief valve of the standard sections)")]
    try:
        name, kind = inlet(net)
        lines.append(f"  inlet {name} ({OPTION[kind][4]}: {OPTION[kind][0]}), output p_{output_node(net)}")
    except ConfigError as exc:
        lines.append(f"  inlet: {exc}")
    for k, n in enumerate(net.node_names):
        kind = net.node_kind[k]
        what = {"boundary": "pressure part (imposed)", "junction": "junction (volume 0)",
                "cap": f"capacity node, {net.node_vol[k] * 1e6:.4g} cm3"}[kind]
        lines.append(f"  node   {n}: {what}")
    for lk in net.links:
        part = f", part {net.part_names[lk.part]}" if lk.part is not None else ""
        lines.append(f"  link   {lk.name}: {type(lk).__name__} {net.node_names[lk.a]} -> {net.node_names[lk.b]}{part}")
    for n, k in net.sources:
        lines.append(f"  source {n}: flow into {net.node_names[k]}")
    for prt in net.parts:
        lw = prt.law
        areas = ", ".join(f"{net.node_names[k]} {a * 1e6:+.4g} mm2" for k, a in prt.areas) or "none"
        lines.append(f"  part   {prt.name}: mass {lw.mass:g} kg, stroke {lw.stroke_min * 1e3:g}..{lw.stroke_max * 1e3:g} "
                     f"mm, spring {lw.stiffness:g} N/m preload {lw.preload:g} N, damping {lw.damping:g} N s/m, "
                     f"friction {lw.static_friction:g}/{lw.dynamic_friction:g} N; pressure areas: {areas}")
    lines.append(f"  state  [{', '.join(net.state_names())}]")
    return "\n".join(lines)


def describe(args) -> int:
    check_output_file("--plot", args.plot, PLOT_SUFFIXES)
    cfg = config.load(args.valve, args.set)
    net = load_network(args, cfg)
    print(summary(net, cfg))
    if args.plot:
        spec = cfg["parts"] if build.is_network(cfg) else build.relief_parts(cfg)
        figures.diagram(spec, net.spec, args.plot, cfg["valve"]["name"])
    return 0
