"""Every user error through the real command line: exit status 2, exactly one line on stderr that
names the key/column/file and the bad value, no traceback, and no output file left behind.

Each class of bad input of the reliability issue has a case below (``python -m valvelut.cli`` in a
subprocess).  LUTs are written here from the analytic model (tests/lumped/test_lumped_lut.py), so nothing
depends on the reference table.  Documented non-errors are checked too: unsorted and duplicated
static rows are sorted and kept (with a note in the report), and ``--clamp`` turns an
out-of-table query into an explicit, reported clamp.
"""
from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import h5py
import pytest

from valvelut.lumped.forces import AnalyticForceModel
from valvelut.pipeline import lut as lutmod
from valvelut import config

from support.analytic import OLD_SWEEP, analytic_points
from conftest import ROOT



def cli(*args, cwd=ROOT):
    return subprocess.run([sys.executable, "-m", "valvelut.cli", *map(str, args)], capture_output=True,
                          text=True, cwd=cwd, timeout=300)


def assert_user_error(r, *needles, out: Path | None = None):
    """Exit 2, one stderr line holding every needle, no traceback, no output file."""
    assert r.returncode == 2, (r.returncode, r.stdout[-500:], r.stderr[-2000:])
    assert "Traceback" not in r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    for n in needles:
        assert str(n) in lines[0], (n, lines[0])
    if out is not None:
        assert not Path(out).exists(), f"{out} left behind"
        leftovers = [p.name for p in Path(out).parent.glob(f".{Path(out).stem}*")]
        assert not leftovers, leftovers
    return lines[0]


@pytest.fixture(scope="module")
def good_lut(tmp_path_factory):
    cfg = config.load(overrides=OLD_SWEEP)  # the reference grid before issue 21 (0.1-0.85 mm x 4-15 bar)
    path = tmp_path_factory.mktemp("lut") / "analytic.h5"
    lutmod.write(path, analytic_points(cfg, AnalyticForceModel(cfg)), cfg)
    return path


def simulate(out, *extra, model=("--model", "analytic")):
    return cli("simulate", *model, "--out", out, *extra)


# ----------------------------------------------------------------------------- parameters

def test_unknown_set_key(tmp_path):
    out = tmp_path / "c.csv"
    assert_user_error(simulate(out, "--q-lpm", "30", "--set", "spring.stifness=9000"), "spring.stifness", out=out)


def test_unknown_key_in_valve_file(tmp_path):
    valve = tmp_path / "v.toml"
    valve.write_text("[spring]\nstifness = 9000\n")
    out = tmp_path / "c.csv"
    assert_user_error(simulate(out, "--q-lpm", "30", "--valve", valve), "spring.stifness", str(valve), out=out)


@pytest.mark.parametrize("item,key,value", [
    ("spring.stiffness=-5", "spring.stiffness", "-5"),
    ("poppet.mass=-0.01", "poppet.mass", "-0.01"),
    ("fluid.viscosity=0", "fluid.viscosity", "0"),
])
def test_negative_parameter(tmp_path, item, key, value):
    out = tmp_path / "c.csv"
    assert_user_error(simulate(out, "--q-lpm", "30", "--set", item), key, value, out=out)


@pytest.mark.parametrize("item,key,value", [
    ("friction.static=abc", "friction.static", "'abc'"),
    ("spring.preload=nan", "spring.preload", "nan"),
    ("sweep.strokes=1e-4,x", "sweep.strokes", "1e-4,x"),
])
def test_non_numeric_parameter(tmp_path, item, key, value):
    out = tmp_path / "c.csv"
    assert_user_error(simulate(out, "--q-lpm", "30", "--set", item), key, value, out=out)


def test_non_numeric_parameter_in_valve_file(tmp_path):
    valve = tmp_path / "v.toml"
    valve.write_text('[spring]\nstiffness = "stiff"\n')
    out = tmp_path / "c.csv"
    assert_user_error(simulate(out, "--q-lpm", "30", "--valve", valve), "spring.stiffness", "'stiff'", out=out)


# ----------------------------------------------------------------------------- flows

@pytest.mark.parametrize("q,value", [("10,-3", "-3"), ("0", "0"), ("20,nan", "nan"), ("inf", "inf"),
                                     ("ten", "'ten'")])
def test_bad_flow(tmp_path, q, value):
    out = tmp_path / "c.csv"
    assert_user_error(simulate(out, "--q-lpm", q), "--q-lpm", value, out=out)


def test_bad_flow_transient(tmp_path):
    out = tmp_path / "t.csv"
    r = cli("transient", "--model", "analytic", "--input", "step", "--q-lpm", "30,-1", "--out", out)
    assert_user_error(r, "--q-lpm", "-1", out=out)


# ----------------------------------------------------------------------------- measured CSV

def loop(tmp_path, text: str, name="m.csv"):
    csv = tmp_path / name
    csv.write_text(text)
    rep = tmp_path / "report.json"
    return cli("loop", "--measured", csv, "--model", "analytic", "--report", rep), csv, rep


