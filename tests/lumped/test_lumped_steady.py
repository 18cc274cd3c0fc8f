"""Steady force balance, force models and the ``simulate`` command (issue A)."""
import csv
import io
import math
import subprocess
import sys

import numpy as np
import pytest

from valvelut.lumped import forces, steady
from valvelut.lumped.forces import AnalyticForceModel, LutForceModel
from valvelut import config
from valvelut.errors import OutOfTableError, ValveLutError
from valvelut.valve import Valve

LPM = steady.LPM


@pytest.fixture
def cfg():
    # the grid of the synthetic tables: the reference valve's sweep before issue 21 (0.1-0.85 mm x 4-15 bar)
    return config.load(overrides={"hydraulics.leakage_area": 0.0,
                                  "sweep.strokes": [0.1e-3, 0.175e-3, 0.25e-3, 0.35e-3, 0.45e-3, 0.55e-3, 0.7e-3, 0.85e-3],
                                  "sweep.pressure_drops": [4e5, 6.75e5, 9.5e5, 12.25e5, 15e5]})


def table(cfg, cd_fun, cf_fun, xs=None, ps=None):
    xs = np.asarray(cfg["sweep"]["strokes"] if xs is None else xs)
    ps = np.asarray(cfg["sweep"]["pressure_drops"] if ps is None else ps)
    X, P = np.meshgrid(xs, ps, indexing="ij")
    a = Valve.from_config(cfg).seat_area
    return xs, ps, cd_fun(X, P), cf_fun(X, P) * P * a


def test_force_balance_known_answer(cfg):
    """Constant Cd and cf: x* chosen, q* from the closed form, solve must return x* and dp*."""
    cd0, cf0 = 0.7, 0.9
    xs, ps, cd, f = table(cfg, lambda X, P: cd0 + 0 * X, lambda X, P: cf0 + 0 * X)
    m = LutForceModel.from_arrays(xs, ps, cd, f, cfg)
    a, d, rho = Valve.from_config(cfg).seat_area, cfg["geometry"]["seat_diameter"], cfg["fluid"]["density"]
    f0, k = cfg["spring"]["preload"], cfg["spring"]["stiffness"]
    for xstar in (0.3e-3, 0.5e-3, 0.8e-3):
        dp = (f0 + k * xstar) / (cf0 * a)
        q = cd0 * math.pi * d * xstar * math.sqrt(2 * dp / rho)
        pt = steady.solve(cfg, m, q)
        assert pt.status == "open"
        assert pt.x == pytest.approx(xstar, rel=1e-9)
        assert pt.dp == pytest.approx(dp, rel=1e-9)
        assert pt.p == pytest.approx(dp, rel=1e-9)  # outlet at 0 gauge


def test_interpolation_exact_on_linear_data(cfg):
    cdf = lambda X, P: 0.5 + 120.0 * X + 3e-8 * P  # noqa: E731
    cff = lambda X, P: 1.0 - 90.0 * X - 1e-8 * P  # noqa: E731
    xs, ps, cd, f = table(cfg, cdf, cff)
    m = LutForceModel.from_arrays(xs, ps, cd, f, cfg)
    rng = np.random.default_rng(1)
    x = rng.uniform(xs[0], xs[-1], 200)
    p = rng.uniform(ps[0], ps[-1], 200)
    c, cf = m.coefficients(x, p)
    np.testing.assert_allclose(c, cdf(x, p), rtol=1e-12)
    np.testing.assert_allclose(cf, cff(x, p), rtol=1e-12)
    a, d, rho = Valve.from_config(cfg).seat_area, cfg["geometry"]["seat_diameter"], cfg["fluid"]["density"]
    np.testing.assert_allclose(m.force(x, p), cff(x, p) * p * a, rtol=1e-12)
    np.testing.assert_allclose(m.flow(x, p), cdf(x, p) * math.pi * d * x * np.sqrt(2 * p / rho), rtol=1e-8)
    # the linear method too
    ml = LutForceModel.from_arrays(xs, ps, cd, f, cfg, method="linear")
    np.testing.assert_allclose(ml.coefficients(x, p)[0], cdf(x, p), rtol=1e-12)


