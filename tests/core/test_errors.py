"""The error hierarchy (valvelut/errors.py) and its exit codes, and a light command-line start-up.

Exit status 2 for everything the user caused (ConfigError, DataFileError, OutOfTableError, plain
ValveLutError), 3 for a computation that failed (CaseFailedError); one line on stderr either way.
Building the parser, ``--help`` and an error exit import no numpy/scipy/h5py (their handlers are
imported when their command runs, valvelut/cli_args.py).
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys

import pytest

from valvelut import cli, cli_args, config, errors, io
from valvelut.errors import (CaseFailedError, ConfigError, DataFileError, OutOfTableError, ValveLutError)
from valvelut.pipeline import foam, geometry, mesh

HEAVY = ("numpy", "scipy", "h5py")


def run_cli(*args, code=None):
    cmd = [sys.executable, "-c", code, *args] if code else [sys.executable, "-m", "valvelut.cli", *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=300)


def one_line(r, status, *needles):
    assert r.returncode == status, (r.returncode, r.stdout[-500:], r.stderr[-2000:])
    assert "Traceback" not in r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("valvelut: error: "), r.stderr
    for n in needles:
        assert n in lines[0], (n, lines[0])
    return lines[0]


# ----------------------------------------------------------------------------- the hierarchy

@pytest.mark.parametrize("cls,code", [(ValveLutError, 2), (ConfigError, 2), (DataFileError, 2),
                                      (OutOfTableError, 2), (CaseFailedError, 3)])
def test_every_class_is_a_valvelut_error_with_its_exit_code(cls, code):
    assert issubclass(cls, ValveLutError) and issubclass(cls, ValueError)
    assert cls.exit_code == code
    assert str(cls("a\n  two-line   message")) == "a two-line message"
    assert errors.EXIT_USER == 2 and errors.EXIT_FAILED == 3


def test_the_core_raises_the_right_class(tmp_path):
    with pytest.raises(ConfigError, match="nosuch.key"):
        config.load(overrides=["nosuch.key=1"])
    with pytest.raises(ConfigError, match="spring.stiffness"):
        config.load(overrides=["spring.stiffness=-1"])
    (tmp_path / "v.toml").write_text("[spring\n")
    with pytest.raises(ConfigError, match="malformed"):
        config.load(tmp_path / "v.toml")
    with pytest.raises(ConfigError, match="not found"):
        config.load(tmp_path / "none.toml")
    with pytest.raises(DataFileError, match="point file not found"):
        io.read_json(tmp_path / "p.json", "point file")
    (tmp_path / "p.json").write_text("{")
    with pytest.raises(DataFileError, match="malformed"):
        io.read_json(tmp_path / "p.json")
    with pytest.raises(ConfigError, match="geometry.inlet_length"):  # the cone tip through the inlet
        geometry.profile(config.load(overrides=["geometry.inlet_length=1e-3"]), 0.1e-3)


# ----------------------------------------------------------------------------- exit codes

def test_a_bad_key_exits_2():
    one_line(run_cli("config", "--set", "nosuch.key=1"), 2, "nosuch.key")


def test_a_bad_option_value_exits_2(tmp_path):
    one_line(run_cli("cfd", "geometry", "--stroke-index", "99", "--out", str(tmp_path / "g")), 2,
             "sweep.strokes index 99")
    assert not (tmp_path / "g").exists()


def test_a_data_file_error_exits_2(tmp_path):
    out = tmp_path / "t.h5"
    one_line(run_cli("cfd", "lut", "--out", str(out), str(tmp_path / "none.json")), 2,
             str(tmp_path / "none.json"), "not found")
    assert not out.exists()


def test_a_computation_failure_exits_3(tmp_path, monkeypatch, capsys):
    """A CaseFailedError raised by a command: one line, status 3 (not a user error)."""
    def failing_build(cfg, stroke, case):
        raise CaseFailedError(f"checkMesh failed for stroke {stroke:g} m in {case}: 11 highly skew faces")

    monkeypatch.setattr(mesh, "build", failing_build)
    assert cli.main(["cfd", "mesh", "--stroke-index", "0", "--out", str(tmp_path / "m")]) == 3
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("valvelut: error: checkMesh failed for stroke")


@pytest.mark.skipif(not foam.available(), reason="OpenFOAM not installed")
def test_a_real_openfoam_failure_exits_3(tmp_path):
    """A real OpenFOAM run that fails (checkMesh on a folder without a case) inside the mesh command,
    through the command line in a subprocess: status 3, one line naming the application and the log."""
    empty = tmp_path / "empty"
    empty.mkdir()
    code = ("import sys\n"
            "from valvelut import cli\n"
            "from valvelut.pipeline import foam, mesh\n"
            f"mesh.build = lambda cfg, x, case: foam.run('checkMesh', {str(empty)!r})\n"
            "sys.exit(cli.main(sys.argv[1:]))\n")
    r = run_cli("cfd", "mesh", "--stroke-index", "0", "--out", str(tmp_path / "m"), code=code)
    one_line(r, 3, "checkMesh failed on", str(empty / "log.checkMesh"))
    with pytest.raises(CaseFailedError) as exc:
        foam.run("checkMesh", empty)
    assert exc.value.exit_code == 3


# ----------------------------------------------------------------------------- light start-up

REPORT = ("import sys\n"
          "from valvelut import cli\n"
          "try:\n"
          "    rc = cli.main(sys.argv[1:])\n"
          "except SystemExit as exc:\n"
          "    rc = exc.code\n"
          "print('HEAVY', sorted(m for m in ('numpy', 'scipy', 'h5py') if m in sys.modules), rc)\n")


def test_building_the_parser_imports_no_numpy_scipy_h5py():
    code = ("import sys, json\n"
            "import valvelut.cli\n"
            "valvelut.cli.build_parser()\n"
            "print(json.dumps(sorted(m for m in ('numpy', 'scipy', 'h5py') if m in sys.modules)))\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout.strip().splitlines()[-1]) == []


@pytest.mark.parametrize("args,rc", [(["--help"], 0), (["loop", "--help"], 0), (["simulate", "--help"], 0),
                                     (["config", "--set", "nosuch.key=1"], 2)])
def test_help_and_an_error_exit_import_no_numpy_scipy_h5py(args, rc):
    r = run_cli(*args, code=REPORT)
    last = r.stdout.strip().splitlines()[-1]
    assert last == f"HEAVY [] {rc}", (last, r.stderr[-1000:])


def _handlers(parser):
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                func = sub.get_default("func")
                if func is not None:
                    yield name, func
                yield from _handlers(sub)


def test_every_lazy_handler_names_a_function_that_exists():
    lazies = [(name, f) for name, f in _handlers(cli.build_parser()) if hasattr(f, "target")]
    assert {n for n, _ in lazies} >= {"simulate", "transient", "stability", "loop", "synth"}
    for name, f in lazies:
        assert callable(cli_args.resolve(f.target)), (name, f.target)
        assert f.__name__ == f.target.rpartition(":")[2]


def test_loop_option_defaults_are_the_loops_own():
    from valvelut.lumped.loop import thresholds as loop

    assert cli_args.DEFAULT_ACCURACY == loop.DEFAULT_ACCURACY
    assert cli_args.LOO_MAX == loop.LOO_MAX
    args = cli.build_parser().parse_args(["loop", "--measured", "m.csv"])
    assert args.accuracy == loop.DEFAULT_ACCURACY and args.clamp is False


def test_a_lazy_option_type_still_parses_and_refuses():
    args = cli.build_parser().parse_args(["stability", "--loop-q-lpm", "10,50,1"])
    assert args.loop_q_lpm == [10.0, 50.0, 1.0]
    with pytest.raises(SystemExit):
        cli.build_parser().parse_args(["stability", "--loop-q-lpm", "ten"])
