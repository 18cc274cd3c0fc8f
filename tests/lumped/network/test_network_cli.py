"""The lumped commands on a valve of parts (issue 23 item 3): simulate, transient, stability, network, config.

Known answers: the damped relief valve (cases/damped_relief.toml) is the reference relief valve plus a damping
piston whose chamber carries no flow at a steady state, so its steady characteristic is the relief valve's to
1e-9 while its eigenvalues differ (the chamber's mode near -G/C, the orifice's conductance over the chamber's
capacity); a pressure-driven network without a table balances its flows and its diaphragm's forces exactly.
"""
from __future__ import annotations

import csv
import io
import json
import math
import types

import h5py
import numpy as np
import pytest

from valvelut import config, parts, paths
from valvelut.cli import main
from valvelut.lumped import forces
from valvelut.lumped import steady as relief_steady
from valvelut.lumped.forces import DP_REG
from valvelut.lumped.network import build
from valvelut.lumped.network import commands as netcommands

LPM = 1.0 / 60000.0
DAMPED = str(paths.cases_dir() / "damped_relief.toml")
FLOWS = [5.0, 10.0, 20.0, 40.0, 60.0]

TOY = """
[valve]
name = "toy_regulator"
[fluid]
density = 1000.0
viscosity = 1e-6
bulk_modulus = 2.0e9
[network]
inlet = "supply"
outlet = "out"
[supply]
kind = "pressure"
pressure = 10e5
[filter]
kind = "orifice"
from = "supply"
to = "upstream"
area = 2e-5
[upstream]
kind = "node"
volume = 1e-6
[control]
kind = "orifice"
from = "upstream"
to = "out"
part = "spool"
diameter = 5e-3
opens = "down"
[out]
kind = "node"
volume = 5e-6
[load]
kind = "orifice"
from = "out"
to = "tank"
area = 3e-6
[drain]
kind = "laminar_gap"
from = "out"
to = "tank"
[feedback]
kind = "pipe"
from = "out"
to = "sense"
length = 0.5
diameter = 4e-3
segments = 3
[sense]
kind = "node"
volume = 1e-6
[tank]
kind = "pressure"
pressure = 0.0
[spool]
kind = "moving"
mass = 0.02
stroke_max = 1.0e-3
diaphragm_diameter = 0.03
diaphragm_centre_diameter = 0.02
diaphragm_front = "sense"
[spool.spring]
stiffness = 2e4
preload = 150.0
[spool.damping]
viscous = 20.0
[spool.friction]
static = 2.0
dynamic = 1.5
"""


def run(capsys, *argv):
    rc = main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


def rows_of(text: str) -> list[dict]:
    return list(csv.DictReader(io.StringIO(text)))


