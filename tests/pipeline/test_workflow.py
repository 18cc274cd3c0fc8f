"""The Snakemake workflow: the DAG is right, and a change of lumped parameters reruns no CFD.

The dry-run tests are fast; `test_tiny_workflow_runs_and_lumped_change_reruns_no_cfd` runs the real
workflow (blockMesh, simpleFoam, post, LUT, plots, characteristic) on a 2-stroke x 2-dp sweep, the
report test reuses that run, and the local-cluster test runs a 2-stroke x 1-dp sweep through the
emulated scheduler of profiles/local-cluster.
"""
import json
import os
import re
import subprocess
import sys
import tomllib
from collections import Counter
from pathlib import Path

import pytest

from valvelut.pipeline import foam
from valvelut import lutfile
from conftest import ROOT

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
    for m in re.finditer(r"^\s*(all|geometry|mesh|solve|post|lut|characteristic|plots)\s+(\d+)\s*$", text, re.M):
        counts[m.group(1)] = int(m.group(2))
    return counts


def write_valve(path: Path, **sections):
    raw = tomllib.loads((ROOT / "cases" / "reference_prv.toml").read_text())
    raw.pop("uncertainty", None)  # its mesh study is named relative to cases/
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
    assert c["lut"] == 1 and c["characteristic"] == 1 and c["plots"] == 1


def _snakemake_fails(workdir: Path, *config):
    cmd = SNAKEMAKE + ["--directory", str(workdir), "--cores", "1", "-n", "--config",
                       f"valve={ROOT / 'cases' / 'reference_prv.toml'}", *config]
    r = subprocess.run(cmd, capture_output=True, text=True, env=_env(), cwd=workdir)
    assert r.returncode != 0, r.stdout + r.stderr
    return r.stdout + r.stderr


@pytest.mark.parametrize("entry, line", [
    ("bogus=1", "config: unknown key 'bogus' (allowed: valve, lut, q_lpm)"),
    ("q_lpm=abc", "config q_lpm: 'abc' is not of type 'array'"),
    ("q_lpm=[20,x]", "config q_lpm[1]: 'x' is not a flow > 0 [l/min]"),
    ("q_lpm=[20,-5]", "config q_lpm[1]: '-5' is not a flow > 0 [l/min]"),
    ("lut=3", "config lut: 3 is not of type"),
])
def test_config_schema_names_the_bad_key_on_one_line(tmp_path, entry, line):
    out = _snakemake_fails(tmp_path, entry)
    assert line in out, out
    msg = next(ln for ln in out.splitlines() if ln.startswith(line.split(":")[0] + ":"))
    assert "schema" not in msg and len(msg) < 200, msg  # the key and value, not the whole schema


def test_config_schema_declares_every_key_with_description_and_default():
    import yaml

    schema = yaml.safe_load((ROOT / "workflow" / "config.schema.yaml").read_text())
    config = yaml.safe_load((ROOT / "workflow" / "config.yaml").read_text())
    assert schema["additionalProperties"] is False
    assert set(schema["properties"]) == set(config) == {"valve", "lut", "q_lpm"}
    for key, prop in schema["properties"].items():
        assert prop["description"] and prop["default"] == config[key], key


