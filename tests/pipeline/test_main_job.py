"""The main job (scripts/reference.sh, `valvelut run`) leaves the committed LUT alone and stamps its own
with a clean commit (issue 22, "Done when"); `valvelut inspect NEW --compare OLD` says how two tables differ.

- the workflow's default LUT is ``results/<name>/<name>.h5`` (untracked, git-ignored), never the tracked
  ``luts/<name>.h5`` that Snakemake would delete before the rule runs (which made every run dirty);
- :func:`valvelut.pipeline.lut.git_commit` says dirty = false in a clean repository, with untracked files
  (results/) present, and true once a tracked file changes;
- ``WorkflowTables`` (``--lut auto``) finds the table ``valvelut run`` wrote in results/;
- the comparison finds a 1 % change at the point it was made, axes that differ, another cfd hash.
"""
from __future__ import annotations

import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import h5py
import pytest

from valvelut import config, lutcompare, lutfile, paths
from valvelut.cli import main
from valvelut.pipeline import lut as plut
from valvelut.pipeline import plan as vplan
from valvelut.pipeline import tables as ptables

ROOT = paths.checkout_root()


def test_default_lut_is_under_results_not_the_committed_one():
    p = vplan.plan(config.load())
    assert p.default_lut() == "results/reference_prv/reference_prv.h5"
    assert not p.default_lut().startswith("luts/")


@pytest.mark.skipif(ROOT is None, reason="needs the source checkout (git)")
def test_default_lut_is_ignored_by_git_and_the_committed_one_tracked():
    ignored = subprocess.run(["git", "-C", str(ROOT), "check-ignore", "-q", "results/reference_prv/reference_prv.h5"])
    assert ignored.returncode == 0
    tracked = subprocess.run(["git", "-C", str(ROOT), "ls-files", "--error-unmatch", "luts/reference_prv.h5"],
                             capture_output=True)
    assert tracked.returncode == 0


