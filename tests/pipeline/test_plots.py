"""valvelut.pipeline.plots and ``valvelut inspect LUT --plot DIR`` on a synthetic LUT (physically shaped values
for the reference valve) and, when the workflow has produced it, on luts/reference_prv.h5."""
from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from valvelut.pipeline import lut as L
from valvelut.pipeline import plots
from valvelut.lumped.forces import AnalyticForceModel
from valvelut import config
from valvelut.errors import ValveLutError
from valvelut import lutfile
from conftest import ROOT as REPO

REFERENCE_LUT = REPO / "luts" / "reference_prv.h5"
EXTRA = {"openfoam_version": "OpenFOAM v1912 (test)", "command": "pytest tests/pipeline/test_plots.py"}
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
MAX_PNG = 300_000


def synth_points(cfg: dict, failed=(), missing=()) -> list[dict]:
    """Point dicts shaped like the reference valve's CFD (Cd rising with stroke, F below dp A_seat)."""
    g, rho = cfg["geometry"], cfg["fluid"]["density"]
    d = g["seat_diameter"]
    a_seat = math.pi * d * d / 4
    pts = []
    for i, x in enumerate(cfg["sweep"]["strokes"]):
        for j, dp in enumerate(cfg["sweep"]["pressure_drops"]):
            if (i, j) in missing:
                continue
            ok = (i, j) not in failed
            cd = 0.5 + 150.0 * x + 2e-9 * dp
            q = cd * math.pi * d * x * math.sqrt(2 * dp / rho)
            theta = 50.0 + 1.5e4 * x
            ffl = 2 * cd * dp * math.cos(math.radians(theta)) * math.pi * d * x * 1.1
            fa = dp * a_seat - ffl
            nan = float("nan")
            pts.append({
                "stroke": x, "pressure_drop": dp, "pressure_drop_actual": dp, "flow_rate": q if ok else nan,
                "flow_imbalance": 1e-5, "cd": cd if ok else nan, "force_axial": fa if ok else nan,
                "force_pressure": 0.98 * fa if ok else nan, "force_viscous": 0.02 * fa if ok else nan,
                "flow_force": ffl if ok else nan, "jet_angle": theta if ok else nan, "p_min": -3e5,
                "status": "converged" if ok and i < 4 else ("averaged" if ok else "failed"), "converged": ok,
                "iterations": 300 + 40 * i + 10 * j, "wall_time": 20.0, "cells": 4460,
                "residual_p": 1e-5, "residual_U": 2e-4, "spread_flow": 1e-3 * (1 + i), "spread_force": 2e-3 * (1 + j),
                "spread_cd": 1e-3 * (1 + i), "uncertainty_cd": 0.002 * (1 + i), "uncertainty_force": 0.003 * (1 + j),
                "turbulence": "laminar", "re_gap": 2 * q / (math.pi * d * cfg["fluid"]["viscosity"]),
            })
    return pts


@pytest.fixture(scope="module")
def cfg():  # a 6 x 4 sweep, whatever the reference valve's is
    return config.apply_overrides(config.load(), {"sweep.strokes": [0.1e-3, 0.25e-3, 0.4e-3, 0.55e-3, 0.7e-3, 0.85e-3],
                                                  "sweep.pressure_drops": [6e5, 9e5, 12e5, 15e5]})


@pytest.fixture(scope="module")
def holey(tmp_path_factory, cfg):
    path = tmp_path_factory.mktemp("lut") / "holey.h5"
    L.write(path, synth_points(cfg, failed=[(2, 1)], missing=[(5, 3)]), cfg, EXTRA)
    return path


def check_png(path: Path, min_size=(600, 400)) -> None:
    import matplotlib.image

    assert path.is_file() and path.read_bytes()[:8] == PNG_MAGIC, path
    assert path.stat().st_size < MAX_PNG, (path, path.stat().st_size)
    img = matplotlib.image.imread(path)
    assert img.shape[1] >= min_size[0] and img.shape[0] >= min_size[1]
    assert img[..., :3].std() > 0.05  # not blank


def test_plot_lut_filled(holey, tmp_path):
    """Filled points are plotted like converged ones (the full set with holes: test_cli_inspect_plot)."""
    lut = lutfile.read(holey, fill="linear")
    check_png(plots.plot_uncertainty(lut, tmp_path / "uncertainty.png"))


