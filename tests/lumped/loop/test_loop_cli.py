"""`valvelut loop` / `valvelut synth` command line: report contract, plots, fitted valve, errors."""
import json
import subprocess
import sys

import pytest

from valvelut import config
from valvelut.cli import main
from valvelut import lutfile
from conftest import SEED_DATA

SEED = str(SEED_DATA / "prv_static_dalla_vedova.csv")


def run(*args):
    return subprocess.run([sys.executable, "-m", "valvelut.cli", *args], capture_output=True, text=True)


def test_synth_loop_simulate_round_trip(tmp_path, capsys):
    csv = tmp_path / "bench.csv"
    assert main(["synth", "--model", "analytic", "--effect", "back_pressure", "--size", "3e10", "--n", "30",
                 "--out", str(csv)]) == 0
    truth = json.loads(capsys.readouterr().out)
    assert truth["effect"] == "back_pressure"
    rep_path, plots, valve = tmp_path / "r" / "report.json", tmp_path / "plots", tmp_path / "fitted.toml"
    assert main(["loop", "--measured", str(csv), "--model", "analytic", "--report", str(rep_path), "--plots",
                 str(plots), "--write-valve", str(valve)]) == 0
    out = capsys.readouterr().out
    assert "selected: back_pressure" in out
    rep = json.loads(rep_path.read_text())
    assert rep["selected"] == "back_pressure" and rep["unexplained"] is False
    assert {"baseline", "candidates", "selected", "final", "unexplained"} <= set(rep)
    assert (plots / "residuals.png").stat().st_size > 10000
    assert (plots / "characteristic.png").stat().st_size > 10000
    assert not list(tmp_path.rglob(".*tmp*"))  # no temporary files left
    fitted = config.load(valve)
    assert fitted["outlet"]["line_resistance"] == pytest.approx(3e10, rel=0.2)
    # simulate runs the fitted valve like any other
    assert main(["simulate", "--valve", str(valve), "--model", "analytic", "--q-lpm", "20,40"]) == 0
    sim = capsys.readouterr().out.splitlines()
    assert sim[0].startswith("q_lpm,p_bar,x_mm") and len(sim) == 3


def test_seed_table_auto_detects_held_stroke(tmp_path, capsys):
    rep_path = tmp_path / "rep.json"
    assert main(["loop", "--measured", SEED, "--model", "analytic", "--report", str(rep_path)]) == 0
    rep = json.loads(rep_path.read_text())
    assert rep["mode"] == "held-stroke"
    assert {e["effect"] for e in rep["excluded"]} >= {"preload_error", "dry_friction"}
    assert rep["criterion"] == "LOO" and "final_loo" in rep


@pytest.mark.parametrize("body,needle", [
    ("q_lpm,p_bar,x_mm\n10,8,0.3\n20,abc,0.4\n", "line 3: column p_bar: 'abc'"),
    ("q_lpm,x_mm\n10,0.3\n", "missing column p_bar"),
    ("q_lpm,p_bar,x_mm\n10,-8,0.3\n", "column p_bar: -8 is negative"),
])
def test_bad_measured_file_one_line_exit_2_no_report(tmp_path, body, needle):
    csv = tmp_path / "bad.csv"
    csv.write_text(body)
    rep = tmp_path / "rep.json"
    r = run("loop", "--measured", str(csv), "--model", "analytic", "--report", str(rep))
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0] and str(csv) in lines[0]
    assert "Traceback" not in r.stderr
    assert not rep.exists()


def test_mode_flag_and_errors(tmp_path):
    pq = tmp_path / "pq.csv"
    pq.write_text("q_lpm,p_bar\n10,8.4\n30,10.2\n50,12.1\n")
    r = run("loop", "--measured", str(pq), "--model", "analytic", "--mode", "held-stroke")
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "x_mm" in r.stderr
    r = run("loop", "--measured", SEED, "--model", "analytic", "--mode", "time")
    assert r.returncode == 2 and "t_s" in r.stderr
    r = run("loop", "--measured", SEED, "--model", "analytic", "--effects", "gremlins")
    assert r.returncode == 2 and "gremlins" in r.stderr
    r = run("loop", "--measured", str(tmp_path / "none.csv"), "--model", "analytic")
    assert r.returncode == 2 and "none.csv" in r.stderr


