"""kill -9 of the whole workflow at other moments than tests/pipeline/test_workflow.py's (which kills it after
the first finished point): while simpleFoam is running its first case (nothing finished yet), and
while a later case is running (some finished).  The rerun finishes the job, keeps the finished cases
(their solve.json are not rewritten), and gives a LUT equal to the uninterrupted run's.

Needs ``valvelut run`` to pass the valve to ``snakemake --unlock`` (valvelut/cli.py cmd_run): without
``--config valve=...`` the unlock fails in a folder without cases/reference_prv.toml, the stale lock
stays and the rerun stops with LockException.

Marked slow (three tiny workflows, a few minutes on two cores): ``pytest -m slow tests/pipeline/test_interrupt.py``.
"""
from __future__ import annotations

import os
import signal
import time
from pathlib import Path

import numpy as np
import pytest

from valvelut.pipeline import foam
from test_workflow import TINY, run_workflow, write_valve
from valvelut import lutfile

pytestmark = [pytest.mark.cfd, pytest.mark.slow,
              pytest.mark.skipif(not foam.available(), reason="OpenFOAM not installed")]


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    work = tmp_path_factory.mktemp("ref")
    valve = write_valve(work / "tiny.toml", **TINY)
    lut = work / "tiny.h5"
    proc = run_workflow(work, valve, lut)
    out, _ = proc.communicate(timeout=900)
    assert proc.returncode == 0, out[-4000:]
    return lut


def _running_solves(work: Path) -> list[Path]:
    """Case folders whose simpleFoam has started (log present) but that have no point.json yet."""
    return [p.parent for p in work.glob("results/tiny/cfd-*/x*/dp*/log.simpleFoam")
            if not (p.parent / "point.json").exists() and p.stat().st_size > 2000]


@pytest.mark.parametrize("finished_before_kill", [0, 2])
def test_kill_while_a_case_is_solving(reference, tmp_path, finished_before_kill):

    valve = write_valve(tmp_path / "tiny.toml", **TINY)
    lut = tmp_path / "tiny.h5"
    proc = run_workflow(tmp_path, valve, lut, start_new_session=True)
    deadline = time.time() + 600
    while time.time() < deadline:
        done = list(tmp_path.glob("results/tiny/cfd-*/x*/dp*/point.json"))
        if len(done) >= finished_before_kill and _running_solves(tmp_path):
            break
        assert proc.poll() is None, proc.stdout.read()[-3000:]
        time.sleep(0.2)
    else:
        pytest.fail("no running case to kill")
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    assert not lut.exists()
    # a finished case = its CFD solve is done and post-processed (point.json); the kill may land
    # while snakemake has not yet recorded a post job as complete: then post (seconds) reruns, the
    # solve must not
    finished = {p.parent / "solve.json": (p.parent / "solve.json").stat().st_mtime_ns
                for p in tmp_path.glob("results/tiny/cfd-*/x*/dp*/point.json")}
    assert len(finished) >= finished_before_kill
    proc = run_workflow(tmp_path, valve, lut)
    out, _ = proc.communicate(timeout=900)
    assert proc.returncode == 0, out[-4000:]
    for p, mtime in finished.items():
        assert p.stat().st_mtime_ns == mtime, f"{p} was recomputed"
    a, b = lutfile.read(reference), lutfile.read(lut)
    np.testing.assert_array_equal(a.tables["converged"], b.tables["converged"])
    for name in ("cd", "force_axial", "flow_rate"):
        # the reference is a separate run: the mean rule stops at an iteration that depends on when the
        # monitor polls (machine load), so two runs agree within the mean's tolerance, not to the bit
        # (3e-5 in Cd seen with load 10 on two cores); an idle machine gives identical numbers
        np.testing.assert_allclose(a.tables[name], b.tables[name], rtol=3e-3, equal_nan=True, err_msg=name)
    assert not list(tmp_path.glob("results/**/.*.tmp*")), "temporary files left behind"
