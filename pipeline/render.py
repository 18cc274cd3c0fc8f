"""Field pictures of one CFD case: pressure and velocity magnitude around the gap and in the whole
domain, rendered off screen with pyvista to PNG (``valvelut fields CASE_DIR --out PNG``).

The wedge is cut in its mid-plane (y = 0; x radial, z the valve axis) and the cut is mirrored about
the axis, so a picture shows the full axial section of the valve (flow upwards, +z; the poppet
cone points down into the bore).  Left column: the whole fluid domain; right column: a zoom on the
gap between the seat edge S and the cone (``zoom`` = half-width of the window, default
max(5 gap widths, 1 mm)) with a colour scale of its own (the range of the points inside it).
``field="wall"`` instead plots the gauge pressure along the poppet wall against the arc length from
the cone tip (as the seed paper's Fig. 11).  One row per field: ``p`` (gauge static pressure, rho * kinematic p, in bar; the outlet is at
``outlet.pressure``, 0 by default) and
``U`` (velocity magnitude in m/s) with evenly spaced in-plane streamlines (white, as the seed
paper's Fig. 10).  Pressure panels carry isobars.  Walls are drawn in black, the axis dash-dotted,
solid parts grey; the whole-domain panels show the zoom window as a green frame.

The case is read from ``system/controlDict`` (nothing is written into the case); a decomposed
case (only ``processor*/`` results) is read as decomposed.  Reads ``case.json`` (from
:func:`valvelut.pipeline.solve.setup`) for stroke, pressure drop, density and geometry, and shows
``point.json`` values (flow, Cd, force) in the title when the case has been post-processed.

pyvista renders each panel off screen (parallel projection onto the (r, z) plane, exact extent);
matplotlib frames the panels with axes in mm, colour bars with units and a title line.  PNGs above
``MAX_PNG_BYTES`` are redrawn at a lower resolution.  pyvista and matplotlib are imported inside the
functions.
"""
from __future__ import annotations

import io
import json
import math
from pathlib import Path

import numpy as np

from valvelut.errors import ConfigError, DataFileError
from valvelut.lutfile import atomic_file
from valvelut.pipeline.plots import pyplot
from valvelut.valve import Valve

FIELDS = ("p", "U")
FIELD_META = {
    "p": {"title": "p [bar]", "label": "static pressure p (gauge)", "cmap": "coolwarm"},
    "U": {"title": "|U| [m/s]", "label": "velocity magnitude |U|", "cmap": "inferno"},
}
PANEL = (900, 720)  # aspect of the zoom window (width, height)
SOLID_COLOUR = "#d0d0d0"  # background = solid parts (poppet, body)
N_CONTOURS = 12  # isobars in the pressure panels
DPI = 100
MAX_PNG_BYTES = 280_000  # above this the PNG is written at a lower resolution (a 256-colour palette last)


def _load_json(path: Path) -> dict:
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise DataFileError(f"{path}: cannot read ({exc})") from None


def case_info(case_dir: str | Path) -> dict:
    """Set-up facts of a case (``case.json``) plus the point dict (``point.json``) if present."""
    case_dir = Path(case_dir)
    if not case_dir.is_dir():
        raise DataFileError(f"{case_dir}: case folder not found")
    cj = case_dir / "case.json"
    if not cj.is_file():
        raise DataFileError(f"{cj}: not found (not a case set up by valvelut: run valvelut.pipeline.solve.setup)")
    info = _load_json(cj)
    for key in ("stroke", "geometry", "density"):
        if key not in info:
            raise DataFileError(f"{cj}: has no {key}")
    pj = case_dir / "point.json"
    info["point"] = _load_json(pj) if pj.is_file() else None
    sj = case_dir / "solve.json"
    info["solve"] = _load_json(sj) if sj.is_file() else None
    return info


def read_case(case_dir: str | Path, time: float | None = None):
    """(internal mesh with point data U and p, time) of the latest (or nearest given) time."""
    import pyvista

    pyvista.OFF_SCREEN = True
    case_dir = Path(case_dir)
    control = case_dir / "system" / "controlDict"
    if not control.is_file():
        raise DataFileError(f"{control}: not found (not an OpenFOAM case)")
    reader = pyvista.POpenFOAMReader(str(control))
    times = list(reader.time_values)
    if len(times) <= 1 and any(case_dir.glob("processor*")):
        reader.case_type = "decomposed"
        times = list(reader.time_values) or times
    if not times:
        raise DataFileError(f"{case_dir}: no time folders to read")
    t = times[-1] if time is None else min(times, key=lambda v: abs(v - time))
    reader.set_active_time_value(t)
    data = reader.read()
    mesh = data["internalMesh"]
    for name in FIELDS:
        if name not in mesh.point_data:
            raise DataFileError(f"{case_dir}: time {t:g} has no field {name}")
    return mesh, float(t)


