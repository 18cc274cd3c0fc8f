"""Issue 21, item 4: the valve's working envelope, the sweep derived from it, the viscosity coverage of
a table, nothing silent outside it (--clamp marks), and the near-closed law below the first CFD stroke."""
import csv
import io
import math
import re

import numpy as np
import pytest

from valvelut import config, envelope
from valvelut.errors import ConfigError, OutOfTableError
from valvelut.lumped import steady, transient, inputs
from valvelut.lumped.coverage import check_fluid
from valvelut.lumped.forces import U_LAW, LutForceModel
from valvelut.pipeline import lut as lutmod
from valvelut.valve import Valve
from support.analytic import OLD_SWEEP

LPM = steady.LPM


def main_(capsys, *args):
    from valvelut.cli import main

    rc = main(list(args))
    o = capsys.readouterr()
    return rc, o.out, o.err


DERIVE = ["sweep.strokes=", "sweep.pressure_drops="]  # empty lists: derived from [envelope]


def derived(extra=()):
    """The reference valve with its sweep derived from its envelope (what `strokes = []` gives)."""
    return config.load(overrides=DERIVE + list(extra))


def no_studies(text):
    """The reference valve file without its study files, its sweep lists emptied (derived)."""
    lines = [ln for ln in text.splitlines() if not ln.strip().startswith(("mesh_study", "path_study", "model_study"))]
    lines = [re.sub(r"^strokes = .*", "strokes = []", ln) for ln in lines]
    return "\n".join(re.sub(r"^pressure_drops = .*", "pressure_drops = []", ln) for ln in lines)


@pytest.fixture
def ref_file(tmp_path):
    p = tmp_path / "ref.toml"
    p.write_text(no_studies(config.REFERENCE_VALVE.read_text()))
    return p


# ------------------------------------------------------------------ derived sweep

def test_reference_sweep_is_derived_from_its_envelope():
    cfg = derived()
    env, sw = cfg["envelope"], cfg["sweep"]
    assert envelope.stated(cfg)
    xs, dps = sw["strokes"], sw["pressure_drops"]
    assert len(xs) == env["n_strokes"] and len(dps) == env["n_pressure_drops"]
    # strokes: from the smallest gap that holds the mesh's cells of min_cell_size to the upper stop
    n = round(cfg["mesh"]["cells_across_gap"] * cfg["mesh"]["refinement"])
    gap = Valve.from_config(cfg).gap
    assert gap(xs[0]) >= n * env["min_cell_size"] * (1 - 1e-12)
    assert gap(xs[0] * 0.99) < n * env["min_cell_size"]
    assert xs[-1] == cfg["poppet"]["stroke_max"]
    steps = np.diff(xs)
    assert np.all(steps[1:] >= steps[:-1] * 0.99)  # denser at small strokes
    # equivalent drops: every drop of the envelope for every oil of the range
    nu = cfg["fluid"]["viscosity"]
    lo = env["min_open_pressure"] / env["pressure_margin"] * (nu / env["viscosity_max"]) ** 2
    hi = env["max_inlet_pressure"] * env["pressure_margin"] * (nu / env["viscosity_min"]) ** 2
    assert dps[0] <= lo and dps[-1] >= hi
    assert dps[0] > 0.95 * lo and dps[-1] < 1.05 * hi  # not wider than asked


def test_envelope_geometry_is_the_valves():
    """valvelut.envelope's gap and Cd reference area are the valve's own (valvelut.valve.Valve, any family)."""
    for angle in (45.0, 60.0, 75.0):
        cfg = config.load(overrides=[f"geometry.cone_half_angle_deg={angle}"])
        v = Valve.from_config(cfg)
        for x in (1e-5, 3e-4, 1e-3):
            assert envelope.gap_of(cfg)(x) == pytest.approx(float(v.gap(x)), rel=1e-14)
            assert envelope.reference_area(cfg, x) == pytest.approx(float(v.reference_area(x)), rel=1e-14)


def test_derived_lists_equal_the_same_lists_typed_in(tmp_path, ref_file):
    cfg = config.load(ref_file)
    typed = ref_file.read_text().replace("strokes = []", f"strokes = {cfg['sweep']['strokes']}").replace(
        "pressure_drops = []", f"pressure_drops = {cfg['sweep']['pressure_drops']}")
    p = tmp_path / "typed.toml"
    p.write_text(typed)
    assert config.cfd_hash(config.load(p)) == config.cfd_hash(cfg)


