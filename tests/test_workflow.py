"""The Snakemake workflow: the DAG is right, and a change of lumped parameters reruns no CFD.

The dry-run tests are fast; `test_tiny_workflow_runs_and_lumped_change_reruns_no_cfd` runs the real
workflow (blockMesh, simpleFoam, post, LUT, characteristic) on a 2-stroke x 1-dp sweep.
"""
import json
import os
import re
import shutil
import subprocess
import sys
import tomllib
from collections import Counter
from pathlib import Path

import pytest

from pipeline import foam

ROOT = Path(__file__).resolve().parents[1]
SNAKEMAKE = [sys.executable, "-m", "snakemake", "--snakefile", str(ROOT / "Snakefile")]


def _env():
    env = foam.foam_env()
    env["PATH"] = f"{Path(sys.executable).parent}:{env['PATH']}"
    return env


def dry_run(workdir: Path, valve: Path, *extra):
    cmd = SNAKEMAKE + ["--directory", str(workdir), "--cores", "2", "-n", "--quiet", "rules",
                       "--config", f"valve={valve}", *extra]
    r = subprocess.run(cmd, capture_output=True, text=True, env=_env(), cwd=workdir)
    assert r.returncode == 0, r.stdout + r.stderr
    return r.stdout + r.stderr


def job_counts(text: str) -> Counter:
    counts = Counter()
    for m in re.finditer(r"^\s*(all|geometry|mesh|solve|post|lut|characteristic)\s+(\d+)\s*$", text, re.M):
        counts[m.group(1)] = int(m.group(2))
    return counts


def write_valve(path: Path, **sections):
    raw = tomllib.loads((ROOT / "cases" / "reference_prv.toml").read_text())
    for sec, vals in sections.items():
        raw.setdefault(sec, {}).update(vals)
    lines = []
    for sec, vals in raw.items():
        lines.append(f"[{sec}]")
        for k, v in vals.items():
            lines.append(f"{k} = {json.dumps(v)}")
    path.write_text("\n".join(lines) + "\n")
    return path


def test_dry_run_lists_the_whole_sweep(tmp_path):
    valve = ROOT / "cases" / "reference_prv.toml"
    out = dry_run(tmp_path, valve, f"lut={tmp_path}/lut.h5")
    c = job_counts(out)
    nx, npd = 6, 4
    import valvelut.config as vc
    cfg = vc.load(valve)
    nx, npd = len(cfg["sweep"]["strokes"]), len(cfg["sweep"]["pressure_drops"])
    assert c["geometry"] == nx and c["mesh"] == nx
    assert c["solve"] == nx * npd and c["post"] == nx * npd
    assert c["lut"] == 1 and c["characteristic"] == 1


def test_lumped_parameters_do_not_change_cfd_paths(tmp_path):
    a = write_valve(tmp_path / "a.toml")
    b = write_valve(tmp_path / "b.toml", spring={"stiffness": 5000.0, "preload": 100.0},
                    damping={"viscous": 10.0}, friction={"static": 1.0, "dynamic": 0.5})
    c = write_valve(tmp_path / "c.toml", geometry={"seat_diameter": 0.0205})

    def cfd_dirs(v):
        cmd = SNAKEMAKE + ["--directory", str(tmp_path), "-n", "--cores", "1", "--config", f"valve={v}",
                           f"lut={tmp_path}/lut.h5"]
        r = subprocess.run(cmd, capture_output=True, text=True, env=_env(), cwd=tmp_path)
        assert r.returncode == 0, r.stderr
        return set(re.findall(r"results/\w+/cfd-[0-9a-f]{12}", r.stdout + r.stderr))

    assert cfd_dirs(a) == cfd_dirs(b)
    assert cfd_dirs(a).isdisjoint(cfd_dirs(c))


@pytest.mark.cfd
@pytest.mark.skipif(not foam.available(), reason="OpenFOAM not installed")
def test_tiny_workflow_runs_and_lumped_change_reruns_no_cfd(tmp_path):
    valve = write_valve(tmp_path / "tiny.toml", valve={"name": "tiny"},
                        sweep={"strokes": [0.3e-3, 0.6e-3], "pressure_drops": [8e5, 12e5]})
    lut = tmp_path / "tiny.h5"
    cmd = SNAKEMAKE + ["--directory", str(tmp_path), "--cores", "2", "--config", f"valve={valve}", f"lut={lut}",
                       "q_lpm=[20,30]"]
    r = subprocess.run(cmd, capture_output=True, text=True, env=_env(), cwd=tmp_path)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    assert lut.is_file()
    char = (tmp_path / "results" / "tiny" / "characteristic.csv").read_text().splitlines()
    assert char[0].startswith("q_lpm,p_bar,x_mm") and len(char) == 3
    # each rule left its log and benchmark
    assert list(tmp_path.glob("results/tiny/cfd-*/benchmarks/solve_x00_dp00.tsv"))
    assert list(tmp_path.glob("results/tiny/cfd-*/logs/solve_x00_dp00.log"))
    # change the spring only: nothing but the characteristic is rerun
    text = valve.read_text().replace("stiffness = 9150.0", "stiffness = 8000.0")
    assert text != valve.read_text()
    valve.write_text(text)
    c = job_counts(dry_run(tmp_path, valve, f"lut={lut}", "q_lpm=[20,30]"))
    assert c["characteristic"] == 1
    assert c["solve"] == 0 and c["mesh"] == 0 and c["post"] == 0 and c["lut"] == 0
