"""``valvelut loop`` on a network valve (issue 23 item 3): which named part's parameter explains a residual.

Round trips on data made by the thrust regulator network itself (cases/thrust_regulator.toml, steady points over
the inlet pressure): at its own parameters nothing is claimed; with one undeclared change (the adjusting spring's
preload +2 %, the filter clogged to 60 % of its area, the diaphragm's friction 30 -> 45 N on an up/down data set)
that parameter is found at its size, the error after ~0 (noise-free) and within the noise at 0.2 % noise (the
seed's instruments); ``--candidates`` restricts the search; a bad CSV is one line and exit 2.
"""
from __future__ import annotations

import argparse
import json

import numpy as np
import pytest

from valvelut import config, paths
from valvelut.cli import main
from valvelut.lumped.network import commands as netcommands
from valvelut.lumped.network import netdata, netloop, steady

VALVE = str(paths.cases_dir() / "thrust_regulator.toml")
COLS = ("p_out1_bar", "p_branch_bar", "x_diaphragm_mm", "x_control_element_mm", "q_control_lpm")
SCALE = {"p": 1e5, "q": 1.0 / 60000.0, "x": 1e-3}
INLET = np.linspace(28.0, 56.0, 8)  # bar gauge: the regulating range (the control element free)


def network(sets=()):
    cfg = config.load(VALVE, list(sets))
    args = argparse.Namespace(valve=VALVE, lut=None, model="lut", clamp=False, fill=None)
    return netcommands.load_network(args, cfg)


@pytest.fixture(scope="module")
def net():
    return network()


def synth(sets=(), branches=("none",), cols=COLS, noise=0.0, seed=3, inlet=INLET) -> str:
    """A measured CSV made by the regulator with ``sets`` applied (each branch swept in its direction)."""
    n = network(sets)
    rng = np.random.default_rng(seed)
    head = ["p_supply_bar", *cols] + (["direction"] if branches != ("none",) else [])
    lines = [",".join(head)]
    for br in branches:
        guess = None
        for p in (inlet if br != "down" else inlet[::-1]):
            n.set_signal("supply", p * 1e5)
            st = steady.solve(n, branch=["none", br], guess=guess)
            assert st.status == "open"
            guess = st.y
            vals = [st.out[c.rsplit("_", 1)[0]] / SCALE[c[0]] for c in cols]
            vals = [v * (1.0 + noise * rng.standard_normal()) for v in vals]
            lines.append(",".join([f"{p:.6g}"] + [f"{v:.10g}" for v in vals] + ([br] if br != "none" else [])))
    return "\n".join(lines) + "\n"


def loop(net, text, names=None, accuracy=0.002):
    data = netdata.parse(text, net, "supply", "<test>")
    return netloop.run(net, data, accuracy, names).report


def test_declared_model_claims_nothing(net):
    rep = loop(net, synth())
    assert rep["selected"] is None and rep["final_params"] == {}
    assert rep["baseline"]["rms_pct"] < 1e-5 and rep["final"]["rms_pct"] < 1e-5
    assert not rep["unexplained"]
    gen = rep["candidates_generated"]
    # generated from the network: every moving part's spring, every orifice's area / Cd, a leak per node
    for key in ("diaphragm.spring.preload", "diaphragm.spring.stiffness", "control_element.spring.preload",
                "filter.area", "filter.discharge_coefficient", "orifice2.area", "sensing_valve.discharge_coefficient",
                "inlet_line.local_loss", "leak_out1.area", "leak_sense.area", "leak_piston_back.area"):
        assert key in gen
    assert "sensing_valve.area" not in gen  # an orifice opened by a part: no fixed area
    assert not any(k.startswith("leak_supply") or k.startswith("leak_ambient") for k in gen)  # tanks leak nowhere
    assert len(gen) == 29
    excluded = {e["effect"]: e["reason"] for e in rep["excluded"]}
    assert "does not feel friction" in excluded["diaphragm.friction.static"]  # no up/down branches in these data
    assert "steady" in excluded["diaphragm.damping.viscous"]
    assert "lut_orifice" in excluded["control (lut_orifice)"]
    assert rep["n_points"] == 8 and rep["n_residuals"] == 40


def test_preload_error_found_in_full_search(net):
    true = 1200.5 * 1.02
    rep = loop(net, synth([f"diaphragm.spring.preload={true}"]))
    assert rep["selected"] == "diaphragm.spring.preload"
    assert rep["final_params"]["diaphragm.spring.preload"] == pytest.approx(true, rel=1e-4)
    assert rep["baseline"]["rms_pct"] > 1.0  # 1.41 %: the set point moved by 24 N / A_eff = 0.28 bar
    assert rep["baseline"]["columns"]["p_out1_bar"]["rms_bar"] == pytest.approx(0.369, rel=0.02)
    assert rep["final"]["rms_pct"] < 1e-4
    assert "diaphragm.spring.preload = 1225 N" in rep["explanation"]
    # the sense line's divider moves the set point too: fitted, and not better than the preload
    assert rep["runner_up"] is not None and rep["runner_up"] != rep["selected"]


