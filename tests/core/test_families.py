"""Geometry families (valvelut.valve, valvelut.contours): known areas, contact lines, jet angles and the
one-line errors of impossible valves. The areas measured on meshed geometry are in test_family_cfd.py."""
from __future__ import annotations

import math

import numpy as np
import pytest

from valvelut import config, contours
from valvelut.errors import ConfigError
from valvelut.valve import BallValve, ConeValve, ContourValve, DiscValve, MultiSlopeValve, Valve

BASE = {"chamber_diameter": 32e-3, "inlet_length": 16e-3, "chamber_length": 20e-3, "seat_diameter": 16e-3}
FAMILIES = {
    "cone": dict(kind="cone", poppet_diameter=22e-3),
    "multislope": dict(kind="multislope", slope_angles_deg=[20.0, 45.0, 70.0], slope_lengths=[3e-3, 8e-3, 2e-3],
                       poppet_diameter=24e-3),
    "ball": dict(kind="ball", ball_diameter=20e-3),
    "ball_conical_seat": dict(kind="ball", ball_diameter=20e-3, seat_type="chamfer", seat_chamfer_width=2.5e-3,
                              seat_chamfer_angle_deg=30.0),
    "disc_land": dict(kind="disc", poppet_diameter=24e-3, seat_type="land", seat_land_width=1e-3, seat_land_height=2e-3),
    "cone_nose": dict(kind="cone", poppet_diameter=22e-3, nose_length=0.5e-3, nose_clearance=0.05e-3),
    "cone_chamfer": dict(kind="cone", poppet_diameter=22e-3, seat_type="chamfer", seat_chamfer_width=1e-3,
                         seat_chamfer_angle_deg=30.0),
    "contour": dict(kind="contour", poppet_contour=[[0, 5e-3], [6e-3, 6e-3], [10e-3, 9e-3], [11e-3, 12e-3]],
                    seat_contour=[[8e-3, -2e-3], [8e-3, 0], [9e-3, 0.5e-3], [14e-3, 0.5e-3]]),
}


def valve(name: str, **extra) -> Valve:
    return Valve.from_config(config.resolve({"geometry": {**BASE, **FAMILIES[name], **extra}}, name))


def frustum(a, b) -> float:
    return math.pi * (a[0] + b[0]) * math.dist(a, b)


def test_each_kind_builds_its_family():
    kinds = {n: type(valve(n)) for n in FAMILIES}
    assert kinds["cone"] is ConeValve and kinds["multislope"] is MultiSlopeValve and kinds["ball"] is BallValve
    assert kinds["disc_land"] is DiscValve and kinds["contour"] is ContourValve


def test_the_cone_on_a_sharp_edge_keeps_its_closed_forms_and_the_contour_search_agrees():
    v = valve("cone")
    rs, beta = 8e-3, math.radians(45.0)
    assert v.seat_area == pytest.approx(math.pi * rs ** 2, rel=1e-15)
    assert v.contact_radius == pytest.approx(rs, rel=1e-12)
    for x in (0.02e-3, 0.3e-3, 1e-3):
        h = x * math.sin(beta)
        assert v.reference_area(x) == pytest.approx(math.pi * 16e-3 * x, rel=1e-15)
        assert v.flow_area(x) == pytest.approx(math.pi * h * (2 * rs - h * math.cos(beta)), rel=1e-15)
        # the smallest frustum is not exactly the normal's (the radius weight pulls it inward): within 1e-3
        searched = contours.throat(v.body, v.poppet_contour(x))[0]
        assert searched == pytest.approx(v.flow_area(x), rel=1e-3)
        assert searched <= v.flow_area(x) * (1 + 1e-12)
        assert v.jet_angle(x) == pytest.approx(beta)


def test_multislope_flow_area_is_the_incomplete_cone_while_the_normal_lands_on_one_slope():
    v = valve("multislope")
    # slope 2 (45 deg) passes r = 8 mm at the contact; the normal from the seat edge S lands on it
    s = np.array([8e-3, 0.0])
    for x in (0.05e-3, 0.3e-3):
        beta = math.radians(45.0)
        h = x * math.sin(beta)
        g = s + h * np.array([-math.cos(beta), math.sin(beta)])
        assert v.flow_area(x) == pytest.approx(frustum(s, g), rel=2e-3)
        assert v.jet_angle(x) == pytest.approx(beta, abs=math.radians(1.0))


