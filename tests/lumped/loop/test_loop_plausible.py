"""Plausibility of the loop's measured data (issue 22, item 1 and the loop's share of item 5):
unit factors, strokes past the stops, flows the valve cannot pass, the table rule with --clamp,
LUT flags at the data's operating points, a truthful mode message, output options checked first."""
import argparse
import copy
import glob
import json
import math
import types
from pathlib import Path

import numpy as np
import pytest
from conftest import SEED_DATA

from valvelut import config, paths
from valvelut.cli import main
from valvelut.errors import DataFileError, OutOfTableError, ValveLutError
from valvelut.lumped import forces, synth
from valvelut.lumped import plausible as P
from valvelut.lumped.loop import run_loop
from valvelut.lumped.loop.cli import check_loop_outputs as check_outputs
from valvelut.lumped.loop.mode import classify_forces, detect_mode
from valvelut.lumped.measured import Measured, read_csv
from valvelut.valve import Valve

SEED = SEED_DATA / "prv_static_dalla_vedova.csv"
LPM = 1 / 60000


@pytest.fixture(scope="module")
def ref():
    return config.load()


@pytest.fixture(scope="module")
def lut_model(ref):
    if not config.REFERENCE_LUT.is_file():
        pytest.fail("the reference LUT is part of the project (luts/reference_prv.h5)")
    return forces.load_model(argparse.Namespace(lut=None, model="lut", fill=None, clamp=False), ref)


@pytest.fixture(scope="module")
def seed():
    return read_csv(SEED)


def scaled(d, q=1.0, p=1.0, x=1.0):
    return Measured(q=d.q * q, p=d.p * p, x=d.x * x, rows=d.rows, source="m.csv")


def write_scaled(path: Path, q=1.0, p=1.0, x=1.0) -> Path:
    rows = [r.split(",") for r in SEED.read_text().split()[1:]]
    path.write_text("q_lpm,p_bar,x_mm\n" + "".join(f"{float(a) * q:.6g},{float(b) * p:.6g},{float(c) * x:.6g}\n"
                                                   for a, b, c in rows))
    return path


# ----------------------------------------------------------------------------- the valve's numbers

def test_cracking_pressure_is_preload_over_seat_area(ref):
    a_seat = math.pi * 21.3e-3 ** 2 / 4  # the reference's sharp seat
    assert Valve.from_config(ref).seat_area == pytest.approx(a_seat, rel=1e-9)
    assert P.cracking_pressure(ref) == pytest.approx(285.0 / a_seat, rel=1e-9)
    assert P.cracking_pressure(ref) == pytest.approx(7.99826e5, rel=1e-5)
    # outlet pressure and a stroke_min preload add to it
    cfg = config.load(overrides=["outlet.pressure=2e5", "poppet.stroke_min=1e-5"])
    assert P.cracking_pressure(cfg) == pytest.approx((285.0 + 9150.0 * 1e-5) / a_seat + 2e5, rel=1e-9)


def test_limits_of_the_reference(ref, lut_model):
    lim = P.limits(ref, lut_model)
    assert lim.stroke_max == 1e-3 and lim.stroke_tol == pytest.approx(0.2e-3)
    assert lim.p_envelope == pytest.approx(16e5 * 1.3)
    assert lim.p_table == pytest.approx(lut_model.dp_range[1])  # the table's oil is the valve's
    assert lim.p_hard == pytest.approx(lut_model.dp_range[1])
    am = P.limits(ref, forces.AnalyticForceModel(ref))
    assert am.p_table is None and am.p_hard == pytest.approx(20.8e5)
    assert P.limits(ref, forces.AnalyticForceModel(ref), clamp=True).p_hard == pytest.approx(50 * 7.99826e5, rel=1e-5)


# ----------------------------------------------------------------------------- legitimate data pass

def test_the_seed_data_pass(ref, lut_model, seed):
    assert P.check_measured(seed, ref, lut_model) == []
    assert P.check_measured(seed, ref, forces.AnalyticForceModel(ref)) == []
    assert P.flow_ratio(seed, ref, lut_model, P.limits(ref, lut_model)) == pytest.approx(0.691, abs=0.01)