def test_clogged_filter_found_where_its_inlet_is_measured(net):
    cols = COLS + ("p_filter_in_bar",)
    names = ["inlet_line.local_loss", "filter.area", "filter.discharge_coefficient", "leak_branch.area"]
    rep = loop(net, synth(["filter.area=0.72e-4"], cols=cols), names)
    assert rep["selected"] == "filter.area"
    assert rep["final_params"]["filter.area"] == pytest.approx(0.72e-4, rel=1e-4)
    assert rep["final"]["rms_pct"] < 1e-4
    # Cd and area of one orifice act only as their product: named as indistinguishable, the area claimed
    assert rep["ambiguous_with"] == ["filter.discharge_coefficient"]
    fits = {c["effect"]: c for c in rep["candidates"]}
    assert fits["inlet_line.local_loss"]["delta_chi2"] < 0.99 * fits["filter.area"]["delta_chi2"]


def test_clogged_filter_without_its_inlet_is_ambiguous_with_the_inlet_line(net):
    """Only p_branch reads the loss ahead of the branch: the line's local loss fits as well as the filter."""
    rep = loop(net, synth(["filter.area=0.72e-4"]), ["filter.area", "inlet_line.local_loss"])
    # the same fit: the first generated of the two is claimed (file order: the line before the filter), the other
    # named as indistinguishable, at its true size
    assert rep["selected"] == "inlet_line.local_loss"
    assert rep["ambiguous_with"] == ["filter.area"]
    assert "indistinguishable on these data from filter.area" in rep["selected_reason"]
    fits = {c["effect"]: c for c in rep["candidates"]}
    assert fits["filter.area"]["value"] == pytest.approx(0.72e-4, rel=1e-4)
    assert fits["filter.area"]["chi2"] < 1e-6 and rep["final"]["rms_pct"] < 1e-4


def test_friction_found_on_up_down_data_with_noise(net):
    text = synth(["diaphragm.friction.static=45", "diaphragm.friction.dynamic=45"], ("up", "down"),
                 inlet=np.linspace(28.0, 56.0, 6), noise=0.002)
    rep = loop(net, text, ["diaphragm.friction.static", "diaphragm.spring.preload", "filter.area"])
    assert rep["selected"] == "diaphragm.friction.static"
    assert rep["final_params"]["diaphragm.friction.static"] == pytest.approx(45.0, rel=0.03)
    assert not rep["unexplained"] and rep["final_norm_rms"] < 1.2  # within the noise
    assert rep["baseline_norm_rms"] > 3.0
    unc = rep["final_params_uncertainty"]["diaphragm.friction.static"]
    assert unc["ci95"][0] < 45.0 < unc["ci95"][1]


def test_candidates_restrict_the_question(net):
    """Asked only about parts that do not explain the friction residual: nothing is claimed."""
    text = synth(["diaphragm.friction.static=45", "diaphragm.friction.dynamic=45"], ("up", "down"),
                 inlet=np.linspace(30.0, 54.0, 4))
    rep = loop(net, text, ["filter.area", "diaphragm.spring.stiffness"])
    assert sorted(c["effect"] for c in rep["candidates"]) == ["diaphragm.spring.stiffness", "filter.area"]
    assert all(c["fitted"] for c in rep["candidates"])  # the named ones are all fitted in full
    assert rep["candidates_asked"] == ["filter.area", "diaphragm.spring.stiffness"]
    assert rep["selected"] is None and rep["unexplained"]
    assert "no single named parameter explains it" in rep["selected_reason"]


def write(tmp_path, text, name="m.csv"):
    p = tmp_path / name
    p.write_text(text)
    return str(p)


def test_cli_report_and_plots(tmp_path, capsys):
    text = synth(["diaphragm.friction.static=45", "diaphragm.friction.dynamic=45"], ("up", "down"),
                 cols=("p_out1_bar", "x_diaphragm_mm"), inlet=np.linspace(30.0, 54.0, 4))
    csv = write(tmp_path, text)
    rc = main(["loop", "--valve", VALVE, "--measured", csv, "--candidates",
               "diaphragm.friction,diaphragm.spring.preload", "--report", str(tmp_path / "r.json"),
               "--plots", str(tmp_path / "plots")])
    out = capsys.readouterr().out
    assert rc == 0
    assert "the residual is explained by diaphragm.friction.static = 45 N (declared 30 N; error" in out
    rep = json.loads((tmp_path / "r.json").read_text())
    assert rep["selected"] == "diaphragm.friction.static" and rep["mode"] == "network-steady"
    for key in ("baseline", "final", "candidates", "excluded", "selected_reason", "final_params", "noise",
                "thresholds", "points", "inputs", "plots"):
        assert key in rep
    assert rep["points"][0]["p_out1_bar"] > 0 and "p_out1_model0_bar" in rep["points"][0]
    assert sorted(p.rsplit("/", 1)[-1] for p in rep["plots"]) == ["p_out1_bar.png", "residuals.png",
                                                                 "x_diaphragm_mm.png"]