def _lut_points(cfg, failed=()):
    import math

    from valvelut.lumped import synth

    m = synth.reynolds_table_model(cfg)
    a_seat = math.pi * cfg["geometry"]["seat_diameter"] ** 2 / 4
    pts = []
    for i, x in enumerate(cfg["sweep"]["strokes"]):
        for j, dp in enumerate(cfg["sweep"]["pressure_drops"]):
            cd, cf = m.coefficients(x, dp)
            q = float(m.flow(x, dp))
            fa = cf * dp * a_seat
            st = "failed" if (i, j) in failed else "converged"
            pts.append({"stroke": x, "pressure_drop": dp, "pressure_drop_actual": dp, "flow_rate": q,
                        "flow_imbalance": 0.0, "cd": float("nan") if st == "failed" else cd, "force_axial": fa,
                        "force_pressure": fa, "force_viscous": 0.0, "flow_force": dp * a_seat - fa,
                        "jet_angle": 69.0, "p_min": 0.0, "status": st, "converged": st != "failed",
                        "iterations": 100, "wall_time": 1.0, "cells": 1000, "residual_p": 1e-5, "residual_U": 1e-5,
                        "spread_flow": 0.0, "spread_force": 0.0, "spread_cd": 0.0, "uncertainty_cd": 0.01,
                        "uncertainty_force": 0.02, "turbulence": "laminar",
                        "re_gap": 2 * q / (math.pi * cfg["geometry"]["seat_diameter"] * 25e-6)})
    return pts


def test_loop_on_a_lut_file_with_holes(tmp_path, capsys):
    from valvelut.pipeline import lut as L
    from support.analytic import OLD_SWEEP

    cfg = config.load(overrides=OLD_SWEEP)  # a grid inside the synthetic model's 1..40 bar (the reference before issue 21)
    path = tmp_path / "t.h5"
    L.write(path, _lut_points(cfg, failed=[(5, 0)]), cfg, {"openfoam_version": "test", "command": "pytest"})
    csv = tmp_path / "held.csv"
    csv.write_text("q_lpm,p_bar,x_mm\n20,9.0,0.42\n30,10.5,0.5\n40,11.5,0.58\n50,12.5,0.66\n")
    r = run("loop", "--measured", str(csv), "--lut", str(path))
    assert r.returncode == 2 and "fill" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    rep = tmp_path / "rep.json"
    assert main(["loop", "--measured", str(csv), "--lut", str(path), "--fill", "nearest", "--report", str(rep)]) == 0
    out = json.loads(rep.read_text())
    assert out["mode"] == "held-stroke" and out["lut_filled_points"]
    assert out["noise"]["model_cd_pct"] == pytest.approx(1.0)  # the table's uncertainty_cd
    # a smooth surface through the CFD points instead of interpolating each one
    assert main(["loop", "--measured", str(csv), "--lut", str(path), "--fill", "nearest", "--smooth-lut",
                 "--report", str(rep)]) == 0
    sm = json.loads(rep.read_text())["lut_smoothing"]
    assert sm["degree"] in (1, 2, 3) and sm["points"] == len(cfg["sweep"]["strokes"]) * len(cfg["sweep"]["pressure_drops"]) - 1 and sm["cd_rms_rel_residual_pct"] < 5
    assert sm["degree_loo_chi2_per_point"][str(sm["degree"])] == min(sm["degree_loo_chi2_per_point"].values())


def test_seed_table_with_the_reference_lut(tmp_path):
    """The committed reference run (reports/loop_dalla_vedova): held stroke; the stroke offset is the
    effect the data point to (selected, or the best partial candidate when the table leaves a residual
    it cannot explain - then the report says unexplained, never a confident wrong answer)."""
    valve = lutfile.read(config.REFERENCE_LUT, allow_holes=True).valve  # the committed table: it must be there
    assert valve["geometry"] == config.load()["geometry"], "the committed reference LUT is of another geometry"
    rep_path = tmp_path / "rep.json"
    assert main(["loop", "--measured", SEED, "--fill", "linear", "--report", str(rep_path)]) == 0
    rep = json.loads(rep_path.read_text())
    assert rep["mode"] == "held-stroke"
    top = rep["candidates"][0]
    assert top["effect"] == "stroke_offset"
    assert rep["selected"] == "stroke_offset" or (rep["selected"] is None and rep["unexplained"]
                                                   and rep["best_partial"] == "stroke_offset")
    assert 0.12e-3 < top["params"]["sensor.stroke_offset"] < 0.22e-3
    assert rep["flow_area_check"]["zero_flow_stroke_mm"] == pytest.approx(0.172, abs=0.005)
    assert top["p_max_pct"] < rep["baseline"]["p_max_pct"] / 3