def test_plot_dir_is_a_file(holey, tmp_path):
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(ValveLutError, match="not a folder"):
        plots.plot_lut(lutfile.read(holey, allow_holes=True), f)


def test_seed_curves_branches_join_and_momentum_form(cfg):
    """Without CFD flow data the momentum form of the model equals eq. (4) (branches join); with a flow
    k times the model's eq. (1) flow it is k^2 times larger (rho Q^2 cos(theta) / (Cd A))."""
    x = np.array([0.1e-3, 0.4e-3, 0.85e-3])
    dp = 12e5
    q1 = AnalyticForceModel(cfg).flow(x, dp)
    c = plots.seed_curves(cfg, x, dp, q_cfd=q1, formula=AnalyticForceModel)
    np.testing.assert_allclose(c["flow_force_momentum"], c["flow_force_eq4"], rtol=1e-6)
    c2 = plots.seed_curves(cfg, x, dp, q_cfd=1.2 * q1, formula=AnalyticForceModel)
    np.testing.assert_allclose(c2["flow_force_momentum"], 1.44 * c["flow_force_eq4"], rtol=1e-6)
    a_seat = math.pi * cfg["geometry"]["seat_diameter"] ** 2 / 4
    np.testing.assert_allclose(c["force"], dp * a_seat - c["flow_force_eq4"], rtol=1e-12)
    # eq. (4) is linear in x and dp, zero at the closed seat
    assert plots.seed_curves(cfg, np.array([0.0]), dp, formula=AnalyticForceModel)["flow_force_eq4"][0] == 0.0
    nan = plots.seed_curves(cfg, x, dp, q_cfd=np.array([np.nan, q1[1], q1[2]]), formula=AnalyticForceModel)["flow_force_momentum"]
    assert np.isnan(nan[0]) and np.isfinite(nan[1:]).all()


def test_matplotlib_imported_lazily():
    code = ("import sys, valvelut.pipeline.plots, valvelut.pipeline.lut_cli; "
            "sys.exit(1 if 'matplotlib' in sys.modules or 'pyvista' in sys.modules else 0)")
    r = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr


def test_cli_inspect_plot(holey, tmp_path, capsys):
    from valvelut import cli
    out = tmp_path / "figs"
    assert cli.main(["inspect", str(holey), "--plot", str(out)]) == 0
    cap = capsys.readouterr()
    assert "22/24 converged" in cap.out and "wrote 4 plots" in cap.err
    assert sorted(p.name for p in out.iterdir()) == sorted(plots.FIGURES)
    for name in plots.FIGURES:
        check_png(out / name)
    (tmp_path / "f").write_text("")
    assert cli.main(["inspect", str(holey), "--plot", str(tmp_path / "f")]) == 2
    assert capsys.readouterr().err.count("\n") == 1


def test_plot_reference_lut(tmp_path):
    """The two busiest figures on the real table (all four: test_cli_inspect_plot, docs/figures)."""
    lut = lutfile.read(REFERENCE_LUT, allow_holes=True)
    check_png(plots.plot_force(lut, tmp_path / "force.png", AnalyticForceModel))
    check_png(plots.plot_uncertainty(lut, tmp_path / "uncertainty.png"))


def test_small_and_all_failed_tables(tmp_path):
    """One pressure drop, two strokes, one of them failed; and a table with no usable point at all."""
    cfg = config.apply_overrides(config.load(), {"sweep.strokes": [0.2e-3, 0.6e-3], "sweep.pressure_drops": [9e5]})
    L.write(tmp_path / "s.h5", synth_points(cfg, failed=[(0, 0)]), cfg, EXTRA)
    lut = lutfile.read(tmp_path / "s.h5", allow_holes=True)
    check_png(plots.plot_force(lut, tmp_path / "f.png", AnalyticForceModel))
    check_png(plots.plot_uncertainty(lut, tmp_path / "u.png"), min_size=(600, 300))
    L.write(tmp_path / "n.h5", synth_points(cfg, failed=[(0, 0), (1, 0)]), cfg, EXTRA)
    lut = lutfile.read(tmp_path / "n.h5", allow_holes=True)
    for p in (plots.plot_cd(lut, tmp_path / "c.png"), plots.plot_jet_angle(lut, tmp_path / "j.png", AnalyticForceModel)):
        assert p.read_bytes()[:8] == PNG_MAGIC