def one_line_exit2(capsys, argv, *words):
    rc = main(argv)
    err = capsys.readouterr().err.strip()
    assert rc == 2
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    for w in words:
        assert w in err, err
    return err


@pytest.mark.parametrize("text,words", [
    ("p_supply_bar,p_out_bar\n40,20\n", ("unknown column 'p_out_bar'", "valid:", "p_out1_bar", "x_diaphragm_mm")),
    ("p_out1_bar,x_diaphragm_mm\n20,0.3\n", ("missing the input column p_supply_bar",)),
    ("p_supply_bar\n40\n", ("no measured column",)),
    ("p_supply_bar,p_out1_bar\n40,abc\n", ("line 2", "p_out1_bar", "not a number")),
    ("p_supply_bar,p_out1_bar\n40,nan\n", ("not a finite number",)),
    ("p_supply_bar,p_out1_bar,t_s\n40,20,0\n", ("t_s", "steady")),
    ("p_supply_bar,x_diaphragm_mm\n40,300\n", ("outside the stops of diaphragm", "looks like um")),
    ("p_supply_bar,p_out1_bar\n4000000,20\n", ("looks like Pa",)),
    ("p_supply_bar,p_out1_bar,direction\n40,20,sideways\n", ("not up or down",)),
    ("p_supply_bar,p_out1_bar,p_out1_bar\n40,20,20\n", ("appears twice",)),
])
def test_bad_csv_is_one_line(tmp_path, capsys, text, words):
    one_line_exit2(capsys, ["loop", "--valve", VALVE, "--measured", write(tmp_path, text)], *words)


def test_bad_candidates_and_options_are_one_line(tmp_path, capsys):
    csv = write(tmp_path, "p_supply_bar,p_out1_bar\n40,20.7\n50,20.8\n")
    base = ["loop", "--valve", VALVE, "--measured", csv]
    one_line_exit2(capsys, base + ["--candidates", "nozzle.area"], "not a candidate parameter", "filter.area")
    one_line_exit2(capsys, base + ["--candidates", "diaphragm.damping.viscous"], "damping does not act")
    one_line_exit2(capsys, base + ["--candidates", "diaphragm.friction.static"], "does not feel friction")
    one_line_exit2(capsys, base + ["--effects", "dry_friction"], "--effects", "--candidates")
    # the relief valve keeps its own loop: --candidates is for a network's parts
    one_line_exit2(capsys, ["loop", "--measured", csv, "--candidates", "poppet.spring.preload"], "--effects")


def test_column_names_follow_the_network(net):
    inputs, meas = netdata.valid_columns(net)
    assert set(inputs) == {"p_supply_bar", "p_ambient_bar"}
    assert {"p_out1_bar", "p_sense_bar", "q_filter_lpm", "q_feedback[0]_lpm", "x_diaphragm_mm"} <= set(meas)
    assert "p_feedback.1_bar" not in meas  # a pipe's inner node is not a column
    d = netdata.parse("# a comment\np_supply_bar,p_out1_bar,p_ambient_bar\n50,20.8,0.1\n40,20.7,0\n", net, "supply")
    assert [c.name for c in d.inputs] == ["p_supply_bar", "p_ambient_bar"]
    assert d.inputs[0].values.tolist() == [40e5, 50e5] and d.rows.tolist() == [4, 3]  # sorted, lines kept
    assert d.measured[0].key == "p_out1" and not d.has_branches


def test_flow_driven_network(capsys, tmp_path):
    """A flow source as the input (cases/damped_relief.toml, q_supply_lpm): a preload error 285 -> 290 N."""
    valve = str(paths.cases_dir() / "damped_relief.toml")
    cfg = config.load(valve, ["cone.spring.preload=290"])
    n = netcommands.load_network(argparse.Namespace(valve=valve, lut=None, model="lut", clamp=False, fill=None), cfg)
    lines, guess = ["q_supply_lpm,p_inlet_bar,x_cone_mm"], None
    for q in (10.0, 25.0, 40.0, 55.0):
        n.set_signal("supply", q / 60000.0)
        st = steady.solve(n, guess=guess)
        guess = st.y
        lines.append(f"{q:g},{st.out['p_inlet'] / 1e5:.10g},{st.out['x_cone'] * 1e3:.10g}")
    csv = write(tmp_path, "\n".join(lines) + "\n")
    rc = main(["loop", "--valve", valve, "--measured", csv, "--candidates",
               "cone.spring.preload,cone.spring.stiffness,leak_inlet.area"])
    out = capsys.readouterr().out
    assert rc == 0
    assert "the residual is explained by cone.spring.preload = 290 N (declared 285 N; error 1.3" in out
    # the flow source is the input here: a pressure column for it does not exist
    one_line_exit2(capsys, ["loop", "--valve", valve, "--measured", write(tmp_path, "p_supply_bar,p_inlet_bar\n1,8\n",
                                                                          "b.csv")],
                   "unknown column 'p_supply_bar'", "q_supply_lpm")