def test_every_rule_declares_threads_and_resources(tmp_path):
    """threads in the Snakefile (workflow/Snakefile, workflow/rules/*.smk), and mem_mb and runtime as the scheduler sees them, on every rule."""
    text = "\n".join(f.read_text() for f in [ROOT / "workflow" / "Snakefile",
                                              *sorted((ROOT / "workflow" / "rules").glob("*.smk"))])
    rules = dict(re.findall(r"^rule (\w+):\n((?:(?:    .*)?\n)+?)(?=^\S|\Z)", text, re.M))
    rules.pop("all")
    assert set(rules) == {"geometry", "mesh", "solve", "post", "lut", "characteristic", "plots"}
    for rule, body in rules.items():
        assert re.search(r"^    threads: \d+$", body, re.M), rule
    cmd = SNAKEMAKE + ["--directory", str(tmp_path), "--cores", "1", "-n", "--config",
                       f"valve={ROOT / 'cases' / 'reference_prv.toml'}", f"lut={tmp_path}/lut.h5"]
    r = subprocess.run(cmd, capture_output=True, text=True, env=_env(), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    jobs = [(rule, res) for rule, res in re.findall(r"^rule (\w+):\n(?:    .*\n)*?    resources: (.*)$",
                                                     r.stdout + r.stderr, re.M) if rule != "all"]
    assert {rule for rule, _ in jobs} == set(rules)
    for rule, res in jobs:
        assert re.search(r"\bmem_mb=\d+", res) and re.search(r"\bruntime=\d+", res), (rule, res)


def test_lint_is_clean(tmp_path):
    """snakemake --lint finds nothing: every rule names its software (workflow/envs/valvelut.yaml)."""
    cmd = SNAKEMAKE + ["--directory", str(tmp_path), "--lint", "--config",
                       f"valve={ROOT / 'cases' / 'reference_prv.toml'}"]
    r = subprocess.run(cmd, capture_output=True, text=True, env=_env(), cwd=tmp_path)
    out = r.stdout + r.stderr
    assert r.returncode == 0 and "Lints for" not in out and "good condition" in out, out


def _requirement(line: str) -> tuple[str, str]:
    m = re.match(r"\s*([A-Za-z0-9_.-]+)(?:\[[^]]*\])?\s*(.*)", line)
    return m.group(1).lower(), m.group(2).replace(" ", "")


def test_conda_environment_has_every_dependency_of_the_package():
    """The rules' conda environment pins the same packages, at the same lower bounds, as pyproject."""
    import yaml

    env = yaml.safe_load((ROOT / "workflow" / "envs" / "valvelut.yaml").read_text())
    assert "conda-forge" in env["channels"]
    conda, pip = {}, {}
    for dep in env["dependencies"]:
        if isinstance(dep, dict):
            pip.update(_requirement(d) for d in dep["pip"])
        else:
            name, spec = _requirement(dep.replace("=", "==", 1) if re.match(r"^python=", dep) else dep)
            conda[name] = spec
    assert conda["python"].startswith("==3.11")
    conda_name = {"snakemake": "snakemake-minimal"}  # the reports extra: pygments, listed on its own
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    for line in project["dependencies"]:
        name, spec = _requirement(line)
        name = conda_name.get(name, name)
        got = conda.get(name, pip.get(name))
        assert got == spec, f"{name}: environment {got!r}, pyproject {spec!r}"
    assert "pygments" in conda
    hook = ROOT / "workflow" / "envs" / "valvelut.post-deploy.sh"
    assert os.access(hook, os.X_OK)
    r = subprocess.run(["bash", str(hook)], capture_output=True, text=True,
                       env={k: v for k, v in os.environ.items() if k != "VALVELUT_SOURCE"})
    assert r.returncode != 0 and "VALVELUT_SOURCE" in r.stderr, r.stderr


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


# The reference valve on the coarse mesh of its family (refinement 1: 4,460 cells, a quarter of the
# table's): the workflow's wiring is what these tests check, and the three of them that run it took
# ~13 of the suite's 14 minutes on the table's mesh.
TINY = {"valve": {"name": "tiny"},
        "sweep": {"strokes": [0.3e-3, 0.6e-3], "pressure_drops": [8e5, 12e5]},
        "mesh": {"refinement": 1.0},
        "solver": {"max_iterations": 400, "min_iterations": 100, "window": 100, "max_spread": 0.5}}


def run_workflow(workdir: Path, valve: Path, lut: Path, **popen):
    cmd = [sys.executable, "-m", "valvelut.cli", "run", "--valve", str(valve), "--lut", str(lut),
           "--directory", str(workdir), "--", "--config", "q_lpm=[20,30]"]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=_env(),
                            cwd=workdir, **popen)


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    if not foam.available():
        pytest.skip("OpenFOAM not installed")
    work = tmp_path_factory.mktemp("tiny")
    valve = write_valve(work / "tiny.toml", **TINY)
    lut = work / "tiny.h5"
    proc = run_workflow(work, valve, lut)
    out, _ = proc.communicate(timeout=900)
    assert proc.returncode == 0, out[-4000:]
    return work, valve, lut


@pytest.mark.cfd
def test_tiny_workflow_runs_and_lumped_change_reruns_no_cfd(tiny_run):
    work, valve, lut = tiny_run
    assert lut.is_file()
    char = (work / "results" / "tiny" / "characteristic.csv").read_text().splitlines()
    assert char[0].startswith("q_lpm,p_bar,x_mm") and len(char) == 3
    # each rule left its log and benchmark
    assert list(work.glob("results/tiny/cfd-*/benchmarks/solve_x00_dp00.tsv"))
    assert list(work.glob("results/tiny/cfd-*/logs/solve_x00_dp00.log"))
    # change the spring only: nothing but the characteristic is rerun
    original = valve.read_text()
    changed = original.replace("stiffness = 9150.0", "stiffness = 8000.0")
    assert changed != original
    try:
        valve.write_text(changed)
        c = job_counts(dry_run(work, valve, f"lut={lut}", "q_lpm=[20,30]"))
    finally:
        valve.write_text(original)
    assert c["characteristic"] == 1
    assert c["solve"] == 0 and c["mesh"] == 0 and c["post"] == 0 and c["lut"] == 0


