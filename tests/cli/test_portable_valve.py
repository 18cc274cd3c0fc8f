"""Valve files work from anywhere (issue 22, item 4): a copy of the reference valve without its study
files works for every command that needs no CFD study; building a LUT names the missing study and what
to do; a table of another geometry, or an oil outside the table, says how to get a matching table."""
import shutil

import pytest

from valvelut import config
from valvelut.cli import main
from valvelut.errors import DataFileError


def _no_warning(err: str) -> bool:
    """stderr holds only notes (the LUT's cavitation note, ...): no warning, no error."""
    return all(ln.startswith("valvelut: note: ") for ln in err.strip().splitlines())


@pytest.fixture
def copied(tmp_path):
    """cases/reference_prv.toml copied alone into a fresh folder (its studies stay behind)."""
    valve = tmp_path / "x.toml"
    shutil.copy(config.REFERENCE_VALVE, valve)
    return valve


def _one_line(capsys) -> str:
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1, lines
    return lines[0]


def test_a_copied_valve_file_loads_and_config_prints_it(copied, capsys):
    assert main(["config", "--valve", str(copied)]) == 0
    assert capsys.readouterr().err == ""
    cfg = config.load(copied)
    # the study paths are still resolved relative to the file (and simply not there)
    assert cfg["uncertainty"]["mesh_study"] == str(copied.parent / "reference_prv" / "studies" / "mesh_study_gap14.json")
    assert cfg["spring"] == config.load()["spring"] and cfg["geometry"] == config.load()["geometry"]
    assert config.cfd_hash(cfg) == config.cfd_hash(config.load())


def test_a_copied_valve_file_simulates_the_same_numbers(copied, capsys):
    assert main(["simulate", "--q-lpm", "20"]) == 0
    original = capsys.readouterr().out
    assert main(["simulate", "--valve", str(copied), "--q-lpm", "20"]) == 0
    cap = capsys.readouterr()
    assert _no_warning(cap.err) and cap.out == original
    row = dict(zip(*[line.split(",") for line in cap.out.strip().splitlines()]))
    assert float(row["p_bar"]) == pytest.approx(8.2967, abs=5e-4) and row["status"] == "open"


@pytest.mark.parametrize("argv", [["geometry"], ["cfd", "sweep"], ["stability", "--q-lpm", "20"],
                                  ["transient", "--input", "constant", "--q-lpm", "20", "--t-end", "0.005"]])
def test_a_copied_valve_file_works_for_the_other_light_commands(copied, capsys, argv):
    assert main(argv) == 0
    original = capsys.readouterr().out
    assert main([*argv, "--valve", str(copied)]) == 0
    cap = capsys.readouterr()
    assert "not found" not in cap.err and cap.out == original and cap.out


def test_building_a_lut_from_the_copy_names_the_missing_study_and_what_to_do(copied, tmp_path, capsys):
    out = tmp_path / "t.h5"
    assert main(["cfd", "lut", "--valve", str(copied), "--out", str(out), str(tmp_path / "p0.json")]) == 2
    assert _one_line(capsys) == (
        f"valvelut: error: uncertainty.mesh_study: reference_prv/studies/mesh_study_gap14.json not found (relative "
        f"to {copied}); copy the study files with the valve file or set uncertainty.mesh_study = \"\" "
        f"(--set uncertainty.mesh_study=) to build the LUT without that term")
    assert not out.exists()
    # with that term dropped, the next missing study is named the same way
    assert main(["cfd", "lut", "--valve", str(copied), "--set", "uncertainty.mesh_study=", "--out", str(out),
                 str(tmp_path / "p0.json")]) == 2
    assert "uncertainty.path_study: reference_prv/studies/path_study_gap14.json not found" in _one_line(capsys)


def test_the_workflow_refuses_the_copy_before_it_starts(copied, tmp_path, capsys):
    assert main(["run", "--valve", str(copied), "--directory", str(tmp_path / "w"), "-n"]) == 2
    line = _one_line(capsys)
    assert "uncertainty.mesh_study: reference_prv/studies/mesh_study_gap14.json not found" in line
    assert f"(relative to {copied.resolve()})" in line


def test_the_copy_with_its_studies_beside_it_builds_again(copied):
    shutil.copytree(config.REFERENCE_VALVE.parent / "reference_prv", copied.parent / "reference_prv")
    cfg = config.load(copied)
    config.check_study_files(cfg, copied)  # no error: every study is there
    shutil.rmtree(copied.parent / "reference_prv" / "studies")
    with pytest.raises(DataFileError, match=r"^uncertainty\.mesh_study: reference_prv/studies/mesh_study_gap14\.json"):
        config.check_study_files(cfg, copied)


def test_the_reference_valve_still_has_all_its_studies():
    config.check_study_files(config.load(), config.REFERENCE_VALVE)


def test_a_table_of_another_geometry_says_how_to_get_a_matching_one(capsys):
    assert main(["simulate", "--q-lpm", "10", "--set", "geometry.seat_diameter=20mm"]) == 2
    line = _one_line(capsys)
    assert "LUT computed for geometry.seat_diameter=0.0213, the valve has 0.02" in line
    assert "`valvelut run --valve FILE --lut NEW.h5` (OpenFOAM: minutes to hours) and pass --lut NEW.h5" in line
    assert "--lut auto to compute it" in line and "--model analytic for the paper's formulas" in line
    # the way out it names works
    assert main(["simulate", "--q-lpm", "10", "--set", "geometry.seat_diameter=20mm", "--model", "analytic"]) == 0


def test_an_oil_outside_the_table_says_which_envelope_keys_to_widen_and_to_rebuild(capsys):
    assert main(["simulate", "--q-lpm", "20", "--set", "fluid.viscosity=120cSt"]) == 2
    line = _one_line(capsys)
    assert line.startswith("valvelut: error: fluid.viscosity 0.00012 m2/s (120 cSt) is outside the oils this table "
                           "covers over the envelope's 6.15..20.8 bar: 15..76.1 cSt")
    assert "widen envelope.viscosity_min/viscosity_max in the valve file" in line
    assert "`valvelut run --valve FILE --lut NEW.h5`" in line and "--model analytic" in line and "--clamp" in line
    assert main(["simulate", "--q-lpm", "20", "--set", "fluid.viscosity=46cSt"]) == 0  # inside: computed