def one_error(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("valvelut: error: "), lines
    return lines[0]


@pytest.fixture(scope="module")
def toy(tmp_path_factory):
    p = tmp_path_factory.mktemp("toy") / "toy.toml"
    p.write_text(TOY)
    return str(p)


@pytest.fixture(scope="module")
def ref():
    cfg = config.load()
    return cfg, forces.load_model(types.SimpleNamespace(lut=None, model="lut"), cfg)


# ----------------------------------------------------------------------------- simulate

def test_the_damped_relief_steady_points_are_the_relief_valves_to_1e_9(ref):
    """Continuation over the flows (each point from the previous one's state) on the damped valve equals the
    relief valve's own steady solver point by point: the chamber carries no flow and no force at rest."""
    cfg, model = ref
    dcfg = config.load(DAMPED)
    net = netcommands.load_network(types.SimpleNamespace(valve=DAMPED, lut=None, model="lut"), dcfg)
    pts = netcommands.steady_points(net, "supply", [q * LPM for q in FLOWS], ["up"])
    for q, st in zip(FLOWS, pts):
        a = relief_steady.solve(cfg, model, q * LPM, direction="up")
        assert st.status == a.status == "open"
        assert st.out["p_inlet"] == pytest.approx(a.p, rel=1e-9)
        assert st.out["x_cone"] == pytest.approx(a.x, rel=1e-9)
        assert abs(st.out["p_chamber"]) < 1e-6 and abs(st.out["q_damping_orifice"]) < 1e-15


def test_simulate_on_the_damped_relief_prints_the_relief_characteristic(capsys):
    q = ",".join(f"{v:g}" for v in FLOWS)
    rc, out, err = run(capsys, "simulate", "--valve", DAMPED, "--q-lpm", q)
    assert rc == 0, err
    rows = rows_of(out)
    assert list(rows[0]) == ["q_supply_lpm", "p_inlet_bar", "p_tank_bar", "p_chamber_bar", "q_seat_lpm",
                             "q_damping_orifice_lpm", "x_cone_mm", "direction", "status", "at_cone", "reason", "flags"]
    rc, rout, rerr = run(capsys, "simulate", "--q-lpm", q)
    assert rc == 0
    relief = rows_of(rout)
    assert [r["p_inlet_bar"] for r in rows] == [r["p_bar"] for r in relief]  # the same 8 digits
    assert [r["x_cone_mm"] for r in rows] == [r["x_true_mm"] for r in relief]
    assert [float(r["q_seat_lpm"]) for r in rows] == pytest.approx(FLOWS, rel=1e-12)  # the leak is in the seat
    assert {r["status"] for r in rows} == {"open"} and {r["at_cone"] for r in rows} == {"free"}
    assert float(rows[2]["p_inlet_bar"]) == pytest.approx(8.2966809, rel=1e-7)  # the reference valve at 20 l/min
    assert [r["flags"] for r in rows] == [f"seat:{r['flags']}" for r in relief]  # the table's cavitation flag
    note = "cavitation flagged at 14 of the 14 table points these results interpolate"
    assert f"valvelut: note: seat: {note}" in err and note in rerr


def test_the_analytic_model_on_the_damped_relief_is_the_relief_valves_too(capsys):
    rc, out, _ = run(capsys, "simulate", "--valve", DAMPED, "--q-lpm", "10,30", "--model", "analytic")
    rc2, rout, _ = run(capsys, "simulate", "--q-lpm", "10,30", "--model", "analytic")
    assert rc == rc2 == 0
    assert [r["p_inlet_bar"] for r in rows_of(out)] == [r["p_bar"] for r in rows_of(rout)]
    assert {r["flags"] for r in rows_of(out)} == {""}  # no table, no flags


def test_a_saturated_point_names_the_stop_and_the_table_edge_needs_clamp(capsys):
    rc, out, _ = run(capsys, "simulate", "--valve", DAMPED, "--q-lpm", "200")
    assert rc == 0
    row = rows_of(out)[0]
    assert (row["status"], row["at_cone"], float(row["x_cone_mm"])) == ("saturated", "hi", 1.0)
    rc, out, err = run(capsys, "simulate", "--valve", DAMPED, "--q-lpm", "300")
    assert rc == 2 and out == ""
    assert "read outside its range (seat: 1 of 1 steady point(s)); --clamp" in one_error(err)
    rc, out, err = run(capsys, "simulate", "--valve", DAMPED, "--q-lpm", "300", "--clamp")
    assert rc == 0 and "warning: table read outside its range" in err and rows_of(out)[0]["at_cone"] == "hi"


def test_a_pressure_driven_network_balances_its_flows_and_its_diaphragm(capsys, toy):
    """Without a table: every flow through the series path is the same, and the diaphragm's force on the
    up branch exceeds spring and preload by the static friction (h = +F_s)."""
    rc, out, err = run(capsys, "simulate", "--valve", toy, "--p-bar", "4,6,8,10,12")
    assert rc == 0, err
    rows = rows_of(out)
    assert list(rows[0])[:3] == ["p_supply_bar", "p_upstream_bar", "p_out_bar"]
    a_eff = math.pi * (0.03 ** 2 + 0.03 * 0.02 + 0.02 ** 2) / 12
    for r in rows:
        q_in, q_ctl = float(r["q_filter_lpm"]), float(r["q_control_lpm"])
        assert q_ctl == pytest.approx(q_in, rel=1e-7)
        assert float(r["q_load_lpm"]) + float(r["q_drain_lpm"]) == pytest.approx(q_in, rel=1e-7)
        x = float(r["x_spool_mm"]) * 1e-3
        h = a_eff * float(r["p_sense_bar"]) * 1e5 - (150.0 + 2e4 * x)
        assert h == pytest.approx(2.0, abs=2e-4)  # 8 printed digits of p (3.4 bar: 2e-4 N)
        assert r["p_sense_bar"] == r["p_out_bar"]  # no flow in the feedback pipe at rest
    assert [float(r["p_supply_bar"]) for r in rows] == [4, 6, 8, 10, 12]


# ----------------------------------------------------------------------------- one-line errors

@pytest.mark.parametrize("argv,words", [
    (["simulate", "--valve", DAMPED, "--p-bar", "8"], "simulate --p-bar: the inlet of this network, 'supply', is a "
                                                       "flow source: give --q-lpm"),
    (["simulate", "--valve", DAMPED], "simulate: give --q-lpm (inlet flow)"),
    (["simulate", "--valve", DAMPED, "--q-lpm", "10", "--band"], "simulate --band: not available on a network"),
    (["simulate", "--valve", DAMPED, "--q-lpm", "10", "--method", "pseudo-dynamic"], "--method pseudo-dynamic"),
    (["simulate", "--valve", DAMPED, "--q-lpm", "auto"], "--q-lpm auto: not available on a network"),
    (["transient", "--valve", DAMPED, "--p-bar", "8,9"], "transient --p-bar: the inlet of this network"),
    (["transient", "--valve", DAMPED, "--input", "sweep", "--q-lpm", "20"], "--input sweep needs 3 value(s)"),
    (["stability", "--valve", DAMPED], "stability: give --q-lpm"),
    (["stability", "--valve", DAMPED, "--q-lpm", "10", "--map"], "stability --map: not available on a network"),
    (["simulate", "--p-bar", "8"], "simulate --p-bar: the relief valve is driven by its inlet flow: give --q-lpm"),
    (["simulate"], "simulate: give --q-lpm"),
    (["stability", "--p-bar", "8"], "stability --p-bar: the relief valve is driven by its inlet flow"),
])
def test_an_option_that_does_not_fit_the_valve_is_one_line_exit_2(capsys, argv, words):
    rc, out, err = run(capsys, *argv)
    assert rc == 2 and out == ""
    assert words in one_error(err)


def test_the_other_input_option_on_a_pressure_driven_network(capsys, toy):
    rc, _, err = run(capsys, "simulate", "--valve", toy, "--q-lpm", "5")
    assert rc == 2
    assert "the inlet of this network, 'supply', is a pressure part: give --p-bar" in one_error(err)


def test_a_network_without_an_inlet_is_refused(capsys, tmp_path):
    p = tmp_path / "v.toml"
    p.write_text(TOY.replace('inlet = "supply"\n', ""))
    rc, _, err = run(capsys, "simulate", "--valve", str(p), "--p-bar", "5")
    assert rc == 2 and "network.inlet is not set" in one_error(err) and "supply, tank" in err


# ----------------------------------------------------------------------------- transient

def test_transient_step_on_the_damped_relief(capsys, tmp_path):
    """A 20 -> 40 l/min step: it starts and ends on the steady characteristic; the chamber pressure rises
    while the cone opens and returns to the tank's."""
    out_h5, png = tmp_path / "t.h5", tmp_path / "t.png"
    rc, out, err = run(capsys, "transient", "--valve", DAMPED, "--input", "step", "--q-lpm", "20,40", "--t-end",
                       "0.03", "--dt-out", "1e-4", "--plot", str(png))
    assert rc == 0, err
    rows = rows_of(out)
    assert list(rows[0]) == ["t_s", "p_inlet_bar", "p_tank_bar", "p_chamber_bar", "q_seat_lpm",
                             "q_damping_orifice_lpm", "q_supply_lpm", "x_cone_mm", "v_cone_m_s", "mode_cone"]
    assert len(rows) == 301 and float(rows[-1]["t_s"]) == pytest.approx(0.03, rel=1e-12)
    p = np.array([float(r["p_inlet_bar"]) for r in rows])
    pc = np.array([float(r["p_chamber_bar"]) for r in rows])
    assert p[0] == pytest.approx(8.2966809, rel=1e-6) and p[-1] == pytest.approx(8.6519867, rel=1e-5)
    assert p.max() > 15.9246543 and pc.max() > 10.0 and abs(pc[-1]) < 1e-3
    assert err.startswith("transient 0.03 s: x_cone_end=0.44349 mm p_inlet_end=8.652 bar")
    assert png.stat().st_size > 10000
    rc, _, _ = run(capsys, "transient", "--valve", DAMPED, "--input", "step", "--q-lpm", "20,40", "--t-end", "0.03",
                   "--dt-out", "1e-4", "--out", str(out_h5))
    assert rc == 0
    with h5py.File(out_h5) as f:
        assert f["p_inlet_bar"].attrs["units"] == "bar" and f["mode_cone"].attrs["units"] == "1"
        assert np.allclose(f["p_inlet_bar"][:], p, rtol=1e-8)
        assert f.attrs["inlet"] == "supply"


def test_max_events_and_keep_partial_on_a_network(capsys, tmp_path):
    friction = ["--set", "cone.friction.static=3", "--set", "cone.friction.dynamic=2"]
    argv = ["transient", "--valve", DAMPED, "--input", "sweep", "--q-lpm", "20,60,5", "--t-ramp", "0.05",
            *friction, "--max-events", "2"]
    out = tmp_path / "t.csv"
    rc, _, err = run(capsys, *argv, "--out", str(out))
    assert rc == 3 and not out.exists()
    assert "2 events before t = 0.047" in one_error(err) and "(max_events=2): raise --max-events" in err
    rc, _, err = run(capsys, *argv, "--out", str(out), "--keep-partial")
    assert rc == 0 and out.exists() and "(--keep-partial)" in err
    rows = rows_of(out.read_text())
    assert float(rows[-1]["t_s"]) < 0.11 and {r["mode_cone"] for r in rows} <= {"0", "1", "2", "3"}


# ----------------------------------------------------------------------------- stability

def _eigs(line: str) -> np.ndarray:
    inside = line.split("eig=[")[1].split("]")[0]
    return np.array([complex(e.replace(" ", "")) for e in inside.split(", ")])


def test_stability_of_the_damped_relief_differs_from_the_relief_valves(capsys, tmp_path):
    rc, out, err = run(capsys, "stability", "--valve", DAMPED, "--q-lpm", "10,30", "--out", str(tmp_path / "s.json"),
                       "--plot", str(tmp_path / "s.png"))
    assert rc == 0, err
    lines = out.strip().splitlines()
    assert lines[0].startswith("q_supply=10 l/min p_inlet=8.119 bar x_cone=0.1226 mm stable f=")
    rc, rout, _ = run(capsys, "stability", "--q-lpm", "10,30")
    relief = rout.strip().splitlines()
    for damped, plain in zip(lines, relief):
        d, r = _eigs(damped), _eigs(plain)
        assert d.size == 4 and r.size == 3  # the chamber's pressure is a state
        zeta = [max(-e.real / abs(e) for e in ev if e.imag) for ev in (d, r)]
        assert zeta[0] > zeta[1] * 1.01  # the damping piston damps the poppet mode
    res = json.loads((tmp_path / "s.json").read_text())
    fast = min(e[0] for e in res["points"][0]["eigenvalues"])
    rho, cd, area, vol, bulk = 900.0, 0.61, math.pi * 0.4e-3 ** 2 / 4, 2e-6, 1.5e9
    g = cd * area * math.sqrt(2 / rho) / math.sqrt(DP_REG)  # the regularised orifice's slope at dp = 0
    assert fast == pytest.approx(-g / (vol / bulk), rel=0.01)
    assert res["points"][0]["states"] == ["x_cone", "v_cone", "p_inlet", "p_chamber"]
    assert (tmp_path / "s.png").stat().st_size > 5000


def test_stability_of_a_pressure_driven_network(capsys, toy):
    rc, out, err = run(capsys, "stability", "--valve", toy, "--p-bar", "6,10")
    assert rc == 0, err
    lines = out.strip().splitlines()
    assert len(lines) == 2 and lines[0].startswith("p_supply=6 bar p_out=3.33 bar x_spool=0.7832 mm stable")
    p_out, x = float(lines[0].split("p_out=")[1].split()[0]), float(lines[0].split("x_spool=")[1].split()[0])
    a_eff = math.pi * (0.03 ** 2 + 0.03 * 0.02 + 0.02 ** 2) / 12
    assert a_eff * p_out * 1e5 == pytest.approx(150.0 + 2e4 * x * 1e-3, rel=2e-4)  # no friction offset: h = 0
    assert _eigs(lines[0]).size == 10  # x, v, 5 capacity nodes, 3 pipe segments


# ----------------------------------------------------------------------------- network, config

def test_network_command_prints_the_parts_and_draws_them(capsys, tmp_path):
    png = tmp_path / "n.png"
    rc, out, err = run(capsys, "network", "--valve", DAMPED, "--plot", str(png))
    assert rc == 0, err
    assert "  link   seat: LutOrifice inlet -> tank, part cone" in out
    assert "pressure areas: chamber -113.1 mm2, tank +113.1 mm2" in out
    assert out.strip().endswith("state  [x_cone, v_cone, p_inlet, p_chamber]")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20000
    rc, out, _ = run(capsys, "network")
    assert rc == 0 and "(the relief valve of the standard sections)" in out
    assert "state  [x_poppet, v_poppet, p_inlet]" in out


def test_the_layout_puts_the_inlet_first_and_each_node_a_layer_further():
    spec = config.load(DAMPED)["parts"]
    pos = netcommands.figures.layout(spec, "supply")
    order = sorted(pos, key=lambda n: pos[n][0])
    assert order == ["supply", "inlet", "tank", "chamber"] and len({y for _, y in pos.values()}) == 1


def test_config_schema_lists_each_part_kinds_keys(capsys):
    rc, out, _ = run(capsys, "config", "--schema")
    rows = {r["key"]: r for r in json.loads(out)}
    assert rows["<moving>.spring.stiffness"]["unit"] == "N/m" and rows["<moving>.spring.stiffness"]["part_kind"] == "moving"
    assert rows["<node>.pressure0"]["default"] is None  # nan: not set
    assert rows["outlet.pressure"]["unit"] == "Pa (gauge)"  # the sections stay
    assert {r["part_kind"] for r in rows.values() if "part_kind" in r} == set(parts.PART_KINDS)
    rc, out, _ = run(capsys, "config", "--schema", "--parts", "--table")
    lines = out.splitlines()
    assert len(lines) == 1 + len(parts.describe_parts())
    assert any(ln.startswith("<lut_orifice>.reverse ") and "mirror" in ln for ln in lines)


def test_config_shows_a_networks_parts(capsys):
    rc, out, err = run(capsys, "config", "--valve", DAMPED)
    assert rc == 0
    cfg = json.loads(out)
    assert cfg["parts"]["cone"]["pressures"] == {"chamber": -1.1309733552923255e-4, "tank": 1.1309733552923255e-4}
    assert err.startswith("valvelut: note: a network of 7 parts: supply (flow_source), inlet (node), seat "
                          "(lut_orifice)")
    rc, _, err = run(capsys, "config")
    assert rc == 0 and err == ""


def test_a_lut_orifice_reads_its_own_table_file_relative_to_the_valve(capsys, tmp_path):
    """seat.lut names a table next to the valve file: the same table gives the same characteristic, and
    --plot draws it."""
    import shutil

    shutil.copy(paths.reference_lut(), tmp_path / "seat.h5")
    text = open(DAMPED).read().replace('leakage_area = 1e-9 ', 'lut = "seat.h5"\nleakage_area = 1e-9 ')
    assert 'lut = "seat.h5"' in text
    (tmp_path / "v.toml").write_text(text)
    png = tmp_path / "c.png"
    rc, out, err = run(capsys, "simulate", "--valve", str(tmp_path / "v.toml"), "--q-lpm", "10,40", "--plot", str(png),
                       "--lut", str(tmp_path / "no_such.h5"))  # not read: every table link names its file
    assert rc == 0, err
    rc, ref_out, _ = run(capsys, "simulate", "--valve", DAMPED, "--q-lpm", "10,40")
    assert out == ref_out and png.stat().st_size > 10000


def test_the_damped_relief_reads_the_reference_table():
    """Same geometry and fluid: the reference table is accepted (no luts/damped_relief.h5)."""
    cfg = config.load(DAMPED)
    assert not (paths.reference_lut().parent / "damped_relief.h5").exists()
    assert paths.committed_lut(cfg["valve"]["name"]) == paths.reference_lut()
    assert build.is_network(cfg) and cfg["geometry"] == config.load()["geometry"]
