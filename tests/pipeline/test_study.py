"""valvelut.pipeline.study: GCI on analytic sequences of known order, averaging statistics on synthetic
series, cavitation flag, interpolation-error estimate.  No OpenFOAM (CFD runs are marked)."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import valvelut.config
import valvelut.paths
from valvelut.pipeline import study
from valvelut.errors import ValveLutError
from valvelut import lutfile
from valvelut.lumped.steady import characteristic_band


def _seq(p, hs, phi0=1.0, c=0.3):
    return [phi0 + c * h ** p for h in hs]


@pytest.mark.parametrize("p", [1.0, 1.5, 2.0])
@pytest.mark.parametrize("r", [1.3, math.sqrt(2.0), 2.0])
def test_gci_recovers_order_and_limit(p, r):
    hs = [0.01, 0.01 * r, 0.01 * r * r]
    res = study.gci(_seq(p, hs), hs)
    assert res.convergence == "monotone"
    assert res.p_observed == pytest.approx(p, rel=1e-8)
    assert res.p == pytest.approx(p, rel=1e-8)
    assert res.phi_ext == pytest.approx(1.0, rel=1e-10)
    # exact error of the fine mesh: 0.3 h1^p; GCI_fine = 1.25 * that / phi1
    f1 = 1.0 + 0.3 * hs[0] ** p
    assert res.gci_fine == pytest.approx(1.25 * 0.3 * hs[0] ** p / f1, rel=1e-8)
    # per-mesh GCI grows toward the coarse mesh
    assert res.gci[0] < res.gci[1] < res.gci[2]
    assert res.gci[2] == pytest.approx(1.25 * 0.3 * hs[2] ** p / (1 + 0.3 * hs[2] ** p), rel=1e-8)


def test_gci_unequal_ratios():
    hs = [1.0, 1.5, 2.7]  # r21 = 1.5, r32 = 1.8
    res = study.gci(_seq(2.0, hs, phi0=5.0, c=-0.1), hs)
    assert res.p_observed == pytest.approx(2.0, rel=1e-8)
    assert res.phi_ext == pytest.approx(5.0, rel=1e-10)


@pytest.mark.parametrize("p", [0.8, 1.0, 2.0])
def test_gci_first_order_with_a_halved_then_sqrt2_mesh_is_monotone(p):
    """r21 = 2, r32 = sqrt(2) (refinements 4 / 2 / 1.41): a first-order sequence has eps21 > eps32
    (R = 1.21), yet it converges; it is monotone with its order, not 'divergent'."""
    hs = [1.0, 2.0, 2.0 * math.sqrt(2.0)]
    res = study.gci(_seq(p, hs, phi0=0.5, c=0.002), hs)
    assert res.convergence == "monotone"
    assert res.p_observed == pytest.approx(p, rel=1e-8)
    assert res.phi_ext == pytest.approx(0.5, rel=1e-10)
    # a sequence whose differences shrink too fast toward the coarse mesh for any positive order
    # (eps32 / eps21 below ln r32 / ln r21 = 0.5) is divergent
    res = study.gci([0.5, 0.502, 0.5029], hs)
    assert res.convergence == "divergent" and res.fs == 3.0


def test_gci_order_above_formal_is_bounded():
    hs = [1.0, 2.0, 4.0]
    res = study.gci(_seq(3.0, hs, c=0.01), hs, p_formal=2.0)
    assert res.p_observed == pytest.approx(3.0, rel=1e-8)
    assert res.p == 2.0  # not credited: the band is wider (conservative)
    exact = abs(_seq(3.0, hs, c=0.01)[0] - 1.0)
    assert res.gci_fine * res.phi[0] > exact


def test_gci_oscillatory_and_converged():
    hs = [1.0, 2.0, 4.0]
    res = study.gci([1.00, 1.02, 0.99], hs)
    assert res.convergence == "oscillatory"
    assert res.fs == 3.0
    assert res.gci_fine == pytest.approx(3.0 * 0.03 / 1.0 / 3.0)
    res = study.gci([2.0, 2.0, 2.0], hs)
    assert res.convergence == "converged" and res.gci_fine == 0.0
    res = study.gci([1.0, 1.1, 1.15], hs)  # |eps21| > |eps32|: divergent
    assert res.convergence == "divergent"
    with pytest.raises(ValueError):
        study.gci([1, 2, 3], [2.0, 1.0, 4.0])


@pytest.mark.parametrize("p", [0.8, 1.5, 2.0])
def test_lsq_uncertainty_of_an_exact_power_law_is_fs_times_the_error(p):
    """phi = phi0 + a h^p on five meshes: the free-order fit recovers p and phi0 with no scatter, Fs = 1.25,
    and each mesh's band is 1.25 |phi_i - phi0| (the exact error times the safety factor)."""
    h = np.array([1.0, 1.3, 1.7, 2.2, 3.0])
    phi = 0.52 + 0.004 * h ** p
    r = study.lsq_uncertainty(phi, h)
    assert r["fit"] == "power" and r["order"] == pytest.approx(p, rel=1e-3)
    assert r["phi0"] == pytest.approx(0.52, rel=1e-6) and r["sd"] < 1e-9 and r["fs"] == 1.25
    np.testing.assert_allclose(r["u"], 1.25 * 0.004 * h ** p, rtol=1e-3)
    # the order of the meshes given does not matter
    k = [3, 0, 4, 1, 2]
    np.testing.assert_allclose(study.lsq_uncertainty(phi[k], h[k])["u"], np.asarray(r["u"])[k], rtol=1e-9)


def test_lsq_uncertainty_above_the_formal_order_uses_the_fixed_order_fits_with_fs_3():
    h = np.array([1.0, 1.41, 2.0, 2.83])
    r = study.lsq_uncertainty(1.0 + 0.001 * h ** 4, h)
    assert r["order_observed"] > 2.1 and r["fit"] in ("h", "h2", "h+h2") and r["fs"] == 3.0
    assert all(u >= abs(v - 1.0) for u, v in zip(r["u"], 1.0 + 0.001 * h ** 4))


def test_lsq_uncertainty_of_scattered_data_covers_the_truth_and_is_wider_than_the_scatter():
    """A converging sequence with +-0.5 % mesh-to-mesh scatter (a flow state that changes with the mesh):
    the scatter is above the data range, the 3 U_s / D branch applies and every mesh's band covers its
    true error (phi - 1) and the scatter."""
    h = np.array([1.0, 1.41, 2.0, 2.83])
    phi = 1.0 + 0.003 * h ** 2 + 0.005 * np.array([1, -1, 1, -1])
    r = study.lsq_uncertainty(phi, h)
    assert r["fs"] == 3.0 and r["sd"] >= r["data_range"]
    assert all(u > abs(v - 1.0) for u, v in zip(r["u"], phi))
    assert min(r["u_rel"]) > 0.005


def test_lsq_uncertainty_refuses_what_it_cannot_use():
    with pytest.raises(ValueError, match="four or more meshes"):
        study.lsq_uncertainty([1, 2, 3], [1, 2, 3])
    with pytest.raises(ValueError, match="same cell size"):
        study.lsq_uncertainty([1, 2, 3, 4], [1, 2, 2, 3])
    with pytest.raises(ValueError, match="finite"):
        study.lsq_uncertainty([1, float("nan"), 3, 4], [1, 2, 3, 4])
    assert study.lsq_uncertainty([0.5] * 4, [1, 2, 3, 4])["u"] == [0.0] * 4