def section(mesh, density: float):
    """Mid-plane cut of the wedge, mirrored about the axis, in mm: points (r, z, 0) with point arrays
    ``p_bar`` (gauge pressure [bar]) and ``U_mag`` [m/s]."""
    import pyvista

    cut = mesh.slice(normal=(0.0, 1.0, 0.0), origin=(0.0, 0.0, 0.0))
    if cut.n_points == 0:
        raise DataFileError("the mid-plane y = 0 does not cut the mesh (not a valvelut wedge?)")
    cut = cut.triangulate()
    pts = np.asarray(cut.points, dtype=float)
    faces = np.asarray(cut.faces).reshape(-1, 4)[:, 1:]
    n = pts.shape[0]
    r, z = pts[:, 0] * 1e3, pts[:, 2] * 1e3
    both = np.vstack([np.column_stack([r, z, np.zeros(n)]), np.column_stack([-r, z, np.zeros(n)])])
    tri = np.vstack([faces, faces[:, ::-1] + n])
    poly = pyvista.PolyData(both, np.hstack([np.full((tri.shape[0], 1), 3), tri]).ravel())
    p = np.asarray(cut.point_data["p"], dtype=float) * density / 1e5
    u = np.linalg.norm(np.asarray(cut.point_data["U"], dtype=float), axis=1)
    poly.point_data["p_bar"] = np.concatenate([p, p])
    poly.point_data["U_mag"] = np.concatenate([u, u])
    U = np.asarray(cut.point_data["U"], dtype=float)
    vec = np.zeros((2 * n, 3))
    vec[:n, 0], vec[:n, 1] = U[:, 0], U[:, 2]
    vec[n:, 0], vec[n:, 1] = -U[:, 0], U[:, 2]
    poly.point_data["U_rz"] = vec  # in-plane velocity (u_r, u_z) of the mirrored section
    return poly


def streamlines(poly, extent, start, spacing: float):
    """Evenly spaced in-plane streamlines of ``poly`` (as the seed paper's Fig. 10), or None."""
    r0, r1, z0, z1 = extent
    # the right half (r >= 0) only, mirrored afterwards: the two halves of the section share no points
    part = poly.clip_box((max(r0, 0.0), r1, z0, z1, -1.0, 1.0), invert=False)
    if part.n_points == 0 or float(np.abs(part.point_data["U_rz"]).max()) == 0.0:
        return None
    try:
        lines = part.streamlines_evenly_spaced_2D(vectors="U_rz", start_position=(start[0], start[1], 0.0),
                                                  separating_distance=spacing, separating_distance_ratio=0.5,
                                                  step_length=spacing / 10.0, step_unit="l", max_steps=3000,
                                                  closed_loop_maximum_distance=0.25 * spacing,
                                                  compute_vorticity=False)
    except (ValueError, RuntimeError):  # no usable seed (e.g. a start point outside the section)
        return None
    if not lines.n_points:
        return None
    if r0 < 0.0:
        lines = lines.merge(lines.reflect((1.0, 0.0, 0.0), point=(0.0, 0.0, 0.0)))
    return lines


def _gap(info: dict) -> tuple[float, float, float]:
    """(seat radius [mm], gap [mm], cone half angle [rad]) of a case (``case.json``)."""
    valve = Valve.from_config(info)
    return valve.seat_radius * 1e3, float(info.get("gap") or valve.gap(info["stroke"])) * 1e3, valve.cone_half_angle


def gap_window(info: dict, zoom_mm: float | None = None) -> tuple[float, float, float, float]:
    """(r_min, r_max, z_min, z_max) [mm] of the zoom window around the gap S-G (right half)."""
    rs, h, beta = _gap(info)
    cr, cz = rs - 0.5 * h * math.cos(beta), 0.5 * h * math.sin(beta)
    w = float(zoom_mm) if zoom_mm else max(5.0 * h, 1.0)
    if w <= 0:
        raise ConfigError(f"--zoom {zoom_mm}: must be > 0 mm")
    # window a bit downstream (the jet leaves along the cone, up and outwards)
    cr += 0.25 * w * math.sin(beta)
    cz += 0.25 * w * math.cos(beta)
    hw = w * PANEL[1] / PANEL[0]
    return cr - w, cr + w, cz - hw, cz + hw


