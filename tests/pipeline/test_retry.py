"""valvelut.pipeline.retry: a failed CFD case is retried once with safer settings, then stays failed.

The real run uses the small flat-disc wedge of tests/pipeline/test_solve.py (about 1,000 cells): the first
attempt is made to diverge (no ramp, U relaxation 1.5, p relaxation 2), the retry's safer settings
(U 0.5, p 1, a 200-iteration ramp) settle it.
"""
from __future__ import annotations

import json
import subprocess
import sys
import time

import pytest

import valvelut.config
from valvelut.pipeline import foam, retry

from test_solve import disc_cfg, make_disc_mesh
from valvelut import lutfile

BAD = {"solver.ramp_iterations": 0, "solver.relax_U": 1.5, "solver.relax_p": 2.0, "solver.max_iterations": 400}


def test_safer_overrides_are_valid_and_safer():
    cfg = valvelut.config.apply_overrides(disc_cfg(), BAD)
    over = retry.safer_overrides(cfg)
    assert over["solver.relax_U"] == 0.5 and over["solver.relax_p"] == 1.0
    assert over["solver.ramp_iterations"] == 200 and over["solver.max_iterations"] == 600
    safe = valvelut.config.apply_overrides(cfg, over)  # valid for the schema
    assert safe["solver"]["relax_turbulence"] <= 0.5
    ref = valvelut.config.load()
    over = retry.safer_overrides(ref)
    assert over["solver.ramp_iterations"] == 4 * ref["solver"]["ramp_iterations"]
    assert over["solver.max_iterations"] == round(1.5 * ref["solver"]["max_iterations"])


def test_case_not_set_up_is_user_error(tmp_path):
    from valvelut.errors import ValveLutError

    with pytest.raises(ValveLutError, match="case.json"):
        retry.run_with_retry(disc_cfg(), tmp_path)


@pytest.mark.cfd
@pytest.mark.skipif(not foam.available(), reason="OpenFOAM not installed")
def test_diverging_case_is_retried_and_settles(tmp_path):
    from valvelut.pipeline import post, solve

    cfg = disc_cfg()
    mesh = tmp_path / "mesh"
    make_disc_mesh(cfg, 0.4e-3, mesh)
    case = tmp_path / "case"
    solve.setup(cfg, mesh, 12e5, case)
    t0 = time.time()
    info = retry.run_with_retry(cfg, case, first=BAD)
    wall = time.time() - t0
    a = info["attempts"]
    assert len(a) == 2 and info["retried"]
    assert a[0]["status"] == "failed" and a[0]["reason"]
    assert a[0]["settings"]["solver.relax_U"] == 1.5
    assert a[1]["settings"]["solver.relax_U"] == 0.5 and a[1]["settings"]["solver.ramp_iterations"] == 200
    assert info["status"] in ("converged", "averaged"), a
    saved = json.loads((case / "solve.json").read_text())
    assert saved["attempts"] == json.loads(json.dumps(a, default=float)) and saved["status"] == info["status"]
    pt = post.point(cfg, case)  # the retried case is an ordinary converged point
    assert pt["converged"] and pt["flow_rate"] > 0
    print(f"retry: attempt 1 {a[0]['status']} after {a[0]['iterations']} it ({a[0]['reason']}); "
          f"attempt 2 {a[1]['status']} after {a[1]['iterations']} it; {wall:.1f} s")


@pytest.mark.cfd
@pytest.mark.skipif(not foam.available(), reason="OpenFOAM not installed")
def test_cli_solve_failing_twice_stays_failed_and_lut_masks_it(tmp_path):
    """`valvelut cfd solve` with settings that fail even after the retry (an iteration budget too
    small to settle): status failed, two attempts in solve.json; `cfd lut` warns on stderr."""
    cfg = disc_cfg()
    mesh = tmp_path / "mesh"
    make_disc_mesh(cfg, 0.4e-3, mesh)
    sets = {"geometry.cone_half_angle_deg": 85.0, "geometry.seat_diameter": 16e-3,
            "geometry.poppet_diameter": 22e-3, "geometry.chamber_diameter": 32e-3, "geometry.inlet_length": 16e-3,
            "geometry.chamber_length": 20e-3, "solver.non_orthogonal_correctors": 0, "solver.ramp_iterations": 0,
            "solver.relax_U": 1.5, "solver.relax_p": 2.0, "solver.max_iterations": 20, "solver.min_iterations": 10,
            "solver.window": 10, "sweep.strokes": "0.4e-3", "sweep.pressure_drops": "12e5",
            "uncertainty.mesh_study": "", "uncertainty.path_study": "", "uncertainty.fine_mesh_study": "",
            "uncertainty.model_study": ""}  # the reference valve's studies are of another geometry
    args = [a for k, v in sets.items() for a in ("--set", f"{k}={v}")]
    case = tmp_path / "x0" / "dp0"
    r = subprocess.run([sys.executable, "-m", "valvelut.cli", "cfd", "solve", *args, "--mesh", str(mesh),
                        "--dp-index", "0", "--out", str(case)], capture_output=True, text=True, env=foam.foam_env()
                       | {"PATH": f"{sys.executable.rsplit('/', 1)[0]}:{foam.foam_env()['PATH']}"})
    assert r.returncode == 0, r.stderr
    info = json.loads((case / "solve.json").read_text())
    assert info["status"] == "failed" and len(info["attempts"]) == 2
    assert "attempts=2" in r.stdout and "failed after 2 attempt(s)" in r.stderr
    pt = subprocess.run([sys.executable, "-m", "valvelut.cli", "cfd", "post", *args, "--case", str(case),
                         "--out", str(case / "point.json")], capture_output=True, text=True)
    assert pt.returncode == 0, pt.stderr
    out = tmp_path / "t.h5"
    lr = subprocess.run([sys.executable, "-m", "valvelut.cli", "cfd", "lut", *args, "--out", str(out),
                         str(case / "point.json")], capture_output=True, text=True)
    assert lr.returncode == 0, lr.stderr
    assert "1 failed" in lr.stdout and "warning" in lr.stderr and "x=0.400mm dp=12.00bar" in lr.stderr

    from valvelut.errors import ValveLutError

    with pytest.raises(ValveLutError, match="failed/missing"):
        lutfile.read(out)