def _flows(cfg, model):
    """Flows 15..100 % of what the valve passes at 70 % of its stroke on its spring."""
    a = Valve.from_config(cfg).seat_area
    xs = 0.7 * cfg["poppet"]["stroke_max"]
    with forces.clamping(model, "quiet"):
        q = float(model.flow(xs, (cfg["spring"]["preload"] + cfg["spring"]["stiffness"] * xs) / a))
    return np.linspace(0.15, 1.0, 10) * q


@pytest.mark.parametrize("case", sorted(Path(p).stem for p in glob.glob(str(config.REFERENCE_VALVE.parent / "*.toml"))))
@pytest.mark.parametrize("mode", ["spring", "held-stroke"])
def test_synthetic_data_of_every_example_valve_pass(case, mode):
    """`valvelut synth` data (analytic model) of each example valve, clean and with a real leakage,
    preload or stroke-offset effect, are not refused."""
    cfg = config.load(config.REFERENCE_VALVE.parent / f"{case}.toml")
    model = forces.AnalyticForceModel(cfg)
    q = _flows(cfg, model)
    crack = P.cracking_pressure(cfg)
    effects = [(None, None), ("leakage", 0.05 * q[-1] / crack), ("preload_error", 1.1 * cfg["spring"]["preload"]),
               ("stroke_offset", 0.1 * cfg["poppet"]["stroke_max"])]
    for eff, size in effects:
        kw = {}
        if mode == "held-stroke":
            kw["x_held"] = synth.held_strokes(synth.true_config(cfg, eff, size, ()), model, q)
        data, _ = synth.generate(cfg, model, effect=eff, size=size, mode=mode, q=q, seed=2, **kw)
        assert P.check_measured(data, cfg, model) == [], (case, mode, eff)


def test_synthetic_held_stroke_data_on_the_reference_table_pass_with_a_warning(ref, lut_model):
    q = np.linspace(10, 65, 12) * LPM
    data, _ = synth.generate(ref, lut_model, mode="held-stroke", q=q, x_held=synth.held_strokes(ref, lut_model, q))
    warn = P.check_measured(data, ref, lut_model)
    # synth spreads the pressures over the table (to 49 bar), beyond the envelope's 16 bar x 1.3
    assert len(warn) == 1 and "above the envelope's max inlet pressure 16 bar x margin = 20.8 bar" in warn[0]
    assert "the table covers them" in warn[0]


# ----------------------------------------------------------------------------- unit factors

@pytest.mark.parametrize("col,factor,unit,largest", [
    ("p", 1e5, "Pa", "1.356e+06"), ("p", 100, "kPa", "1356"), ("p", 14.5038, "psi", "196.7"), ("p", 0.1, "MPa", "1.356"),
    ("x", 1000, "um", "748"), ("x", 1e-3, "m", "0.000748"), ("x", 1 / 25.4, "in", "0.02945"),
    ("q", LPM, "m3/s", "0.001083"), ("q", 1 / 60, "l/s", "1.083"), ("q", 1 / 3.78541, "gpm", "17.16"),
])
@pytest.mark.parametrize("which", ["lut", "analytic"])
def test_a_unit_factor_is_named(ref, lut_model, seed, col, factor, unit, largest, which):
    model = lut_model if which == "lut" else forces.AnalyticForceModel(ref)
    name = {"p": "p_bar", "x": "x_mm", "q": "q_lpm"}[col]
    with pytest.raises(DataFileError) as ei:
        P.check_measured(scaled(seed, **{col: factor}), ref, model)
    msg = str(ei.value)
    assert msg.startswith(f"m.csv: {name} looks like {unit}: largest {largest} "), msg
    assert "\n" not in msg


def test_pa_message_names_cracking_and_max_inlet(ref, seed):
    with pytest.raises(DataFileError, match=r"^m\.csv: p_bar looks like Pa: largest 1\.356e\+06 \(the valve cracks at "
                                            r"8 bar, max inlet 16 bar\)$"):
        P.check_measured(scaled(seed, p=1e5), ref, forces.AnalyticForceModel(ref))


def test_um_message_names_stroke_max(ref, lut_model, seed):
    with pytest.raises(DataFileError, match=r"^m\.csv: x_mm looks like um: largest 748 \(stroke_max 1 mm\)$"):
        P.check_measured(scaled(seed, x=1000), ref, lut_model)