def _outline(poly):
    """Boundary edges of the section (walls, inlet, outlet, and the axis line)."""
    return poly.extract_feature_edges(boundary_edges=True, feature_edges=False, manifold_edges=False,
                                      non_manifold_edges=False)


def _valve_name(case_dir, info: dict) -> str:
    """The valve's name: from case.json, or from the workflow layout results/<valve>/cfd-<hash>/xNN/dpNN."""
    if info.get("valve_name"):
        return str(info["valve_name"])
    p = Path(case_dir).resolve()
    return p.parents[2].name if len(p.parents) > 2 and p.parents[1].name.startswith("cfd-") else ""


def _title(info: dict, t: float, name: str = "") -> str:
    x = info["stroke"] * 1e3
    dp = info.get("pressure_drop")
    parts = [f"stroke {x:.3g} mm (gap {info.get('gap', float('nan')) * 1e3:.3g} mm)",
             f"Δp {dp / 1e5:.4g} bar" if dp is not None else ""]
    pt = info.get("point")
    if pt:
        def fin(k):
            v = pt.get(k)
            return isinstance(v, (int, float)) and math.isfinite(v)
        if fin("flow_rate"):
            parts.append(f"Q {pt['flow_rate'] * 6e4:.1f} l/min")
        if fin("cd"):
            parts.append(f"Cd {pt['cd']:.3f}")
        if fin("force_axial"):
            parts.append(f"F {pt['force_axial']:.1f} N")
        if fin("jet_angle"):
            parts.append(f"jet angle {pt['jet_angle']:.0f}°")
    status = (info.get("solve") or {}).get("status") or (pt or {}).get("status")
    parts.append(f"{info.get('turbulence', '')}, {status or 'not solved'}, iteration {t:g}".strip(", "))
    text = ", ".join(p for p in parts if p)
    return f"{name}: {text}" if name else text


def _panel(poly, edges, key: str, cmap: str, clim, extent, width_px: int, contours=None, lines=None):
    """Render ``poly`` coloured by ``key`` inside ``extent`` (r0, r1, z0, z1) [mm] -> RGB array."""
    import pyvista

    r0, r1, z0, z1 = extent
    height_px = max(50, int(round(width_px * (z1 - z0) / (r1 - r0))))
    pl = pyvista.Plotter(off_screen=True, window_size=(width_px, height_px))
    try:
        pl.set_background(SOLID_COLOUR)
        pl.add_mesh(poly, scalars=key, cmap=cmap, clim=clim, show_scalar_bar=False, lighting=False,
                    interpolate_before_map=True)
        if contours is not None and contours.n_points:
            pl.add_mesh(contours, color="#202020", line_width=1, opacity=0.45, lighting=False)
        if lines is not None:
            pl.add_mesh(lines, color="white", line_width=1, opacity=0.55, lighting=False)
        if edges.n_points:
            pl.add_mesh(edges, color="black", line_width=2, lighting=False)
        cx, cz = 0.5 * (r0 + r1), 0.5 * (z0 + z1)
        pl.enable_parallel_projection()
        cam = pl.camera
        cam.focal_point = (cx, cz, 0.0)
        cam.position = (cx, cz, 1000.0)
        cam.up = (0.0, 1.0, 0.0)
        cam.parallel_scale = 0.5 * (z1 - z0)
        cam.clipping_range = (1.0, 2000.0)
        img = pl.screenshot(return_img=True)
    finally:
        pl.close()
    return img