def test_explicit_lists_win(tmp_path, ref_file):
    text = ref_file.read_text().replace("strokes = []", "strokes = [0.2e-3, 0.5e-3]")
    p = tmp_path / "x.toml"
    p.write_text(text)
    cfg = config.load(p)
    assert cfg["sweep"]["strokes"] == [0.2e-3, 0.5e-3]
    assert len(cfg["sweep"]["pressure_drops"]) == cfg["envelope"]["n_pressure_drops"]  # the other one derived
    # --set of a list wins too; --set of an envelope key derives the derived list again
    c2 = config.load(p, ["sweep.pressure_drops=5e5,9e5"])
    assert c2["sweep"]["pressure_drops"] == [5e5, 9e5]
    c3 = config.load(p, ["envelope.max_inlet_pressure=30e5"])
    assert c3["sweep"]["pressure_drops"][-1] > cfg["sweep"]["pressure_drops"][-1]
    assert c3["sweep"]["strokes"] == [0.2e-3, 0.5e-3]


@pytest.mark.parametrize("setting, words", [
    ("envelope.viscosity_min=9e-5", ["envelope.viscosity_min", "9e-05", "envelope.viscosity_max"]),
    ("envelope.viscosity_max=-1e-6", ["envelope.viscosity_max", "-1e-06"]),
    ("envelope.min_open_pressure=20e5", ["envelope.min_open_pressure", "envelope.max_inlet_pressure"]),
    ("envelope.pressure_margin=0.5", ["envelope.pressure_margin", "0.5"]),
    ("envelope.min_cell_size=1e-4", ["envelope.min_cell_size", "0.0001"]),
    ("envelope.n_strokes=1", ["envelope.n_strokes"]),
    ("envelope.rated_flow=0.01", ["envelope.rated_flow", "poppet.stroke_max"]),
])
def test_bad_envelope_values_give_one_line_errors_naming_the_key(ref_file, setting, words):
    with pytest.raises(ConfigError) as e:
        config.load(ref_file, [setting])
    msg = str(e.value)
    assert len(msg.splitlines()) == 1
    for w in words:
        assert w in msg, msg


def test_empty_sweep_without_an_envelope_is_refused(tmp_path, ref_file):
    text = ref_file.read_text().replace("viscosity_max = 76e-6", "viscosity_max = 0.0")
    p = tmp_path / "noenv.toml"
    p.write_text(text)
    with pytest.raises(ConfigError, match=r"sweep.strokes is empty .* envelope.viscosity_max is not stated"):
        config.load(p)


def test_bad_envelope_on_the_command_line_exits_2(capsys):
    rc, _, err = main_(capsys, "config", "--set", "envelope.viscosity_min=1")
    assert rc == 2 and "envelope.viscosity_min" in err and len(err.strip().splitlines()) == 1


# ------------------------------------------------------------------ tables for the tests

def analytic_table(cfg, cd_fun=None):
    """(xs, ps, cd, force) on cfg's sweep: a smooth Cd rising with the gap Reynolds number, cf < 1."""
    xs = np.asarray(cfg["sweep"]["strokes"])
    ps = np.asarray(cfg["sweep"]["pressure_drops"])
    X, P = np.meshgrid(xs, ps, indexing="ij")
    re = X * np.sqrt(P) / 1e-4 * 25e-6 / cfg["fluid"]["viscosity"]
    cd = cd_fun(X, P) if cd_fun else 0.62 * re / np.sqrt(re ** 2 + 0.05)
    a = Valve.from_config(cfg).seat_area
    cf = 1.0 - 0.6 * X / 1e-3
    return xs, ps, cd, cf * P * a


def test_viscosity_outside_the_tables_coverage_is_refused(capsys):
    cfg = derived()
    xs, ps, cd, f = analytic_table(cfg)
    m = LutForceModel.from_arrays(xs, ps, cd, f, cfg)
    check_fluid(cfg, m)  # the table's own oil
    for nu in (cfg["envelope"]["viscosity_min"], cfg["envelope"]["viscosity_max"], 46e-6, 20.7e-6):
        check_fluid(config.load(overrides=[f"fluid.viscosity={nu}"]), m)  # every oil of the envelope
    thick = config.load(overrides=["fluid.viscosity=1.2e-4"])
    with pytest.raises(OutOfTableError) as e:
        check_fluid(thick, m)
    msg = str(e.value)
    assert "fluid.viscosity 0.00012 m2/s" in msg and "120 cSt" in msg and "15..76.1 cSt" in msg
    assert "envelope.viscosity_min/viscosity_max" in msg and "--model analytic" in msg
    assert len(msg.splitlines()) == 1
    check_fluid(thick, m, clamp=True)  # --clamp: a warning, the queries are clamped and marked
    assert "warning: fluid.viscosity" in capsys.readouterr().err
    # a table whose valve record states no envelope (written before its valve had one) but whose drops are
    # the envelope's derivation: held to the command's envelope
    bare = {**cfg, "envelope": {**cfg["envelope"], "viscosity_max": 0.0, "viscosity_min": 0.0}}
    with pytest.raises(OutOfTableError, match="fluid.viscosity"):
        check_fluid(thick, LutForceModel.from_arrays(xs, ps, cd, f, bare))
    # a table listed by hand (not derived from the envelope) is held only at each query
    old = config.load(overrides=OLD_SWEEP)
    xs, ps, cd, f = analytic_table(old)
    check_fluid(thick, LutForceModel.from_arrays(xs, ps, cd, f, old))


