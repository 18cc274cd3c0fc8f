"""PNG/PDF/SVG figures of a network valve (matplotlib imported inside the functions, Agg backend).

    diagram(spec, network, path, title)   the network as a picture: nodes (capacity nodes as circles,
        junctions as dots, pressure parts and flow sources as boxes), links as arrows from ``from`` to ``to``
        labelled with name and kind, every moving part as a box below, a dashed line to each link it moves
        and dotted lines to the nodes whose pressure acts on its areas (labelled with the area); a layered
        layout, layers by breadth-first search from the inlet over the links
    characteristic(rows, path, input_col, title)   steady pressures and strokes against the input
    transient(cols, events, path, title)  strokes, pressures and flows against time
    loop(cols, input_col, output_col, path, title)  output pressure and strokes against the input signal
    eigenvalues(result, path, title)      the eigenvalues of each operating point in the complex plane

All write atomically (temporary file + os.replace, ``valvelut.io.atomic_path``).
"""
from __future__ import annotations

import math
from collections import deque

import numpy as np

from valvelut.io import atomic_path

LINKS = ("orifice", "lut_orifice", "pipe", "laminar_gap")
DX, DY = 5.0, 3.2  # layer spacing, spacing of the nodes of a layer (data units)
COLOURS = {"node": "#cfe3f7", "junction": "white", "pressure": "#d9d9d9", "flow_source": "#d6f0d0",
           "moving": "#fbd9a8"}


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path) -> None:
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=120, bbox_inches="tight", format=str(path).rsplit(".", 1)[-1].lower())
    _plt().close(fig)


# ------------------------------------------------------------------ the picture

def layout(spec: dict, start: str = "") -> dict[str, tuple[float, float]]:
    """Positions of the nodes and flow sources: layer = breadth-first distance from ``start`` (the inlet;
    else the first flow source or pressure part) over links and sources, nodes of a layer stacked; parts not
    reached go to further layers."""
    verts = [n for n, p in spec.items() if p["kind"] in ("node", "pressure", "flow_source")]
    adj: dict[str, list[str]] = {v: [] for v in verts}
    for n, p in spec.items():
        if p["kind"] in LINKS:
            adj[p["from"]].append(p["to"])
            adj[p["to"]].append(p["from"])
        elif p["kind"] == "flow_source":
            adj[n].append(p["into"])
            adj[p["into"]].append(n)
    if start not in adj:
        start = next((v for v in verts if spec[v]["kind"] == "flow_source"), verts[0] if verts else "")
    depth: dict[str, int] = {}
    for root in [start] + verts:
        if root in depth or not root:
            continue
        depth[root] = (max(depth.values()) + 1) if depth else 0
        todo = deque([root])
        while todo:
            v = todo.popleft()
            for w in adj[v]:
                if w not in depth:
                    depth[w] = depth[v] + 1
                    todo.append(w)
    layers: dict[int, list[str]] = {}
    for v in verts:  # file order within a layer
        layers.setdefault(depth[v], []).append(v)
    pos = {}
    for d, vs in layers.items():
        for i, v in enumerate(vs):
            pos[v] = (DX * d, DY * ((len(vs) - 1) / 2 - i))
    return pos


def _node_label(name: str, p: dict) -> str:
    kind = p["kind"]
    if kind == "node":
        return f"{name}\n{p['volume'] * 1e6:.3g} cm³" if p["volume"] > 0 else f"{name}\n(junction)"
    if kind == "pressure":
        return f"{name}\npressure {p['pressure'] / 1e5:.3g} bar"
    return f"{name}\nflow source"


def _part_label(name: str, p: dict) -> str:
    return (f"{name}  (moving)\nm {p['mass'] * 1e3:.3g} g, k {p['spring']['stiffness']:.4g} N/m\n"
            f"F0 {p['spring']['preload']:.4g} N, c {p['damping']['viscous']:.3g} N s/m\n"
            f"stroke {p['stroke_min'] * 1e3:.3g}..{p['stroke_max'] * 1e3:.3g} mm")