def test_pa_without_an_envelope_or_table(ref, seed):
    cfg = copy.deepcopy(ref)
    cfg["envelope"]["max_inlet_pressure"] = 0.0  # not stated
    model = forces.AnalyticForceModel(cfg)
    assert P.limits(cfg, model).p_hard == pytest.approx(50 * 7.99826e5, rel=1e-5)
    with pytest.raises(DataFileError, match="p_bar looks like Pa: largest 1.356e"):
        P.check_measured(scaled(seed, p=1e5), cfg, model)


# ----------------------------------------------------------------------------- out of range, no unit explains it

def test_strokes_above_stroke_max_name_the_rows(ref, lut_model, seed):
    with pytest.raises(DataFileError) as ei:
        P.check_measured(scaled(seed, x=2), ref, lut_model)
    msg = str(ei.value)
    assert "x_mm: 2 row(s) above poppet.stroke_max 1 mm (+20 % for the sensor's zero)" in msg
    assert "lines 2 (1.496 mm), 3 (1.258 mm)" in msg and "sensor.stroke_offset" in msg


def test_strokes_inside_the_sensor_tolerance_pass(ref, seed):
    d = scaled(seed, x=1.19 / 0.748)  # largest 1.19 mm: within 20 % of stroke_max
    P.check_strokes(d, P.limits(ref, forces.AnalyticForceModel(ref)))


def test_true_stroke_below_the_seat_names_the_rows(seed):
    cfg = config.load(overrides=["sensor.stroke_offset=0.5e-3"])  # true = reading - 0.5 mm
    with pytest.raises(DataFileError) as ei:
        P.check_strokes(seed, P.limits(cfg, forces.AnalyticForceModel(cfg)))
    msg = str(ei.value)
    assert "x_mm: 1 row(s) read a true stroke below poppet.stroke_min 0 mm" in msg
    assert "line 5 (0.2903 mm)" in msg


def test_flows_above_what_the_valve_passes(ref, lut_model, seed):
    with pytest.raises(DataFileError) as ei:
        P.check_measured(scaled(seed, q=3.5), ref, lut_model)
    msg = str(ei.value)
    assert "q_lpm: 2 row(s) pass more than the valve can: line 2: 227.4 l/min at 13.56 bar is 1.94 x the 117.1 l/min" \
           in msg, msg
    assert "poppet.stroke_max 1 mm" in msg
    # the bound is the model's orifice flow fully open at the row's drop, checked here
    q_full = float(lut_model.flow(1e-3, 13.56e5))
    assert q_full / LPM == pytest.approx(117.1, abs=0.1)


def test_pressures_beyond_the_envelope_not_explained_by_a_unit(ref, seed):
    """The analytic model has no table: the envelope's 16 bar x 1.3 bounds the pressures; 30 bar as psi
    would be 2.1 bar, below half the cracking pressure, so no unit is named."""
    with pytest.raises(DataFileError) as ei:
        P.check_measured(scaled(seed, p=30 / 13.56), ref, forces.AnalyticForceModel(ref))
    msg = str(ei.value)
    assert "p_bar: 3 row(s) above 20.8 bar, the most this valve allows (the valve cracks at 8 bar, max inlet 16 bar)" \
           in msg, msg
    assert "lines 2 (30 bar), 3 (26.75 bar), 4 (22.61 bar)" in msg and "looks like" not in msg
    # with --clamp the pressures are bounded by 50 x cracking only: computed, with a warning
    (warn,) = P.check_measured(scaled(seed, p=30 / 13.56), ref, forces.AnalyticForceModel(ref), clamp=True)
    assert "p_bar: 3 row(s) above the envelope's max inlet pressure 16 bar x margin = 20.8 bar, largest 30 bar " \
           "(line 2); computed, by the analytic model" in warn


def test_unit_guess_prefers_the_unit_nearest_the_working_pressure():
    # 196.7 as kPa is 1.97 bar, as psi 13.56 bar: psi is nearer the 16 bar the valve works at
    assert P.unit_guess("p_bar", 196.7, 4.0, 57.8, 16.0, bigger=True) == "psi"
    assert P.unit_guess("p_bar", 196.7, 1.0, 57.8, 1.0, bigger=True) == "kPa"
    assert P.unit_guess("p_bar", 1e9, 4.0, 57.8, 16.0, bigger=True) is None