@pytest.mark.parametrize("text,needles", [
    ("q_lpm,x_mm\n10,0.3\n20,0.4\n", ["missing column p_bar"]),
    ("q_lpm,p_bar,x_mm\n10,8.4,0.29\n20,nan,0.39\n", ["line 3", "column p_bar", "'nan'"]),
    ("q_lpm,p_bar,x_mm\n10,8.4,0.29\n20,,0.39\n", ["line 3", "column p_bar", "empty"]),
    ("q_lpm,p_bar,x_mm\n10,8.4,-0.29\n20,9.3,0.39\n", ["line 2", "column x_mm", "-0.29", "negative"]),
    ("q_lpm,p_bar,x_mm\n-10,8.4,0.29\n20,9.3,0.39\n", ["line 2", "column q_lpm", "-10"]),
    ("q_lpm,p_bar,x_mm\n10,8.4,0.29\n20,9.3,abc\n", ["line 3", "column x_mm", "'abc'"]),
    ("q_lpm,p_bar,x_mm\n10,8.4,0.29,7\n", ["line 2", "4 fields"]),
    ("q_lpm,p_bar,x_mm,direction\n10,8.4,0.29,sideways\n", ["line 2", "column direction", "'sideways'"]),
    ("t_s,q_lpm,p_bar,x_mm\n0,10,8.4,0.29\n0.1,20,9.3,0.39\n0.1,20,9.3,0.39\n", ["column t_s", "0.1", "repeats"]),
])
def test_bad_measured_csv(tmp_path, text, needles):
    r, csv, rep = loop(tmp_path, text)
    assert_user_error(r, str(csv), *needles, out=rep)


def test_unsorted_and_duplicated_static_rows_are_sorted_and_kept(tmp_path):
    """Documented behaviour (lumped/measured.py): static rows sorted by branch and flow, repeated
    points kept as repeat measurements, both noted in the report; this is not an error."""
    r, csv, rep = loop(tmp_path, "q_lpm,p_bar,x_mm\n20,9.3,0.39\n10,8.4,0.29\n10,8.4,0.29\n")
    assert r.returncode == 0, r.stderr
    data = json.loads(rep.read_text())["data"]
    assert any("sorted" in n for n in data["notes"])
    assert any("repeated point" in n and "lines 3/4" in n for n in data["notes"])


def test_measured_csv_not_utf8(tmp_path):
    csv = tmp_path / "m.csv"
    csv.write_bytes(b"q_lpm,p_bar,x_mm\n10,8.4,\xff\xfe\n")
    rep = tmp_path / "report.json"
    assert_user_error(cli("loop", "--measured", csv, "--model", "analytic", "--report", rep), str(csv), "UTF-8",
                      out=rep)


# ----------------------------------------------------------------------------- missing files

def test_missing_valve_file(tmp_path):
    out = tmp_path / "c.csv"
    assert_user_error(simulate(out, "--q-lpm", "30", "--valve", tmp_path / "nope.toml"), str(tmp_path / "nope.toml"),
                      "not found", out=out)


def test_missing_measured_file(tmp_path):
    rep = tmp_path / "report.json"
    r = cli("loop", "--measured", tmp_path / "nope.csv", "--model", "analytic", "--report", rep)
    assert_user_error(r, str(tmp_path / "nope.csv"), "not found", out=rep)


def test_missing_lut_file(tmp_path):
    out = tmp_path / "c.csv"
    assert_user_error(simulate(out, "--q-lpm", "30", model=("--lut", tmp_path / "nope.h5")),
                      str(tmp_path / "nope.h5"), "not found", out=out)


def test_missing_lut_for_export(tmp_path):
    out = tmp_path / "t.mat"
    assert_user_error(cli("export", tmp_path / "nope.h5", "--format", "mat", "-o", out), str(tmp_path / "nope.h5"),
                      out=out)


# ----------------------------------------------------------------------------- valve file

@pytest.mark.parametrize("text,needle", [
    ("[geometry]\nseat_diameter = \n", "line 2"),
    ("[geometry\nseat_diameter = 0.016\n", "line 1"),
    ("spring = 3\n", "[spring]"),
    ("[nozzle]\nangle = 3\n", "[nozzle]"),
    ("[fluid]\ndensity = " + "9" * 400 + "\n", "fluid.density"),
    ("[fluid]\ndensity = " + "[" * 3000 + "]" * 3000 + "\n", "nested too deeply"),
])
def test_malformed_valve_file(tmp_path, text, needle):
    valve = tmp_path / "v.toml"
    valve.write_text(text)
    out = tmp_path / "c.csv"
    assert_user_error(simulate(out, "--q-lpm", "30", "--valve", valve), str(valve), needle, out=out)


def test_valve_file_binary(tmp_path):
    valve = tmp_path / "v.toml"
    valve.write_bytes(b"\x89PNG\r\n\x1a\n\x00\xff")
    out = tmp_path / "c.csv"
    assert_user_error(simulate(out, "--q-lpm", "30", "--valve", valve), str(valve), "malformed", out=out)


# ----------------------------------------------------------------------------- geometry