def test_ball_on_a_sharp_edge_the_throat_points_at_the_centre():
    v = valve("ball")
    rb, rs = 10e-3, 8e-3
    zc0 = math.sqrt(rb ** 2 - rs ** 2)  # centre above the seat plane at closure
    assert v.closure[0] == pytest.approx(zc0, rel=1e-6)  # the arc polyline's sagitta: 2e-6 of the radius
    for x in (0.05e-3, 0.5e-3):
        c = np.array([0.0, zc0 + x])
        s = np.array([rs, 0.0])
        g = c + (s - c) * rb / math.dist(s, c)
        assert v.flow_area(x) == pytest.approx(frustum(s, g), rel=1e-12)
        searched = contours.throat(v.body, v.poppet_contour(x))[0]  # on the arc polyline
        assert searched == pytest.approx(v.flow_area(x), rel=2e-3)
    assert v.seat_area == pytest.approx(math.pi * rs ** 2, rel=1e-12)


def test_ball_on_a_conical_seat_touches_the_cone_where_its_normal_passes_the_centre():
    v = valve("ball_conical_seat")
    a = math.radians(30.0)  # seat half angle from the axis; the face's normal makes that angle with the r
    # axis, and the ball touches where its radius lies along that normal: r_c = R cos(a)
    assert v.contact_radius == pytest.approx(10e-3 * math.cos(a), rel=1e-4)
    assert 8e-3 < v.contact_radius < 8e-3 + 2.5e-3


def test_disc_on_a_land_seals_at_the_inner_edge_and_jets_at_the_free_streamline_angle():
    v = valve("disc_land")
    assert v.contact_radius == pytest.approx(8e-3)
    assert v.seat_area == pytest.approx(math.pi * 8e-3 ** 2)
    x = 0.1e-3
    # the curtain at the inner edge (the smallest frustum leans inward by a little: 2e-5 here)
    assert v.flow_area(x) == pytest.approx(2 * math.pi * 8e-3 * x, rel=1e-4)
    assert math.degrees(v.jet_angle(x)) == pytest.approx(69.0)


def test_nose_in_the_bore_the_clearance_is_the_passage_until_it_clears():
    v = valve("cone_nose")
    rb, c = 8e-3, 0.05e-3
    annulus = math.pi * (rb ** 2 - (rb - c) ** 2)
    assert v.flow_area(0.3e-3) == pytest.approx(annulus, rel=1e-9)  # nose 0.2 mm in the bore
    assert v.flow_area(0.8e-3) > 5 * annulus  # cleared: the cone gap is the passage
    # continuous in x: no jump where the nose clears
    xs = np.linspace(0.45e-3, 0.6e-3, 31)
    a = np.array([v.flow_area(float(x)) for x in xs])
    assert np.all(np.diff(a) >= -1e-15) and np.max(np.diff(a)) < 0.2 * a[0]
    assert "A_min" in v.reference_definition  # pi d x means nothing while the nose is in the bore


def test_chamfered_seat_moves_the_contact_line_and_the_seat_area():
    v = valve("cone_chamfer")
    # 45 deg cone on a 30 deg chamfer: the cone (flatter) touches the chamfer's outer edge
    assert v.contact_radius == pytest.approx(9e-3, rel=1e-9)
    assert v.seat_area == pytest.approx(math.pi * 9e-3 ** 2, rel=1e-9)
    assert v.reference_area(0.2e-3) == pytest.approx(math.pi * 18e-3 * 0.2e-3, rel=1e-12)


def test_closed_force_area_is_inside_the_contact_line_for_every_family():
    """A closed valve's force is p times the area inside the contact line: for each family the area
    the contours give equals pi r_c^2 (minus a stem)."""
    for name in FAMILIES:
        v = valve(name)
        assert v.seat_area == pytest.approx(math.pi * (v.contact_radius ** 2 - v.stem_radius ** 2), rel=1e-12), name
    v = valve("cone", stem_diameter=4e-3)
    assert v.seat_area == pytest.approx(math.pi * (8e-3 ** 2 - 2e-3 ** 2), rel=1e-12)


def test_domain_is_closed_and_its_volume_is_positive_for_every_family():
    for name in FAMILIES:
        v = valve(name)
        d = v.domain(0.3e-3)
        assert d.area > 0 and d.volume > 0, name
        assert d.gap == pytest.approx(v.gap(0.3e-3), rel=1e-9), name
        assert {n for n, _ in d.segments} >= {"inlet", "seat", "chamber", "outlet", "poppet"}


# ---------------------------------------------------------------- validation

