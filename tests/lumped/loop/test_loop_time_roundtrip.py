"""Time series round-trip through the closed loop (issue 25, item 1).

The data come from ``valvelut transient`` itself, run as a user would on the reference valve and its
committed table (a flow step at several phases inside a sampling interval, several sample rates, a ramp,
noise), written as the columns of a measured file (t_s, q_lpm, p_bar, x_mm) and fed to ``valvelut loop``.
With nothing changed nothing is found and the baseline is at the noise (normalised RMS <= 1.2), the
step's time inside its interval is found (``input_timing``), and an effect changed in the data is found
at its size within 20 %.
"""
from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from valvelut import cli


def transient_data(tmp_path, capsys, *args: str, noise: float = 0.0, seed: int = 0) -> str:
    """A measured time series made by ``valvelut transient ARGS`` (readings with relative noise)."""
    out = tmp_path / "transient.csv"
    assert cli.main(["transient", *args, "--out", str(out)]) == 0
    capsys.readouterr()
    rows = list(csv.DictReader(out.open()))
    rng = np.random.default_rng(seed)
    e = noise * rng.standard_normal((len(rows), 3))
    path = tmp_path / "measured.csv"
    with path.open("w") as f:
        f.write("t_s,q_lpm,p_bar,x_mm\n")
        for r, (eq, ep, ex) in zip(rows, e):
            f.write(f"{r['t_s']},{float(r['q_in_lpm']) * (1 + eq):.9g},{float(r['p_bar']) * (1 + ep):.9g},"
                    f"{float(r['x_mm']) * (1 + ex):.9g}\n")
    return str(path)


def loop(tmp_path, capsys, measured: str) -> dict:
    rep = tmp_path / "report.json"
    assert cli.main(["loop", "--measured", measured, "--report", str(rep)]) == 0
    capsys.readouterr()
    return json.loads(rep.read_text())


def test_the_issue_s_step_response_round_trips(tmp_path, capsys):
    """`valvelut transient --input step --q-lpm 20,30 --dt-out 5e-5` (the issue's data): before, a baseline
    of 1.76 % rms and 18 % max in p, and an effect "found"; now nothing, at the noise."""
    rep = loop(tmp_path, capsys, transient_data(tmp_path, capsys, "--input", "step", "--q-lpm", "20,30",
                                                "--dt-out", "5e-5"))
    assert rep["mode"] == "time"
    assert rep["selected"] is None and rep["unexplained"] is False, rep["selected_reason"]
    assert rep["baseline"]["p_max_pct"] < 0.05 and rep["baseline_norm_rms"] <= 1.2
    (step,) = rep["input_timing"]["steps"]
    assert step["t_step_s"] == pytest.approx(0.01, abs=0.05 * 5e-5)  # the step's own time


@pytest.mark.parametrize("dt,t_step", [
    pytest.param(5e-5, 0.0100125, marks=pytest.mark.slow),  # a quarter of the interval after a reading
    pytest.param(2e-5, 0.010011, marks=pytest.mark.slow),  # 0.55 of a faster logger's interval
    (1e-4, 0.01009),  # 0.9 of a slow logger's interval (the valve rings at ~7 kHz: 1.4 readings a period)
])
def test_a_step_between_two_readings_is_found_at_its_time(tmp_path, capsys, dt, t_step):
    rep = loop(tmp_path, capsys, transient_data(tmp_path, capsys, "--input", "step", "--q-lpm", "20,30",
                                                "--t-start", str(t_step), "--t-end", "0.03", "--dt-out", str(dt)))
    assert rep["selected"] is None and rep["unexplained"] is False, rep["selected_reason"]
    assert rep["baseline_norm_rms"] <= 1.2
    (step,) = rep["input_timing"]["steps"]
    assert step["t_step_s"] == pytest.approx(t_step, abs=0.05 * dt)
    assert step["between_s"][0] < t_step <= step["between_s"][1]


@pytest.mark.slow
def test_a_ramp_and_noise_find_nothing(tmp_path, capsys):
    rep = loop(tmp_path, capsys, transient_data(tmp_path, capsys, "--input", "ramp", "--q-lpm", "20,30",
                                                "--t-start", "0.0100137", "--t-ramp", "0.004", "--t-end", "0.03",
                                                "--dt-out", "5e-5", noise=0.002))
    assert rep["selected"] is None and rep["unexplained"] is False, rep["selected_reason"]
    assert rep["baseline_norm_rms"] <= 1.2
    assert "input_timing" not in rep  # a ramp is no jump between two readings: straight lines through them


@pytest.mark.slow
@pytest.mark.parametrize("seed", [1, 2])
def test_a_noisy_step_between_readings_finds_nothing(tmp_path, capsys, seed):
    rep = loop(tmp_path, capsys, transient_data(tmp_path, capsys, "--input", "step", "--q-lpm", "20,30",
                                                "--t-start", "0.0100311", "--t-end", "0.03", "--dt-out", "5e-5",
                                                noise=0.002, seed=seed))
    assert rep["selected"] is None and rep["unexplained"] is False, rep["selected_reason"]
    assert rep["baseline_norm_rms"] <= 1.2
    assert rep["input_timing"]["steps"][0]["t_step_s"] == pytest.approx(0.0100311, abs=0.2 * 5e-5)


def test_an_effect_in_a_step_between_readings_is_found_at_its_size(tmp_path, capsys):
    """The bench valve's damping is 30 N s/m, not the declared 50: found at its size, the step's phase
    found with it, the residual brought to the noise."""
    rep = loop(tmp_path, capsys, transient_data(tmp_path, capsys, "--input", "step", "--q-lpm", "20,30",
                                                "--t-start", "0.0100311", "--t-end", "0.03", "--dt-out", "5e-5",
                                                "--set", "damping.viscous=30", noise=0.002, seed=3))
    assert rep["selected"] == "damping" and rep["unexplained"] is False, rep["selected_reason"]
    assert rep["final_params"]["damping.viscous"] == pytest.approx(30.0, rel=0.2)
    assert rep["final_norm_rms"] <= 1.2
    assert rep["input_timing"]["steps"][0]["t_step_s"] == pytest.approx(0.0100311, abs=0.2 * 5e-5)


def test_static_data_made_by_simulate_round_trip_exactly(tmp_path, capsys):
    """p-Q data (no stroke column) and p-Q-x data of `valvelut simulate` come back with no error."""
    out = tmp_path / "sim.csv"
    assert cli.main(["simulate", "--q-lpm", ",".join(str(q) for q in range(10, 65, 5)), "--out", str(out)]) == 0
    capsys.readouterr()
    rows = list(csv.DictReader(out.open()))
    for cols in (("q_lpm", "p_bar"), ("q_lpm", "p_bar", "x_mm")):
        path = tmp_path / f"{len(cols)}.csv"
        path.write_text(",".join(cols) + "\n" + "".join(",".join(r[c] for c in cols) + "\n" for r in rows))
        rep = loop(tmp_path, capsys, str(path))
        assert rep["mode"] == "spring" and rep["selected"] is None, rep["selected_reason"]
        assert rep["baseline"]["p_max_pct"] < 1e-5  # the CSV's 8 digits
        if "x_mm" in cols:
            assert rep["baseline"]["x_max_pct"] < 1e-5
