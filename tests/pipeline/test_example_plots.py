"""`valvelut inspect LUT --plot DIR` (the workflow's plots rule) on every committed table, any family.

It used to fail on every example valve but the cone (``forces.jet_angle_model = von_mises is a fit for
cones``), so `valvelut run --valve cases/X.toml` stopped at its last rule.
"""
from __future__ import annotations

import pytest

from valvelut import paths
from valvelut.cli import main

TABLES = sorted(p.stem for p in paths.reference_lut().parent.glob("*.h5"))


def test_every_example_has_a_committed_table():
    assert {"reference_prv", "ball_check", "contour_poppet", "disc_nozzle_flapper", "multislope_regulator"} <= set(TABLES)


@pytest.mark.parametrize("name", TABLES)
def test_inspect_plots_every_committed_table(tmp_path, capsys, name):
    lut = paths.reference_lut().parent / f"{name}.h5"
    assert main(["inspect", str(lut), "--plot", str(tmp_path)]) == 0
    err = capsys.readouterr().err
    assert "error" not in err
    for png in ("cd.png", "force.png", "jet_angle.png", "uncertainty.png"):
        assert (tmp_path / png).stat().st_size > 10_000