@pytest.mark.parametrize("name, extra, match", [
    ("ball", {"ball_diameter": 15e-3}, "ball_diameter .* must exceed geometry.seat_diameter"),
    ("disc_land", {"poppet_diameter": 15e-3}, "poppet_diameter .* must exceed"),
    ("multislope", {"slope_lengths": [0.5e-3, 0.5e-3, 0.5e-3], "poppet_diameter": 2e-3}, "cannot close on its seat"),
    ("multislope", {"slope_lengths": [1e-3, 1e-3]}, "2 values for 3 slopes"),
    ("cone", {"cone_half_angle_deg": 89.0}, "cone_half_angle_deg: must be <= 85"),
    ("cone_nose", {"nose_clearance": 0.0}, "nose_clearance"),
    ("cone_nose", {"nose_length": 0.02e-3}, "nose_length .* too short"),
    ("disc_land", {"seat_land_width": 0.0}, "seat_land_width: must be > 0"),
    ("cone", {"ball_diameter": 12e-3}, "geometry.ball_diameter is not a key of geometry.kind = cone"),
    ("contour", {"poppet_contour": [[0, 5e-3], [10e-3, 5e-3], [5e-3, 4e-3], [6e-3, 9e-3]]}, "crosses itself"),
    ("contour", {"poppet_contour": [[0, 5e-3], [6e-3, 6e-3]]}, "cannot close on its seat"),
    ("ball", {"chamber_diameter": 19e-3}, "chamber_diameter .* too small"),
])
def test_impossible_valves_are_refused_in_one_line_naming_the_key(name, extra, match):
    with pytest.raises(ConfigError, match=match) as err:
        valve(name, **extra)
    assert "\n" not in str(err.value)


def test_contours_that_intersect_are_measured_by_shapely():
    body = np.array([(8e-3, -5e-3), (8e-3, 0.0), (16e-3, 0.0)])
    poppet = np.array([(0.0, -3e-3), (12e-3, 1e-3)])  # cuts through the seat edge
    assert contours.overlap_area(body, poppet) > 0
    s, rc = contours.closing_lift(body, poppet)
    assert contours.overlap_area(body, poppet - (0.0, s)) < 1e-15


def test_format_one_valves_keep_their_cfd_hash():
    """The new geometry keys are not part of a plain cone's CFD spec: the committed LUT stays valid."""
    cfg = config.load()
    spec = config.cfd_spec(cfg)["geometry"]
    assert set(spec) == {"seat_diameter", "cone_half_angle_deg", "poppet_diameter", "stem_diameter",
                         "chamber_diameter", "inlet_length", "chamber_length"}
    other = config.apply_overrides(cfg, {"geometry.seat_type": "chamfer", "geometry.seat_chamfer_width": 1e-3})
    assert config.cfd_hash(other) != config.cfd_hash(cfg)


# ---------------------------------------------------------------- contour files

POPPET_MM = [(0, 5), (6, 6), (10, 9), (11, 12)]
SEAT_MM = [(8, -2), (8, 0), (9, 0.5), (14, 0.5)]


def write_valve(tmp_path, geometry: str):
    p = tmp_path / "v.toml"
    p.write_text("[geometry]\nkind = \"contour\"\nchamber_diameter = 32e-3\n" + geometry)
    return p


def write_csv(path, pts, header="r_mm,z_mm", scale=1.0):
    path.write_text(header + "\n" + "\n".join(f"{r * scale},{z * scale}" for r, z in pts) + "\n")
    return path.name


def write_dxf(path, pts, insunits: int | None, arc: bool = False):
    import ezdxf

    doc = ezdxf.new()
    if insunits is not None:
        doc.header["$INSUNITS"] = insunits
    msp = doc.modelspace()
    if arc:  # the same face with its last segment as two lines and an arc piece in between, out of order
        msp.add_line(pts[2], pts[3])
        msp.add_lwpolyline(pts[:3])
    else:
        msp.add_lwpolyline(pts)
    doc.saveas(path)
    return path.name


def test_csv_contours_in_mm_or_m_give_the_same_valve(tmp_path):
    a = write_valve(tmp_path, f'poppet_contour_file = "{write_csv(tmp_path / "p.csv", POPPET_MM)}"\n'
                              f'seat_contour_file = "{write_csv(tmp_path / "s.csv", SEAT_MM)}"\n')
    cfg_mm = config.load(a)
    b = tmp_path / "b"
    b.mkdir()
    bv = write_valve(b, f'poppet_contour_file = "{write_csv(b / "p.csv", POPPET_MM, "r [m],z [m]", 1e-3)}"\n'
                        f'seat_contour_file = "{write_csv(b / "s.csv", SEAT_MM, "r (m),z (m)", 1e-3)}"\n')
    cfg_m = config.load(bv)
    assert np.allclose(cfg_mm["geometry"]["poppet_contour"], np.array(POPPET_MM) * 1e-3, rtol=1e-12)
    assert np.allclose(cfg_mm["geometry"]["seat_contour"], cfg_m["geometry"]["seat_contour"], rtol=1e-12)
    v = Valve.from_config(cfg_mm)
    assert v.contact_radius == pytest.approx(8e-3) and v.seat_area == pytest.approx(math.pi * 64e-6)