def test_multi_mesh_uncertainty_of_the_committed_studies(capsys):
    """The two committed mesh studies of the reference valve's 20-cell mesh family hold four meshes (refinement 4 / 2.83 / 2 / 1.41)
    at 0.45 and 0.85 mm: the least-squares band of the table's mesh covers its difference from the finest
    mesh; `valvelut study lsq` prints the same table; a study of another family is refused."""
    import json

    from valvelut import cli

    rep = valvelut.paths.checkout_root() / "reports" / "cfd_fidelity"
    files = [rep / "mesh_study.json", rep / "mesh_study_fine.json"]
    studies = [json.loads(f.read_text()) for f in files]
    recs = study.multi_mesh_uncertainty(studies, 2.0, [str(f) for f in files])
    assert sorted((round(r["stroke"] * 1e3, 2), round(r["pressure_drop"] / 1e5)) for r in recs) == \
        [(0.45, 4), (0.45, 15), (0.85, 4), (0.85, 15)]
    for r in recs:
        assert r["refinements"][0] == pytest.approx(4.0) and r["mesh"] == pytest.approx(2.0)
        for q in ("cd", "force"):
            d = r[q]
            i = r["refinements"].index(r["mesh"])
            assert d["u_rel_mesh"] >= abs(d["phi"][i] - d["phi"][0]) / abs(d["phi"][i]), (r["stroke"], q)
    # the four-mesh studies are of the reference valve's earlier mesh family (20 cells across the gap)
    assert cli.main(["study", "lsq", "--set", "mesh.cells_across_gap=10", *map(str, files)]) == 0
    out = capsys.readouterr().out
    assert out.count("(table: 2)") == 4
    other = json.loads(json.dumps(studies[1]))
    other["family"]["geometry"]["seat_diameter"] = 0.019
    with pytest.raises(ValveLutError, match="another valve or mesh family"):
        study.multi_mesh_uncertainty([studies[0], other], 2.0)
    with pytest.raises(ValveLutError, match="four or more meshes"):
        study.multi_mesh_uncertainty(studies[:1], 2.0)
    broken = json.loads(json.dumps(studies[1]))
    del broken["points"][0]["pressure_drop"]
    with pytest.raises(ValveLutError, match="b.json: malformed mesh study"):
        study.multi_mesh_uncertainty([studies[0], broken], 2.0, ["a.json", "b.json"])
    broken = json.loads(json.dumps(studies[1]))
    broken["points"][0]["runs"][0]["cd"] = "x"
    with pytest.raises(ValveLutError, match="b.json: malformed mesh study"):
        study.multi_mesh_uncertainty([studies[0], broken], 2.0, ["a.json", "b.json"])
    with pytest.raises(ValveLutError, match="b.json: not a study"):
        study.multi_mesh_uncertainty([studies[0], [1, 2]], 2.0, ["a.json", "b.json"])


def test_gci_for_mesh_interpolates_in_h():
    hs = [1.0, 2.0, 4.0]
    res = study.gci(_seq(2.0, hs, c=0.001), hs)
    for h in (1.0, 1.5, 2.0, 4.0):
        exact = 0.001 * h ** 2 / (1 + 0.001 * h ** 2)
        assert study.gci_for_mesh(res, h) == pytest.approx(1.25 * exact, rel=1e-6)


def test_cell_size():
    assert study.cell_size(10000) == pytest.approx(0.01)
    assert study.cell_size(1000, dim=3) == pytest.approx(0.1)


# ------------------------------------------------------------------ averaging

def _ar1(n, phi, sigma=1.0, seed=0):
    rng = np.random.default_rng(seed)
    x = np.empty(n)
    x[0] = 0.0
    e = rng.normal(0.0, sigma, n)
    for i in range(1, n):
        x[i] = phi * x[i - 1] + e[i]
    return x


def test_autocorrelation_time_white_and_ar1():
    x = np.random.default_rng(1).normal(size=20000)
    assert study.integrated_autocorrelation_time(x) == pytest.approx(1.0, abs=0.15)
    phi = 0.8  # tau = (1 + phi) / (1 - phi) = 9
    x = _ar1(50000, phi, seed=2)
    assert study.integrated_autocorrelation_time(x) == pytest.approx(9.0, rel=0.2)


def test_sem_covers_true_mean_of_correlated_series():
    # 200 AR(1) series of 2000 samples: the 2-sigma interval covers the true mean ~95 % of the time
    hits = 0
    for k in range(200):
        x = 5.0 + _ar1(2000, 0.9, seed=100 + k)
        m, sem, tau = study.mean_sem(x)
        hits += abs(m - 5.0) < 2 * sem
    assert 0.88 < hits / 200 <= 1.0
    # the naive (white-noise) error would be ~sqrt(19) too small
    x = _ar1(2000, 0.9, seed=7)
    assert study.mean_sem(x)[1] > 3 * x.std(ddof=1) / math.sqrt(x.size)


def test_mser_cuts_transient():
    rng = np.random.default_rng(3)
    x = np.concatenate([np.linspace(10.0, 1.0, 200), 1.0 + 0.01 * rng.normal(size=800)])
    d = study.mser_start(x)
    assert 150 <= d <= 260
    st = study.stationary_stats(x)
    assert st["mean"] == pytest.approx(1.0, abs=0.005)


def _series(flow, force, dp=1000.0):
    n = len(flow)
    return {"iteration": np.arange(1, n + 1, dtype=float), "flow_in": np.asarray(flow), "flow_out": np.asarray(flow),
            "p_in": np.full(n, dp), "p_out": np.zeros(n), "force_z": np.asarray(force)}


def test_judge_mean_stops_on_noisy_stationary_and_not_on_drift():
    rng = np.random.default_rng(4)
    n = 600
    osc = 1.0 + 0.03 * np.sin(np.arange(n) / 5.0) + 0.005 * rng.normal(size=n)  # +-3 % oscillation
    lim = study.MeanLimits(min_iterations=200, sem_tolerance=2e-3, skip=50)
    action, st = study.judge_mean_drift(_series(osc, 2 * osc), lim)
    assert action == "stop", st
    drifting = osc * np.linspace(1.0, 0.85, n)  # the laminar wander seen on the reference valve
    action, _ = study.judge_mean_drift(_series(drifting, 2 * osc), lim)
    assert action == "continue"
    action, _ = study.judge_mean_drift(_series(osc[:150], 2 * osc[:150]), lim)
    assert action == "continue"  # before min_iterations


def test_a_started_case_is_judged_from_its_own_minimum_without_the_ramp():
    """A case started from another solution (chained, mapped) has no pressure ramp and no cold-start
    transient: the mean rule judges it from solver.min_iterations_started with nothing skipped, a cold
    start from min_iterations after the ramp; a settled series of 160 iterations stops only the former."""
    cfg = valvelut.config.load(overrides={"solver.min_iterations": 200, "solver.min_iterations_started": 100,
                                          "solver.ramp_iterations": 50})
    cold = study.mean_limits(cfg, {"initial_fields": {"kind": "rest"}})
    assert (cold.min_iterations, cold.skip) == (200, 50)
    assert study.mean_limits(cfg).min_iterations == 200  # no case: as cold
    for kind in ("scaled", "mapped", "morphed"):
        lim = study.mean_limits(cfg, {"initial_fields": {"kind": kind}})
        assert (lim.min_iterations, lim.skip) == (100, 1), kind
    rng = np.random.default_rng(7)
    flow = 1.0 + 1e-4 * rng.normal(size=160)
    s = _series(flow, 2 * flow)
    assert study.judge_mean_drift(s, study.mean_limits(cfg, {"initial_fields": {"kind": "scaled"}}))[0] == "stop"
    assert study.judge_mean_drift(s, cold)[0] == "continue"


def test_a_started_case_may_stop_at_its_own_sem_tolerance():
    """solver.sem_tolerance_started (> 0) is the mean rule's tolerance of started cases only; 0 keeps
    solver.sem_tolerance.  A series whose mean's relative sem lies between 1e-3 and 1.5e-3 stops a
    started case judged at 1.5e-3, not one judged at 1e-3, nor a cold start."""
    base = {"solver.min_iterations": 200, "solver.min_iterations_started": 100, "solver.ramp_iterations": 50,
            "solver.sem_tolerance": 1e-3}
    cfg = valvelut.config.load(overrides={**base, "solver.sem_tolerance_started": 1.5e-3})
    same = valvelut.config.load(overrides={**base, "solver.sem_tolerance_started": 0.0})
    started = {"initial_fields": {"kind": "mapped"}}
    assert study.mean_limits(cfg, started).sem_tolerance == 1.5e-3
    assert study.mean_limits(cfg, {"initial_fields": {"kind": "rest"}}).sem_tolerance == 1e-3
    assert study.mean_limits(same, started).sem_tolerance == 1e-3
    rng = np.random.default_rng(2)
    flow = 1.0 + 0.024 * rng.normal(size=400)
    s = _series(flow, 2 * flow)
    sem = study.series_stats(s, 1)["flow"]["rel_sem"]
    assert 1e-3 < sem < 1.5e-3
    assert study.judge_mean_drift(s, study.mean_limits(cfg, started))[0] == "stop"
    assert study.judge_mean_drift(s, study.mean_limits(same, started))[0] == "continue"
    with pytest.raises(ValveLutError, match="sem_tolerance_started"):
        valvelut.config.load(overrides={"solver.sem_tolerance_started": -1e-3})