def test_out_of_table_error_and_counted_clamp(cfg):
    xs, ps, cd, f = table(cfg, lambda X, P: 0.7 + 0 * X, lambda X, P: 0.9 + 0 * X)
    m = LutForceModel.from_arrays(xs, ps, cd, f, cfg)
    with pytest.raises(OutOfTableError, match=r"stroke 0\.9 mm outside the table range 0\.\.0\.85 mm"):
        m.force(0.9e-3, 10e5)
    lo = cfg["sweep"]["pressure_drops"][0] / 1e5
    with pytest.raises(OutOfTableError, match=rf"pressure drop 20 bar outside the table range {lo:g}\.\.15 bar"):
        m.flow(0.5e-3, 20e5)
    assert issubclass(OutOfTableError, ValveLutError)
    mc = LutForceModel.from_arrays(xs, ps, cd, f, cfg, clamp=True)
    mc.force(np.array([0.9e-3, 0.5e-3, 0.5e-3]), np.array([10e5, 20e5, 10e5]))
    assert mc.clamped == 2
    # near-closed law: between x = 0 and the first stroke cf goes to 1 (closed seat), between the table's
    # row and 1 (issue 21: the law replaced the linear seat band, whose 0.95 here was an assumption)
    assert m.force(0.0, 10e5) == pytest.approx(10e5 * Valve.from_config(cfg).seat_area, rel=1e-12)
    _, cfh = m.coefficients(0.05e-3, 10e5)
    assert 0.9 < cfh < 1.0
    # a steady solution outside the table is an error, not silent extrapolation
    with pytest.raises(OutOfTableError):
        steady.solve(cfg, m, 200 * LPM)


def test_viscosity_maps_through_gap_reynolds(cfg):
    cdf = lambda X, P: 0.5 + 2e-8 * P  # noqa: E731
    xs, ps, cd, f = table(cfg, cdf, lambda X, P: 0.9 - 1e-8 * P)
    m = LutForceModel.from_arrays(xs, ps, cd, f, cfg)
    m2 = forces.adapt(m, config.apply_overrides(cfg, {"fluid.viscosity": cfg["fluid"]["viscosity"] * 2}))
    # nu doubled: lookup at dp' = dp / 4
    assert m2.coefficients(0.4e-3, 40e5)[0] == pytest.approx(cdf(0, 10e5), rel=1e-12)
    assert m.coefficients(0.4e-3, 10e5)[0] == pytest.approx(cdf(0, 10e5), rel=1e-12)
    with pytest.raises(OutOfTableError, match="equivalent dp"):
        m2.flow(0.4e-3, 10e5)


def test_analytic_branches_join_at_switch(cfg):
    for jet in (69.0, "von_mises"):
        m = AnalyticForceModel(cfg, jet_angle_deg=jet)
        xs = m.switch_stroke
        dp = 10e5
        below, above = m.force(xs * (1 - 1e-12), dp), m.force(xs, dp)
        assert above == pytest.approx(below, rel=1e-9)
        # eq. (4) check by hand
        th = float(m.theta(xs))
        ffl = 2 * m.cd * dp * math.cos(th) * math.pi * m.seat_diameter * xs
        assert m.flow_force(xs, dp) == pytest.approx(ffl, rel=1e-9)
    # the printed eq. (5) jumps by the factor Cd^3
    m5 = AnalyticForceModel(cfg, seed_eq5=True)
    f4 = m5.flow_force(m5.switch_stroke * (1 - 1e-12), 10e5)
    f5 = m5.flow_force(m5.switch_stroke, 10e5)
    assert f5 / f4 == pytest.approx(m5.cd ** 3, rel=1e-6)
    # von Mises angle -> 69 deg at large opening, 21 deg at zero
    mv = AnalyticForceModel(cfg, jet_angle_deg="von_mises")
    assert math.degrees(float(mv.theta(0.0))) == pytest.approx(20.99, abs=0.01)
    assert math.degrees(float(mv.theta(1e-3))) == pytest.approx(68.96, abs=0.01)