def _draw_vertex(ax, xy, name, p, inlet: str):
    kind = p["kind"]
    junction = kind == "node" and p["volume"] <= 0
    style = "circle,pad=0.5" if kind == "node" else "round,pad=0.45"
    colour = COLOURS["junction" if junction else kind]
    label = _node_label(name, p) + ("\n(inlet)" if name == inlet else "")
    ax.text(*xy, label, ha="center", va="center", fontsize=8.5, zorder=4,
            bbox={"boxstyle": style, "fc": colour, "ec": "#333333", "lw": 1.2})


def _edge(ax, a, b, rad: float, label: str, colour: str = "#1f4e8c", side: float = 1.0):
    """An arrow a -> b (an arc for rad != 0), its label beside it: on the side the arc bends to, else above
    (``side`` -1: below); returns the arrow's midpoint and the label's position."""
    from matplotlib.patches import FancyArrowPatch

    ax.add_patch(FancyArrowPatch(a, b, arrowstyle="-|>", mutation_scale=16, lw=1.6, color=colour,
                                 connectionstyle=f"arc3,rad={rad}", shrinkA=34, shrinkB=34, zorder=2))
    (x0, y0), (x1, y1) = a, b
    length = math.hypot(x1 - x0, y1 - y0) or 1.0
    nx, ny = (y1 - y0) / length, -(x1 - x0) / length  # the side an arc of rad > 0 bends to
    mx, my = (x0 + x1) / 2 + rad * (y1 - y0) / 2, (y0 + y1) / 2 - rad * (x1 - x0) / 2  # the arc's midpoint
    if rad < 0 or (rad == 0.0 and ny * side < 0) or (rad == 0.0 and ny == 0 and nx * side < 0):
        nx, ny = -nx, -ny
    lx, ly = mx + 0.5 * nx, my + 0.5 * ny
    if label:
        ax.text(lx, ly, label, ha="center", va="center", fontsize=7.5, color=colour, zorder=1.8,  # under the arrows
                bbox={"boxstyle": "round,pad=0.2", "fc": "white", "ec": "none", "alpha": 0.85})
    return (mx, my), (lx, ly)


