"""The thrust regulator's control element (cases/thrust_regulator.toml, docs/thrust_regulator.md) and its
committed CFD table luts/thrust_regulator.h5 (issue 23): the table is the valve's own, covers the
regulator's working envelope, its Cd is that of a sharp edge, and the flow area is the seed's
incomplete cone (its Appendix: the lateral surface of the frustum of the normal dropped from the seat
edge A to the slope, pi (r_A + r_B) |AB|) on each of the three slopes. Fast: no CFD."""
from __future__ import annotations

import math

import numpy as np
import pytest

from valvelut import api, config, paths
from valvelut.errors import DataFileError
from valvelut.tables import FileTables
from valvelut.valve import Valve

ROOT = paths.checkout_root()
VALVE = ROOT / "cases" / "thrust_regulator.toml"
LUT = ROOT / "luts" / "thrust_regulator.h5"
LPM = 1e-3 / 60


@pytest.fixture(scope="module")
def cfg():
    return config.load(VALVE)


@pytest.fixture(scope="module")
def lut():
    return api.open_lut(LUT)


def slopes(g: dict) -> list[tuple[np.ndarray, np.ndarray, float]]:
    """The three slopes of the closed element in the body's frame (seat plane z = 0, edge A at r = R_s),
    from the valve file's numbers alone: (inner corner, unit direction outward, length along the slope),
    tip slope first. The outermost slope passes through the edge A at closure (a sharp seat)."""
    rs = g["seat_diameter"] / 2
    beta = [math.radians(a) for a in g["slope_angles_deg"]]
    lengths = g["slope_lengths"]
    r_corner = [g["tip_diameter"] / 2]
    for b, length in zip(beta, lengths):
        r_corner.append(r_corner[-1] + length * math.tan(b))
    # the last inner corner lies on the outer slope, below the edge by (R_s - r) / tan(beta_3)
    top = np.array([r_corner[-2], -(rs - r_corner[-2]) / math.tan(beta[-1])])
    corners = [top]
    for b, length in zip(beta[-2::-1], lengths[-2::-1]):
        corners.insert(0, corners[0] - np.array([length * math.tan(b), length]))
    return [(c, np.array([math.sin(b), math.cos(b)]), length / math.cos(b))
            for c, b, length in zip(corners, beta, lengths)]


def incomplete_cone(g: dict, x: float, k: int) -> float | None:
    """pi (r_A + r_B) |AB|: B the foot of the normal from the edge A onto slope k at stroke x, None when
    the foot is off that slope."""
    a = np.array([g["seat_diameter"] / 2, 0.0])
    corner, u, length = slopes(g)[k]
    p = corner + np.array([0.0, x])  # the element lifts by x along the axis
    t = float(np.dot(a - p, u))
    if not 0.0 < t < length:
        return None
    b = p + t * u
    return math.pi * (a[0] + b[0]) * math.dist(a, b)


# strokes on each slope (docs/thrust_regulator.md): slope 3 up to 0.22 mm, slope 2 0.28-0.68 mm,
# slope 1 from 0.93 mm; the table's own strokes are two on each
ON_SLOPE = {2: (0.02e-3, 0.05e-3, 0.15e-3, 0.2e-3), 1: (0.3e-3, 0.35e-3, 0.5e-3, 0.6e-3, 0.65e-3),
            0: (0.95e-3, 1.0e-3, 1.1e-3, 1.2e-3)}


def test_the_slopes_of_the_file_make_the_valves_face(cfg):
    """The frame of the closed form above is the valve's: its face points are the corners, shifted by
    the closing lift."""
    v = Valve.from_config(cfg)
    face = v.face_points  # tip at z = 0 in the element's own frame
    corners = [c for c, _, _ in slopes(cfg["geometry"])]
    lift = face[1, 1] - corners[0][1]
    for c, f in zip(corners, face[1:4]):
        assert f == pytest.approx(c + np.array([0.0, lift]), abs=1e-12)
    assert v.contact_radius == pytest.approx(8e-3, rel=1e-9)
    assert v.seat_area == pytest.approx(math.pi * 8e-3 ** 2, rel=1e-9)


