"""Units at the edge (issue 22, item 2): ``--set`` values with a unit (valvelut.units, pint), bare
values that look like another unit warned about, and ``config --schema`` showing the bounds it enforces."""
import json
import subprocess
import sys
import tomllib

import pytest

from valvelut import config, paths, units
from valvelut.cli import main
from valvelut.errors import ConfigError

CASES = sorted(paths.cases_dir().glob("*.toml"))


def _no_warning(err: str) -> bool:
    """stderr holds only notes (the LUT's cavitation note, ...): no warning, no error."""
    return all(ln.startswith("valvelut: note: ") for ln in err.strip().splitlines())


def _set(item: str):
    """The resolved value of one --set item on the reference valve."""
    section, name, _ = config.parse_set(item)
    return config.load(overrides=[item])[section][name]


def _err_line(capsys) -> str:
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1, lines
    return lines[0]


# ----------------------------------------------------------------------------- values with a unit

@pytest.mark.parametrize("item,si", [
    ("outlet.pressure=2bar", 2e5),
    ("outlet.pressure=2 bar", 2e5),
    ("outlet.pressure=-0.5bar", -0.5e5),
    ("outlet.pressure=3MPa", 3e6),
    ("outlet.pressure=1psi", 6894.757293168361),
    ("fluid.viscosity=46cSt", 46e-6),
    ("fluid.viscosity=46mm^2/s", 46e-6),
    ("spring.preload=300N", 300.0),
    ("spring.preload=0.3kN", 300.0),
    ("geometry.seat_diameter=21.3mm", 0.0213),
    ("spring.stiffness=9.15N/mm", 9150.0),
    ("fluid.density=0.9g/cm^3", 900.0),
    ("fluid.bulk_modulus=1.5GPa", 1.5e9),
    ("envelope.rated_flow=60l/min", 1e-3),
    ("poppet.mass=10g", 0.01),
    ("geometry.cone_half_angle_deg=0.8rad", 45.83662361046586),
    ("fluid.vapour_pressure=0.05bar", 5000.0),  # absolute key: 0.05 bar absolute, no atmospheric offset
    ("solver.timeout=2h", 7200.0),
])
def test_a_value_with_a_unit_is_converted_to_the_keys_si_unit(item, si):
    assert _set(item) == pytest.approx(si, rel=1e-12)


def test_a_bare_number_stays_si():
    assert _set("outlet.pressure=200000") == 2e5
    assert _set("spring.stiffness=9150") == 9150.0
    assert config.parse_set("outlet.pressure=2") == ("outlet", "pressure", 2.0)


def test_a_list_takes_a_unit_per_value():
    assert _set("sweep.strokes=0.1mm,0.5mm") == pytest.approx([1e-4, 5e-4], rel=1e-12)
    assert _set("sweep.strokes=[0.1mm, 500um]") == pytest.approx([1e-4, 5e-4], rel=1e-12)


def test_converted_values_carry_no_float_noise():
    assert _set("fluid.density=0.9g/cm^3") == 900.0  # not 899.9999999999999
    assert _set("fluid.viscosity=46cSt") == 4.6e-05


def test_a_temperature_with_an_offset_converts_to_kelvin():
    assert units.parse_value("t", "20degC", "K") == (pytest.approx(293.15, abs=1e-12), False)


@pytest.mark.parametrize("item,line", [
    ("spring.preload=2bar", "--set spring.preload=2bar: bar is a pressure, spring.preload is a force [N]"),
    ("outlet.pressure=300N", "--set outlet.pressure=300N: N is a force, outlet.pressure is a pressure [Pa (gauge)]"),
    ("fluid.viscosity=46mm", "--set fluid.viscosity=46mm: mm is a length, fluid.viscosity is a kinematic viscosity "
                             "[m2/s]"),
    ("sweep.strokes=0.1mm,2bar", "--set sweep.strokes=2bar: bar is a pressure, sweep.strokes is a length [m] "
                                 "(item of '0.1mm,2bar')"),
    ("outlet.pressure=2bra", "--set outlet.pressure=2bra: unknown unit 'bra' (expected a unit of [Pa (gauge)], "
                             "e.g. 2bar)"),
    ("outlet.pressure=2 m^", "--set outlet.pressure=2 m^: cannot read 'm^' as a unit"),
    ("outlet.pressure=bar", "--set outlet.pressure: expected a number (SI [Pa (gauge)], or with a unit, e.g. 2bar), "
                            "got 'bar'"),
])
def test_a_unit_of_the_wrong_dimension_or_unknown_is_one_line_exit_2(capsys, item, line):
    assert main(["config", "--set", item]) == 2
    err = _err_line(capsys)
    assert err.startswith(f"valvelut: error: {line}"), err
    assert "Traceback" not in err


# ----------------------------------------------------------------------------- bare values out of range

