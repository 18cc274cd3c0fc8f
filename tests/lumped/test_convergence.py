"""Unconverged is never ``open`` (issue 22, item 3): the pseudo-dynamic scheme, the direct solver and
transients report ``not_converged`` / ``failed`` / ``truncated`` with a reason; the commands exit 3
(nothing written) unless ``--keep-partial``; ``transient`` reports the state at t_end; its time
options that contradict each other are refused."""
import csv
import io
import math

import pytest

from valvelut import config
from valvelut.cli import main
from valvelut.errors import CaseFailedError
from valvelut.lumped import inputs, steady, transient
from valvelut.lumped.network import hybrid
from valvelut.lumped.forces import AnalyticForceModel

LPM = steady.LPM


def run_main(capsys, *args):
    """In-process CLI run: (exit code, stdout, stderr)."""
    rc = main(list(args))
    out = capsys.readouterr()
    return rc, out.out, out.err


ZERO_DAMPING = ("simulate", "--method", "pseudo-dynamic", "--set", "damping.viscous=0", "--q-lpm", "1,2")


# ------------------------------------------------------------------ pseudo-dynamic scheme

def test_pseudo_dynamic_zero_damping_is_not_converged_exit_3(capsys, tmp_path):
    """Zero viscous damping: the poppet and the inlet capacity stay in a limit cycle (x 12-48 um, p -1.4 to
    17.5 bar at 1 l/min); main printed 17.41 and 14.57 bar as `open` with exit 0."""
    out = tmp_path / "c.csv"
    rc, text, err = run_main(capsys, *ZERO_DAMPING, "--out", str(out))
    assert rc == 3
    assert not out.exists() and text == ""
    lines = err.strip().splitlines()
    assert lines[0].startswith("valvelut: error: q=1 l/min (pseudo-dynamic): not_converged: still oscillating")
    assert lines[1].startswith("valvelut: error: q=2 l/min (pseudo-dynamic): not_converged: still oscillating")
    assert "x amplitude 17.8 um" in lines[0] and "--method direct" in lines[0] and "damping.viscous" in lines[0]
    assert lines[-1] == ("valvelut: error: 2 point(s) not converged or failed; nothing written (--keep-partial "
                         "writes them with their status and reason)")


def test_pseudo_dynamic_zero_damping_keep_partial_writes_the_status(capsys, tmp_path):
    out = tmp_path / "c.csv"
    rc, _, err = run_main(capsys, *ZERO_DAMPING, "--out", str(out), "--keep-partial")
    assert rc == 0
    rows = list(csv.DictReader(io.StringIO(out.read_text())))
    assert [r["status"] for r in rows] == ["not_converged", "not_converged"]
    assert all(r["reason"].startswith("still oscillating at t_end = 0.1 s") for r in rows)
    # the existing columns keep their order; reason and flags are added at the end
    assert list(rows[0]) == ["q_lpm", "p_bar", "x_mm", "x_true_mm", "dp_bar", "p_out_bar", "direction", "method",
                             "status", "source", "clamped", "reason", "flags"]
    assert "valvelut: warning: 2 point(s) not converged or failed, kept with their status and reason" in err


def test_pseudo_dynamic_with_damping_agrees_with_direct(capsys):
    """Default damping (50 N s/m): the scheme settles, its points are `open` and equal the direct solve
    within 1e-5 bar and 1e-5 mm (absolute); the direct values are pinned."""
    rc_d, direct, _ = run_main(capsys, "simulate", "--q-lpm", "1,10,30")
    rc_p, pseudo, _ = run_main(capsys, "simulate", "--q-lpm", "1,10,30", "--method", "pseudo-dynamic")
    assert rc_d == rc_p == 0
    d = list(csv.DictReader(io.StringIO(direct)))
    p = list(csv.DictReader(io.StringIO(pseudo)))
    assert [float(r["p_bar"]) for r in d] == pytest.approx([8.014986, 8.1187282, 8.4844409], abs=1e-6)
    for a, b in zip(d, p):
        assert a["status"] == b["status"] == "open" and b["reason"] == ""
        assert float(b["p_bar"]) == pytest.approx(float(a["p_bar"]), abs=1e-5)
        assert float(b["x_mm"]) == pytest.approx(float(a["x_mm"]), abs=1e-5)


