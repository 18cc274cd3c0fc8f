"""Closed loop on synthetic data with an undeclared effect (model + one effect + 0.2 % noise).

For each effect of the library: the loop selects it, recovers its size within 20 % and brings
the error down to the noise; noise-only data select nothing; effects outside the library (a Cd
scale error, a flow-meter gain error) are reported as unexplained. Static data with and without
branches, and held-stroke (orifice) data. Time series: tests/lumped/loop/test_loop_time.py.
"""
import json

import numpy as np
import pytest

from valvelut.lumped import effects as fx
from valvelut.lumped import steady, synth
from valvelut.lumped.loop import run_loop, thresholds
from valvelut.lumped.loop.report import jsonable
from valvelut import config

pytestmark = pytest.mark.valve("test-valve")

NOISE = 0.002


# a fixed test valve (independent of the reference valve's evolving choices)


@pytest.fixture(scope="module")
def model(cfg):
    # a LUT-type model built from analytic arrays with a Reynolds-dependent Cd (the CFD table may not exist yet)
    return synth.reynolds_table_model(cfg)


def run(cfg, model, effect=None, size=None, mode="spring", branches=False, truth_set=(), n=40, seed=0,
        truth_model=None):
    data, _ = synth.generate(cfg, truth_model or model, effect, size, truth_set=truth_set, mode=mode,
                             branches=branches, n=n, noise=NOISE, seed=seed)
    return run_loop(data, model, cfg, mode="auto")


def recovered(rep, cfg, effect, size):
    """Fitted size / true size of the effect (its change from the declared value)."""
    key = fx.LIBRARY[effect].params[0].key
    s, k = key.split(".")
    declared = cfg[s][k]
    fitted = rep["final_params"][key]
    return (fitted - declared) / (size - declared)


CASES = [
    # mode, branches, effect, true value of its parameter (SI)
    ("spring", False, "back_pressure", 3e10),
    ("spring", False, "stroke_offset", 0.03e-3),
    ("spring", False, "preload_error", 160.0),
    ("spring", False, "spring_rate", 15000.0),
    ("spring", True, "spring_rate", 6000.0),
    ("spring", False, "leakage", 3.3e-11),
    ("spring", False, "viscosity", 40e-6),
    ("spring", True, "dry_friction", 3.0),
    ("spring", True, "back_pressure", 3e10),
    ("spring", True, "stroke_offset", -0.02e-3),
    ("held-stroke", False, "stroke_offset", 0.03e-3),
    ("held-stroke", False, "back_pressure", 3e10),
    ("held-stroke", False, "leakage", 3.3e-11),
    ("held-stroke", False, "viscosity", 40e-6),
]


@pytest.mark.parametrize("mode,branches,effect,size", CASES)
def test_loop_finds_the_undeclared_effect(cfg, model, mode, branches, effect, size):
    res = run(cfg, model, effect, size, mode=mode, branches=branches)
    rep = res.report
    assert rep["mode"] == mode  # auto detection
    assert rep["selected"] == effect, rep["selected_reason"]
    assert rep["unexplained"] is False
    assert recovered(rep, cfg, effect, size) == pytest.approx(1.0, abs=0.2)
    # error brought down to the noise: the residual left is consistent with the estimated noise
    assert rep["final_norm_rms"] < 1.3
    assert rep["final"]["p_rms_pct"] <= 1.3 * rep["noise"]["p_pct"]
    if mode == "spring":
        assert rep["final"]["x_rms_pct"] <= 1.3 * rep["noise"]["x_pct"]
    # and the error before was well above it
    assert rep["baseline_norm_rms"] > 3
    # the report names the signature that pointed to it
    win = rep["candidates"][0]
    assert win["effect"] == effect and win["signature_match"] > 0.3 and win["signature"]


@pytest.mark.parametrize("mode,branches", [("spring", False), ("spring", True), ("held-stroke", False)])
@pytest.mark.parametrize("seed", [0, 1])
def test_noise_only_selects_nothing(cfg, model, mode, branches, seed):
    rep = run(cfg, model, mode=mode, branches=branches, seed=seed).report
    assert rep["selected"] is None and rep["unexplained"] is False
    assert rep["final"] == rep["baseline"]
    # the noise estimated from the data is the 0.2 % put in (p in held-stroke mode carries Q and x noise too)
    assert 0.6 * 100 * NOISE < rep["noise"]["x_pct"] < 1.6 * 100 * NOISE