@pytest.mark.parametrize("k", [2, 1, 0])
def test_the_flow_area_is_the_incomplete_cone_of_each_slope(cfg, k):
    g = cfg["geometry"]
    v = Valve.from_config(cfg)
    beta = math.radians(g["slope_angles_deg"][k])
    for x in ON_SLOPE[k]:
        a = incomplete_cone(g, x, k)
        assert a is not None, (x, k)
        # every other slope's normal misses its slope or gives a larger area
        others = [incomplete_cone(g, x, j) for j in range(3) if j != k]
        assert all(o is None or o > a for o in others), (x, k)
        # the smallest frustum of the contour search: the normal's, pulled inward by <= 2e-3 of it
        found = v.flow_area(x)
        assert found <= a * (1 + 1e-9) and found == pytest.approx(a, rel=2e-3), (x, k)
        assert math.degrees(v.jet_angle(x)) == pytest.approx(math.degrees(beta), abs=3.0), (x, k)
    # the seed's eq. (5): on one slope the area is a quadratic in the stroke (exact for the closed form;
    # the contour search follows it to 2e-3)
    xs = np.array(ON_SLOPE[k])
    exact = np.array([incomplete_cone(g, x, k) for x in xs])
    fit = np.polyfit(xs, exact, 2)
    assert np.polyval(fit, xs) == pytest.approx(exact, rel=1e-9)
    if k == 2:  # the slope the edge closes on: A(0) = 0 and dA/dx(0) = 2 pi R_s sin(beta)
        assert fit[2] == pytest.approx(0.0, abs=1e-15)
        assert fit[1] == pytest.approx(2 * math.pi * g["seat_diameter"] / 2 * math.sin(beta), rel=1e-9)


def test_the_outer_slope_has_the_cones_closed_form(cfg):
    """Slope 3 carries the edge at closure: h = x sin(beta), A = pi h (2 R_s - h cos(beta)) (seed a's cone)."""
    g = cfg["geometry"]
    rs, beta = g["seat_diameter"] / 2, math.radians(g["slope_angles_deg"][2])
    for x in ON_SLOPE[2]:
        h = x * math.sin(beta)
        assert incomplete_cone(g, x, 2) == pytest.approx(math.pi * h * (2 * rs - h * math.cos(beta)), rel=1e-12)


def test_the_committed_table_is_the_valves_own(cfg, lut):
    assert lut.attrs["cfd_hash"] == config.cfd_hash(cfg)
    assert lut.attrs["geometry_kind"] == "multislope"
    assert lut.attrs["cd_reference"] == Valve.from_config(cfg).reference_definition
    table = FileTables(LUT).table_for(cfg)  # what every lumped command does with it
    assert table.valve["fluid"]["density"] == 998.0 and table.valve["fluid"]["viscosity"] == 1.0e-6
    other = config.load(VALVE, ["geometry.seat_diameter=15mm"])
    with pytest.raises(DataFileError, match=r"LUT computed for geometry\.seat_diameter=0\.016, the valve has 0\.015"):
        FileTables(LUT).table_for(other)


def test_the_tables_reference_and_gap_areas_are_the_incomplete_cone(cfg, lut):
    g = cfg["geometry"]
    xs = lut.axes["stroke"]
    on = {x: k for k, group in ON_SLOPE.items() for x in group}
    assert sorted(on[x] for x in xs) == [0, 0, 1, 1, 2, 2]  # two table strokes on each slope
    for i, x in enumerate(xs):
        a = incomplete_cone(g, float(x), on[float(x)])
        assert lut.raw.per_stroke["reference_area"][i] == pytest.approx(a, rel=2e-3)
        assert lut.raw.per_stroke["gap_area"][i] == pytest.approx(a, rel=2e-3)