def test_pseudo_dynamic_open_point_has_a_small_force_residual():
    cfg = config.load()
    m = AnalyticForceModel(cfg)
    pt = steady.solve(cfg, m, 30 * LPM, method="pseudo-dynamic")
    assert pt.status == "open" and pt.reason == ""
    assert abs(pt.residual) <= 1e-6 * (cfg["spring"]["preload"] + cfg["spring"]["stiffness"] * pt.x)
    assert pt.p / 1e5 == pytest.approx(8.2656083, abs=1e-6)


# ------------------------------------------------------------------ direct solver

class _JumpModel(AnalyticForceModel):
    """The flow-force coefficient drops by 20 % above stroke X: the force balance has no root there."""

    X = 0.0

    def coeffs1(self, x, dp, clamp=None):
        cd, cf = super().coeffs1(x, dp, clamp)
        return cd, (0.8 * cf if x > self.X else cf)


def test_direct_open_points_have_a_small_residual():
    cfg = config.load()
    m = AnalyticForceModel(cfg)
    for q in (1, 10, 30, 65):
        pt = steady.solve(cfg, m, q * LPM)
        assert pt.status == "open" and pt.reason == ""
        assert abs(pt.residual) <= 1e-6 * (cfg["spring"]["preload"] + cfg["spring"]["stiffness"] * pt.x)


def test_direct_without_a_root_is_not_converged():
    """Brent's method ends on the jump of the fluid force: it used to return that stroke as `open`."""
    cfg = config.load()
    x_ok = steady.solve(cfg, AnalyticForceModel(cfg), 30 * LPM).x
    _JumpModel.X = 0.99 * x_ok
    pt = steady.solve(cfg, _JumpModel(cfg), 30 * LPM)
    assert pt.status == "not_converged"
    assert pt.x == pytest.approx(_JumpModel.X, rel=1e-9)
    assert pt.residual == pytest.approx(5.94, abs=0.01)
    assert pt.reason.startswith("force balance residual 5.94 N at stroke 0.282938 mm")
    ch = steady.characteristic(cfg, _JumpModel(cfg), [10 * LPM, 30 * LPM])
    assert ch.status == ["open", "not_converged"]


def test_stability_refuses_an_unconverged_operating_point(capsys, monkeypatch, tmp_path):
    """`stability` linearises only about steady points: a not_converged one exits 3 (or is kept with
    --keep-partial, without eigenvalues)."""
    real = steady.solve

    def fake(cfg, model, q, *a, **k):
        pt = real(cfg, model, q, *a, **k)
        if abs(q - 2 * LPM) < 1e-12:
            pt.status, pt.reason = "not_converged", "test: no root"
        return pt

    monkeypatch.setattr(steady, "solve", fake)
    out = tmp_path / "s.json"
    rc, _, err = run_main(capsys, "stability", "--model", "analytic", "--q-lpm", "1,2", "--out", str(out))
    assert rc == 3 and not out.exists()
    assert "valvelut: error: q=2 l/min: steady point not_converged: test: no root" in err
    rc, text, err = run_main(capsys, "stability", "--model", "analytic", "--q-lpm", "1,2", "--out", str(out),
                             "--keep-partial")
    assert rc == 0 and "q=1 l/min p=8.007 bar" in text
    import json

    pts = json.loads(out.read_text())["points"]
    assert pts[1] == {"q_lpm": 2.0, "status": "not_converged", "reason": "test: no root"}


# ------------------------------------------------------------------ transients