@pytest.mark.skipif(ROOT is None, reason="needs the source checkout (the Snakefile)")
def test_dry_run_of_the_main_job_writes_no_tracked_lut(tmp_path):
    """`valvelut run -n` for the reference valve: the lut rule's output is results/reference_prv/reference_prv.h5."""
    r = subprocess.run([sys.executable, "-m", "valvelut.cli", "run", "--directory", str(tmp_path), "-n"],
                       capture_output=True, text=True, cwd=tmp_path, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    text = r.stdout + r.stderr
    assert "output: results/reference_prv/reference_prv.h5" in text
    assert "luts/reference_prv.h5" not in text


def _git(repo: Path, *args: str) -> None:
    subprocess.run(["git", "-C", str(repo), *args], check=True, capture_output=True)


def test_git_commit_is_clean_in_a_clean_repository(tmp_path):
    repo = tmp_path / "repo"
    repo.mkdir()
    _git(repo, "init", "-q")
    _git(repo, "config", "user.email", "t@example.org")
    _git(repo, "config", "user.name", "t")
    (repo / "a.txt").write_text("a\n")
    (repo / ".gitignore").write_text("results/\n")
    _git(repo, "add", "-A")
    _git(repo, "commit", "-qm", "one")
    head = subprocess.run(["git", "-C", str(repo), "rev-parse", "HEAD"], capture_output=True, text=True).stdout.strip()
    (repo / "results").mkdir()
    (repo / "results" / "new.h5").write_text("x")  # what a run writes: ignored
    (repo / "untracked.txt").write_text("x")  # untracked files do not make the tree dirty
    assert plut.git_commit(repo) == (head, "false")
    (repo / "a.txt").write_text("b\n")  # a tracked file changed (what overwriting luts/<name>.h5 did)
    assert plut.git_commit(repo) == (head, "true")
    assert plut.git_commit(tmp_path / "not-a-repo") == ("unknown", "unknown")


def test_workflow_tables_find_the_table_valvelut_run_wrote(tmp_path, monkeypatch):
    cfg = config.load()
    out = tmp_path / "results" / "reference_prv" / "reference_prv.h5"
    out.parent.mkdir(parents=True)
    shutil.copy(config.REFERENCE_LUT, out)
    monkeypatch.setattr(ptables, "run_workflow", lambda *a, **k: (_ for _ in ()).throw(AssertionError("ran")))
    prov = ptables.WorkflowTables(tmp_path)
    assert prov.existing(cfg) == out and prov.table_for(cfg).path == out
    assert prov.existing(config.apply_overrides(cfg, {"mesh.refinement": 3.0})) is None  # another CFD set-up


# ------------------------------------------------------------------ valvelut inspect NEW --compare OLD

def _copy_scaled(src: Path, dst: Path, i: int, j: int, factor: float, table: str = "cd") -> Path:
    shutil.copy(src, dst)
    with h5py.File(dst, "r+") as f:
        f[table][i, j] = f[table][i, j] * factor
    return dst


def test_compare_finds_a_one_percent_change_where_it_is(tmp_path):
    new = _copy_scaled(config.REFERENCE_LUT, tmp_path / "new.h5", 3, 2, 1.01)
    d = lutcompare.compare(lutfile.read(new, allow_holes=True), lutfile.read(config.REFERENCE_LUT, allow_holes=True))
    assert d["axes_equal"] and d["common_grid"] == [8, 6] and d["cfd_hash_equal"]
    cd = d["tables"]["cd"]
    assert cd["max_rel_diff"] == pytest.approx(0.01, rel=1e-9) and cd["points"] == 48
    ref = lutfile.read(config.REFERENCE_LUT, allow_holes=True)
    assert cd["at_stroke_m"] == ref.axes["stroke"][3] and cd["at_pressure_drop_pa"] == ref.axes["pressure_drop"][2]
    assert d["tables"]["force_axial"]["max_rel_diff"] == 0.0
    assert d["git_commit"][0] == d["git_commit"][1] == ref.attrs["git_commit"]


def test_compare_on_other_axes_and_hash(tmp_path):
    """A table on a sub-grid of other strokes (the first two dropped) and another cfd hash."""
    from valvelut.lumped.forces import AnalyticForceModel
    from valvelut.pipeline import lut as lutmod

    sw = {"sweep.strokes": [0.2e-3, 1.0e-3], "sweep.pressure_drops": [397000.0, 969000.0]}
    cfg = config.load(overrides=sw)
    m = AnalyticForceModel(cfg)
    pts = []
    for x in cfg["sweep"]["strokes"]:
        for dp in cfg["sweep"]["pressure_drops"]:
            q, f = float(m.flow(x, dp)), float(m.force(x, dp))
            pts.append({"stroke": x, "pressure_drop": dp, "pressure_drop_actual": dp, "flow_rate": q, "cd": m.cd,
                        "force_axial": f, "force_pressure": f, "force_viscous": 0.0, "flow_force": dp * m.seat_area - f,
                        "jet_angle": 69.0, "p_min": 0.0, "re_gap": 2 * q / (math.pi * m.seat_diameter * 25e-6),
                        "flow_imbalance": 0.0, "status": "converged", "converged": True, "turbulence": "laminar",
                        "iterations": 100, "wall_time": 1.0, "cells": 1000, "residual_p": 1e-5, "residual_U": 1e-5,
                        "spread_flow": 1e-4, "spread_force": 1e-4, "spread_cd": 1e-4, "uncertainty_cd": 0.01,
                        "uncertainty_force": 0.01})
    path = tmp_path / "other.h5"
    lutmod.write(path, pts, cfg)
    d = lutcompare.compare(lutfile.read(path), lutfile.read(config.REFERENCE_LUT, allow_holes=True))
    assert not d["axes_equal"] and d["common_grid"] == [1, 2]  # 1 mm; 3.97 and 9.69 bar
    assert not d["cfd_hash_equal"] and d["tables"]["cd"]["points"] == 2
    assert d["tables"]["cd"]["at_stroke_m"] == 1.0e-3
    text = lutcompare.text(d)
    assert "axes: differ (common grid 1 strokes x 2 pressure drops)" in text and "cfd hash: differ" in text


def test_inspect_compare_command(tmp_path, capsys):
    new = _copy_scaled(config.REFERENCE_LUT, tmp_path / "new.h5", 7, 5, 0.98, "force_axial")
    assert main(["inspect", str(new), "--compare", str(config.REFERENCE_LUT)]) == 0
    out = capsys.readouterr().out
    assert f"new LUT: {new}" in out and "axes: equal (common grid 8 strokes x 6 pressure drops)" in out
    assert "force_axial: max relative difference 2 % over 48 points (at stroke 1 mm, dp 57.8 bar)" in out
    assert "cd: max relative difference 0 % over 48 points" in out and "cfd hash: equal" in out
    assert main(["inspect", str(new), "--compare", str(config.REFERENCE_LUT), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["tables"]["force_axial"]["max_rel_diff"] == pytest.approx(0.02, rel=1e-9)
    assert main(["inspect", str(new), "--compare", str(tmp_path / "missing.h5")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "missing.h5" in err and err.startswith("valvelut: error: ")


@pytest.mark.skipif(ROOT is None, reason="needs the source checkout")
def test_reference_script_compares_the_new_lut():
    text = (ROOT / "scripts" / "reference.sh").read_text()
    assert "results/reference_prv/reference_prv.h5" in text and "--compare luts/reference_prv.h5" in text