# ----------------------------------------------------------------------------- the table rule

def test_table_rule_refuses_a_row_outside_the_table(ref, lut_model):
    x = np.array([0.5e-3, 1.1e-3])
    dp = np.array([10e5, 12e5])
    with pytest.raises(OutOfTableError) as ei:
        P.refuse_outside(lut_model, x, dp, np.array([2, 3]), "m.csv")
    msg = str(ei.value)
    assert msg.startswith("m.csv: line 3: the data point reads the table at stroke 1.1 mm, pressure drop 12 bar, outside "
                          "its 0.099..1 mm x 0.665..57.8 bar (1 of 2 rows)"), msg
    assert "--clamp" in msg and "--model analytic" in msg
    assert list(P.table_rows(lut_model, x, dp)) == [1]
    assert len(P.table_rows(forces.AnalyticForceModel(ref), x, dp)) == 0


def past_the_table(d):
    """The seed with its largest stroke (line 2) read as 1.1 mm: inside the sensor tolerance, past the table."""
    x = d.x.copy()
    x[d.rows == 2] = 1.1e-3
    return Measured(q=d.q, p=d.p, x=x, rows=d.rows, source="m.csv")


def test_run_loop_refuses_held_data_past_the_table_without_clamp(ref, lut_model, seed):
    d = past_the_table(seed)
    assert P.check_measured(d, ref, lut_model) == []  # plausible: the table rule refuses it
    with pytest.raises(OutOfTableError, match=r"m\.csv: line 2: the data point reads the table at stroke 1\.1 mm"):
        run_loop(d, lut_model, ref, clamp=False)


# ----------------------------------------------------------------------------- LUT flags

def _flag_model(ref):
    xs = np.array([0.1e-3, 0.4e-3, 0.7e-3, 1.0e-3])
    ps = np.array([1e5, 4e5, 16e5, 64e5])
    am = forces.AnalyticForceModel(ref)
    X, Pp = np.meshgrid(xs, ps, indexing="ij")
    m = forces.LutForceModel.from_arrays(xs, ps, np.full(X.shape, 0.7), am.force(X, Pp), ref)
    cav = np.zeros((4, 4), int)
    cav[:, 3] = 1  # the largest drop cavitates at every stroke
    cav[3, 2] = 1
    m.lut = types.SimpleNamespace(tables={"cavitation": cav}, stroke=xs, pressure_drop=ps, shape=cav.shape,
                                  converged=np.ones(cav.shape, bool))
    return m


def test_lut_flags_at_counts_the_cells_the_points_read(ref):
    m = _flag_model(ref)
    pts = [(0.2e-3, 2e5), (0.8e-3, 20e5), (0.05e-3, 2e5), (0.5e-3, 100e5)]
    (f,) = P.lut_flags_at(m, pts)
    assert f["flag"] == "cavitation" and f["table_points"] == 16 and f["table_flagged"] == 5
    # cells: (0..1, 0..1); (2..3, 2..3); below the first stroke: the first cell; edge cell (1..2, 2..3)
    assert f["used"] == 4 + 4 + 0 + 4 - 2  # the first-row points are in the first cell already; two shared
    assert f["points_flagged"] == [0, 1, 0, 1]
    assert f["used_flagged"] == 4  # (2,3), (3,2), (3,3), (1,3)
    note = P.flag_note(f, 4)
    assert note == ("cavitation flagged at 5 of 16 table points; the data's operating points use 4 of them "
                    "(2 of 4 points read a flagged cell; single-phase CFD there)")
    assert P.lut_flags_at(forces.AnalyticForceModel(ref), pts) == []


def test_lut_flags_of_the_reference_table_at_the_seed(ref, lut_model, seed):
    (f,) = P.lut_flags_at(lut_model, list(zip(seed.x, seed.p)))
    cav = np.asarray(lut_model.lut.tables["cavitation"]) > 0
    assert f["table_points"] == cav.size == 48 and f["table_flagged"] == int(cav.sum())
    assert len(f["points_flagged"]) == 4 and 0 < f["used"] <= 16


# ----------------------------------------------------------------------------- the mode message