def test_a_contour_file_without_units_is_refused_unless_the_valve_file_states_them(tmp_path):
    p = write_csv(tmp_path / "p.csv", POPPET_MM, "r,z")
    s = write_csv(tmp_path / "s.csv", SEAT_MM, "r,z")
    v = write_valve(tmp_path, f'poppet_contour_file = "{p}"\nseat_contour_file = "{s}"\n')
    with pytest.raises(ConfigError, match="declares no length unit") as err:
        config.load(v)
    assert "\n" not in str(err.value) and "poppet_contour_file" in str(err.value)
    v.write_text(v.read_text() + 'contour_unit = "mm"\n')
    assert Valve.from_config(config.load(v)).contact_radius == pytest.approx(8e-3)


def test_dxf_contours_need_declared_units(tmp_path):
    p3 = [(r, z) for r, z in POPPET_MM]
    s = write_csv(tmp_path / "s.csv", SEAT_MM)
    v = write_valve(tmp_path, f'poppet_contour_file = "{write_dxf(tmp_path / "p.dxf", p3, 0)}"\n'
                              f'seat_contour_file = "{s}"\n')
    with pytest.raises(ConfigError, match=r"INSUNITS = 0\) declares no length unit"):
        config.load(v)
    write_dxf(tmp_path / "p.dxf", p3, 4, arc=True)  # mm, entities out of order
    cfg = config.load(v)
    assert np.allclose(cfg["geometry"]["poppet_contour"], np.array(POPPET_MM) * 1e-3, atol=1e-12)
    v.write_text(v.read_text() + 'contour_unit = "m"\n')
    with pytest.raises(ConfigError, match="is in mm, geometry.contour_unit says m"):
        config.load(v)


def test_contour_points_and_a_file_together_are_refused(tmp_path):
    v = write_valve(tmp_path, f'poppet_contour_file = "{write_csv(tmp_path / "p.csv", POPPET_MM)}"\n'
                              'poppet_contour = [[0, 0.005], [0.011, 0.012]]\nseat_contour = [[0.008, 0], [0.014, 0]]\n')
    with pytest.raises(ConfigError, match="not both"):
        config.load(v)


# ---------------------------------------------------------------- the examples and `valvelut geometry`

EXAMPLES = ("reference_prv", "multislope_regulator", "ball_check", "disc_nozzle_flapper", "contour_poppet")


@pytest.mark.parametrize("name", EXAMPLES)
def test_each_example_valve_loads_and_draws_its_profile(name, tmp_path, capsys):
    import json

    from valvelut import cli, paths

    toml = paths.checkout_root() / "cases" / f"{name}.toml"
    png = tmp_path / "p.png"
    assert cli.main(["geometry", "--valve", str(toml), "--plot", str(png)]) == 0
    out = json.loads(capsys.readouterr().out)
    cfg = config.load(toml)
    assert out["kind"] == cfg["geometry"]["kind"]
    assert png.stat().st_size > 10_000 and png.read_bytes()[:4] == b"\x89PNG"
    strokes = out["strokes"]
    assert [s["stroke"] for s in strokes] == cfg["sweep"]["strokes"]
    assert all(s["flow_area"] > 0 and s["gap"] > 0 for s in strokes)
    assert all(b["flow_area"] >= a["flow_area"] * 0.999 for a, b in zip(strokes, strokes[1:]))
    # the CFD workflow's geometry step: watertight trimesh solids of the poppet and the fluid
    assert cli.main(["cfd", "geometry", "--valve", str(toml), "--stroke-index", "0", "--out", str(tmp_path / "g")]) == 0
    info = json.loads((tmp_path / "g" / "geometry.json").read_text())
    assert info["poppet_watertight"] and info["fluid_watertight"]
    if "fluid_volume_section" in info:  # every family but the blockMesh cone: against Pappus on the section
        assert info["fluid_volume"] == pytest.approx(info["fluid_volume_section"], rel=1e-3)


