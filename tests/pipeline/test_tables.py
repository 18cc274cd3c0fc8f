"""The table-provider interface (valvelut.tables) and its pipeline implementation
(valvelut.pipeline.tables.WorkflowTables: the workflow run on demand for a valve without a table)."""
import shutil

import pytest

from valvelut import config
from valvelut.errors import DataFileError
from valvelut.pipeline import foam, lut as plut
from valvelut.pipeline import tables as ptables
from valvelut.tables import FileTables, TableProvider
from test_lut import make_cfg, make_points
from test_workflow import TINY, write_valve


def test_file_tables_read_the_table_and_refuse_another_geometry():
    cfg = config.load()
    p = FileTables(config.REFERENCE_LUT)
    assert isinstance(p, TableProvider)
    lut = p.table_for(cfg)
    assert lut.valve["geometry"] == cfg["geometry"]
    other = config.apply_overrides(cfg, {"geometry.seat_diameter": 20e-3})
    with pytest.raises(DataFileError, match="geometry.seat_diameter"):
        p.table_for(other)


def test_workflow_tables_reuse_a_table_of_the_same_cfd_hash_without_running_anything(tmp_path, monkeypatch):
    cfg = make_cfg()
    prov = ptables.WorkflowTables(tmp_path)
    assert isinstance(prov, TableProvider)
    out = prov.path_for(cfg)
    out.parent.mkdir(parents=True)
    plut.write(out, make_points(cfg), cfg, {"openfoam_version": "test"})

    def no_run(*a, **k):
        raise AssertionError("the workflow ran although the table exists")

    monkeypatch.setattr(ptables, "run_workflow", no_run)
    assert prov.table_for(cfg).path == out
    spring = config.apply_overrides(cfg, {"spring.stiffness": 2 * cfg["spring"]["stiffness"]})
    assert prov.path_for(spring) == out and prov.table_for(spring).path == out  # spring is not CFD
    geo = config.apply_overrides(cfg, {"geometry.cone_half_angle_deg": 40.0})
    assert prov.path_for(geo) != out
    with pytest.raises(AssertionError, match="the workflow ran"):
        prov.table_for(geo)


@pytest.mark.slow
@pytest.mark.cfd
@pytest.mark.skipif(not foam.available(), reason="OpenFOAM not installed")
def test_workflow_tables_compute_a_missing_table_with_the_workflow(tmp_path):
    """A valve without a table: the provider writes its valve file, runs the real workflow (OpenFOAM on
    the tiny 2 x 2 sweep) and returns the table it made; asked again, it reads the same file."""
    cfg = config.load(write_valve(tmp_path / "tiny.toml", **TINY))
    prov = ptables.WorkflowTables(tmp_path / "work", cores=2)
    lut = prov.table_for(cfg)
    assert lut.path == prov.path_for(cfg) and lut.converged.all()
    assert lut.axes["stroke"].tolist() == TINY["sweep"]["strokes"]
    mtime = lut.path.stat().st_mtime_ns
    shutil.rmtree(tmp_path / "work" / "results" / "tiny")  # the cases are not needed to reuse the table
    assert prov.table_for(cfg).path.stat().st_mtime_ns == mtime


def test_workflow_tables_take_the_table_valvelut_run_wrote_when_its_cfd_hash_matches(tmp_path, monkeypatch):
    """luts/<name>.h5, what `valvelut run` writes, is the valve's table while its cfd hash is the
    valve's: the committed reference LUT serves the reference valve without a run."""
    cfg = config.load()
    (tmp_path / "luts").mkdir()
    shutil.copy(config.REFERENCE_LUT, tmp_path / "luts" / "reference_prv.h5")
    monkeypatch.setattr(ptables, "run_workflow", lambda *a, **k: (_ for _ in ()).throw(AssertionError("ran")))
    prov = ptables.WorkflowTables(tmp_path)
    assert prov.existing(cfg) == tmp_path / "luts" / "reference_prv.h5"
    assert prov.table_for(cfg).path == tmp_path / "luts" / "reference_prv.h5"
    finer = config.apply_overrides(cfg, {"mesh.refinement": 2 * cfg["mesh"]["refinement"]})  # another CFD
    assert prov.existing(finer) is None


def test_the_command_line_injects_the_provider_for_lut_auto(capsys):
    """`--lut auto` on the reference valve: the workflow's table is the committed one (same cfd hash),
    so the characteristic is the one of the default `--lut`, and nothing runs."""
    from valvelut.cli import main

    assert main(["simulate", "--q-lpm", "10,30"]) == 0
    default = capsys.readouterr().out
    assert main(["simulate", "--q-lpm", "10,30", "--lut", "auto"]) == 0
    assert capsys.readouterr().out == default
    assert main(["simulate", "--q-lpm", "10", "--set", "geometry.seat_diameter=0.02"]) == 2
    assert "--lut auto to compute it" in capsys.readouterr().err
