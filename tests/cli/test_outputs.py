"""One rule for every output option (issue 22): a file option naming a folder (existing, or ending
with '/') or a suffix the command does not write is refused before any work, with one line and exit 2,
and nothing is created; missing parent folders are created when the file is written
(``valvelut.io.check_output_file`` / ``check_output_dir`` / ``check_outputs``).  Also the flow list
options (``--q-lpm``) and ``run --directory NEW``."""
import csv
import io
import time

import pytest

from valvelut import io as vio
from valvelut.cli import main
from valvelut.errors import ConfigError
from conftest import ROOT as REPO_ROOT

LUT = REPO_ROOT / "luts" / "reference_prv.h5"


def run_main(capsys, *args):
    rc = main([str(a) for a in args])
    out = capsys.readouterr()
    return rc, out.out, out.err


def one_error(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("valvelut: error: "), err
    return lines[0][len("valvelut: error: "):]


def listing(folder):
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*"))


# ------------------------------------------------------------------ the helpers

def test_check_output_file_rules(tmp_path):
    (tmp_path / "d").mkdir()
    (tmp_path / "f.txt").write_text("x")
    with pytest.raises(ConfigError, match=r"^--out: .*/d is a folder; give a file name \(\.csv\)$"):
        vio.check_output_file("--out", tmp_path / "d", (".csv",))
    with pytest.raises(ConfigError, match=r"^--out: .*/new/ is a folder; give a file name \(\.csv/\.h5\)$"):
        vio.check_output_file("--out", f"{tmp_path}/new/", (".csv", ".h5"))
    with pytest.raises(ConfigError, match=r"^--out: t\.xlsx has extension '\.xlsx'; this command writes \.csv$"):
        vio.check_output_file("--out", "t.xlsx", (".csv",))
    with pytest.raises(ConfigError, match="has no extension; this command writes .json"):
        vio.check_output_file("--report", tmp_path / "report", (".json",))
    with pytest.raises(ConfigError, match=r"f\.txt is a file, not a folder, so .*f\.txt/a/b\.csv cannot be written"):
        vio.check_output_file("--out", tmp_path / "f.txt" / "a" / "b.csv", (".csv",))
    assert vio.check_output_file("--out", tmp_path / "n" / "m" / "T.CSV", (".csv",)) == tmp_path / "n" / "m" / "T.CSV"
    assert vio.check_output_file("--out", None, (".csv",)) is None
    assert listing(tmp_path) == ["d", "f.txt"]  # the check creates nothing


def test_check_output_dir_rules(tmp_path):
    (tmp_path / "f.png").write_text("x")
    with pytest.raises(ConfigError, match=r"^--plots: .*f\.png is a file; give a folder \(it is created if missing\)$"):
        vio.check_output_dir("--plots", tmp_path / "f.png")
    assert vio.check_output_dir("--plots", tmp_path / "new" / "deeper") == tmp_path / "new" / "deeper"
    assert not (tmp_path / "new").exists()


# ------------------------------------------------------------------ simulate / transient / stability

@pytest.mark.parametrize("kind", ["existing", "slash"])
def test_simulate_out_folder_is_refused(capsys, tmp_path, kind):
    target = tmp_path / "d"
    if kind == "existing":
        target.mkdir()
        arg = str(target)
    else:
        arg = f"{target}/"  # main wrote a FILE named d here
    rc, text, err = run_main(capsys, "simulate", "--q-lpm", "10", "--out", arg)
    assert rc == 2 and text == ""
    assert one_error(err) == f"--out: {arg} is a folder; give a file name (.csv)"
    assert listing(tmp_path) == (["d"] if kind == "existing" else [])
    assert not target.is_file()


def test_simulate_unknown_extension_is_refused(capsys, tmp_path):
    rc, _, err = run_main(capsys, "simulate", "--q-lpm", "10", "--out", tmp_path / "t.xlsx")
    assert rc == 2 and one_error(err).endswith("t.xlsx has extension '.xlsx'; this command writes .csv")
    assert listing(tmp_path) == []


def test_simulate_out_into_a_new_folder_is_written(capsys, tmp_path):
    out = tmp_path / "a" / "b" / "c.csv"
    rc, _, _ = run_main(capsys, "simulate", "--q-lpm", "10", "--out", out)
    assert rc == 0
    rows = list(csv.DictReader(io.StringIO(out.read_text())))
    assert float(rows[0]["p_bar"]) == pytest.approx(8.1187282, abs=1e-6) and rows[0]["status"] == "open"


@pytest.mark.parametrize("opt,value,needle", [
    ("--out", "t.xlsx", "--out: {d}/t.xlsx has extension '.xlsx'; this command writes .csv, .h5, .hdf5"),
    ("--out", "sub/", "--out: {d}/sub/ is a folder; give a file name (.csv/.h5/.hdf5)"),
    ("--plot", "p.jpg", "--plot: {d}/p.jpg has extension '.jpg'; this command writes .png, .pdf, .svg"),
    ("--loop-plot", "", "--loop-plot: {d}/ is a folder; give a file name (.png/.pdf/.svg)"),
])
def test_transient_outputs_are_checked(capsys, tmp_path, opt, value, needle):
    rc, text, err = run_main(capsys, "transient", "--model", "analytic", "--q-lpm", "10,20", opt, f"{tmp_path}/{value}")
    assert rc == 2 and text == ""
    assert one_error(err) == needle.format(d=tmp_path)
    assert listing(tmp_path) == []


def test_stability_outputs_are_checked(capsys, tmp_path):
    rc, _, err = run_main(capsys, "stability", "--model", "analytic", "--q-lpm", "10", "--out", tmp_path / "s.csv")
    assert rc == 2 and one_error(err).endswith("s.csv has extension '.csv'; this command writes .json")
    rc, _, err = run_main(capsys, "stability", "--model", "analytic", "--q-lpm", "10", "--plot", tmp_path)
    assert rc == 2 and one_error(err) == f"--plot: {tmp_path} is a folder; give a file name (.png/.pdf/.svg)"


# ------------------------------------------------------------------ export, inspect, geometry

@pytest.mark.parametrize("fmt", ["csv", "mat"])
def test_export_to_a_folder_is_refused(capsys, tmp_path, fmt):
    (tmp_path / "d").mkdir()
    for arg in (f"{tmp_path}/expdir/", str(tmp_path / "d")):
        rc, _, err = run_main(capsys, "export", LUT, "--format", fmt, "-o", arg)
        assert rc == 2 and one_error(err) == f"-o/--out: {arg} is a folder; give a file name (.{fmt})"
    other = "mat" if fmt == "csv" else "csv"
    rc, _, err = run_main(capsys, "export", LUT, "--format", fmt, "-o", tmp_path / f"t.{other}")
    assert rc == 2 and one_error(err).endswith(f"t.{other} has extension '.{other}'; this command writes .{fmt}")
    assert listing(tmp_path) == ["d"]


@pytest.mark.parametrize("fmt", ["csv", "mat"])
def test_export_into_a_new_folder_is_written(capsys, tmp_path, fmt):
    out = tmp_path / "new" / f"t.{fmt}"
    rc, _, err = run_main(capsys, "export", LUT, "--format", fmt, "-o", out)
    assert rc == 0 and out.is_file() and f"wrote {out} ({fmt}, 8 x 6 points)" in err
    if fmt == "csv":
        assert len(out.read_text().strip().splitlines()) == 1 + 8 * 6


def test_inspect_plot_and_geometry_plot_are_checked(capsys, tmp_path):
    f = tmp_path / "f"
    f.write_text("x")
    rc, text, err = run_main(capsys, "inspect", LUT, "--plot", f)
    assert rc == 2 and text == "" and one_error(err) == f"--plot: {f} is a file; give a folder (it is created if missing)"
    rc, text, err = run_main(capsys, "geometry", "--plot", tmp_path / "g.jpg")
    assert rc == 2 and one_error(err).endswith("g.jpg has extension '.jpg'; this command writes .png")
    assert listing(tmp_path) == ["f"]


# ------------------------------------------------------------------ loop (checked before the fit)

def test_loop_plots_existing_file_is_refused_before_any_work(capsys, tmp_path):
    f = tmp_path / "plots.png"
    f.write_text("x")
    t0 = time.perf_counter()
    rc, _, err = run_main(capsys, "loop", "--measured", tmp_path / "nope.csv", "--model", "analytic", "--plots", f)
    assert rc == 2 and one_error(err) == f"--plots: {f} is a file; give a folder (it is created if missing)"
    assert time.perf_counter() - t0 < 5.0  # refused before reading the data or fitting
    rc, _, err = run_main(capsys, "loop", "--measured", tmp_path / "nope.csv", "--report", tmp_path / "r.txt")
    assert rc == 2 and one_error(err).endswith("r.txt has extension '.txt'; this command writes .json")


# ------------------------------------------------------------------ run --directory

def test_run_directory_that_does_not_exist_is_created(capsys, tmp_path):
    new = tmp_path / "a" / "work"
    rc, _, err = run_main(capsys, "run", "--directory", new, "-n")
    assert rc == 0 and new.is_dir()
    assert f"valvelut: note: created the working folder {new}" in err


def test_run_directory_that_is_a_file_is_refused(capsys, tmp_path):
    f = tmp_path / "f"
    f.write_text("x")
    rc, _, err = run_main(capsys, "run", "--directory", f, "-n")
    assert rc == 2 and one_error(err) == f"--directory: {f} is a file; give a folder (it is created if missing)"


# ------------------------------------------------------------------ --q-lpm values

@pytest.mark.parametrize("value,msg", [
    ("0", "--q-lpm: values must be finite and > 0, got 0"),
    ("-10", "--q-lpm: values must be finite and > 0, got -10"),
    ("nan", "--q-lpm: values must be finite and > 0, got nan"),
    ("inf", "--q-lpm: values must be finite and > 0, got inf"),
    ("1,,2", "--q-lpm: empty value in '1,,2'; give comma-separated numbers"),
    ("5lpm", "--q-lpm: '5lpm' is not a number (give the number only: the option's unit is fixed); expected "
             "comma-separated numbers, got '5lpm'"),
    ("ten", "--q-lpm: 'ten' is not a number; expected comma-separated numbers, got 'ten'"),
    (" ", "--q-lpm: no values given"),
])
def test_q_lpm_values(capsys, tmp_path, value, msg):
    out = tmp_path / "c.csv"
    rc, text, err = run_main(capsys, "simulate", "--q-lpm", value, "--out", out)
    assert rc == 2 and text == "" and one_error(err) == msg and not out.exists()


def test_q_lpm_trailing_comma_is_allowed(capsys):
    rc, text, _ = run_main(capsys, "simulate", "--q-lpm", "10,30,")
    assert rc == 0
    assert [round(float(r["p_bar"]), 5) for r in csv.DictReader(io.StringIO(text))] == [8.11873, 8.48444]