@pytest.mark.cfd
def test_report_shows_the_lut_plots_and_the_characteristic(tiny_run):
    """snakemake --report on the finished tiny workflow: one HTML file with the plots of the LUT,
    the characteristic CSV and the workflow description."""
    from valvelut.pipeline.plots import FIGURES

    work, valve, lut = tiny_run
    assert sorted(p.name for p in (work / "results" / "tiny" / "plots").glob("*.png")) == sorted(FIGURES)
    report = work / "report.html"
    cmd = SNAKEMAKE + ["--directory", str(work), "--report", str(report),
                       "--config", f"valve={valve}", f"lut={lut}", "q_lpm=[20,30]"]
    r = subprocess.run(cmd, capture_output=True, text=True, env=_env(), cwd=work, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    html = report.read_text()
    for name in (*FIGURES, "characteristic.csv", "LUT plots", "Characteristic", "valvelut workflow for the valve"):
        assert name in html, name


LOCAL_CLUSTER_TINY = {**TINY, "sweep": {**TINY["sweep"], "pressure_drops": [8e5]}}


@pytest.mark.cfd
@pytest.mark.slow  # over a minute: the default run stays within 15 minutes (README)
def test_local_cluster_profile_submits_every_job_through_the_scheduler_scripts(tmp_path):
    """The tiny workflow (2 strokes x 1 dp) with --profile profiles/local-cluster up to the LUT and its
    plots (the characteristic needs >= 2 pressure drops): every job went through
    scripts/local_submit.sh (one job record each, exit code 0) and the LUT is there."""
    if not foam.available():
        pytest.skip("OpenFOAM not installed")
    valve = write_valve(tmp_path / "tiny.toml", **LOCAL_CLUSTER_TINY)
    lut = tmp_path / "tiny.h5"
    cmd = SNAKEMAKE + ["plots", "--directory", str(tmp_path), "--profile", str(ROOT / "profiles" / "local-cluster"),
                       "--config", f"valve={valve}", f"lut={lut}"]
    r = subprocess.run(cmd, capture_output=True, text=True, env=_env(), cwd=tmp_path, timeout=600)
    out = r.stdout + r.stderr
    assert r.returncode == 0, out[-4000:]
    assert lut.is_file() and (tmp_path / "results" / "tiny" / "plots" / "cd.png").is_file()
    jobs = [d for d in (tmp_path / ".snakemake" / "local-cluster").iterdir() if d.is_dir()]
    rules = Counter(json.loads((d / "properties.json").read_text())["rule"] for d in jobs)
    assert rules == {"geometry": 2, "mesh": 2, "solve": 2, "post": 2, "lut": 1, "plots": 1}
    for d in jobs:
        assert (d / "exit").read_text().strip() == "0", (d / "log").read_text()[-2000:]
    assert len(re.findall(r"with external jobid '\d+'", out)) == len(jobs), out[-4000:]


@pytest.mark.cfd
@pytest.mark.slow  # over a minute: the default run stays within 15 minutes (README)
def test_killed_workflow_resumes_without_recomputing_and_gives_the_same_lut(tiny_run, tmp_path):
    """kill -9 the whole workflow (process group) mid-sweep, run again: finished cases are kept and
    the LUT equals the one of the uninterrupted run."""
    import signal
    import time

    import numpy as np

    _, _, ref_lut = tiny_run
    valve = write_valve(tmp_path / "tiny.toml", **TINY)
    lut = tmp_path / "tiny.h5"
    proc = run_workflow(tmp_path, valve, lut, start_new_session=True)
    deadline = time.time() + 600
    while time.time() < deadline:
        done = list(tmp_path.glob("results/tiny/cfd-*/x*/dp*/point.json"))
        if len(done) >= 1:
            break
        assert proc.poll() is None, proc.stdout.read()[-3000:]
        time.sleep(0.5)
    time.sleep(1.0)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    assert not lut.exists(), "the workflow finished before it could be killed"
    finished = {p: p.stat().st_mtime for p in tmp_path.glob("results/tiny/cfd-*/x*/dp*/point.json")}
    assert finished
    proc = run_workflow(tmp_path, valve, lut)
    out, _ = proc.communicate(timeout=900)
    assert proc.returncode == 0, out[-4000:]
    for p, mtime in finished.items():  # finished cases were not recomputed
        assert p.stat().st_mtime == mtime, p
    a, b = lutfile.read(ref_lut), lutfile.read(lut)
    for name in ("cd", "force_axial", "flow_rate", "converged"):
        np.testing.assert_allclose(a.tables[name], b.tables[name], rtol=1e-12, equal_nan=True, err_msg=name)


def test_dry_run_chains_the_cases_by_initial_fields(tmp_path):
    """solver.initial_fields: previous_dp chains the pressure drops of each stroke; neighbours also starts
    the first dp of a stroke from the previous stroke's when x_i / x_(i-1) <= neighbour_stroke_ratio;
    rest starts every case from rest."""
    def inits(kind):
        valve = write_valve(tmp_path / f"{kind}.toml", sweep={"strokes": [0.1e-3, 0.12e-3, 0.3e-3],
                                                             "pressure_drops": [6e5, 9e5]},
                            solver={"initial_fields": kind, "neighbour_stroke_ratio": 1.3})
        cmd = SNAKEMAKE + ["--directory", str(tmp_path), "--cores", "2", "-n", "-p", "--config", f"valve={valve}",
                           f"lut={tmp_path}/{kind}.h5"]
        r = subprocess.run(cmd, capture_output=True, text=True, env=_env(), cwd=tmp_path)
        assert r.returncode == 0, r.stdout + r.stderr
        pairs = re.findall(r"--mesh \$\(dirname \S+/x(\d\d)/mesh/mesh\.json\) --dp-index (\d\d) --init-from \S+/x(\d\d)/dp(\d\d) ",
                           r.stdout)
        return {(int(a), int(b)): (int(c), int(d)) for a, b, c, d in pairs}

    assert inits("rest") == {}
    assert inits("previous_dp") == {(0, 1): (0, 0), (1, 1): (1, 0), (2, 1): (2, 0)}
    assert inits("neighbours") == {(0, 1): (0, 0), (1, 1): (1, 0), (2, 1): (2, 0), (1, 0): (0, 0)}


def test_dry_run_orders_the_cases_level_by_level_largest_stroke_first(tmp_path):
    """Job priorities (what Snakemake starts first when cores free up): geometry and meshes first,
    every case of pressure drop j before any of j + 1, the larger strokes first within a level,
    post-processing before any solve."""
    valve = write_valve(tmp_path / "v.toml", sweep={"strokes": [0.1e-3, 0.3e-3, 0.5e-3],
                                                    "pressure_drops": [6e5, 9e5]})
    cmd = SNAKEMAKE + ["--directory", str(tmp_path), "--cores", "2", "-n", "--config", f"valve={valve}",
                       f"lut={tmp_path}/v.h5"]
    r = subprocess.run(cmd, capture_output=True, text=True, env=_env(), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    jobs = {}
    for block in re.split(r"\n(?=\[)", r.stdout + r.stderr):
        m = re.search(r"rule (solve|post):.*?wildcards: ix=(\d\d), jp=(\d\d)(?:.*?priority: (\d+))?", block, re.S)
        if m:
            jobs[(m.group(1), int(m.group(2)), int(m.group(3)))] = int(m.group(4) or 0)
        m = re.search(r"rule (geometry|mesh):.*?wildcards: ix=(\d\d)(?:\n.*?priority: (\d+))?", block, re.S)
        if m:
            jobs[(m.group(1), int(m.group(2)), -1)] = int(m.group(3) or 0)
    solve_order = sorted((k for k in jobs if k[0] == "solve"), key=lambda k: -jobs[k])
    assert [(i, j) for _, i, j in solve_order] == [(2, 0), (1, 0), (0, 0), (2, 1), (1, 1), (0, 1)], jobs
    assert min(v for k, v in jobs.items() if k[0] == "post") > max(v for k, v in jobs.items() if k[0] == "solve")
    # every mesh before any solve: else the strokes meshed first run their whole chains while the
    # others' solves wait for a mesh job (measured: the largest strokes came last)
    assert {k[:2] for k in jobs if k[0] == "mesh"} == {("mesh", i) for i in range(3)}
    assert min(v for k, v in jobs.items() if k[0] in ("geometry", "mesh")) > \
        max(v for k, v in jobs.items() if k[0] in ("solve", "post"))