@pytest.mark.parametrize("key,value,unit", [
    ("outlet.pressure", 2.0, "bar"),
    ("outlet.pressure", -0.5, "bar"),
    ("envelope.max_inlet_pressure", 20.0, "bar"),
    ("fluid.atmospheric_pressure", 1.01325, "bar"),
    ("fluid.atmospheric_pressure", 101.325, "kPa"),
    ("fluid.bulk_modulus", 1.5, "GPa"),
    ("fluid.bulk_modulus", 15000.0, "bar"),
    ("fluid.viscosity", 46.0, "cSt"),
    ("envelope.viscosity_max", 76.0, "cSt"),
    ("fluid.density", 0.9, "g/cm^3"),
    ("geometry.seat_diameter", 21.3, "mm"),
    ("geometry.seat_diameter", 21300.0, "um"),
    ("poppet.stroke_max", 1.0, "mm"),
    ("forces.clearance", 10.0, "um"),
    ("spring.stiffness", 9.15, "N/mm"),
    ("envelope.rated_flow", 60.0, "l/min"),
    ("hydraulics.volume", 10.0, "cm^3"),
])
def test_a_bare_value_far_outside_the_usual_range_names_the_likely_unit(key, value, unit):
    section, name = key.split(".")
    p = config.SCHEMA[section][name]
    assert units.likely_unit(key, value, p.unit) == unit
    assert units.hint(key, value, p.unit) == f"{key} = {value:g} {units.si_name(p.unit)}: did you mean {value:g} {unit}?"


@pytest.mark.parametrize("key,value", [
    ("outlet.pressure", 0.0), ("outlet.pressure", 2e5), ("outlet.pressure", -5e4), ("fluid.viscosity", 46e-6),
    ("geometry.seat_diameter", 0.0213), ("spring.stiffness", 9150.0), ("fluid.density", 870.0),
    ("fluid.bulk_modulus", 1.5e9), ("spring.preload", 2.0), ("poppet.mass", 50.0), ("mesh.refinement", 1e6),
])
def test_a_usual_value_is_not_flagged(key, value):
    section, name = key.split(".")
    assert units.hint(key, value, config.SCHEMA[section][name].unit) is None


def test_bare_outlet_pressure_2_is_2_pa_with_a_warning(capsys):
    """`simulate --set outlet.pressure=2 --q-lpm 20`: still SI (2 Pa, exit 0), and one warning line."""
    assert main(["simulate", "--set", "outlet.pressure=2", "--q-lpm", "20"]) == 0
    cap = capsys.readouterr()
    row = dict(zip(*[line.split(",") for line in cap.out.strip().splitlines()]))
    assert float(row["p_out_bar"]) == pytest.approx(2e-5, rel=1e-9)
    assert [ln for ln in cap.err.strip().splitlines() if not ln.startswith("valvelut: note: ")] == [
        "valvelut: warning: outlet.pressure = 2 Pa: did you mean 2 bar? (a bare --set value is SI; give the unit: "
        "--set outlet.pressure=2bar)"]


def test_outlet_pressure_2bar_is_2_bar_on_top_of_the_same_drop(capsys):
    assert main(["simulate", "--q-lpm", "20"]) == 0
    base = dict(zip(*[line.split(",") for line in capsys.readouterr().out.strip().splitlines()]))
    assert main(["simulate", "--set", "outlet.pressure=2bar", "--q-lpm", "20"]) == 0
    cap = capsys.readouterr()
    assert _no_warning(cap.err)
    row = dict(zip(*[line.split(",") for line in cap.out.strip().splitlines()]))
    assert float(row["p_out_bar"]) == pytest.approx(2.0, rel=1e-12)
    assert float(row["dp_bar"]) == pytest.approx(float(base["dp_bar"]), rel=1e-6)
    assert float(row["p_bar"]) == pytest.approx(float(base["p_bar"]) + 2.0, rel=1e-6)
    assert float(row["x_mm"]) == pytest.approx(float(base["x_mm"]), rel=1e-6)


def test_a_bare_value_breaking_the_bounds_gets_the_hint_in_its_one_error_line(capsys):
    assert main(["config", "--set", "envelope.rated_flow=60"]) == 2
    err = _err_line(capsys)
    assert "envelope.rated_flow: must be <= 1 [m3/s], got 60" in err
    assert "envelope.rated_flow = 60 m3/s: did you mean 60 l/min?" in err
    # a config refused for another reason after the bare value: the hint is in the one line, no separate warning
    assert main(["config", "--set", "geometry.seat_diameter=21.3"]) == 2
    err = _err_line(capsys)
    assert "must exceed geometry.seat_diameter (21.3 m)" in err and "did you mean 21.3 mm?" in err


def test_programmatic_overrides_are_never_warned_about(capsys):
    cfg = config.apply_overrides(config.load(), {"outlet.pressure": 2.0})
    assert cfg["outlet"]["pressure"] == 2.0
    assert capsys.readouterr().err == ""