@pytest.mark.parametrize("mode,branches", [("spring", False), ("spring", True), ("held-stroke", False)])
def test_cd_scale_error_is_unexplained(cfg, model, mode, branches):
    """A discharge coefficient 5 % above the table's at every point (a seat edge the CFD geometry
    does not have): no effect of the library makes it, so the loop says unexplained."""
    truth = synth.reynolds_table_model(cfg, cd_scale=1.05)
    rep = run(cfg, model, mode=mode, branches=branches, truth_model=truth).report
    assert rep["selected"] is None and rep["unexplained"] is True, (mode, rep["selected_reason"])
    assert rep["best_partial"] is not None  # something helps, but nothing explains it


@pytest.mark.parametrize("gain", [1.02, 1.08])
def test_a_flow_meter_gain_error_is_unexplained(cfg, model, gain):
    """The flow meter reads 2 % / 8 % high (a gain error, outside the library): on the spring no
    effect of the library moves p and x the way it does, so nothing is selected and the loop says
    unexplained."""
    data, _ = synth.generate(cfg, model, n=40, noise=NOISE, seed=0)
    data.q = data.q * gain
    rep = run_loop(data, model, cfg, mode="spring").report
    assert rep["selected"] is None and rep["unexplained"] is True, rep["selected_reason"]
    assert rep["baseline_norm_rms"] > 3


PAIRS = [
    # mode, branches, (effect, true value), (effect, true value), how the second is found: "greedy" (the
    # first alone removes >= 97 % of the residual above the noise and is selected, the second added
    # after it) or "pair" (neither alone explains: every pair is fitted jointly)
    ("spring", False, ("stroke_offset", 0.05e-3), ("back_pressure", 2e10), "greedy"),
    ("spring", True, ("dry_friction", 5.0), ("leakage", 3e-11), "pair"),
    ("held-stroke", False, ("stroke_offset", 0.03e-3), ("back_pressure", 3e10), "greedy"),
]


@pytest.mark.parametrize("mode,branches,first,second,route", PAIRS)
def test_two_undeclared_effects_at_once_are_both_found(cfg, model, mode, branches, first, second, route):
    """Data with two effects: both are selected, both sizes recovered within 20 %, the error brought
    down to the noise.  When no single candidate explains the residual, the loop fits every pair
    jointly and selects the one that reaches the noise and beats the best single candidate by the
    selection margin."""
    (e1, v1), (e2, v2) = first, second
    s2, k2 = fx.LIBRARY[e2].params[0].key.split(".")
    data, _ = synth.generate(cfg, model, e1, v1, truth_set={f"{s2}.{k2}": v2}, mode=mode, branches=branches,
                             n=40, noise=NOISE, seed=0)
    rep = run_loop(data, model, cfg, mode="auto").report
    assert rep["mode"] == mode
    assert sorted(rep["selected_effects"]) == sorted([e1, e2]), rep["selected_reason"]
    assert rep["unexplained"] is False and rep["best_partial"] is None
    assert recovered(rep, cfg, e1, v1) == pytest.approx(1.0, abs=0.2)
    assert recovered(rep, cfg, e2, v2) == pytest.approx(1.0, abs=0.2)
    assert rep["final_norm_rms"] < 1.3 and rep["baseline_norm_rms"] > 3
    if route == "pair":
        best_single = rep["candidates"][0]
        assert best_single["explained"] < thresholds.EXPLAINED_MIN  # none alone explains
        assert "no single candidate explains" in rep["selected_reason"]
        top = rep["pair_round"][0]
        assert top["fits_noise"] and top["delta_score"] >= thresholds.SELECT_MARGIN and sorted(top["effects"]) == sorted([e1, e2])
    else:
        assert rep["pair_round"] == [] and rep["further_rounds"]


@pytest.mark.parametrize("mode", ["spring", "held-stroke"])
@pytest.mark.parametrize("n", [14, 20])
def test_a_dozen_or_two_points_find_the_effect_without_a_false_alarm(cfg, model, mode, n):
    """Between 12 and ~25 points the scatter of the data is itself uncertain by tens of percent; it is
    pooled with the instrument figure (weights by the two estimates' relative variances) instead of
    replacing it, so an effect the model explains to the noise is not called unexplained because the
    data's scatter came out low by chance (it did with 20 held-stroke points before)."""
    for seed in range(3):
        rep = run(cfg, model, "stroke_offset", 0.03e-3, mode=mode, n=n, seed=seed).report
        assert rep["selected"] == "stroke_offset" and rep["unexplained"] is False, (seed, rep["selected_reason"])
        assert recovered(rep, cfg, "stroke_offset", 0.03e-3) == pytest.approx(1.0, abs=0.2)
        assert 0.3 < rep["noise"]["data_weight"] < 0.8


