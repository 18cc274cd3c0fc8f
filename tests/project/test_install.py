"""Both install modes: the editable checkout the set-up script makes, and a wheel built by
``pip wheel .`` installed into a fresh virtual environment, used from an empty folder."""
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from valvelut import paths

ROOT = paths.checkout_root()
pytestmark = pytest.mark.skipif(ROOT is None, reason="needs the source checkout")


def _site_packages() -> str:
    import sysconfig

    return sysconfig.get_paths()["purelib"]


@pytest.fixture(scope="module")
def wheel_env(tmp_path_factory):
    """A fresh venv (no pip of its own) holding only the valvelut wheel; its dependencies come from
    this environment's site-packages through a .pth line (no network)."""
    tmp = tmp_path_factory.mktemp("wheel")
    subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation", "-w",
                    str(tmp / "dist"), str(ROOT)], check=True, capture_output=True, cwd=tmp)
    wheel = next((tmp / "dist").glob("valvelut-*.whl"))
    venv = tmp / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    py = venv / "bin" / "python"
    purelib = subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                             check=True, capture_output=True, text=True).stdout.strip()
    Path(purelib, "_valvelut_test_deps.pth").write_text(_site_packages() + "\n")
    subprocess.run([sys.executable, "-m", "pip", "--python", str(py), "install", "-q", "--no-deps", str(wheel)],
                   check=True, capture_output=True)
    return venv


def test_the_wheel_ships_the_package_data_and_runs_from_an_empty_folder(wheel_env, tmp_path):
    py = wheel_env / "bin" / "python"
    code = ("import json, valvelut, valvelut.paths as p, valvelut.pipeline.lut, valvelut.lumped.steady;"
            "print(json.dumps({'pkg': valvelut.__file__, 'root': str(p.checkout_root()),"
            "'valve': str(p.reference_valve()), 'lut': str(p.reference_lut()), 'snake': str(p.snakefile()),"
            "'template': str(p.case_template())}))")
    r = subprocess.run([str(py), "-c", code], cwd=tmp_path, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    info = json.loads(r.stdout)
    venv = str(wheel_env.resolve())
    assert info["pkg"].startswith(venv) and info["root"] == "None"
    for key in ("valve", "lut", "snake", "template"):
        assert info[key].startswith(venv) and Path(info[key]).exists(), (key, info[key])
    assert (Path(info["template"]) / "system" / "fvSolution").is_file()
    assert (Path(info["snake"]).parent / "rules" / "cfd.smk").is_file()
    assert sorted(p.name for p in (Path(info["valve"]).parent / "reference_prv" / "studies").glob("*.json"))
    r = subprocess.run([str(wheel_env / "bin" / "valvelut"), "simulate", "--q-lpm", "10,30"], cwd=tmp_path,
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    rows = r.stdout.strip().splitlines()
    assert rows[0].startswith("q_lpm,p_bar,x_mm") and len(rows) == 3
    assert list(tmp_path.iterdir()) == []  # nothing written into the working folder
    # the packaged workflow: a dry run of the whole sweep for the reference valve, results here
    r = subprocess.run([str(wheel_env / "bin" / "valvelut"), "run", "--dry-run", "--directory", str(tmp_path)],
                       cwd=tmp_path, capture_output=True, text=True, env={**os.environ, "PATH": str(wheel_env / "bin")
                                                                           + os.pathsep + os.environ.get("PATH", "")})
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    assert "This was a dry-run" in r.stdout and "rule solve" in r.stdout.replace("localrule", "rule")


def test_the_editable_checkout_is_found_from_another_folder(tmp_path):
    code = ("import valvelut.paths as p, valvelut.pipeline.solve as s, valvelut.lumped.steady;"
            "print(p.checkout_root()); print(p.reference_valve())")
    r = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    root, valve = r.stdout.split()
    assert Path(root) == ROOT and Path(valve) == ROOT / "cases" / "reference_prv.toml"