# ------------------------------------------------------------------ --clamp marks every row

@pytest.fixture(scope="module")
def old_grid_lut(tmp_path_factory):
    """A LUT file on the old reference grid (0.1-0.85 mm x 4-15 bar), analytic-like values."""
    cfg = config.load(overrides=OLD_SWEEP)
    xs, ps, cd, f = analytic_table(cfg)
    pts = []
    a = Valve.from_config(cfg).seat_area
    for i, x in enumerate(xs):
        for j, dp in enumerate(ps):
            q = cd[i, j] * math.pi * cfg["geometry"]["seat_diameter"] * x * math.sqrt(2 * dp / 900.0)
            pts.append({"stroke": x, "pressure_drop": dp, "pressure_drop_actual": dp, "flow_rate": q, "cd": cd[i, j],
                        "force_axial": f[i, j], "force_pressure": f[i, j], "force_viscous": 0.0,
                        "flow_force": dp * a - f[i, j], "jet_angle": 69.0, "p_min": 0.0,
                        "re_gap": 2 * q / (math.pi * cfg["geometry"]["seat_diameter"] * 25e-6), "flow_imbalance": 0.0,
                        "status": "converged", "converged": True, "turbulence": "laminar", "iterations": 100,
                        "wall_time": 1.0, "cells": 1000, "residual_p": 1e-5, "residual_U": 1e-5, "spread_flow": 1e-4,
                        "spread_force": 1e-4, "spread_cd": 1e-4, "uncertainty_cd": 0.01, "uncertainty_force": 0.01})
    path = tmp_path_factory.mktemp("lut") / "old_grid.h5"
    lutmod.write(path, pts, cfg)
    return path


def test_clamp_marks_rows_in_simulate_and_transient_csv(old_grid_lut, tmp_path, capsys):
    out = tmp_path / "s.csv"
    rc, _, err = main_(capsys, "simulate", "--lut", str(old_grid_lut), "--q-lpm", "3,30,130", "--clamp",
                       "--out", str(out))
    assert rc == 0, err
    rows = list(csv.DictReader(io.StringIO(out.read_text())))
    assert [r["clamped"] for r in rows] == ["0", "0", "1"]
    assert [r["source"] for r in rows] == ["law", "cfd", "cfd"]
    assert "1 LUT queries clamped" in err and "near-closed law" in err
    # without --clamp: one line naming the value, the range and what to do; exit 2
    rc, _, err = main_(capsys, "simulate", "--lut", str(old_grid_lut), "--q-lpm", "130")
    assert rc == 2 and len(err.strip().splitlines()) == 1
    assert "outside the table range 0..0.85 mm" in err and "sweep" in err and "--model analytic" in err
    # transient: every row whose state lies outside the table says so
    out = tmp_path / "t.csv"
    png = tmp_path / "t.png"
    rc, _, err = main_(capsys, "transient", "--lut", str(old_grid_lut), "--input", "step", "--q-lpm", "30,130",
                       "--t-end", "0.02", "--clamp", "--out", str(out), "--plot", str(png))
    assert rc == 0, err
    rows = list(csv.DictReader(io.StringIO(out.read_text())))
    flagged = [r for r in rows if r["clamped"] == "1"]
    assert flagged and all(float(r["x_true_mm"]) > 0.85 - 1e-9 or float(r["p_bar"]) > 15 for r in flagged)
    assert all(r["clamped"] == "0" for r in rows if 0.1 <= float(r["x_true_mm"]) <= 0.85 and 4 <= float(r["p_bar"]) <= 15)
    n = int(err.split("clamped=")[1].split()[0])
    assert n > 0 and f"{n} LUT queries clamped" in err and f"{len(flagged)} output rows" in err
    assert png.stat().st_size > 0