def test_area_effective(cfg):
    m = AnalyticForceModel(cfg)
    x = 0.5e-3
    exact = m.seat_area - 2 * m.cd * math.cos(math.radians(69)) * math.pi * m.seat_diameter * x
    assert m.area_effective(x, 10e5) == pytest.approx(exact, rel=1e-6)


def test_friction_up_branch_equals_raised_preload():
    cfg = config.load()
    m = AnalyticForceModel(cfg)
    F = 7.0
    cf_ = config.apply_overrides(cfg, {"friction.static": F, "friction.dynamic": F})
    cp = config.apply_overrides(cfg, {"spring.preload": cfg["spring"]["preload"] + F})
    cm = config.apply_overrides(cfg, {"spring.preload": cfg["spring"]["preload"] - F})
    for q in (10 * LPM, 40 * LPM):
        up, ref = steady.solve(cf_, m, q, "up"), steady.solve(cp, m, q)
        dn, refd = steady.solve(cf_, m, q, "down"), steady.solve(cm, m, q)
        assert up.x == pytest.approx(ref.x, rel=1e-10) and up.p == pytest.approx(ref.p, rel=1e-10)
        assert dn.x == pytest.approx(refd.x, rel=1e-10) and dn.p == pytest.approx(refd.p, rel=1e-10)
        assert up.p > dn.p


def test_stops_back_pressure_sensor_offset():
    cfg = config.load(overrides={"outlet.line_resistance": 1e11, "sensor.stroke_offset": 0.02e-3,
                                 "outlet.pressure": 1e5})
    m = AnalyticForceModel(cfg)
    q = 30 * LPM
    pt = steady.solve(cfg, m, q)
    assert pt.p_out == pytest.approx(1e5 + 1e11 * q * q)
    assert pt.x_sensor == pytest.approx(pt.x + 0.02e-3)
    # closed below cracking: pressure from the seat leak only
    pc = steady.solve(config.load(), m, 1e-9)
    assert pc.status == "closed" and pc.x == 0.0
    # saturated at the upper stop
    ps = steady.solve(config.load(overrides={"poppet.stroke_max": 0.3e-3, "sweep.strokes": [0.1e-3, 0.3e-3]}), m, 60 * LPM)
    assert ps.status == "saturated" and ps.x == pytest.approx(0.3e-3)
    assert steady.orifice_pressure(config.load(), m, ps.q, ps.x) == pytest.approx(ps.p, rel=1e-10)


def test_characteristic_vectorised_and_bypass():
    cfg = config.load(overrides={"hydraulics.leak_coefficient": 1e-11})
    m = AnalyticForceModel(cfg)
    ch = steady.characteristic(cfg, m, np.array([10, 20, 30]) * LPM)
    assert ch.x.shape == (3,) and np.all(np.diff(ch.p) > 0) and ch.status == ["open"] * 3
    # flow conservation at the answer
    for pt in ch.points:
        assert float(steady.outflow(cfg, m, pt.x, pt.dp)) == pytest.approx(pt.q, rel=1e-11)


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "valvelut.cli", *args], capture_output=True, text=True)


def run_main(capsys, *args):
    """In-process CLI run (fast): (return code, stdout, stderr)."""
    from valvelut.cli import main

    rc = main(list(args))
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_simulate_cli(tmp_path, capsys):
    out = tmp_path / "c.csv"
    rc, _, err = run_main(capsys, "simulate", "--model", "analytic", "--q-lpm", "10,20,30", "--out", str(out),
                          "--set", "spring.preload=120")
    assert rc == 0, err
    rows = list(csv.DictReader(io.StringIO(out.read_text())))
    assert [float(r["q_lpm"]) for r in rows] == [10, 20, 30]
    assert {"q_lpm", "p_bar", "x_mm"} <= set(rows[0])
    rc, text, _ = run_main(capsys, "simulate", "--model", "analytic", "--q-lpm", "10", "--method", "pseudo-dynamic")
    assert rc == 0 and text.startswith("q_lpm,p_bar,x_mm")
    # the real console entry: one-line error and exit status 2
    r = run_cli("simulate", "--model", "analytic", "--q-lpm", "10", "--set", "spring.bogus=1")
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "spring.bogus" in r.stderr