def render(case_dir: str | Path, out: str | Path, field: str | None = None, time: float | None = None,
           zoom_mm: float | None = None, width_px: int = 700, stream: bool = True) -> Path:
    """Render ``field`` ("p", "U", or None for both; "wall": :func:`render_wall`) to the PNG ``out`` (atomically).

    pyvista renders each panel off screen (parallel projection onto the (r, z) plane, exact extent);
    matplotlib frames them with axes in mm, colour bars with units and the title.
    """
    import pyvista

    if field == "wall":
        return render_wall(case_dir, out, time)
    if field is not None and field not in FIELDS:
        raise ConfigError(f"--field {field!r}: expected p, U or wall")
    fields = FIELDS if field is None else (field,)
    out = Path(out)
    if out.suffix.lower() != ".png":
        raise ConfigError(f"--out {out}: expected a .png file")
    folder = out.parent if str(out.parent) else Path(".")
    if not folder.is_dir():
        raise ConfigError(f"--out {out}: folder {folder} does not exist")
    info = case_info(case_dir)
    mesh, t = read_case(case_dir, time)
    pyvista.OFF_SCREEN = True
    poly = section(mesh, float(info["density"]))
    edges = _outline(poly)
    b = poly.bounds
    m = 0.03 * max(b[1] - b[0], b[3] - b[2])
    whole = (b[0] - m, b[1] + m, b[2] - m, b[3] + m)
    zoom = gap_window(info, zoom_mm)
    pts = np.asarray(poly.points)
    inside = ((pts[:, 0] >= zoom[0]) & (pts[:, 0] <= zoom[1]) & (pts[:, 1] >= zoom[2]) & (pts[:, 1] <= zoom[3]))
    if not inside.any():
        raise ConfigError(f"{case_dir}: zoom window r {zoom[0]:.3g}..{zoom[1]:.3g} mm, "
                          f"z {zoom[2]:.3g}..{zoom[3]:.3g} mm holds no mesh point")

    rs, h, beta = _gap(info)
    # streamline seeds: in the bore for the whole domain, mid-gap for the zoom
    seeds = ((0.5 * rs, -0.5 * info["geometry"]["inlet_length"] * 1e3),
             (rs - 0.5 * h * math.cos(beta), 0.5 * h * math.sin(beta)))

    plt = pyplot()
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import Normalize

    nrow = len(fields)
    fig, axes = plt.subplots(nrow, 2, figsize=(12, 5.2 * nrow + 0.6), squeeze=False, layout="constrained",
                             gridspec_kw={"width_ratios": [1.0, (zoom[1] - zoom[0]) / (zoom[3] - zoom[2])
                                                           * (whole[3] - whole[2]) / (whole[1] - whole[0])]})
    for row, name in enumerate(fields):
        key = "p_bar" if name == "p" else "U_mag"
        meta = FIELD_META[name]
        vals = np.asarray(poly.point_data[key], dtype=float)
        for col, (extent, sel, where) in enumerate(((whole, np.ones(vals.shape, bool), "whole domain"),
                                                    (zoom, inside, "zoom on the gap"))):
            v = vals[sel & np.isfinite(vals)]
            lo, hi = (float(v.min()), float(v.max())) if v.size else (0.0, 1.0)
            if name == "U":
                lo = 0.0
            if hi <= lo:
                hi = lo + max(abs(lo) * 1e-3, 1e-9)
            contours = None
            if name == "p":
                contours = poly.contour(isosurfaces=np.linspace(lo, hi, N_CONTOURS + 2)[1:-1], scalars=key)
            lines = None
            if name == "U" and stream:
                start = seeds[col]
                lines = streamlines(poly, extent, start, 0.035 * (extent[1] - extent[0]))
            img = _panel(poly, edges, key, meta["cmap"], (lo, hi), extent, width_px, contours, lines)
            ax = axes[row, col]
            ax.imshow(img, extent=extent, origin="upper", interpolation="antialiased")
            ax.set_xlim(extent[0], extent[1])
            ax.set_ylim(extent[2], extent[3])
            ax.set_xlabel("r [mm]")
            ax.set_ylabel("z [mm]  (axis, flow +z)")
            ax.set_title(f"{meta['label']}, {where}", fontsize=10)
            fig.colorbar(ScalarMappable(norm=Normalize(lo, hi), cmap=meta["cmap"]), ax=ax, label=meta["title"],
                         shrink=0.9, pad=0.02)
            if col == 0:
                ax.axvline(0.0, color="0.35", lw=0.8, ls="-.")
                r0, r1, z0, z1 = zoom
                ax.plot([r0, r1, r1, r0, r0], [z0, z0, z1, z1, z0], color="lime", lw=1.2)
    fig.suptitle(_title(info, t, _valve_name(case_dir, info)), fontsize=11)
    try:
        return atomic_file(out, lambda tmp: tmp.write_bytes(_png_bytes(fig)))
    finally:
        plt.close(fig)


def _png_bytes(fig) -> bytes:
    """The figure as PNG; busy fields make big PNGs: the resolution is lowered step by step, a
    256-colour palette last, to stay near ``MAX_PNG_BYTES``."""
    dpi = DPI
    for _ in range(2):  # the size goes with the pixel count: one resave at the scaled resolution
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=dpi)
        data = buf.getvalue()
        if len(data) <= MAX_PNG_BYTES:
            break
        dpi = max(60.0, dpi * math.sqrt(MAX_PNG_BYTES / len(data)) * 0.92)
    else:
        from PIL import Image

        img = Image.open(io.BytesIO(data)).convert("RGB")
        img = img.quantize(colors=256, method=Image.Quantize.FASTOCTREE, dither=Image.Dither.NONE)
        buf = io.BytesIO()
        img.save(buf, format="PNG", optimize=True)
        data = buf.getvalue()
    return data