def test_clamp_marks_stability_points(old_grid_lut, tmp_path, capsys):
    import json

    out = tmp_path / "s.json"
    rc, so, err = main_(capsys, "stability", "--lut", str(old_grid_lut), "--q-lpm", "2,30,130", "--clamp",
                        "--out", str(out))
    assert rc == 0, err
    pts = json.loads(out.read_text())["points"]
    assert [p["source"] for p in pts] == ["law", "cfd", "cfd"] and [p["clamped"] for p in pts] == [0, 0, 1]
    assert "(near-closed law)" in so and "CLAMPED" in so


# ------------------------------------------------------------------ near-closed law

@pytest.mark.parametrize("kind", ["rising", "flat", "falling"])
def test_near_closed_law_joins_the_first_cfd_row(kind):
    cfg = derived()
    fun = {"rising": None, "flat": lambda X, P: 0.6 + 0 * X, "falling": lambda X, P: 0.7 - 50 * X}[kind]
    xs, ps, cd, f = analytic_table(cfg, fun)
    m = LutForceModel.from_arrays(xs, ps, cd, f, cfg)
    x0 = xs[0]
    h = 1e-6 * x0
    for dp in (ps[0], 0.5 * (ps[1] + ps[2]), ps[-1]):
        lo, hi = m.coeffs1(x0 - h, dp), m.coeffs1(x0 + h, dp)
        np.testing.assert_allclose(lo, hi, rtol=1e-5)  # continuous value
        if kind == "rising":  # a law fits the row's slope: continuous slope too
            s_lo = (np.array(m.coeffs1(x0 - h, dp)) - m.coeffs1(x0 - 3 * h, dp)) / (2 * h)
            s_hi = (np.array(m.coeffs1(x0 + 3 * h, dp)) - m.coeffs1(x0 + h, dp)) / (2 * h)
            np.testing.assert_allclose(s_lo, s_hi, rtol=2e-3, atol=1e-3 * abs(s_hi).max())
        assert m.coeffs1(0.0, dp) == (0.0, 1.0)  # closed seat: no seat flow, F = dp A_seat
        for x in np.linspace(0, x0, 7)[1:-1]:
            c, cf = m.coeffs1(x, dp)
            assert 0 < c <= m.coeffs1(x0, dp)[0] * 1.01 and m.coeffs1(x0, dp)[1] - 1e-9 <= cf <= 1.0
            np.testing.assert_allclose(m.coefficients(x, dp), (c, cf), rtol=1e-12)  # same on the array path
    # the law answers for any dp (its Reynolds dependence), the table does not
    assert m.coeffs1(0.5 * x0, ps[0] / 10)[0] < m.coeffs1(0.5 * x0, ps[0])[0]
    with pytest.raises(OutOfTableError):
        m.coeffs1(2 * x0, ps[0] / 10)
    assert list(m.source([0.0, 0.5 * x0, x0, xs[-1]])) == ["law", "law", "cfd", "cfd"]


def test_near_closed_rows_say_so_and_carry_the_laws_band(old_grid_lut, tmp_path, capsys):
    out = tmp_path / "b.csv"
    rc, _, err = main_(capsys, "simulate", "--lut", str(old_grid_lut), "--q-lpm", "2,30", "--band", "--out", str(out))
    assert rc == 0, err
    rows = list(csv.DictReader(io.StringIO(out.read_text())))
    assert rows[0]["source"] == "law" and rows[0]["status"] == "open" and rows[1]["source"] == "cfd"
    # in the law's range the stroke band is the law's (+-U_LAW on Cd, less towards the first stroke), not the
    # table's 2 %: several times wider relative to the stroke
    rel = [float(r["x_band_mm"]) / float(r["x_true_mm"]) for r in rows]
    x0 = 0.1
    assert rel[0] > 0.5 * U_LAW * (1 - float(rows[0]["x_true_mm"]) / x0) and rel[0] > 3 * rel[1]
    assert "near-closed law" in err


def test_transient_rows_below_the_first_stroke_are_marked(old_grid_lut):
    cfg = config.load()
    from valvelut import lutfile

    m = LutForceModel(lutfile.read(old_grid_lut), clamp=True)  # closing, the old grid's 4 bar is left at 0.18 mm
    tr = transient.simulate(cfg, m, 0.01, q_in=inputs.Step(0.002, 20 * LPM, 2 * LPM))
    cols = tr.columns()
    law = np.asarray(cols["source"]) == "law"
    assert np.any(law) and np.all((tr.x[law] < 0.1e-3)) and np.all(tr.x[~law] >= 0.1e-3 * (1 - 1e-12))