def test_x_end_is_the_state_at_t_end():
    """dt_out that does not divide t_end: the grid still ends at t_end exactly (it used to stop at the
    last multiple, 1.2 ms here, 20 % below the stroke at 1.5 ms).  Compared with a grid that hits t_end
    and with the solver's own steps."""
    cfg = config.load()
    m = AnalyticForceModel(cfg)
    step = inputs.Step(1e-3, 10 * LPM, 30 * LPM)
    a = transient.simulate(cfg, m, 1.5e-3, q_in=step, dt_out=4e-4)
    b = transient.simulate(cfg, m, 1.5e-3, q_in=step, dt_out=5e-4)
    c = transient.simulate(cfg, m, 1.5e-3, q_in=step)
    assert list(a.t) == pytest.approx([0, 4e-4, 8e-4, 1.2e-3, 1.5e-3], abs=1e-15) and a.t[-1] == 1.5e-3
    assert b.t[-1] == c.t[-1] == 1.5e-3
    assert a.x[-1] == pytest.approx(b.x[-1], rel=1e-9) and a.x[-1] == pytest.approx(c.x[-1], rel=1e-9)
    assert a.p[-1] == pytest.approx(c.p[-1], rel=1e-9)
    assert a.x[-1] == pytest.approx(0.27017e-3, rel=1e-4)
    assert abs(a.x[-2] - a.x[-1]) > 0.1 * a.x[-1]  # the sample before is a different state
    assert transient.output_times(0.0, 0.1, 0.025).tolist() == pytest.approx([0, 0.025, 0.05, 0.075, 0.1])
    assert transient.output_times(0.0, 0.3, 0.1)[-1] == 0.3 and len(transient.output_times(0.0, 0.3, 0.1)) == 4


def test_transient_cli_summary_reports_t_end(capsys):
    rc, text, err = run_main(capsys, "transient", "--model", "analytic", "--input", "step", "--q-lpm", "10,30",
                             "--t-start", "0.001", "--t-end", "0.0015", "--dt-out", "0.0004")
    assert rc == 0
    last = text.strip().splitlines()[-1].split(",")
    assert float(last[0]) == 0.0015
    assert f"x_end={float(last[1]):.5g} mm" in err and "x_end=0.27017 mm" in err


def _friction():
    cfg = config.load(overrides={"friction.static": 2.0, "friction.dynamic": 2.0})
    return cfg, AnalyticForceModel(cfg), inputs.Step(0.005, 10 * LPM, 20 * LPM)


def test_transient_max_events_is_a_failed_computation():
    cfg, m, step = _friction()
    with pytest.raises(CaseFailedError, match=r"2 events before t = 0.0099028\d* s of 0.03 s \(max_events=2\)"):
        transient.simulate(cfg, m, 0.03, q_in=step, max_events=2)
    tr = transient.simulate(cfg, m, 0.03, q_in=step, max_events=2, keep_partial=True)
    assert tr.status == "truncated" and tr.truncated
    assert tr.t[-1] == pytest.approx(0.0099028, abs=1e-7)
    assert "--t-end" in tr.reason and "damping.viscous" in tr.reason
    full = transient.simulate(cfg, m, 0.03, q_in=step)
    assert full.status == "complete" and full.reason == "" and full.t[-1] == 0.03


def test_transient_cli_truncated_exit_3_or_keep_partial(capsys, monkeypatch, tmp_path):
    args = ("transient", "--model", "analytic", "--set", "friction.static=2", "--set", "friction.dynamic=2",
            "--input", "step", "--q-lpm", "10,20", "--t-start", "0.005", "--t-end", "0.03", "--max-events", "2")
    out = tmp_path / "t.csv"
    rc, text, err = run_main(capsys, *args, "--out", str(out))
    assert rc == 3 and not out.exists()
    assert err.strip().splitlines() == ["valvelut: error: transient: 2 events before t = 0.00990282 s of 0.03 s "
                                        "(max_events=2); the poppet chatters: raise --max-events (max_events), shorten --t-end or add damping "
                                        "(damping.viscous)"]
    rc, text, err = run_main(capsys, *args, "--out", str(out), "--keep-partial")
    assert rc == 0
    assert "(truncated: last sample t=0.00990282 s)" in err
    assert float(out.read_text().strip().splitlines()[-1].split(",")[0]) == pytest.approx(0.0099028, abs=1e-7)