@pytest.mark.parametrize("name", EXAMPLES)
def test_each_example_has_its_own_committed_table_and_the_lumped_model_reproduces_its_cfd_points(name):
    """The committed LUT of each example is the valve's own (CFD hash), states the area its Cd refers
    to, and the lumped force model gives back the CFD flow and force at every table point: Cd referred
    to the family's reference area round-trips through Q = Cd A_ref(x) sqrt(2 dp / rho)."""
    from valvelut import api, paths
    from valvelut.lumped import forces

    root = paths.checkout_root()
    cfg = config.load(root / "cases" / f"{name}.toml")
    lut = api.open_lut(root / "luts" / f"{name}.h5")
    assert lut.attrs["cfd_hash"] == config.cfd_hash(cfg)
    v = Valve.from_config(cfg)
    if name != "reference_prv":  # written before the attribute existed; a cone on a sharp seat: pi d x
        assert lut.attrs["cd_reference"] == v.reference_definition
        assert lut.attrs["geometry_kind"] == cfg["geometry"]["kind"]
    model = forces.LutForceModel(lut.raw)
    xs, dps = lut.axes["stroke"], lut.axes["pressure_drop"]
    q, f = lut["flow_rate"], lut["force_axial"]
    dpa = lut["pressure_drop_actual"]
    for i, x in enumerate(xs):
        for j, dp in enumerate(dps):
            if not np.isfinite(q[i, j]):
                continue
            assert dpa[i, j] == pytest.approx(dp, rel=1e-6)
            assert model.flow(x, dp) == pytest.approx(q[i, j], rel=1e-4), (x, dp)
            assert model.force(x, dp) == pytest.approx(f[i, j], rel=1e-4), (x, dp)
    # the characteristic the workflow prints (simulate --q-lpm auto): steady points inside the table
    from valvelut.lumped import steady
    from valvelut.lumped.tableflows import table_flows

    flows = table_flows(cfg, model)
    ch = steady.characteristic(cfg, model, flows)
    assert len(flows) == 4 and all(s == "open" for s in ch.status)
    assert np.all((ch.x >= xs[0]) & (ch.x <= xs[-1]))


@pytest.mark.parametrize("name", list(FAMILIES))
def test_the_analytic_force_model_knows_each_family(name):
    """--model analytic on any family: the closed valve's force is p A_seat (inside the contact line),
    Q = Cd A_ref(x) sqrt(2 dp / rho) on the family's reference area, and with jet_angle_model = geometry
    the momentum flow force 2 Cd dp cos(theta) A_ref(x) uses the family's own jet angle.  While a nose is
    in the bore the orifice is in series with the clearance's laminar resistance 12 mu l / (pi d_m c^3),
    l = nose_length - x (tests/lumped/test_nose_law.py), and the flow force scales with Q^2."""
    from valvelut.lumped import forces

    cfg = config.resolve({"geometry": {**BASE, **FAMILIES[name]}, "forces": {"jet_angle_model": "geometry"}}, name)
    v = Valve.from_config(cfg)
    m = forces.AnalyticForceModel(cfg)
    dp, rho, cd = 10e5, cfg["fluid"]["density"], cfg["forces"]["discharge_coefficient"]
    assert m.force(0.0, dp) == pytest.approx(dp * v.seat_area, rel=1e-12)
    for x in (0.1e-3, 0.4e-3, 0.9e-3):
        q_orifice = cd * v.reference_area_at(x) * math.sqrt(2 * dp / rho)
        ratio = 1.0
        if x < v.nose_length:  # the root of dp = R q + (dp / q_orifice^2) q^2
            c, mu = v.nose_clearance, rho * cfg["fluid"]["viscosity"]
            r = 12 * mu * (v.nose_length - x) / (math.pi * (v.seat_diameter - c) * c ** 3)
            ratio = max(np.roots([dp / q_orifice ** 2, r, -dp]).real) / q_orifice
            assert ratio < 0.9  # the clearance matters here
        assert m.flow(x, dp) == pytest.approx(q_orifice * ratio, rel=2e-3)
        theta = v.jet_angle(x)
        ff = 2 * cd * dp * math.cos(theta) * v.reference_area_at(x) * ratio ** 2
        assert m.flow_force(x, dp) == pytest.approx(ff, rel=5e-3, abs=1e-6 * dp * v.seat_area)
        assert m.force(x, dp) == pytest.approx(m.qf1(x, dp)[1], rel=1e-9)


def test_a_sweep_stroke_whose_gap_the_mesh_cannot_resolve_is_refused():
    with pytest.raises(ConfigError, match=r"sweep.strokes value 1e-06 m leaves a gap .* the mesh cannot resolve") as err:
        config.load(overrides={"sweep.strokes": [1e-6, 0.5e-3]})
    assert "\n" not in str(err.value)