def wall_profile(case_dir: str | Path, time: float | None = None) -> dict:
    """Gauge pressure along the poppet wall in the mid-plane (as the seed paper's Fig. 11).

    Returns ``s`` (arc length from the cone tip [mm]), ``r``, ``z`` [mm], ``p`` [bar] (face values of
    patch ``poppet``, ordered from the tip to the outlet), and ``time``.
    """
    import pyvista

    pyvista.OFF_SCREEN = True
    case_dir = Path(case_dir)
    info = case_info(case_dir)
    control = case_dir / "system" / "controlDict"
    if not control.is_file():
        raise DataFileError(f"{control}: not found (not an OpenFOAM case)")
    reader = pyvista.POpenFOAMReader(str(control))
    if len(reader.time_values) <= 1 and any(case_dir.glob("processor*")):
        reader.case_type = "decomposed"
    times = list(reader.time_values)
    if not times:
        raise DataFileError(f"{case_dir}: no time folders to read")
    t = times[-1] if time is None else min(times, key=lambda v: abs(v - time))
    reader.enable_all_patch_arrays()
    reader.set_active_time_value(t)
    data = reader.read()
    if "boundary" not in data.keys() or "poppet" not in data["boundary"].keys():
        raise DataFileError(f"{case_dir}: no patch poppet")
    patch = data["boundary"]["poppet"]
    pts = np.asarray(patch.cell_centers().points, dtype=float)
    p = np.asarray(patch.cell_data["p"], dtype=float) * float(info["density"]) / 1e5
    r, z = pts[:, 0] * 1e3, pts[:, 2] * 1e3
    # order along the profile: from the tip (lowest z) upwards; the cone and the cylinder are monotonic in z
    # except for the flat cone base of a poppet wider than the cone, ordered by r there
    order = np.lexsort((r, z))
    r, z, p = r[order], z[order], p[order]
    s = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(r), np.diff(z)))]) + math.hypot(r[0], 0.0)
    return {"s": s, "r": r, "z": z, "p": p, "time": float(t), "info": info}


def render_wall(case_dir: str | Path, out: str | Path, time: float | None = None) -> Path:
    """Line plot of the pressure along the poppet wall (``valvelut fields --field wall``)."""
    out = Path(out)
    if out.suffix.lower() != ".png":
        raise ConfigError(f"--out {out}: expected a .png file")
    folder = out.parent if str(out.parent) else Path(".")
    if not folder.is_dir():
        raise ConfigError(f"--out {out}: folder {folder} does not exist")
    w = wall_profile(case_dir, time)
    info = w["info"]
    valve = Valve.from_config(info)
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(9, 5.0), layout="constrained")
    ax.plot(w["s"], w["p"], "-", color="tab:blue", lw=1.8, label="CFD, poppet wall (mid-plane face centres)")
    dp = info.get("pressure_drop")
    p_out = float(info.get("outlet_pressure", 0.0)) / 1e5
    if dp is not None:
        ax.axhline(p_out + dp / 1e5, color="tab:red", ls="--", lw=1, label=f"inlet {p_out + dp / 1e5:.4g} bar")
    ax.axhline(p_out, color="0.3", ls=":", lw=1, label=f"outlet {p_out:.4g} bar")
    # the gap: the point of the cone nearest the seat edge S
    rs = valve.seat_radius * 1e3
    k = int(np.argmin(np.hypot(w["r"] - rs, w["z"])))
    ax.axvline(w["s"][k], color="tab:green", lw=1, label=f"gap (nearest to the seat edge), s = {w['s'][k]:.3g} mm")
    rp = valve.poppet_radius * 1e3
    kb = int(np.argmin(np.abs(w["r"] - rp) + 1e3 * (w["r"] < rp - 1e-6)))
    ax.axvline(w["s"][kb], color="0.5", lw=1, ls="-.", label="cone base / poppet rim")
    ax.set_xlabel("arc length along the poppet from the cone tip s [mm]")
    ax.set_ylabel("static pressure p (gauge) [bar]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    lines, line = [], "pressure along the poppet wall — "
    for part in _title(info, w["time"], _valve_name(case_dir, info)).split(", "):  # wrap between items
        if len(line) + len(part) > 95 and line.strip():
            lines.append(line.rstrip(", "))
            line = ""
        line += part + ", "
    lines.append(line.rstrip(", "))
    fig.suptitle("\n".join(lines), fontsize=9.5)

    def writer(tmp: Path) -> None:
        with open(tmp, "wb") as fh:
            fig.savefig(fh, format="png", dpi=DPI)

    try:
        return atomic_file(out, writer)
    finally:
        plt.close(fig)