def test_candidate_set_depends_on_mode(cfg, model):
    rep = run(cfg, model, "stroke_offset", 0.03e-3, mode="held-stroke", n=12).report
    excl = {e["effect"] for e in rep["excluded"]}
    assert {"preload_error", "dry_friction"} <= excl
    assert "held-stroke" in rep["mode_note"]
    single = run(cfg, model, n=12).report
    assert "dry_friction" in {e["effect"] for e in single["excluded"]}  # needs both branches


def test_small_data_use_leave_one_out(cfg, model):
    res = run(cfg, model, "back_pressure", 6e10, mode="held-stroke", n=6)
    rep = res.report
    assert rep["criterion"] == "LOO" and rep["selected"] == "back_pressure"
    assert "final_loo" in rep and rep["final_loo"]["p_rms_pct"] >= rep["final"]["p_rms_pct"] * 0.99
    assert all("p_err_loo_pct" in r for r in rep["per_point"])


def test_report_contract_keys(cfg, model):
    rep = run(cfg, model, "preload_error", 160.0, n=12).report
    for k in ("baseline", "candidates", "selected", "final", "unexplained"):
        assert k in rep
    for s in (rep["baseline"], rep["final"]):
        assert set(s) >= {"p_rms_pct", "p_max_pct", "x_rms_pct", "x_max_pct"}
    for c in rep["candidates"]:
        assert set(c) >= {"effect", "params", "p_rms_pct", "x_rms_pct", "score"}
    assert set(fx.STATIC_EFFECTS) <= set(fx.LIBRARY)
    json.dumps(jsonable(rep))  # serialisable


def test_percent_error_definition(cfg, model):
    data, _ = synth.generate(cfg, model, n=5, noise=0.0)
    data.p = data.p * 1.01  # measured 1 % above the model
    res = run_loop(data, model, cfg, mode="spring")
    ep = [r["p_err0_pct"] for r in res.report["per_point"]]
    assert np.allclose(ep, 100 * (1 / 1.01 - 1))  # 100 (model - measured) / measured
    assert res.report["baseline"]["p_max_pct"] == pytest.approx(100 * (1 - 1 / 1.01))


def test_fitted_effect_is_part_of_the_model(cfg, model, tmp_path):
    """The written valve carries the effect; the steady model (what `simulate` runs) reproduces the data."""
    res = run(cfg, model, "back_pressure", 3e10, n=20)
    path = tmp_path / "fitted.toml"
    head = ["test"]
    config.write_valve(path, res.cfg_final, head)
    fitted = config.load(path)
    assert fitted["outlet"]["line_resistance"] == pytest.approx(3e10, rel=0.2)
    d = res.prob.data
    ch = steady.characteristic(fitted, model, d.q)
    assert np.sqrt(np.mean((ch.p / d.p - 1) ** 2)) < 2 * NOISE


def test_unknown_effect_name(cfg, model):
    data, _ = synth.generate(cfg, model, n=5)
    with pytest.raises(Exception, match="unknown effect"):
        run_loop(data, model, cfg, effect_names=["gremlins"])


def test_lut_uncertainty_enters_the_noise_level(cfg, model):
    import copy
    from types import SimpleNamespace

    m = copy.copy(model)
    u = np.full((len(m.stroke_axis), len(m.dp_axis)), 0.03)
    m.lut = SimpleNamespace(tables={"uncertainty_cd": u}, axes={"stroke": m.stroke_axis, "pressure_drop": m.dp_axis})
    data, _ = synth.generate(cfg, m, "stroke_offset", 0.03e-3, mode="held-stroke", n=8)
    rep = run_loop(data, m, cfg).report
    assert rep["noise"]["model_cd_pct"] == pytest.approx(3.0)
    assert rep["noise"]["p_pct"] > 6.0  # 2 x 3 % at a held stroke (p ~ 1/Cd^2) on top of the readings
    off = run_loop(data, m, cfg, model_uncertainty=False).report
    assert "model_cd_pct" not in off["noise"] and off["noise"]["p_pct"] < 1.0