def test_mode_message_never_calls_unequal_forces_consistent():
    mode, why = classify_forces(158.0, 4188.0, 300.0, 9150.0)  # the micrometre case of the issue
    assert mode == "spring" and "consistent" not in why
    assert "changes by 158.0 N, the spring force by 4188.0 N" in why and "far less than a spring equilibrium" in why
    mode, why = classify_forces(100.0, 110.0, 300.0, 9150.0)
    assert mode == "spring" and why.endswith("consistent with a spring equilibrium (equal within 70.0 N)")
    mode, why = classify_forces(250.0, 100.0, 300.0, 9150.0)  # above the band, below 3 ds + 5 %
    assert mode == "spring" and "consistent" not in why and "more than a spring equilibrium gives (by 150.0 N" in why
    mode, why = classify_forces(400.0, 100.0, 300.0, 9150.0)
    assert mode == "held-stroke" and "no spring equilibrium" in why


def test_detect_mode_on_synthetic_spring_data_is_consistent(ref):
    model = forces.AnalyticForceModel(ref)
    data, _ = synth.generate(ref, model, mode="spring", n=12, seed=1)
    mode, why = detect_mode(data, ref, model)
    assert mode == "spring" and "consistent with a spring equilibrium" in why


# ----------------------------------------------------------------------------- output options

def _out_args(**kw):
    base = dict(plots=None, report=None, summary=None, write_valve=None)
    base.update(kw)
    return argparse.Namespace(**base)


def test_output_options_are_checked_first(tmp_path):
    f = tmp_path / "file"
    f.write_text("x")
    check_outputs(_out_args(plots=str(tmp_path / "new" / "pl"), report=str(tmp_path / "r.json"),
                            summary=str(tmp_path / "s.md"), write_valve=str(tmp_path / "v.toml")))
    for kw, needle in ((dict(plots=str(f)), "is a file; give a folder"),
                       (dict(plots=str(f / "sub")), "is a file, not a folder"),
                       (dict(report=str(tmp_path / "r.txt")), "--report"),
                       (dict(summary=str(tmp_path / "s.json")), "this command writes .md, .txt"),
                       (dict(write_valve=str(tmp_path / "v.json")), "this command writes .toml"),
                       (dict(report=str(tmp_path)), "--report")):
        with pytest.raises(ValveLutError, match=needle):
            check_outputs(_out_args(**kw))


# ----------------------------------------------------------------------------- the command line

def _one_line_error(capsys, args) -> str:
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("valvelut: error: "), err
    return err[0]


@pytest.mark.parametrize("scale,needles", [
    (dict(p=1e5), ["p_bar looks like Pa: largest 1.356e+06", "cracks at 8 bar", "max inlet 16 bar"]),
    (dict(x=1000), ["x_mm looks like um: largest 748 (stroke_max 1 mm)"]),
    (dict(x=2), ["x_mm: 2 row(s) above poppet.stroke_max 1 mm", "lines 2 (1.496 mm), 3 (1.258 mm)"]),
    (dict(q=3.5), ["q_lpm: 2 row(s) pass more than the valve can", "227.4 l/min at 13.56 bar"]),
])
def test_cli_refuses_implausible_data(tmp_path, capsys, scale, needles):
    csv = write_scaled(tmp_path / "m.csv", **scale)
    rep = tmp_path / "r.json"
    line = _one_line_error(capsys, ["loop", "--measured", str(csv), "--report", str(rep)])
    for n in needles:
        assert n in line, line
    assert not rep.exists()


def test_cli_plots_on_an_existing_file_fails_before_the_fit(tmp_path, capsys):
    f = tmp_path / "plots.png"
    f.write_bytes(b"x")
    line = _one_line_error(capsys, ["loop", "--measured", str(SEED), "--plots", str(f)])
    assert f"--plots: {f} is a file; give a folder" in line