@pytest.mark.parametrize("args,needle", [
    (["--set", "spring.bogus=1"], "spring.bogus"),
    (["--set", "poppet.mass=-1"], "poppet.mass"),
    (["--set", "friction.static=abc"], "friction.static"),
    (["--q-lpm", "10,-3"], "--q-lpm"),
])
def test_simulate_user_errors(tmp_path, capsys, args, needle):
    out = tmp_path / "x.csv"
    base = ["simulate", "--model", "analytic", "--out", str(out)]
    if "--q-lpm" not in args:
        base += ["--q-lpm", "10"]
    rc, _, err = run_main(capsys, *base, *args)
    assert rc == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0] and "Traceback" not in err
    assert not out.exists()


def test_transient_and_stability_commands(tmp_path, capsys):
    import h5py

    out = tmp_path / "tr.h5"
    png = tmp_path / "tr.png"
    rc, _, err = run_main(capsys, "transient", "--model", "analytic", "--input", "step", "--q-lpm", "30,10",
                          "--t-end", "0.02", "--set", "friction.static=2", "--set", "friction.dynamic=1",
                          "--out", str(out), "--plot", str(png))
    assert rc == 0, err
    assert "events=" in err and png.stat().st_size > 1000
    with h5py.File(out) as f:
        assert f["x_mm"].attrs["units"] == "mm" and f["t_s"][-1] == pytest.approx(0.02)
    csvp = tmp_path / "tr.csv"
    rc, _, err = run_main(capsys, "transient", "--model", "analytic", "--input", "ramp", "--p-bar", "7,9",
                          "--t-end", "0.02", "--out", str(csvp))
    assert rc == 0, err
    rows = list(csv.DictReader(io.StringIO(csvp.read_text())))
    assert float(rows[-1]["p_bar"]) == pytest.approx(8.0)  # ramp 0.01..0.03 s, halfway at 0.02 s
    rc, _, err = run_main(capsys, "transient", "--model", "analytic", "--input", "step", "--q-lpm", "30")
    assert rc == 2 and "--input step needs 2" in err
    js = tmp_path / "s.json"
    rc, text, err = run_main(capsys, "stability", "--model", "analytic", "--q-lpm", "2,30", "--out", str(js),
                             "--set", "damping.viscous=0")
    assert rc == 0, err
    assert "UNSTABLE" in text.splitlines()[0] and "stable" in text.splitlines()[1]
    import json

    d = json.loads(js.read_text())
    assert d["points"][0]["critical_damping"] > 0 and d["points"][1]["stable"]


def test_poppet_force_laws_come_from_the_resolved_config():
    """The spring and mass laws have one home (lumped.balance.Poppet), fed by the resolved config."""
    from valvelut.lumped.balance import Poppet

    cfg = config.load(overrides={"spring.preload": 120.0, "spring.stiffness": 9000.0, "poppet.mass": 0.02,
                                 "damping.viscous": 3.0})
    pop = Poppet.from_config(cfg)
    assert pop.spring(1e-3) == 120.0 + 9000.0 * 1e-3
    assert pop.active(200.0, 1e-3, 0.5) == 200.0 - 120.0 - 9.0 - 1.5
    assert pop.acceleration(200.0, 1e-3, 0.5, 2.0) == pytest.approx((200.0 - 120.0 - 9.0 - 1.5 - 2.0) / 0.02)
    assert pop.true_stroke(pop.sensor(4e-4)) == pytest.approx(4e-4)
    # the steady balance is met with that spring law
    m = AnalyticForceModel(cfg)
    pt = steady.solve(cfg, m, 20 * LPM)
    assert pt.status == "open"
    assert float(m.force(pt.x, pt.dp)) == pytest.approx(pop.spring(pt.x), rel=1e-9)

