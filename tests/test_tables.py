"""The table-provider interface (valvelut.tables) and its pipeline implementation
(valvelut.pipeline.tables.WorkflowTables: the workflow run on demand for a valve without a table)."""
import shutil

import pytest

from valvelut import config, lutfile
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