def test_the_axes_cover_the_working_envelope(cfg, lut):
    xs, dps = lut.axes["stroke"], lut.axes["pressure_drop"]
    assert list(xs) == cfg["sweep"]["strokes"] and list(dps) == cfg["sweep"]["pressure_drops"]
    assert len(xs) == 6 and len(dps) == 6
    v = Valve.from_config(cfg)
    # from near closed (2 % of the full-open area) to the upper stop
    assert v.flow_area(float(xs[0])) < 0.03 * v.flow_area(cfg["poppet"]["stroke_max"])
    assert xs[-1] == cfg["poppet"]["stroke_max"] == 1.2e-3
    # 1 bar (full open near saturation) .. 40 bar (the whole inlet pressure across the element)
    assert dps[0] == 1e5 and dps[-1] == 40e5
    # every point converged, and at the design drop (40 -> 20 bar) the table spans 40-60 l/min
    assert np.all(np.isfinite(lut["cd"])) and np.all(np.isfinite(lut["flow_rate"]))
    j = list(dps).index(20e5)
    q = lut["flow_rate"][:, j]
    assert q[0] < 40 * LPM and q[-1] > 60 * LPM


def test_cd_is_a_sharp_edges(lut):
    cd = np.asarray(lut["cd"])
    assert np.all((cd > 0.5) & (cd < 0.9)), cd
    # referred to the incomplete cone: Q = Cd A_ref sqrt(2 dp / rho) at every point
    rho = lut.raw.valve["fluid"]["density"]
    dps = np.asarray(lut.axes["pressure_drop"])
    q = cd * lut.raw.per_stroke["reference_area"][:, None] * np.sqrt(2 * dps[None, :] / rho)
    assert q == pytest.approx(np.asarray(lut["flow_rate"]), rel=1e-6)


def test_the_single_poppet_reading_stays_inside_the_table(cfg, lut):
    """`simulate --valve cases/thrust_regulator.toml --q-lpm auto`: four steady points, all open."""
    from valvelut.lumped import forces, steady
    from valvelut.lumped.tableflows import table_flows

    model = forces.LutForceModel(lut.raw)
    flows = table_flows(cfg, model)
    ch = steady.characteristic(cfg, model, flows)
    assert len(flows) == 4 and all(s == "open" for s in ch.status)


def test_the_table_carries_its_mesh_and_start_path_uncertainty(lut):
    """The valve's studies (cases/thrust_regulator/studies/) are in the table: the mesh term (GCI of the
    8-cell mesh against 12 and 16 cells) at every point, the start-path term where a point solved from
    rest differs (docs/thrust_regulator.md: 1.2 % in Cd, 5.8 % in force at 0.6 mm, 4.5-20 bar)."""
    gci = np.asarray(lut["gci_cd"])
    assert np.all((gci > 0.02) & (gci < 0.06)), gci
    assert np.all(np.isfinite(lut["gci_force"])) and np.nanmax(lut["gci_force"]) == pytest.approx(0.1015, abs=1e-3)
    xs, dps = list(lut.axes["stroke"]), list(lut.axes["pressure_drop"])
    i, j = xs.index(0.6e-3), dps.index(9.5e5)
    assert abs(lut["path_force"][i, j]) == pytest.approx(0.0582, abs=1e-3)
    assert abs(lut["path_cd"][i, j]) == pytest.approx(0.0119, abs=1e-3)
    assert abs(lut["path_cd"][xs.index(1.2e-3), j]) < 3e-3  # full open: one state
    u = np.asarray(lut["uncertainty_cd"])
    assert np.all((u > 0.01) & (u < 0.03)), u  # GCI/2 in quadrature with the rest


def test_the_valve_draws_and_its_cfd_geometry_is_watertight(tmp_path, capsys):
    """`valvelut geometry` (the areas above at the sweep's strokes) and the workflow's geometry step."""
    import json

    from valvelut import cli

    assert cli.main(["geometry", "--valve", str(VALVE), "--plot", str(tmp_path / "p.png")]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["kind"] == "multislope" and out["contact_diameter"] == pytest.approx(16e-3, rel=1e-9)
    assert [round(s["flow_area"] * 1e6, 2) for s in out["strokes"]] == [0.86, 2.57, 7.51, 15.41, 30.28, 38.58]
    assert (tmp_path / "p.png").stat().st_size > 10_000
    for i in (0, 5):
        d = tmp_path / f"g{i}"
        assert cli.main(["cfd", "geometry", "--valve", str(VALVE), "--stroke-index", str(i), "--out", str(d)]) == 0
        info = json.loads((d / "geometry.json").read_text())
        assert info["poppet_watertight"] and info["fluid_watertight"]
        assert info["fluid_volume"] == pytest.approx(info["fluid_volume_section"], rel=1e-3)