# ------------------------------------------------------------------ cavitation, interpolation

def test_cavitation_flag():
    cfg = valvelut.config.load()
    pa, flag = study.cavitation(cfg, -50e3)
    assert pa == pytest.approx(101325 - 50e3) and flag is False
    pa, flag = study.cavitation(cfg, -99e3)
    assert flag is True  # 2.3 kPa absolute < 5 kPa vapour pressure


def test_interpolation_error_linear_exact_and_quadratic():
    x = np.linspace(0.0, 1.0, 6)
    assert np.nanmax(study.interpolation_error(x, 2 + 3 * x)) < 1e-12
    y = 1.0 + x ** 2
    e = study.interpolation_error(x, y)
    dx = x[1] - x[0]
    # leave-one-out linear error of x^2 is exactly dx^2 (the second difference / 2 * ... )
    assert np.allclose(e[1:-1] * y[1:-1], dx ** 2)
    assert np.isnan(e[0]) and np.isnan(e[-1])
    assert np.nanmax(study.interpolation_error(x, x ** 3, kind="cubic")[2:-2]) < 1e-9
    add = study.suggest_strokes(x, y, tol=0.005)
    assert add and all(0 < a < 1 for a in add)
    assert study.suggest_strokes(x, y, tol=0.5) == []


def test_constant_series_with_roundoff_does_not_block_the_stop():
    rng = np.random.default_rng(5)
    n = 400
    flow = 1.0 + 0.002 * rng.normal(size=n)
    s = _series(flow, 2 * flow)
    s["p_in"] = 1666.666667 + 1e-13 * rng.normal(size=n)  # fixed-value inlet: dp constant to round-off
    assert study.integrated_autocorrelation_time(s["p_in"]) == 1.0
    action, _ = study.judge_mean_drift(s, study.MeanLimits(min_iterations=200, sem_tolerance=1e-3, skip=50))
    assert action == "stop"


def test_prediction_band_grows_with_uncertainty():
    cfg = valvelut.config.load()
    xs = np.linspace(0.05e-3, 1.0e-3, 8)
    dps = np.linspace(2e5, 20e5, 6)
    a_seat = math.pi * cfg["geometry"]["seat_diameter"] ** 2 / 4
    cd = np.full((8, 6), 0.55)
    force = 0.95 * dps[None, :] * a_seat * np.ones((8, 1))
    q = np.array([20.0, 40.0]) / 6e4
    b0 = characteristic_band(cfg, xs, dps, cd, force, 0.0, 0.0, q)
    assert np.all(b0["p_band"] == 0)
    b1 = characteristic_band(cfg, xs, dps, cd, force, 0.01, 0.01, q)
    b2 = characteristic_band(cfg, xs, dps, cd, force, 0.02, 0.02, q)
    assert np.all(b1["p_band"] > 0) and np.all(b2["p_band"] > 1.5 * b1["p_band"])
    # force dominates the pressure: ~ u_force * p
    assert np.all(b1["p_band"] < 0.03 * b1["p"])


def test_mesh_uncertainty_grid():
    pts = [{"stroke": 0.1e-3, "gci_default": {"cd": 0.02}}, {"stroke": 0.1e-3, "gci_default": {"cd": 0.01}},
           {"stroke": 0.5e-3, "gci_default": {"cd": 0.004}}]
    g = study.mesh_uncertainty_grid(pts, [0.05e-3, 0.1e-3, 0.3e-3, 0.9e-3], [1e5, 2e5])
    assert g.shape == (4, 2)
    assert np.allclose(g[:, 0], [0.02, 0.02, 0.012, 0.004])


def test_cli_gci_and_errors(capsys):
    from valvelut import cli

    hs = [1.0, math.sqrt(2), 2.0]
    vals = _seq(2.0, hs, c=0.01)
    cells = [h ** -2 * 1e4 for h in hs]
    rc = cli.main(["study", "gci", "--values", ",".join(map(str, vals)), "--cells", ",".join(map(str, cells))])
    assert rc == 0
    import json

    out = json.loads(capsys.readouterr().out)
    assert out["p_observed"] == pytest.approx(2.0, rel=1e-6) and out["convergence"] == "monotone"
    assert cli.main(["study", "gci", "--values", "1,2", "--cells", "1,2,3"]) == 2
    assert cli.main(["study", "gci", "--values", "1,2,3", "--cells", "10,20,30"]) == 2  # coarse first: refused
    assert "valvelut: error:" in capsys.readouterr().err


def test_turbulence_rule_matches_where_laminar_settles():
    """The recommended rule picks laminar exactly where the laminar steady iteration settled in the
    laminar/SST comparison (reports/cfd_fidelity/models.json, docs/cfd_fidelity.md section 3)."""
    import json

    path = study.REPORT_DIR / "models.json"
    assert path.is_file(), f"{path}: the committed laminar/SST comparison is missing"
    rows = study.model_rule_check(json.loads(path.read_text()))
    assert len(rows) >= 4
    for r in rows:
        assert (r["picked"] == "laminar") == r["laminar_settled"], r
    # and the committed default threshold (2000) would not: it sends unsettled laminar cases to the limit
    rows = study.model_rule_check(json.loads(path.read_text()), re_turbulent=2000.0)
    assert any(r["picked"] == "laminar" and not r["laminar_settled"] for r in rows)


def test_turbulence_rule_thresholds():
    from valvelut.pipeline import solve

    cfg = valvelut.config.apply_overrides(valvelut.config.load(), {"solver.turbulence": "auto",
                                                                    "solver.re_turbulent": 700.0})
    assert solve.choose_turbulence(cfg, 0.1e-3, 6e5)[0] == "laminar"
    assert solve.choose_turbulence(cfg, 0.85e-3, 6e5)[0] == "kOmegaSST"
    _, re_est = solve.choose_turbulence(cfg, 0.4e-3, 6e5)
    assert re_est == pytest.approx(1.4 * 0.4e-3 * math.sqrt(2 * 6e5 / 900) / 25e-6)


def test_lut_carries_cavitation_and_mesh_uncertainty(tmp_path):
    from valvelut.pipeline import lut

    assert "cavitation" in lutfile.TABLES
    cfg = valvelut.config.apply_overrides(valvelut.config.load(), {"sweep.strokes": [0.1e-3, 0.5e-3],
                                                                    "sweep.pressure_drops": [6e5, 12e5]})
    pts = []
    for x in cfg["sweep"]["strokes"]:
        for dp in cfg["sweep"]["pressure_drops"]:
            fa = 0.9 * dp * 2.8e-4
            pts.append({"stroke": x, "pressure_drop": dp, "pressure_drop_actual": dp, "flow_rate": 1e-4,
                        "flow_imbalance": 0.0, "cd": 0.5, "force_axial": fa, "force_pressure": fa,
                        "force_viscous": 0.0, "flow_force": 1.0, "jet_angle": 45.0,
                        "p_min": -50e3 if dp < 1e6 else -150e3, "status": "converged", "converged": True,
                        "iterations": 300, "wall_time": 1.0, "cells": 100, "residual_p": 1e-4, "residual_U": 1e-4,
                        "spread_flow": 1e-3, "spread_force": 1e-3, "spread_cd": 1e-3, "uncertainty_cd": 0.0,
                        "uncertainty_force": 0.0, "turbulence": "laminar", "re_gap": 500.0,
                        "sem_cd": 1e-3, "sem_force": 2e-3})
    data = {"points": [{"stroke": 0.1e-3, "pressure_drop": 6e5, "refinements": [2.0, 1.4, 1.0], "cells": [400, 200, 100],
                        "cd": study.gci([1.0, 1.01, 1.04], [1, 1.4, 2]).as_dict(),
                        "force_axial": study.gci([1.0, 1.002, 1.008], [1, 1.4, 2]).as_dict()}]}
    study.attach_uncertainty(pts, data, 2.0)
    assert all(p["gci_cd"] > 0 and p["uncertainty_cd"] > p["gci_cd"] / 2 for p in pts)
    path = lut.write(tmp_path / "t.h5", pts, cfg)
    L = lutfile.read(path)
    assert np.array_equal(L.tables["cavitation"], [[0, 1], [0, 1]])
    assert L.tables["p_min_abs"][0, 0] == pytest.approx(101325 - 50e3)
    assert np.all(L.tables["gci_cd"] > 0) and np.all(L.tables["sem_force"] == 2e-3)
    assert L.tables["uncertainty_cd"][0, 0] == pytest.approx(math.hypot(1e-3, pts[0]["gci_cd"] / 2))