def test_free_orifice_reference_recovers_a_constant_cd_orifice_with_offset_and_series_restriction():
    """The data-only reference of held-stroke mode: points made by p = R Q^2 + rho/2 (Q/(k (x - s)))^2
    are followed exactly by the three-parameter law (and its parameters come back), while the
    two-parameter one (no R) leaves a residual; leave-one-out is given where a point can be left out."""
    from valvelut.lumped.loop.reference import free_orifice_reference

    rho, k, s, r = 870.0, 0.035, 0.15e-3, 2e5 / (1e-3) ** 2
    x = np.linspace(0.25e-3, 0.8e-3, 7)
    q = np.linspace(10, 70, 7) / 6e4
    p = 1e5 + r * q ** 2 + 0.5 * rho * (q / (k * (x - s))) ** 2
    out = free_orifice_reference(q, p, x, np.full(7, 1e5), rho)
    three = out["k_s_R"]
    assert three["p_max_pct"] < 1e-4 and three["loo_p_max_pct"] < 1e-3
    assert three["params"]["k_m"] == pytest.approx(k, rel=1e-5)
    assert three["params"]["s_mm"] == pytest.approx(0.15, rel=1e-5)
    assert three["params"]["R_bar_at_60_lpm"] == pytest.approx(r * 1e-6 / 1e5, rel=1e-4)
    assert out["k_s"]["p_rms_pct"] > 0.1 and out["k_s"]["loo_p_max_pct"] >= out["k_s"]["p_max_pct"]
    # four points: each three fix the three-parameter law exactly, and the fourth is predicted by it
    four = free_orifice_reference(q[::2], p[::2], x[::2], np.full(4, 1e5), rho)["k_s_R"]
    assert four["loo_p_max_pct"] < 1e-3
    bent = p[::2] * np.array([1.0, 1.03, 1.0, 1.0])  # one point 3 % off the law: no exact three-point fit hides it
    four = free_orifice_reference(q[::2], bent, x[::2], np.full(4, 1e5), rho)["k_s_R"]
    assert four["loo_p_max_pct"] > 2.0


def test_an_effect_the_tables_uncertainty_hides_is_named_against_the_instruments():
    """Held-stroke data on the reference valve's CFD table with a 0.31 bar (at 60 l/min) outlet line:
    with the table's own Cd uncertainty (~1.7 %, ~3.4 % in p at a held stroke) in the noise level
    nothing is selected, honestly; the report then says what the same data give against the
    instruments alone: back_pressure, its size within 20 %."""
    from pathlib import Path
    from types import SimpleNamespace

    from valvelut.lumped import commands

    ref = config.load()
    assert Path(config.REFERENCE_LUT).is_file(), f"{config.REFERENCE_LUT}: the committed reference LUT is missing"
    m = commands.load_model(SimpleNamespace(model="lut", lut=str(config.REFERENCE_LUT), clamp=False), ref)
    q = np.linspace(10.0, 65.0, 40) * steady.LPM
    data, _ = synth.generate(ref, m, "back_pressure", 3e10, mode="held-stroke", q=q, noise=NOISE,
                             x_held=synth.held_strokes(ref, m, q))
    rep = run_loop(data, m, ref, mode="auto").report
    assert rep["mode"] == "held-stroke" and rep["selected"] is None and rep["unexplained"] is False
    alt = rep["against_instruments_only"]
    assert alt["selected"] == "back_pressure" and alt["unexplained"] is False
    assert alt["final_params"]["outlet.line_resistance"] == pytest.approx(3e10, rel=0.2)
    assert "Against the instruments alone" in rep["selected_reason"]


def test_fitted_size_has_an_interval_that_covers_the_truth_and_shrinks_with_more_points(cfg, model):
    """The reported 95 % interval of a fitted effect (final_params_uncertainty) holds the true size on
    independent noise draws, and its width falls about as 1/sqrt(n) (4x the points: about half)."""
    key, size = "sensor.stroke_offset", 0.03e-3
    sds = {}
    for n in (10, 40):
        hits, widths = 0, []
        for seed in range(4):
            data, _ = synth.generate(cfg, model, "stroke_offset", size, mode="held-stroke", n=n, noise=NOISE,
                                     seed=100 + seed)
            rep = run_loop(data, model, cfg, mode="auto").report
            assert rep["selected"] == "stroke_offset", rep["selected_reason"]
            pu = rep["final_params_uncertainty"][key]
            assert pu["ci95"][0] < pu["value"] < pu["ci95"][1]
            assert pu["sd"] > 0
            hits += pu["ci95"][0] <= size <= pu["ci95"][1]
            widths.append(pu["sd"])
        assert hits >= 3, (n, hits)
        sds[n] = float(np.median(widths))
    assert 0.3 < sds[40] / sds[10] < 0.8, sds