def test_cli_clamp_lists_the_rows_on_stderr_and_in_the_report(tmp_path, capsys):
    csv = tmp_path / "m.csv"
    csv.write_text(SEED.read_text().replace("13.56,0.748", "13.56,1.1"))
    line = _one_line_error(capsys, ["loop", "--measured", str(csv), "--effects", "stroke_offset"])
    assert "line 2: the data point reads the table at stroke 1.1 mm" in line and "--clamp" in line
    rep = tmp_path / "r.json"
    assert main(["loop", "--measured", str(csv), "--effects", "stroke_offset", "--clamp", "--report", str(rep)]) == 0
    err = capsys.readouterr().err
    assert "valvelut: warning: 1 of 4 data points read the LUT outside its range, clamped to its edge (--clamp): " \
           "line(s) 2; marked in the report (data_clamped) and the plots" in err
    out = json.loads(rep.read_text())
    assert out["data_clamped"] == {"count": 1, "rows": [2], "points": [0, 0, 0, 1]}
    assert out["inputs"]["options"]["clamp"] is True
    (f,) = out["lut_flags"]
    assert f["flag"] == "cavitation" and len(f["points_flagged"]) == 4
    if f["used_flagged"]:
        assert f"valvelut: note: cavitation flagged at {f['table_flagged']} of 48 table points; the data's operating " \
               f"points use {f['used_flagged']} of them" in err


# ----------------------------------------------------------------------------- command inputs

@pytest.mark.parametrize("argv", [
    ["simulate", "--model", "analytic", "--q-lpm", "40000"],
    ["stability", "--q-lpm", "100000"],
    ["transient", "--input", "constant", "--q-lpm", "1e5", "--t-end", "0.01"],
])
def test_a_command_flow_no_valve_can_pass_is_refused_before_computing(capsys, argv):
    """`simulate --model analytic --q-lpm 40000` used to print a saturated valve at 1.2e6 bar, exit 0."""
    line = _one_line_error(capsys, argv)
    assert line.startswith("valvelut: error: --q-lpm: ") and "l/min this valve passes fully open" in line
    assert "the option's unit is l/min" in line


def test_a_large_but_possible_command_flow_is_computed(capsys):
    """300 l/min on the reference valve (analytic): saturated at 67.5 bar, a real answer, not refused."""
    assert main(["simulate", "--model", "analytic", "--q-lpm", "300"]) == 0
    row = dict(zip(*[ln.split(",") for ln in capsys.readouterr().out.strip().splitlines()]))
    assert row["status"] == "saturated" and float(row["p_bar"]) == pytest.approx(67.51821, rel=1e-6)


@pytest.mark.parametrize("name", ["ball_check", "contour_poppet", "disc_nozzle_flapper", "multislope_regulator"])
def test_an_example_valve_uses_its_own_committed_table_by_default(capsys, name):
    """`simulate --valve cases/X.toml` without --lut reads luts/X.h5 (it used to read the reference LUT and
    refuse it for another geometry)."""
    valve = str(paths.cases_dir() / f"{name}.toml")
    assert main(["simulate", "--valve", valve, "--q-lpm", "auto"]) == 0
    rows = capsys.readouterr().out.strip().splitlines()
    assert len(rows) == 5 and all(",cfd," in r for r in rows[1:])


def test_a_sprung_poppet_read_past_its_stop_is_at_the_stop_not_outside_the_table(ref, lut_model):
    """Spring-mode data of the model itself whose stroke reading at the upper stop is a little past it
    (sensor noise): the poppet is at the stop, where the table ends, so the loop runs without --clamp and
    finds nothing; read as held (a spacer), the same point is outside the table."""
    from valvelut.lumped import steady

    q = np.array([20.0, 35.0, 50.0, 65.0]) * P.LPM
    pts = [steady.solve(ref, lut_model, v) for v in q]
    x = np.array([pt.x for pt in pts])
    x[-1] = ref["poppet"]["stroke_max"] * 1.0005  # past the stop by the noise of a reading
    d = Measured(q=q, p=np.array([pt.p for pt in pts]), x=x, rows=np.arange(2, 6), source="s.csv")
    res = run_loop(d, lut_model, ref, mode="spring", clamp=False, loo="off")
    assert res.report["selected"] is None
    assert res.report["data_clamped"]["count"] == 0
    with pytest.raises(OutOfTableError, match=r"s\.csv: line 5: the data point reads the table at stroke 1 mm, .* "
                       r"outside its 0\.099\.\.1 mm"):
        run_loop(d, lut_model, ref, mode="held-stroke", clamp=False, loo="off")