def test_a_valve_file_value_that_looks_like_another_unit_is_warned_about(tmp_path, capsys):
    text = config.REFERENCE_VALVE.read_text().replace("[spring]\n", "[outlet]\npressure = 2.0\n\n[spring]\n", 1)
    valve = tmp_path / "v.toml"
    valve.write_text(text)
    assert config.load(valve)["outlet"]["pressure"] == 2.0  # files are SI: the value stands
    assert capsys.readouterr().err.strip().splitlines() == [
        f"valvelut: warning: {valve}: outlet.pressure = 2 Pa: did you mean 2 bar? (valve files are SI)"]


@pytest.mark.parametrize("valve", CASES, ids=lambda p: p.name)
def test_the_committed_example_valves_are_not_warned_about(valve, capsys):
    assert CASES, "no example valves found"
    assert units.implausible(tomllib.loads(valve.read_text()), config.SCHEMA) == []
    config.load(valve)
    assert capsys.readouterr().err == ""


def test_the_defaults_are_not_warned_about():
    assert units.implausible(config.defaults(), config.SCHEMA) == []


def test_every_schema_unit_is_a_pint_unit_with_a_name():
    ureg = units.registry()
    for row in config.describe():
        if row["kind"] in ("str", "choice", "bool"):
            continue
        q = ureg.Quantity(1.0, units.pint_unit(row["unit"]))
        name = units.quantity_name(q.dimensionality)
        assert not name.startswith("["), (row["key"], row["unit"], name)
    assert units.pint_unit("m3/(s Pa)") == "m**3/(s*Pa)" and units.pint_unit("Pa (absolute)") == "Pa"


def test_pint_stays_out_of_the_light_paths():
    """`valvelut --help`, `config` and a usual bare --set never import pint (0.5 s)."""
    code = ("import sys, contextlib, io\n"
            "from valvelut.cli import main\n"
            "with contextlib.redirect_stdout(io.StringIO()):\n"
            "    rc = main(['config', '--set', 'outlet.pressure=2e5'])\n"
            "print('PINT', 'pint' in sys.modules, rc)\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.stdout.strip().splitlines()[-1] == "PINT False 0", r.stdout + r.stderr
    r = subprocess.run([sys.executable, "-c", "import sys\nfrom valvelut.cli import build_parser\nbuild_parser()\n"
                        "print('PINT', 'pint' in sys.modules)"], capture_output=True, text=True)
    assert r.stdout.strip() == "PINT False", r.stdout + r.stderr


# ----------------------------------------------------------------------------- config --schema

def test_schema_shows_the_bounds_it_enforces(capsys):
    assert main(["config", "--schema"]) == 0
    rows = {r["key"]: r for r in json.loads(capsys.readouterr().out)}
    assert {"key", "default", "unit", "doc", "lo", "hi", "lo_open", "hi_open", "bounds", "typical"} <= set(
        rows["outlet.pressure"])
    op = rows["outlet.pressure"]
    assert (op["unit"], op["lo"], op["hi"], op["lo_open"], op["bounds"], op["default"]) == \
        ("Pa (gauge)", -1e5, None, False, ">= -100000", 0.0)
    assert op["typical"] == [1e3, 1e8]
    cd = rows["forces.discharge_coefficient"]
    assert (cd["lo"], cd["lo_open"], cd["hi"], cd["bounds"]) == (0.0, True, 1.0, "(0, 1]")
    assert rows["fluid.air_fraction"]["bounds"] == "[0, 0.5]"
    assert rows["fluid.viscosity"]["bounds"] == "> 0"
    assert rows["geometry.kind"]["bounds"].startswith("one of: 'cone'")
    assert rows["spring.preload"]["typical"] is None  # no unit a preload is commonly mistaken in


@pytest.mark.parametrize("key", ["forces.discharge_coefficient", "fluid.air_fraction", "outlet.pressure",
                                 "fluid.viscosity", "mesh.wedge_angle_deg", "sensor.stroke_offset"])
def test_the_schema_bounds_are_the_enforced_ones(key):
    """At each bound the value is accepted when closed and refused when open; just outside it is refused."""
    row = {r["key"]: r for r in config.describe()}[key]
    for bound, is_open, outside in ((row["lo"], row["lo_open"], -1), (row["hi"], row["hi_open"], 1)):
        if bound is None:
            continue
        beyond = bound + outside * max(abs(bound), 1.0) * 1e-6
        with pytest.raises(ConfigError):
            config.load(overrides=[f"{key}={beyond!r}"])
        if is_open:
            with pytest.raises(ConfigError):
                config.load(overrides=[f"{key}={bound!r}"])
        else:
            assert config.load(overrides=[f"{key}={bound!r}"])[key.split(".")[0]][key.split(".")[1]] == bound


def test_schema_table_form(capsys):
    assert main(["config", "--schema", "--table"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].split() == ["key", "unit", "bounds", "default", "meaning"]
    row = next(line for line in lines if line.startswith("outlet.pressure "))
    assert row.split()[:5] == ["outlet.pressure", "Pa", "(gauge)", ">=", "-100000"]
    assert "0.0" in row and "outlet/tank pressure" in row
    assert len(lines) == 1 + len(config.describe())