def _arc(pos, a: str, b: str, k: int, centre) -> float:
    """The bend of the k-th link between the same two nodes (0: straight): away from the picture's centre
    (up when level with it), alternating sides for more."""
    if k == 0:
        return 0.0
    (x0, y0), (x1, y1) = pos[a], pos[b]
    length = math.hypot(x1 - x0, y1 - y0) or 1.0
    nx, ny = (y1 - y0) / length, -(x1 - x0) / length
    away = ((y0 + y1) / 2 - centre[1]) * ny  # > 0: the side n lies away from the centre, vertically
    s = math.copysign(1.0, away) if abs(away) > 1e-9 else math.copysign(1.0, ny if ny else nx)
    return 0.6 * s * (1 if k % 2 else -1) * ((k + 1) // 2)


def _link_label(name: str, p: dict) -> str:
    kind = p["kind"]
    extra = ""
    if kind == "pipe":
        extra = f", {p['length']:g} m x {p['diameter'] * 1e3:g} mm" + (f", {p['segments']} seg." if p["segments"] > 1
                                                                        else "")
    elif kind == "orifice" and not p["part"]:
        extra = f", d {math.sqrt(4 * p['area'] / math.pi) * 1e3:.3g} mm" if p["area"] > 0 else ""
    elif kind == "lut_orifice":
        extra = ", CFD table" + (f" ({p['lut']})" if p["lut"] else "")
    elif kind == "laminar_gap":
        extra = f", gap {p['clearance'] * 1e6:.3g} um x {p['length'] * 1e3:.3g} mm"
    return f"{name}\n{kind}{extra}"


def _part_areas(p: dict) -> dict:
    """{node: area [m2]} on which the node's pressure pushes the part (+ opens), its diaphragm included."""
    act = dict(p["pressures"])
    d, dc = p["diaphragm_diameter"], p["diaphragm_centre_diameter"]
    if d > 0:
        a_eff = math.pi * (d * d + d * dc + dc * dc) / 12
        for node, sign in ((p["diaphragm_front"], 1.0), (p["diaphragm_back"], -1.0)):
            if node:
                act[node] = act.get(node, 0.0) + sign * a_eff
    return act


def _draw_part(ax, name: str, p: dict, xy, attached: dict, pos: dict) -> None:
    """A moving part's box at xy, dashed to the links it moves (their midpoints ``attached``), dotted to the
    nodes whose pressure acts on it."""
    px, py = xy
    for mid in attached.values():
        ax.annotate("", xy=mid, xytext=(px, py), zorder=1, arrowprops={
            "arrowstyle": "-", "ls": "--", "lw": 1.4, "color": "#b35900", "shrinkA": 28, "shrinkB": 12})
        ax.text(px + 0.3 * (mid[0] - px) + 0.1, py + 0.3 * (mid[1] - py), "stroke", fontsize=7, color="#b35900",
                ha="left", va="center", zorder=5)
    for i, (node, area) in enumerate(_part_areas(p).items()):
        if node not in pos:
            continue
        q = pos[node]
        f = 0.42 + 0.2 * (i % 2)  # staggered along the lines
        ax.annotate("", xy=q, xytext=(px, py), zorder=1, arrowprops={
            "arrowstyle": "-", "ls": ":", "lw": 1.4, "color": "#7a3e9d", "shrinkA": 28, "shrinkB": 30})
        ax.text(px + f * (q[0] - px), py + f * (q[1] - py), f"{node}: {area * 1e6:+.4g} mm²", fontsize=7,
                color="#7a3e9d", ha="center", va="center", zorder=5,
                bbox={"boxstyle": "round,pad=0.15", "fc": "white", "ec": "none", "alpha": 0.9})
    ax.text(px, py, _part_label(name, p), ha="center", va="center", fontsize=8, zorder=4,
            bbox={"boxstyle": "round,pad=0.5", "fc": COLOURS["moving"], "ec": "#b35900", "lw": 1.2})


def diagram(spec: dict, network: dict, path, title: str = "") -> None:
    """The network ``spec`` (parts tables) as a picture (see module doc); ``network`` its [network] section."""
    plt = _plt()
    inlet = network.get("inlet", "")
    pos = layout(spec, inlet)
    centre = (float(np.mean([x for x, _ in pos.values()])), float(np.mean([y for _, y in pos.values()])))
    fig, ax = plt.subplots()
    pairs: dict[frozenset, int] = {}
    mids: dict[str, tuple[float, float]] = {}
    seen = list(pos.values())
    for n, p in spec.items():
        if p["kind"] in LINKS:
            key = frozenset((p["from"], p["to"]))
            pairs[key] = pairs.get(key, 0) + 1
            rad = _arc(pos, p["from"], p["to"], pairs[key] - 1, centre)
            mids[n], label_xy = _edge(ax, pos[p["from"]], pos[p["to"]], rad, _link_label(n, p))
            seen += [mids[n], label_xy]
        elif p["kind"] == "flow_source":
            _edge(ax, pos[n], pos[p["into"]], 0.0, "", colour="#2e7d32")
    for n, xy in pos.items():
        _draw_vertex(ax, xy, n, spec[n], inlet)
    moving = [n for n, p in spec.items() if p["kind"] == "moving"]
    y_part = min(y for _, y in seen) - 3.4
    placed: list[float] = []
    for n in moving:
        attached = {m: mids[m] for m, q in spec.items() if q["kind"] in LINKS and q.get("part") == n}
        anchors = list(attached.values()) or [pos[k] for k in _part_areas(spec[n]) if k in pos] or [centre]
        x = float(np.mean([a[0] for a in anchors]))
        while any(abs(x - q) < 3.2 for q in placed):  # boxes about 3 units wide: side by side, never on top
            x += 0.8
        placed.append(x)
        xy = (x, y_part)
        _draw_part(ax, n, spec[n], xy, attached, pos)
        seen.append(xy)
    xs, ys = [x for x, _ in seen], [y for _, y in seen]
    x0, x1, y0, y1 = min(xs) - 1.8, max(xs) + 1.8, min(ys) - 1.2, max(ys) + 1.0
    scale = 0.62  # inch per data unit: the boxes' text (points) fits the spacing
    fig.set_size_inches(max(6.0, scale * (x1 - x0)), max(3.5, scale * (y1 - y0) + 0.6))
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    ax.axis("off")
    ax.set_title((f"{title}: " if title else "") + "network of parts\narrows: links from -> to (flow +); dashed: "
                 "the stroke of a moving part; dotted: a node's pressure on a part's area (+ opens)", fontsize=9)
    _save(fig, path)


# ------------------------------------------------------------------ results

def characteristic(rows: list[dict], path, input_col: str, title: str = "") -> None:
    plt = _plt()
    ok = [r for r in rows if r["status"] in ("open", "saturated")]
    u = np.array([float(r[input_col]) for r in ok])
    fig, ax = plt.subplots(1, 2, figsize=(11, 4.2))
    pcols = [c for c in rows[0] if c.startswith("p_") and c != input_col]
    xcols = [c for c in rows[0] if c.startswith("x_")]
    for a, cols, label in ((ax[0], pcols, "pressure [bar gauge]"), (ax[1], xcols, "stroke [mm]")):
        for n, c in enumerate(cols):
            v = np.array([float(r[c]) for r in ok])
            if c in pcols and np.ptp(v) == 0 and len(v) > 1:
                continue  # an imposed pressure (a tank) is not drawn
            a.plot(u, v, "o", ls=("-", "--", ":", "-.")[n % 4], ms=4, label=c)
            sat = np.array([r["status"] == "saturated" for r in ok])
            if sat.any():
                a.plot(u[sat], v[sat], "o", mfc="white", ms=6, color=a.lines[-1].get_color())
        a.set_xlabel(input_col)
        a.set_ylabel(label)
        a.grid(alpha=0.3)
        a.legend(fontsize=8)
    fig.suptitle((f"{title}: " if title else "") + "steady characteristic (hollow: a part at a stop)", fontsize=10)
    _save(fig, path)


def transient(cols: dict, events: list, path, title: str = "") -> None:
    plt = _plt()
    t = np.asarray(cols["t_s"]) * 1e3
    groups = [("x_", "stroke [mm]"), ("p_", "pressure [bar gauge]"), ("q_", "flow [l/min]")]
    fig, ax = plt.subplots(len(groups), 1, figsize=(9, 8), sharex=True)
    for a, (prefix, label) in zip(ax, groups):
        for c, v in cols.items():
            if c.startswith(prefix) and not (prefix == "p_" and np.ptp(v) == 0):
                a.plot(t, v, lw=1.1, label=c)
        a.set_ylabel(label)
        a.grid(alpha=0.3)
        a.legend(fontsize=7, loc="best")
    for e in events:
        if e["kind"].startswith("impact"):
            ax[0].axvline(e["t"] * 1e3, color="0.7", lw=0.5, zorder=0)
    ax[-1].set_xlabel("t [ms]")
    fig.suptitle((f"{title}: " if title else "") + "network transient (grey: impacts on a stop)", fontsize=10)
    _save(fig, path)


def loop(cols: dict, input_col: str, output_col: str, path, title: str = "") -> None:
    plt = _plt()
    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    u = np.asarray(cols[input_col])
    ax[0].plot(u, cols[output_col], lw=1)
    ax[0].set_ylabel(output_col)
    for c, v in cols.items():
        if c.startswith("x_"):
            ax[1].plot(u, v, lw=1, label=c)
    ax[1].set_ylabel("stroke [mm]")
    ax[1].legend(fontsize=8)
    for a in ax:
        a.set_xlabel(input_col)
        a.grid(alpha=0.3)
    fig.suptitle((f"{title}: " if title else "") + "against the input signal", fontsize=10)
    _save(fig, path)


def eigenvalues(result: dict, path, title: str = "") -> None:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 5))
    for pt in result["points"]:
        ev = np.array([complex(a, b) for a, b in pt.get("eigenvalues", [])])
        if ev.size:
            ax.plot(ev.real, ev.imag, "x", ms=7, label=f"{result['input']} = {pt['value']:g}")
    ax.axvline(0, color="k", lw=0.8)
    ax.set_xscale("symlog", linthresh=100.0)
    re = [a for pt in result["points"] for a, _ in pt.get("eigenvalues", [])] or [0.0]
    ax.set_xlim(min(-1e3, 3.0 * min(re)), max(1e3, 3.0 * max(re)))
    ax.set_xlabel("Re λ [1/s] (symlog)")
    ax.set_ylabel("Im λ [1/s]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title((f"{title}: " if title else "") + "eigenvalues of the linearisation (stable: all left of 0)",
                 fontsize=10)
    _save(fig, path)
