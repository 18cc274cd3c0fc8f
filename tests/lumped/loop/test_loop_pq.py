"""The closed loop on pressure-flow data without a stroke column (a bench with no stroke sensor,
seed (b)'s characteristics): p alone is fitted, the stroke-reading effect is not a candidate, the
x figures are reported as absent (null), and the effects that act on p are still found."""
import json

import numpy as np

import pytest

from valvelut.lumped import effects as fx
from valvelut.lumped import synth
from valvelut.lumped.loop import run_loop
from valvelut.lumped.loop.report import jsonable
from valvelut.lumped.loop.summary import markdown_summary
from valvelut.lumped.measured import Measured, parse_csv

pytestmark = pytest.mark.valve("test-valve")

NOISE = 0.002




@pytest.fixture(scope="module")
def model(cfg):
    return synth.reynolds_table_model(cfg)


def recovered(rep, cfg, effect, size):
    s, k = fx.LIBRARY[effect].params[0].key.split(".")
    return (rep["final_params"][f"{s}.{k}"] - cfg[s][k]) / (size - cfg[s][k])


def p_only(data: Measured) -> Measured:
    """The same measurements with the stroke column dropped, read back through the CSV parser."""
    text = data.to_csv_text().splitlines()
    head = text[0].split(",")
    keep = [i for i, h in enumerate(head) if h != "x_mm"]
    body = "\n".join(",".join(r.split(",")[i] for i in keep) for r in text)
    d = parse_csv(body + "\n", "pq.csv")
    assert not d.has_x
    return d


def run_pq(cfg, model, effect=None, size=None, branches=False, mode="spring", seed=0):
    data, _ = synth.generate(cfg, model, effect, size, mode=mode, branches=branches, n=40, noise=NOISE, seed=seed)
    return run_loop(p_only(data), model, cfg, mode="auto")


@pytest.mark.parametrize("branches,effect,size", [
    (True, "dry_friction", 3.0),
    (False, "back_pressure", 3e10),
    (False, "preload_error", 160.0),
    (False, "spring_rate", 15000.0),  # before spring_rate was in the library: back_pressure, no warning
])
def test_pq_data_find_the_effect_on_p_alone(cfg, model, branches, effect, size):
    res = run_pq(cfg, model, effect, size, branches=branches)
    rep = res.report
    assert rep["mode"] == "spring" and "no stroke column" in rep["mode_reason"]
    assert rep["selected"] == effect, rep["selected_reason"]
    assert recovered(rep, cfg, effect, size) == pytest.approx(1.0, abs=0.2)
    assert rep["final_norm_rms"] < 1.3 and rep["baseline_norm_rms"] > 3
    assert rep["final"]["x_rms_pct"] is None and rep["noise"]["x_pct"] is None
    assert "stroke_offset" in {e["effect"] for e in rep["excluded"]}
    assert "stroke_offset" not in {c["effect"] for c in rep["candidates"]}
    # the report is valid JSON (no NaN) and its summary renders from the file, x shown as absent
    text = json.dumps(jsonable(rep), allow_nan=False)
    md = markdown_summary(json.loads(text))
    assert "| – |" in md and "nan" not in md


def test_pq_noise_only_selects_nothing(cfg, model):
    rep = run_pq(cfg, model, branches=True, seed=3).report
    assert rep["selected"] is None and rep["unexplained"] is False


def test_pq_time_series_identifies_the_capacity(cfg, model):
    data, _ = synth.generate(cfg, model, "entrained_air", 3e8, mode="time", noise=NOISE, seed=0)
    rep = run_loop(p_only(data), model, cfg, mode="auto").report
    assert rep["mode"] == "time" and rep["selected"] == "entrained_air", rep["selected_reason"]
    assert recovered(rep, cfg, "entrained_air", 3e8) == pytest.approx(1.0, abs=0.2)
    assert "stroke overshoot" not in rep["selected_reason"]


def test_pq_cli_writes_report_plots_and_summary(tmp_path):
    """What a user does: a p-Q loop of the reference valve (here made by `valvelut synth` and the
    stroke column dropped) through `valvelut loop` with its defaults."""
    from valvelut.cli import main

    full = tmp_path / "full.csv"
    assert main(["synth", "--effect", "dry_friction", "--size", "6", "--branches", "--n", "16",
                 "--out", str(full)]) == 0
    rows = full.read_text().splitlines()
    drop = rows[0].split(",").index("x_mm")
    csv = tmp_path / "pq.csv"
    csv.write_text("\n".join(",".join(c for j, c in enumerate(r.split(",")) if j != drop) for r in rows) + "\n")
    rep_path, md = tmp_path / "rep.json", tmp_path / "s.md"
    assert main(["loop", "--measured", str(csv), "--report", str(rep_path), "--plots", str(tmp_path / "pl"),
                 "--summary", str(md)]) == 0
    rep = json.loads(rep_path.read_text())
    assert rep["selected"] == "dry_friction" and rep["final"]["x_rms_pct"] is None
    assert all(r["x_mm"] is None for r in rep["per_point"])
    assert "| – |" in md.read_text() and "nan" not in md.read_text()
    assert (tmp_path / "pl" / "residuals.png").stat().st_size > 10_000


@pytest.mark.parametrize("effect,size", [("leakage", 3.3e-11), ("viscosity", 40e-6)])
def test_pq_effects_that_show_mainly_in_the_stroke_are_named_not_confidently_wrong(cfg, model, effect, size):
    """Leakage and viscosity move the stroke of a spring valve (6 % / 4 % rms in x) far more than its
    pressure (0.3-0.4 %): on p alone a small preload change fits as well. The loop may then pick any
    of them, but must name the true one as not distinguishable (and say where to measure)."""
    rep = run_pq(cfg, model, effect, size).report
    assert rep["unexplained"] is False
    if rep["selected"] != effect:
        assert effect in (rep.get("ambiguous_with") or []) + (rep.get("also_consistent") or []), rep["selected_reason"]
        assert "Not distinguishable" in rep["selected_reason"]


def test_a_hysteresis_test_logged_in_time_order_without_direction_column_finds_the_friction(tmp_path, cfg, model):
    """Rows in the order a bench logs them (flow up, then down), no direction column: the loop takes the
    branches from the row order, says so in the report, and finds the friction from the loop."""
    data, _ = synth.generate(cfg, model, "dry_friction", 4.0, branches=True, n=21, noise=NOISE, seed=2)
    up = np.flatnonzero(data.direction == "up")
    dn = np.flatnonzero(data.direction == "down")
    order = np.concatenate([up[np.argsort(data.q[up])], dn[np.argsort(-data.q[dn])]])
    lines = ["q_lpm,p_bar,x_mm"] + [f"{data.q[i] / 1.6666666666666667e-05:.6g},{data.p[i] / 1e5:.6g},"
                                    f"{data.x[i] * 1e3:.6g}" for i in order]
    d = parse_csv("\n".join(lines) + "\n", "bench.csv")
    rep = run_loop(d, model, cfg, mode="auto").report
    assert rep["data"]["has_branches"] and any("row order" in n for n in rep["data"]["notes"])
    assert rep["selected"] == "dry_friction"
    assert recovered(rep, cfg, "dry_friction", 4.0) == pytest.approx(1.0, abs=0.2)
    assert "row order" in markdown_summary(rep)