def test_transient_integrator_failure_is_failed(monkeypatch):
    cfg = config.load()
    m = AnalyticForceModel(cfg)

    def broken(self, t_seg, **ivp):
        raise CaseFailedError(f"transient: integrator failed at t = {self.t:.6g} s (test)")

    monkeypatch.setattr(hybrid.HybridRun, "segment", broken)  # the one hybrid integrator's run
    with pytest.raises(CaseFailedError, match="integrator failed"):
        transient.simulate(cfg, m, 0.01, q_in=10 * LPM)
    tr = transient.simulate(cfg, m, 0.01, q_in=10 * LPM, keep_partial=True)
    assert tr.status == "failed" and tr.t[-1] == 0.0 and "samples kept up to t = 0 s of 0.01 s" in tr.reason


@pytest.mark.parametrize("opts,needle", [
    (("--input", "step", "--t-start", "0.2", "--t-end", "0.1"), "--t-start 0.2 s is not before --t-end 0.1 s"),
    (("--input", "step", "--t-start", "0.2"), "--t-start 0.2 s is not before --t-end 0.1 s (the default)"),
    (("--input", "ramp", "--t-start", "0.1", "--t-end", "0.1"), "--t-start 0.1 s is not before --t-end 0.1 s"),
    (("--input", "step", "--t-start", "-1"), "--t-start must be >= 0, got -1"),
    (("--input", "step", "--t-start", "nan"), "--t-start must be >= 0, got nan"),
    (("--input", "ramp", "--t-ramp", "0"), "--t-ramp must be > 0, got 0"),
    (("--input", "step", "--dt-out", "0"), "--dt-out must be > 0, got 0"),
    (("--input", "step", "--dt-out", "-0.01"), "--dt-out must be > 0, got -0.01"),
    (("--input", "step", "--dt-out", "1"), "--dt-out 1 s is longer than the run (--t-end 0.1 s (the default))"),
    (("--input", "step", "--t-end", "-0.1"), "--t-end must be > 0, got -0.1"),
    (("--input", "step", "--rtol", "2"), "--rtol must be < 1"),
])
def test_transient_time_options_are_checked(capsys, tmp_path, opts, needle):
    out = tmp_path / "t.csv"
    rc, text, err = run_main(capsys, "transient", "--model", "analytic", "--q-lpm", "10,20", *opts, "--out", str(out))
    assert rc == 2 and text == "" and not out.exists()
    assert err.strip() == f"valvelut: error: {needle}" or (err.startswith(f"valvelut: error: {needle}")
                                                         and len(err.strip().splitlines()) == 1)


def test_transient_unused_and_cut_time_options_warn(capsys):
    rc, _, err = run_main(capsys, "transient", "--model", "analytic", "--input", "constant", "--q-lpm", "10",
                          "--t-start", "0.02", "--t-end", "0.01")
    assert rc == 0 and "valvelut: warning: --t-start not used by --input constant" in err
    rc, text, err = run_main(capsys, "transient", "--model", "analytic", "--input", "ramp", "--q-lpm", "10,20",
                             "--t-ramp", "0.2", "--t-end", "0.05")
    assert rc == 0
    assert "valvelut: warning: the ramp ends at 0.21 s, after --t-end 0.05 s: the run stops before it ends" in err
    assert float(text.strip().splitlines()[-1].split(",")[0]) == 0.05


def test_band_of_an_unconverged_point_is_nan_and_said(capsys, tmp_path):
    """`--band` on a point whose (perturbed) characteristic did not converge gives no band (NaN) and a
    warning, not the spread of unconverged answers."""
    out = tmp_path / "b.csv"
    rc, _, err = run_main(capsys, *ZERO_DAMPING[:-1], "1", "--band", "--keep-partial", "--out", str(out))
    assert rc == 0
    row = next(csv.DictReader(io.StringIO(out.read_text())))
    assert row["status"] == "not_converged" and math.isnan(float(row["p_band_bar"]))
    assert math.isnan(float(row["x_band_mm"]))
    assert "valvelut: warning: --band: no band at q = 1 l/min" in err


def test_band_of_converged_points_is_finite(capsys):
    rc, text, _ = run_main(capsys, "simulate", "--q-lpm", "20,40", "--band")
    assert rc == 0
    rows = list(csv.DictReader(io.StringIO(text)))
    assert [float(r["p_band_bar"]) for r in rows] == pytest.approx([0.0503, 0.1492], abs=2e-4)