@pytest.mark.parametrize("size,seed", [(4e-12, 301), (4e-12, 305), (8e-12, 301), (8e-12, 300)])
def test_a_small_effect_is_never_a_confident_wrong_answer(cfg, size, seed):
    """Leakage near the noise level in held-stroke data looks much like a stroke offset (both lower the
    pressure most at small flow, c dp/Q against s/x): the loop either selects it or names it beside the
    winner (ambiguous_with / also_consistent), never another effect alone.  With the analytic force
    model, the first three draws select stroke_offset by a score gap of 2-5, which is not decisive."""
    from valvelut.lumped import forces

    model = forces.AnalyticForceModel(cfg)
    data, _ = synth.generate(cfg, model, "leakage", size, mode="held-stroke", n=12, noise=NOISE, seed=seed)
    rep = run_loop(data, model, cfg, mode="auto").report
    named = rep["ambiguous_with"] + [a["effect"] for a in rep["also_consistent"]]
    assert rep["selected"] in (None, "leakage") or "leakage" in named, rep["selected_reason"]
    for a in rep["also_consistent"]:
        assert 0 <= a["score_gap"] < thresholds.SELECT_MARGIN
        assert a["effect"] in rep["selected_reason"]


@pytest.mark.parametrize("size,seed", [(4e-12, 305), (8e-12, 301)])
def test_the_suggested_measurement_decides_between_the_explanations(cfg, size, seed):
    """When the data cannot rule out an alternative, the report says where a further measurement would
    tell them apart (discriminating_points); three readings taken there on the true valve make the
    loop pick the true effect (leakage, which it had ranked behind a stroke offset)."""
    from valvelut.lumped import forces
    from valvelut.lumped.measured import LPM, Measured

    model = forces.AnalyticForceModel(cfg)
    data, _ = synth.generate(cfg, model, "leakage", size, mode="held-stroke", n=12, noise=NOISE, seed=seed)
    rep = run_loop(data, model, cfg, mode="auto").report
    assert rep["selected"] == "stroke_offset"
    (pt,) = [t for t in rep["discriminating_points"] if t["alternative"] == "leakage"]
    assert pt["separation_sigma"] > 3
    assert pt["q_lpm"] < np.min(data.q) / LPM  # leakage is relatively largest at small flow
    assert "discriminating_points" in rep["selected_reason"]
    truth = synth.true_config(cfg, "leakage", size)
    q = np.full(3, pt["q_lpm"] * LPM)
    x = np.full(3, pt["x_mm"] * 1e-3)
    p = np.atleast_1d(steady.orifice_pressure(truth, model, q, x))
    e = np.random.default_rng(seed + 1).standard_normal((3, 3)) * NOISE
    more = Measured(q=np.r_[data.q, q * (1 + e[0])], p=np.r_[data.p, p * (1 + e[1])], x=np.r_[data.x, x * (1 + e[2])])
    rep2 = run_loop(more, model, cfg, mode="auto").report
    assert rep2["selected"] == "leakage", rep2["selected_reason"]
    assert rep2["final_params"]["hydraulics.leak_coefficient"] == pytest.approx(size, rel=0.5)


def test_a_size_beyond_the_table_is_reported_as_a_bound_and_the_model_is_left_as_it_was(cfg, model):
    """Data of an oil at 80 cSt (3.2x declared): its equivalent pressure drops lie below the table, so
    the data were made with the table's edge values (clamped) and carry no information on how thick
    the oil is beyond that.  The loop still selects viscosity, but reports the 95 % interval open
    (the model leaves the table there) and says that the data give only a bound; and it hands the
    model back with its clamp setting unchanged (so data made with it afterwards still refuse to
    leave the table)."""
    model.clamp, model.clamped = True, 0
    try:
        data, _ = synth.generate(cfg, model, "viscosity", 80e-6, n=40, noise=NOISE, seed=0)
        assert model.clamped > 0  # the truth is outside the table
    finally:
        model.clamp = False
    rep = run_loop(data, model, cfg, mode="auto").report
    assert model.clamp is False
    assert rep["selected"] == "viscosity"
    pu = rep["final_params_uncertainty"]["fluid.viscosity"]
    assert "upper" in pu["open"] and "only" in rep["selected_reason"] and "bound" in rep["selected_reason"]
    # a size inside the table keeps a closed interval
    data, _ = synth.generate(cfg, model, "viscosity", 40e-6, n=40, noise=NOISE, seed=0)
    rep = run_loop(data, model, cfg, mode="auto").report
    assert "open" not in rep["final_params_uncertainty"]["fluid.viscosity"]