def test_poppet_intersects_seat(tmp_path):
    out = tmp_path / "geo"
    r = cli("cfd", "geometry", "--stroke-index", "0", "--out", out, "--set", "geometry.poppet_diameter=0.012")
    assert_user_error(r, "--set", "geometry.poppet_diameter", "0.012", "intersect the seat", out=out)


def test_cone_tip_through_the_inlet(tmp_path):
    out = tmp_path / "geo"
    r = cli("cfd", "geometry", "--stroke-index", "0", "--out", out, "--set", "geometry.inlet_length=1e-3")
    assert_user_error(r, "geometry.inlet_length", "0.001", out=out)


def test_negative_gap(tmp_path):
    out = tmp_path / "geo"
    r = cli("cfd", "geometry", "--stroke-index", "0", "--out", out, "--set", "sweep.strokes=-1e-4,2e-4")
    assert_user_error(r, "sweep.strokes", "-0.0001", "negative", out=out)


def test_negative_stroke_stop(tmp_path):
    out = tmp_path / "c.csv"
    assert_user_error(simulate(out, "--q-lpm", "30", "--set", "poppet.stroke_min=-1e-4"), "poppet.stroke_min",
                      "-0.0001", out=out)


# ----------------------------------------------------------------------------- outside the table

def test_flow_outside_the_table(tmp_path, good_lut):
    out = tmp_path / "c.csv"
    line = assert_user_error(simulate(out, "--q-lpm", "200", model=("--lut", good_lut)), "outside the table", out=out)
    assert "stroke" in line or "pressure" in line


def test_pressure_outside_the_table(tmp_path, good_lut):
    out = tmp_path / "t.csv"
    # stroke_max at the table's last stroke: 40 bar opens the poppet to its stop, inside the strokes
    r = cli("transient", "--lut", good_lut, "--input", "constant", "--p-bar", "40", "--t-end", "0.005", "--out", out,
            "--set", "poppet.stroke_max=0.85e-3")
    dps = config.load(overrides=OLD_SWEEP)["sweep"]["pressure_drops"]  # good_lut's grid
    assert_user_error(r, "pressure drop", "40", f"outside the table range {dps[0] / 1e5:g}..{dps[-1] / 1e5:g} bar", out=out)


def test_explicit_clamp_is_reported(tmp_path, good_lut):
    out = tmp_path / "c.csv"
    r = simulate(out, "--q-lpm", "200", "--clamp", model=("--lut", good_lut))
    assert r.returncode == 0, r.stderr
    assert "clamped" in r.stderr and "Traceback" not in r.stderr and out.is_file()


# ----------------------------------------------------------------------------- HDF5 files

@pytest.mark.parametrize("fraction", [0.0, 0.3, 0.9])
def test_truncated_lut(tmp_path, good_lut, fraction):
    bad = tmp_path / "trunc.h5"
    data = good_lut.read_bytes()
    bad.write_bytes(data[: int(len(data) * fraction)])
    out = tmp_path / "c.csv"
    assert_user_error(simulate(out, "--q-lpm", "30", model=("--lut", bad)), str(bad), out=out)


def test_corrupt_lut(tmp_path, good_lut):
    bad = tmp_path / "corrupt.h5"
    data = bytearray(good_lut.read_bytes())
    for k in range(0, len(data), 97):  # scramble bytes through the file, superblock included
        data[k] ^= 0x5A
    bad.write_bytes(bytes(data))
    out = tmp_path / "c.csv"
    assert_user_error(simulate(out, "--q-lpm", "30", model=("--lut", bad)), str(bad), out=out)


def test_not_hdf5(tmp_path):
    bad = tmp_path / "text.h5"
    bad.write_text("q_lpm,p_bar\n1,2\n")
    out = tmp_path / "x.csv"
    assert_user_error(cli("export", bad, "--format", "csv", "-o", out), str(bad), "not a readable LUT", out=out)


@pytest.mark.parametrize("name,unit", [("stroke", "mm"), ("force_axial", "kN"), ("pressure_drop", "bar")])
def test_lut_with_other_units(tmp_path, good_lut, name, unit):
    bad = tmp_path / "units.h5"
    shutil.copy(good_lut, bad)
    with h5py.File(bad, "r+") as f:
        f[name].attrs["units"] = unit
    out = tmp_path / "c.csv"
    assert_user_error(simulate(out, "--q-lpm", "30", model=("--lut", bad)), str(bad), name, f"'{unit}'", out=out)


def test_lut_with_holes_refused_unless_filled(tmp_path):
    cfg = config.load()
    pts = analytic_points(cfg, AnalyticForceModel(cfg))
    pts[5] = dict(pts[5], status="failed", converged=False, cd=float("nan"))
    holey = tmp_path / "holey.h5"
    lutmod.write(holey, pts, cfg)
    out = tmp_path / "x.csv"
    assert_user_error(cli("export", holey, "--format", "csv", "-o", out), str(holey), "failed/missing", "fill",
                      out=out)
    r = cli("export", holey, "--format", "csv", "-o", out, "--fill", "linear")
    assert r.returncode == 0, r.stderr
    assert out.is_file()
