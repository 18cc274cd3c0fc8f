"""The command line contract: JSON config, one-line errors with exit status 2."""
import json
import subprocess
import sys

import pytest

from valvelut.cli import main


def run(*args):
    return subprocess.run([sys.executable, "-m", "valvelut.cli", *args], capture_output=True, text=True)


def test_config_prints_resolved_json(capsys):
    assert main(["config", "--set", "spring.preload=123"]) == 0
    cfg = json.loads(capsys.readouterr().out)
    assert cfg["spring"]["preload"] == 123.0
    assert cfg["fluid"]["density"] == 900.0


@pytest.mark.parametrize("args,needle", [
    (["config", "--set", "spring.bogus=1"], "spring.bogus"),
    (["config", "--set", "poppet.mass=-1"], "poppet.mass"),
    (["config", "--valve", "/nonexistent/valve.toml"], "/nonexistent/valve.toml"),
])
def test_user_errors_are_one_line_exit_2(args, needle):
    r = run(*args)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0]
    assert "Traceback" not in r.stderr