def _study_data(cfg, refinements=(2.0, 1.4, 1.0)):
    return {"refinements": list(refinements), "family": study.gci_family(cfg),
            "points": [{"stroke": 0.1e-3, "pressure_drop": 6e5, "refinements": list(refinements), "cells": [400, 200, 100],
                        "cd": study.gci([1.0, 1.01, 1.04], [1, 1.4, 2]).as_dict(),
                        "force_axial": study.gci([1.0, 1.002, 1.008], [1, 1.4, 2]).as_dict()}]}


def test_mesh_study_family_check():
    cfg = valvelut.config.load()
    data = _study_data(cfg)
    # another sweep, refinement inside the study, longer runs: the same family
    other = valvelut.config.apply_overrides(cfg, {"sweep.strokes": [0.2e-3, 0.3e-3], "mesh.refinement": 1.4,
                                                  "solver.max_iterations": 5000, "solver.initial_fields": "rest",
                                                  "solver.coarse_start": 0.5, "solver.neighbour_stroke_ratio": 2.0})
    study.check_family(data, other, "study.json")
    for over, word in (({"geometry.seat_diameter": 0.019}, "geometry.seat_diameter"),
                       ({"solver.turbulence": "laminar"}, "solver.turbulence"),
                       ({"mesh.chamber_scale": 0.5}, "mesh.chamber_scale"),
                       ({"mesh.refinement": 3.0}, "outside the study's meshes")):
        with pytest.raises(ValveLutError, match=word) as e:
            study.check_family(data, valvelut.config.apply_overrides(cfg, over), "study.json")
        assert "\n" not in str(e.value) and str(e.value).startswith("study.json")
    with pytest.raises(ValveLutError, match="family"):
        study.check_family({"points": []}, cfg, "old.json")


def test_committed_mesh_study_belongs_to_the_reference_valve():
    """The study the reference valve names (uncertainty.mesh_study) passes the family check that
    `valvelut cfd lut` makes: the workflow's LUT step would refuse it otherwise."""
    import json
    from pathlib import Path

    cfg = valvelut.config.load()
    data = json.loads(Path(cfg["uncertainty"]["mesh_study"]).read_text())
    study.check_family(data, cfg, cfg["uncertainty"]["mesh_study"])
    path = json.loads(Path(cfg["uncertainty"]["path_study"]).read_text())  # and the start-path study
    study.check_path_study(path, cfg, cfg["uncertainty"]["path_study"])
    # the start-path study was run on the valve's 8 x 5 table, before its sweep was derived from the
    # envelope (issue 21): the same geometry, fluid, mesh and solver, only the sweep differs
    old = valvelut.config.apply_overrides(cfg, {
        "sweep.strokes": [0.1e-3, 0.175e-3, 0.25e-3, 0.35e-3, 0.45e-3, 0.55e-3, 0.7e-3, 0.85e-3],
        "sweep.pressure_drops": [4e5, 6.75e5, 9.5e5, 12.25e5, 15e5]})
    assert path["cfd_hash"] == valvelut.config.cfd_hash(old) != valvelut.config.cfd_hash(cfg)
    if cfg["uncertainty"]["fine_mesh_study"]:  # the finer-mesh check (none for the adopted family yet)
        fine = json.loads(Path(cfg["uncertainty"]["fine_mesh_study"]).read_text())
        study.check_family(fine, cfg, cfg["uncertainty"]["fine_mesh_study"])
        assert study.fine_mesh_deviation(fine, cfg["mesh"]["refinement"])
    model = json.loads(Path(cfg["uncertainty"]["model_study"]).read_text())  # and the model-form study
    study.check_model_study(model, cfg, cfg["uncertainty"]["model_study"])


def test_cli_lut_takes_the_mesh_uncertainty_from_the_valve_file(tmp_path):
    """uncertainty.mesh_study in the valve file (relative to it): `valvelut cfd lut` puts the GCI of the
    table's mesh and the combined uncertainty sqrt(sem^2 + (GCI/2)^2 (+ imbalance^2/3 for Cd)) in the LUT."""
    import json
    import subprocess
    import sys

    cfg = valvelut.config.apply_overrides(valvelut.config.load(), {"sweep.strokes": [0.1e-3, 0.5e-3],
                                                                    "sweep.pressure_drops": [6e5, 12e5],
                                                                    "mesh.refinement": 2.0})
    (tmp_path / "studies").mkdir()
    (tmp_path / "studies" / "ms.json").write_text(json.dumps(_study_data(cfg)))
    cfg["uncertainty"]["mesh_study"] = "studies/ms.json"
    cfg["uncertainty"]["fine_mesh_study"] = cfg["uncertainty"]["model_study"] = ""  # their own test below
    valve = tmp_path / "v.toml"
    valvelut.config.write_valve(valve, cfg, ["test"])
    files = []
    for x in cfg["sweep"]["strokes"]:
        for dp in cfg["sweep"]["pressure_drops"]:
            fa = 0.9 * dp * 2.8e-4
            pt = {"stroke": x, "pressure_drop": dp, "pressure_drop_actual": dp, "flow_rate": 1e-4,
                  "flow_imbalance": -0.003, "cd": 0.5, "force_axial": fa, "force_pressure": fa, "force_viscous": 0.0,
                  "flow_force": 1.0, "jet_angle": 45.0, "p_min": -5e3, "status": "converged", "converged": True,
                  "iterations": 300, "wall_time": 1.0, "cells": 100, "residual_p": 1e-4, "residual_U": 1e-4,
                  "spread_flow": 1e-3, "spread_force": 1e-3, "spread_cd": 1e-3, "uncertainty_cd": 1e-3,
                  "uncertainty_force": 2e-3, "turbulence": "kOmegaSST", "re_gap": 500.0}
            f = tmp_path / f"p{len(files)}.json"
            f.write_text(json.dumps(pt))
            files.append(str(f))
    out = tmp_path / "t.h5"
    r = subprocess.run([sys.executable, "-m", "valvelut.cli", "cfd", "lut", "--valve", str(valve), "--out", str(out),
                        *files], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    L = lutfile.read(out)
    gci = study.gci([1.0, 1.01, 1.04], [1, 1.4, 2]).gci[0]
    np.testing.assert_allclose(L.tables["gci_cd"], gci, rtol=1e-12)
    np.testing.assert_allclose(L.tables["sem_cd"], 1e-3)
    # + the inlet-outlet imbalance (0.3 %) as a rectangular type-B term
    np.testing.assert_allclose(L.tables["uncertainty_cd"], math.sqrt(1e-6 + (gci / 2) ** 2 + 0.003 ** 2 / 3), rtol=1e-12)
    # a study of another valve is refused, in one line, and no LUT is written
    bad = _study_data(valvelut.config.apply_overrides(cfg, {"geometry.seat_diameter": 0.019}))
    (tmp_path / "studies" / "ms.json").write_text(json.dumps(bad))
    out2 = tmp_path / "t2.h5"
    r = subprocess.run([sys.executable, "-m", "valvelut.cli", "cfd", "lut", "--valve", str(valve), "--out", str(out2),
                        *files], capture_output=True, text=True)
    assert r.returncode == 2 and "geometry.seat_diameter" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert not out2.exists()


def test_valve_naming_a_missing_mesh_study_is_a_one_line_error(tmp_path):
    cfg = valvelut.config.load()
    cfg["uncertainty"]["mesh_study"] = "nowhere/ms.json"
    valve = tmp_path / "v.toml"
    valve.write_text(valvelut.config.valve_toml(cfg, ["test"]))
    loaded = valvelut.config.load(valve)  # the lumped side needs no study: the file loads (issue 22)
    with pytest.raises(ValveLutError, match=r"uncertainty\.mesh_study: .*nowhere/ms\.json not found") as e:
        valvelut.config.check_study_files(loaded, valve)  # building a LUT does: refused, in one line
    assert "\n" not in str(e.value)


def test_a_cached_study_mesh_of_another_valve_is_rebuilt_not_reused(tmp_path):
    """Study folders are named by stroke and pressure drop only: a mesh left there by another valve
    (or refinement) must not be reused (valvelut.pipeline.study._mesh_is_current removes it)."""
    mesh_dir = tmp_path / "x0850um" / "mesh"
    spec = {"stroke": 0.85e-3, "geometry": {"seat_diameter": 0.0213}, "mesh": {"refinement": 2.0}}
    assert not study._mesh_is_current(mesh_dir, spec)  # nothing there
    mesh_dir.mkdir(parents=True)
    (mesh_dir / "mesh.json").write_text("{}")
    assert not study._mesh_is_current(mesh_dir, spec) and not mesh_dir.exists()  # no record: removed
    mesh_dir.mkdir(parents=True)
    (mesh_dir / "mesh.json").write_text("{}")
    (mesh_dir / study.MESH_SPEC).write_text(__import__("json").dumps(spec))
    assert study._mesh_is_current(mesh_dir, spec)
    other = {**spec, "geometry": {"seat_diameter": 0.019}}
    assert not study._mesh_is_current(mesh_dir, other) and not mesh_dir.exists()


# ------------------------------------------------------------------ start path

def _point(x, dp, cd=0.5, u_cd=1e-3, u_force=2e-3):
    fa = 0.9 * dp * 2.8e-4
    return {"stroke": x, "pressure_drop": dp, "pressure_drop_actual": dp, "flow_rate": 1e-4,
            "flow_imbalance": 0.0, "cd": cd, "force_axial": fa, "force_pressure": fa, "force_viscous": 0.0,
            "flow_force": 1.0, "jet_angle": 45.0, "p_min": -5e3, "status": "converged", "converged": True,
            "iterations": 300, "wall_time": 1.0, "cells": 100, "residual_p": 1e-4, "residual_U": 1e-4,
            "spread_flow": 1e-3, "spread_force": 1e-3, "spread_cd": 1e-3, "uncertainty_cd": u_cd,
            "uncertainty_force": u_force, "turbulence": "laminar", "re_gap": 500.0}


def test_attach_path_adds_half_the_start_path_difference_where_studied():
    pts = [_point(0.1e-3, 6e5), _point(0.5e-3, 6e5), _point(0.5e-3, 12e5)]
    data = {"points": [{"stroke": 0.5e-3, "pressure_drop": 6e5, "path_cd": -0.012, "path_force": 0.004},
                       {"stroke": 0.1e-3, "pressure_drop": 6e5, "path_cd": None, "path_force": None}]}
    assert study.attach_path(pts, data) == 2
    assert pts[1]["path_cd"] == pytest.approx(0.012) and pts[1]["path_force"] == pytest.approx(0.004)
    assert pts[1]["uncertainty_cd"] == pytest.approx(math.sqrt(1e-6 + 0.006 ** 2))
    assert pts[1]["uncertainty_force"] == pytest.approx(math.sqrt(4e-6 + 0.002 ** 2))
    assert "path_cd" not in pts[0] and pts[0]["uncertainty_cd"] == 1e-3  # from rest failed there: nothing known
    assert "path_cd" not in pts[2] and pts[2]["uncertainty_cd"] == 1e-3  # not studied


def test_path_study_refuses_a_table_of_another_valve_or_a_point_off_it(tmp_path):
    from valvelut.pipeline import lut

    cfg = valvelut.config.apply_overrides(valvelut.config.load(), {"sweep.strokes": [0.3e-3, 0.5e-3],
                                                                    "sweep.pressure_drops": [6e5, 9e5]})
    out = tmp_path / "t.h5"
    lut.write(out, [_point(x, dp) for x in cfg["sweep"]["strokes"] for dp in cfg["sweep"]["pressure_drops"]], cfg)
    other = valvelut.config.apply_overrides(cfg, {"geometry.seat_diameter": 0.019})
    with pytest.raises(ValveLutError, match="cfd hash") as e:
        study.path_study(other, out, root=tmp_path / "r")
    assert "\n" not in str(e.value)
    with pytest.raises(ValveLutError, match="not a point of"):
        study.path_study(cfg, out, points=[(0.4e-3, 6e5)], root=tmp_path / "r")
    assert not (tmp_path / "r").exists()  # nothing run
    assert study.path_points(cfg) == [(0.3e-3, 6e5), (0.5e-3, 6e5)]


@pytest.mark.cfd
def test_path_study_solves_from_rest_and_the_lut_carries_the_difference(tmp_path):
    """A real path study on a small wedge: the point is solved from rest (OpenFOAM), compared with the
    value the table holds (here a table written with Cd 0.5), and `valvelut cfd lut` with the valve file
    naming the study puts |table / from rest - 1| and the grown uncertainty at that point only."""
    import json
    import subprocess
    import sys

    from valvelut.pipeline import lut

    cfg = valvelut.config.apply_overrides(valvelut.config.load(), {
        "sweep.strokes": [0.3e-3, 0.5e-3], "sweep.pressure_drops": [6e5, 9e5], "mesh.refinement": 0.5,
        "mesh.cells_across_gap": 10, "solver.turbulence": "laminar", "solver.max_iterations": 400, "solver.min_iterations": 100,
        "solver.max_spread": 1.0})
    files = []
    for x in cfg["sweep"]["strokes"]:
        for dp in cfg["sweep"]["pressure_drops"]:
            f = tmp_path / f"p{len(files)}.json"
            f.write_text(json.dumps(_point(x, dp)))
            files.append(str(f))
    table = tmp_path / "t.h5"
    lut.write(table, [json.loads(Path(f).read_text()) for f in files], cfg)
    data = study.path_study(cfg, table, points=[(0.3e-3, 6e5)], root=tmp_path / "path",
                            out=tmp_path / "studies" / "path.json")
    (rec,) = data["points"]
    run = json.loads((tmp_path / "path" / "x0300um_dp06.0bar" / "result.json").read_text())["point"]
    assert rec["status_rest"] == run["status"] != "failed"
    assert rec["cd_rest"] == run["cd"] and 0.3 < run["cd"] < 1.0  # the solver's own value
    assert rec["path_cd"] == pytest.approx(0.5 / run["cd"] - 1.0, rel=1e-12)
    case = json.loads((tmp_path / "path" / "x0300um_dp06.0bar" / "case" / "case.json").read_text())
    assert case["initial_fields"]["kind"] == "rest"
    study.check_path_study(data, cfg)
    with pytest.raises(ValveLutError, match="coarse_start"):
        study.check_path_study(data, valvelut.config.apply_overrides(cfg, {"solver.coarse_start": 0.25}))
    with pytest.raises(ValveLutError, match="refinement"):
        study.check_path_study(data, valvelut.config.apply_overrides(cfg, {"mesh.refinement": 1.0}))
    with pytest.raises(ValveLutError, match="path study of another valve"):
        study.check_path_study(data, valvelut.config.apply_overrides(cfg, {"geometry.seat_diameter": 0.019}))
    cfg["uncertainty"]["path_study"] = "studies/path.json"
    cfg["uncertainty"]["mesh_study"] = ""  # the reference valve names its own
    cfg["uncertainty"]["fine_mesh_study"] = cfg["uncertainty"]["model_study"] = ""
    valve = tmp_path / "v.toml"
    valvelut.config.write_valve(valve, cfg, ["test"])
    out = tmp_path / "t2.h5"
    r = subprocess.run([sys.executable, "-m", "valvelut.cli", "cfd", "lut", "--valve", str(valve), "--out", str(out),
                        *files], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    L = lutfile.read(out)
    d = abs(rec["path_cd"])
    assert L.tables["path_cd"][0, 0] == pytest.approx(d)
    assert np.isnan(L.tables["path_cd"][1:, :]).all() and np.isnan(L.tables["path_cd"][0, 1])
    assert L.tables["uncertainty_cd"][0, 0] == pytest.approx(math.sqrt(1e-6 + (d / 2) ** 2))
    assert L.tables["uncertainty_cd"][1, 1] == pytest.approx(1e-3)


def test_cli_snappy_passes_the_3d_options_through(monkeypatch, tmp_path):
    """`valvelut study snappy` hands the 3-D mesh options and the MPI ranks to compare_3d (wiring only:
    the 3-D runs themselves are in tests/pipeline/test_snappy.py and docs/cfd_fidelity.md section 5)."""
    from valvelut import cli

    seen = {}

    def fake(cfg, stroke, dp, **kw):
        seen.update(kw, stroke=stroke, dp=dp)
        return {"d_cd": 0.0, "d_force": 0.0, "cpu_ratio": 1.0, "force_lateral": None}

    monkeypatch.setattr(study, "compare_3d", fake)
    assert cli.main(["study", "snappy", "--stroke", "0.85", "--dp", "15", "--gap-level", "5", "--ring-margin", "0.4",
                     "--feature-level", "3", "--processes", "2", "--root", str(tmp_path), "--out",
                     str(tmp_path / "o.json")]) == 0
    assert seen["processes"] == 2 and seen["gap_level"] == 5 and seen["feature_level"] == 3
    assert seen["ring_margin"] == pytest.approx(0.4e-3) and seen["stroke"] == pytest.approx(0.85e-3)
    assert seen["body"] == "quarter" and seen["eccentricity"] == 0.0
    assert cli.main(["study", "snappy", "--body", "half", "--eccentricity", "0.1", "--root", str(tmp_path),
                     "--out", str(tmp_path / "o.json")]) == 0
    assert seen["body"] == "half" and seen["eccentricity"] == pytest.approx(0.1e-3)
    assert cli.main(["study", "snappy", "--surfaces", str(tmp_path), "--location", "1,2,-3",
                     "--root", str(tmp_path), "--out", str(tmp_path / "o.json")]) == 0
    assert seen["surfaces"] == str(tmp_path) and seen["surface_scale"] == 1e-3
    assert seen["body"] == "full"  # CAD surfaces are not assumed symmetric
    assert seen["location"] == pytest.approx((1e-3, 2e-3, -3e-3))
    assert cli.main(["study", "snappy", "--surfaces", str(tmp_path), "--location", "1,2"]) != 0


def test_snappy_refuses_an_eccentric_poppet_the_body_or_the_gap_cannot_hold(capsys):
    """One-line errors before anything is meshed: an eccentric poppet on the quarter body (its x = 0
    symmetry plane would be wrong), an eccentricity that takes more than half of the gap, a negative one."""
    from valvelut import cli

    for argv, msg in ((["--eccentricity", "0.1"], "breaks the quarter body's x = 0 symmetry"),
                      (["--body", "full", "--stroke", "0.1", "--eccentricity", "0.06"], "narrows the 0.0707 mm gap"),
                      (["--body", "half", "--eccentricity", "-0.1"], "must be finite and >= 0")):
        assert cli.main(["study", "snappy", *argv]) != 0
        err = capsys.readouterr().err.strip()
        assert msg in err and "\n" not in err, err


def test_time_mean_of_an_adjustable_time_step_series_is_weighted_by_time():
    """pimpleFoam's adjustable step samples a fast phase more densely than a slow one: the time mean
    (resampled on a uniform grid) is the true mean of the signal, the plain mean of the rows is not."""
    period = 1e-3
    t, tt = [0.0], 0.0
    while tt < 40 * period:  # fine steps in the first half of each period, coarse in the second
        tt += 2e-6 if (tt % period) < period / 2 else 2e-5
        t.append(tt)
    t = np.array(t)
    sig = 1.0 + 0.5 * np.sin(2 * np.pi * t / period)  # true time mean 1
    s = {"iteration": t, "flow_in": sig, "flow_out": sig, "p_in": np.full_like(t, 2.0), "p_out": np.zeros_like(t),
         "force_z": 3.0 * sig}
    assert abs(np.mean(sig) - 1.0) > 0.2  # the rows are biased toward the first half (sin > 0)
    tm = study.time_mean_stats(s)
    assert tm["means"]["flow_in"] == pytest.approx(1.0, abs=5e-3)
    assert tm["means"]["force_z"] == pytest.approx(3.0, abs=1.5e-2)
    assert 0 < tm["stats"]["flow"]["rel_sem"] < 0.05  # a finite, honest-sized error of the mean
    u = study.uniform_series(s)
    assert np.allclose(np.diff(u["time"]), u["time"][1] - u["time"][0])


def test_transient_settings_are_refused_before_any_case_runs(tmp_path):
    cfg = valvelut.config.load()
    for kw, word in (({"duration": 0.0}, "duration"), ({"duration": float("nan")}, "duration"),
                     ({"duration": 1e-3, "max_co": 0.0}, "max_co"), ({"duration": 1e-3, "ddt": "CrankNicolson"}, "ddt")):
        with pytest.raises(ValveLutError, match=word) as e:
            study.transient_study(cfg, [(0.3e-3, 6e5)], root=tmp_path / "r", **kw)
        assert "\n" not in str(e.value)
    with pytest.raises(ValveLutError, match="stroke and pressure drop"):
        study.transient_study(cfg, [(0.3e-3, -6e5)], 1e-3, root=tmp_path / "r")
    assert not (tmp_path / "r").exists()  # nothing run, nothing written


@pytest.mark.cfd
@pytest.mark.slow  # 25-40 s: the default run stays within 15 minutes (README)
def test_transient_laminar_time_mean_stays_on_the_steady_solution_where_one_exists(tmp_path):
    """A real pimpleFoam run on a small wedge at a low gap Reynolds number (~170), where the steady
    laminar iteration converges: started from that solution, the transient settles within 0.1 ms and
    its time mean stays on it: force within 0.5 %, Cd within 1.2 % (measured 0.12 % / 0.78 % on these
    1,530 cells: the transient solver's flux interpolation depends on the time step, SIMPLEC's on the
    relaxation, a discretisation difference of the coarse mesh that bounds what this comparison can
    resolve), with the time steps at the Courant limit asked for."""
    import json
    import re

    cfg = valvelut.config.apply_overrides(valvelut.config.load(), {
        "mesh.refinement": 0.5, "solver.turbulence": "laminar", "solver.max_iterations": 1500,
        "solver.min_iterations": 100, "solver.p_relative_tolerance": 0.01})  # a steady solution that keeps continuity
    data = study.transient_study(cfg, [(0.3e-3, 1e5)], 1e-3, max_co=1.0, root=tmp_path / "tr",
                                 out=tmp_path / "transient.json")
    (rec,) = data["points"]
    lam, tr = rec["steady_laminar"], rec["transient"]
    assert lam["status"] == "converged" and tr["status"] == "averaged"
    assert 100 < tr["re_gap"] < 250 and tr["sem_cd"] < 1e-3
    assert abs(rec["d_cd_steady_laminar"]) < 0.012 and abs(rec["d_force_steady_laminar"]) < 0.005
    assert rec["d_cd_steady_laminar"] == pytest.approx(lam["cd"] / tr["cd"] - 1.0, rel=1e-12)
    case = tmp_path / "tr" / "x0300um_dp01.0bar" / "transient"
    assert "pimpleFoam" in (case / "system" / "controlDict").read_text()
    assert "backward" in (case / "system" / "fvSchemes").read_text()
    assert "bounded" not in (case / "system" / "fvSchemes").read_text()
    solved = json.loads((case / "solve.json").read_text())
    assert solved["stop_rule"] == "time_mean" and solved["t_end"] == pytest.approx(1e-3, rel=1e-3)
    assert solved["t_start"] >= 0.2e-3  # the start from the steady fields is not averaged
    co = [float(v) for v in re.findall(r"Courant Number mean: \S+ max: (\S+)", (case / "log.pimpleFoam").read_text())]
    assert max(co[len(co) // 2:]) < 1.2 and np.median(co[len(co) // 2:]) > 0.8  # the step follows maxCo
    assert json.loads((tmp_path / "transient.json").read_text())["points"][0]["transient"]["cd"] == tr["cd"]
    png = study.plot_transient(data, tmp_path / "tr", tmp_path / "transient.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20_000


# ------------------------------------------------------------------ finer mesh, model form

def _fine_study(cfg, points):
    """A mesh study with refinements 4 / 2.83 / 2 (the table's mesh 2 the coarsest): ``points`` =
    {(stroke, dp): (cd per mesh, force per mesh)}."""
    recs = []
    for (x, dp), (cd, fa) in points.items():
        recs.append({"stroke": x, "pressure_drop": dp, "refinements": [4.0, 2 ** 1.5, 2.0],
                     "cells": [1600, 800, 400], "cd": study.gci(cd, [1, 1.41, 2]).as_dict(),
                     "force_axial": study.gci(fa, [1, 1.41, 2]).as_dict()})
    return {"refinements": [4.0, 2 ** 1.5, 2.0], "family": study.gci_family(cfg), "points": recs}


def test_attach_fine_mesh_floors_the_mesh_term_by_the_difference_from_the_finest_mesh():
    """Where a finer mesh shows the table's mesh further off than its GCI says, that difference is the
    mesh term (u_mesh = max(GCI/2, |dev|)); linear between studied strokes, nothing outside them."""
    cfg = valvelut.config.load()
    data = _fine_study(cfg, {(0.45e-3, 6e5): ([0.500, 0.501, 0.503], [100.0, 100.2, 100.1]),
                             (0.45e-3, 12e5): ([0.500, 0.501, 0.502], [100.0, 100.2, 100.3]),
                             (0.85e-3, 6e5): ([0.500, 0.504, 0.509], [100.0, 100.2, 100.1])})
    devs = study.fine_mesh_deviation(data, 2.0)
    assert [round(r["dev_cd"], 9) for r in devs] == [0.006, 0.004, 0.018]
    assert study.fine_mesh_deviation(data, 1.0) == []  # the table's mesh is not in the study
    u_cd, u_f = math.sqrt(1e-6 + 0.005 ** 2), math.sqrt(4e-6 + 0.005 ** 2)  # iterative and GCI/2 (0.5 %)
    pts = [_point(x, 6e5, u_cd=u_cd, u_force=u_f) | {"gci_cd": 0.01, "gci_force": 0.01}
           for x in (0.1e-3, 0.45e-3, 0.65e-3, 0.85e-3, 1.0e-3)]
    base = [p["uncertainty_cd"] for p in pts]
    assert study.attach_fine_mesh(pts, data, 2.0) == 3
    assert "mesh_dev_cd" not in pts[0] and "mesh_dev_cd" not in pts[4]  # outside 0.45..0.85 mm: GCI only
    assert pts[0]["uncertainty_cd"] == base[0] and pts[4]["uncertainty_cd"] == base[4]
    assert pts[1]["mesh_dev_cd"] == pytest.approx(0.006)  # the largest over dp at the stroke
    assert pts[2]["mesh_dev_cd"] == pytest.approx(0.012)  # halfway to 0.85 mm
    assert pts[3]["mesh_dev_cd"] == pytest.approx(0.018)
    # u^2 = 1e-6 (iterative) + (GCI/2)^2 before; the GCI half (0.005) is replaced by the larger dev
    assert pts[1]["uncertainty_cd"] == pytest.approx(math.sqrt(1e-6 + 0.006 ** 2))
    assert pts[3]["uncertainty_cd"] == pytest.approx(math.sqrt(1e-6 + 0.018 ** 2))
    # force: dev 0.1-0.3 % < GCI/2 = 0.5 %: the GCI stands
    assert pts[1]["mesh_dev_force"] == pytest.approx(0.003) and pts[1]["uncertainty_force"] == u_f


def _transient_study(cfg, terms, refinement=None, duration=5e-3):
    """A transient study record set: ``terms`` = [(stroke, dp, re, d_cd, d_force)]."""
    recs = [{"stroke": x, "pressure_drop": dp, "steady": {"re_gap": re_, "cd": 0.5}, "steady_laminar": {},
             "transient": {"cd": 0.5 / (1 + (dc or 0.0))}, "d_cd_steady": dc, "d_force_steady": df}
            for x, dp, re_, dc, df in terms]
    return {"points": recs, "family": study.gci_family(cfg), "cfd_hash": valvelut.config.cfd_hash(cfg),
            "refinement": float(refinement if refinement is not None else cfg["mesh"]["refinement"]),
            "duration": duration, "max_co": 1.0, "ddt": "backward"}


def test_attach_model_interpolates_the_model_form_term_in_log_reynolds():
    cfg = valvelut.config.load()
    data = _transient_study(cfg, [(0.55e-3, 4e5, 650.0, 0.023, -0.002), (0.25e-3, 4e5, 300.0, 0.007, -0.0006),
                                  (0.85e-3, 4e5, 1050.0, 0.0217, -0.008), (0.1e-3, 4e5, 110.0, None, None)])
    assert [t[0] for t in study.model_form_terms(data)] == pytest.approx([300.0, 650.0, 1050.0])  # sorted, unusable dropped
    pts = [dict(_point(0.5e-3, 6e5), re_gap=re_) for re_ in (100.0, 300.0, math.sqrt(300 * 650), 650.0, 5000.0)]
    pts.append(dict(_point(0.5e-3, 9e5), re_gap=None))
    assert study.attach_model(pts, data) == 5
    d = [p["model_cd"] for p in pts[:5]]
    assert d == pytest.approx([0.007, 0.007, 0.015, 0.023, 0.0217])  # constant beyond, log-Re midpoint halfway
    assert pts[3]["model_force"] == pytest.approx(0.002)
    assert pts[3]["uncertainty_cd"] == pytest.approx(math.sqrt(1e-6 + 0.023 ** 2 / 3))
    assert pts[3]["uncertainty_force"] == pytest.approx(math.sqrt(4e-6 + 0.002 ** 2 / 3))
    assert "model_cd" not in pts[5] and pts[5]["uncertainty_cd"] == 1e-3  # no Reynolds number: nothing known
    # two strokes at nearly the same Re (a check of the Re collapse): one node, the larger difference
    data["points"].append(_transient_study(cfg, [(0.35e-3, 9.5e5, 640.0, 0.017, -0.004)])["points"][0])
    terms = study.model_form_terms(data)
    assert [round(t[0]) for t in terms] == [300, round(math.sqrt(640 * 650)), 1050]
    assert terms[1][1:] == (0.023, 0.004)


def test_model_study_checks_and_merge(tmp_path):
    cfg = valvelut.config.load()
    a = _transient_study(cfg, [(0.55e-3, 4e5, 650.0, 0.023, -0.002)], duration=5e-3)
    b = _transient_study(cfg, [(0.25e-3, 4e5, 300.0, 0.007, -0.0006), (0.55e-3, 4e5, 650.0, 0.02, -0.001)],
                         duration=1e-3)
    m = study.merge_transient_studies([a, b], ["a.json", "b.json"])
    assert [(r["stroke"], r["duration"], r["source"]) for r in m["points"]] == [(0.25e-3, 1e-3, "b.json"),
                                                                               (0.55e-3, 5e-3, "a.json")]
    study.check_model_study(m, cfg, "m.json")
    import json
    import subprocess
    import sys

    (tmp_path / "a.json").write_text(json.dumps(a))
    (tmp_path / "b.json").write_text(json.dumps(b))
    r = subprocess.run([sys.executable, "-m", "valvelut.cli", "study", "merge", str(tmp_path / "a.json"),
                        str(tmp_path / "b.json"), "--out", str(tmp_path / "m.json")], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert "x=0.25 mm dp=4 bar: 1 ms from" in r.stdout and "x=0.55 mm dp=4 bar: 5 ms from" in r.stdout
    assert [p["duration"] for p in json.loads((tmp_path / "m.json").read_text())["points"]] == [1e-3, 5e-3]
    for bad, word in ((_transient_study(valvelut.config.apply_overrides(cfg, {"geometry.seat_diameter": 0.019}),
                                        [(0.55e-3, 4e5, 650.0, 0.02, 0.0)]), "geometry.seat_diameter"),
                      (_transient_study(cfg, [(0.55e-3, 4e5, 650.0, 0.02, 0.0)], refinement=1.0), "refinement"),
                      (_transient_study(cfg, [(0.55e-3, 4e5, 650.0, None, None)]), "no point"),
                      (_study_data(cfg), "not a transient study")):
        with pytest.raises(ValveLutError, match=word) as e:
            study.check_model_study(bad, cfg, "m.json")
        assert "\n" not in str(e.value) and str(e.value).startswith("m.json")
    with pytest.raises(ValveLutError, match="another valve"):
        study.merge_transient_studies([a, _transient_study(valvelut.config.apply_overrides(
            cfg, {"solver.turbulence": "laminar"}), [(0.1e-3, 4e5, 100.0, 0.0, 0.0)])], ["a.json", "c.json"])


def test_cli_lut_takes_the_finer_mesh_and_model_form_terms_from_the_valve_file(tmp_path):
    """`valvelut cfd lut` with a valve naming all four studies: mesh GCI, finer mesh, model form; the
    tables mesh_dev_* and model_* are in the LUT; a model study on another mesh is refused in one line."""
    import json
    import subprocess
    import sys

    cfg = valvelut.config.apply_overrides(valvelut.config.load(), {"sweep.strokes": [0.45e-3, 0.85e-3],
                                                                    "sweep.pressure_drops": [6e5, 12e5],
                                                                    "mesh.refinement": 2.0})
    (tmp_path / "studies").mkdir()
    (tmp_path / "studies" / "ms.json").write_text(json.dumps(_study_data(cfg, (2.0, 1.4, 1.0))))
    (tmp_path / "studies" / "fine.json").write_text(json.dumps(_fine_study(
        cfg, {(0.45e-3, 6e5): ([0.500, 0.501, 0.503], [100.0, 100.2, 100.1]),
              (0.85e-3, 6e5): ([0.500, 0.504, 0.509], [100.0, 100.2, 100.1])})))
    (tmp_path / "studies" / "model.json").write_text(json.dumps(_transient_study(
        cfg, [(0.55e-3, 4e5, 300.0, 0.01, 0.004), (0.85e-3, 4e5, 900.0, 0.02, 0.008)])))
    for key, f in (("mesh_study", "ms"), ("fine_mesh_study", "fine"), ("model_study", "model")):
        cfg["uncertainty"][key] = f"studies/{f}.json"
    cfg["uncertainty"]["path_study"] = ""
    valve = tmp_path / "v.toml"
    valvelut.config.write_valve(valve, cfg, ["test"])
    files = []
    for x in cfg["sweep"]["strokes"]:
        for dp, re_ in zip(cfg["sweep"]["pressure_drops"], (300.0, 900.0)):
            f = tmp_path / f"p{len(files)}.json"
            f.write_text(json.dumps(dict(_point(x, dp), re_gap=re_, turbulence="kOmegaSST")))
            files.append(str(f))
    out = tmp_path / "t.h5"
    cmd = [sys.executable, "-m", "valvelut.cli", "cfd", "lut", "--valve", str(valve), "--out", str(out), *files]
    r = subprocess.run(cmd, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    L = lutfile.read(out)
    np.testing.assert_allclose(L.tables["mesh_dev_cd"], [[0.006, 0.006], [0.018, 0.018]], rtol=1e-9)
    np.testing.assert_allclose(L.tables["model_cd"], [[0.01, 0.02], [0.01, 0.02]], rtol=1e-12)
    np.testing.assert_allclose(L.tables["model_force"], [[0.004, 0.008], [0.004, 0.008]], rtol=1e-12)
    gci = study.gci([1.0, 1.01, 1.04], [1, 1.4, 2]).gci[0]
    u_mesh = np.maximum(gci / 2, [[0.006], [0.018]])
    want = np.sqrt(1e-6 + u_mesh ** 2 + np.array([[0.01, 0.02]]) ** 2 / 3)
    np.testing.assert_allclose(L.tables["uncertainty_cd"], want, rtol=1e-9)
    for q in ("cd", "force"):  # the budget's terms add up to the total in quadrature
        b = lutfile.uncertainty_budget(L, q)
        assert list(b) == list(lutfile.UNCERTAINTY_TERMS)
        np.testing.assert_allclose(np.sqrt(sum(v ** 2 for v in b.values())), L.tables[f"uncertainty_{q}"], rtol=1e-9)
    np.testing.assert_allclose(lutfile.uncertainty_budget(L, "cd")["model form"], L.tables["model_cd"] / math.sqrt(3))
    # a model study on another mesh: refused in one line, nothing written
    (tmp_path / "studies" / "model.json").write_text(json.dumps(_transient_study(
        cfg, [(0.55e-3, 4e5, 300.0, 0.01, 0.004)], refinement=1.0)))
    out.unlink()
    r = subprocess.run(cmd, capture_output=True, text=True)
    assert r.returncode == 2 and "refinement" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert not out.exists()


def test_a_valve_naming_a_study_of_another_valve_is_refused_before_any_case_runs(tmp_path):
    """A valve copied from the reference one with another geometry but its studies still named:
    `valvelut run` (and snakemake on the Snakefile directly) stop at once with a one-line error
    naming the study key, instead of at the LUT step after the whole sweep."""
    import subprocess
    import sys

    cfg = valvelut.config.apply_overrides(valvelut.config.load(), {"geometry.seat_diameter": 0.019,
                                                                    "geometry.poppet_diameter": 0.026,
                                                                    "geometry.chamber_diameter": 0.038})
    valve = tmp_path / "v.toml"
    valvelut.config.write_valve(valve, cfg, ["test"])
    work = tmp_path / "work"
    work.mkdir()
    r = subprocess.run([sys.executable, "-m", "valvelut.cli", "run", "--valve", str(valve), "--directory", str(work),
                        "--cores", "1"], capture_output=True, text=True)
    assert r.returncode == 2, r.stdout + r.stderr
    assert "uncertainty.mesh_study" in r.stderr and "geometry.seat_diameter" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and not any(work.iterdir())
    r = subprocess.run([sys.executable, "-m", "snakemake", "--snakefile", str(valvelut.paths.checkout_root() / "Snakefile"), "-n",
                        "--directory", str(work), "--cores", "1", "--config", f"valve={valve}"],
                       capture_output=True, text=True, cwd=str(valvelut.paths.checkout_root()))
    assert r.returncode != 0 and "uncertainty.mesh_study" in r.stdout + r.stderr
    assert not (work / "results").exists()


def test_a_malformed_study_is_a_one_line_error_naming_its_key(tmp_path):
    import json

    cfg = valvelut.config.load()
    good = _transient_study(cfg, [(0.55e-3, 4e5, 650.0, 0.023, -0.002)])
    ms = _study_data(cfg)
    del ms["points"][0]["refinements"]
    cases = (("model_study", {**good, "points": [{**good["points"][0], "steady": "x"}]}, "AttributeError"),  # a record
             ("model_study", {**good, "refinement": "two"}, "ValueError"),  # not as the study wrote it
             ("mesh_study", ms, "KeyError"))
    for k, (key, bad, exc) in enumerate(cases):
        f = tmp_path / f"s{k}.json"
        f.write_text(json.dumps(bad))
        c = valvelut.config.apply_overrides(cfg, {})
        c["uncertainty"][key] = str(f)
        with pytest.raises(ValveLutError, match=rf"uncertainty\.{key} .*s{k}\.json: malformed study \({exc}") as e:
            study.uncertainty_studies(c)
        assert "\n" not in str(e.value)
