"""LutForceModel on a real LUT file (valvelut.pipeline.lut) built from the analytic model: same answers."""
import csv
import io
import numpy as np
import pytest

from valvelut.lumped import forces, inputs, steady, transient
from valvelut.lumped.forces import AnalyticForceModel, LutForceModel
from valvelut import config
from valvelut import lutfile

from valvelut.pipeline import lut as lutmod  # noqa: E402
from support.analytic import OLD_SWEEP, analytic_points
LPM = steady.LPM
@pytest.fixture(scope="module")
def lut_path(tmp_path_factory):
    cfg = config.load(overrides=OLD_SWEEP)
    m = AnalyticForceModel(cfg)
    path = tmp_path_factory.mktemp("lut") / "analytic.h5"
    lutmod.write(path, analytic_points(cfg, m), cfg)  # a refused point schema fails every test of the module
    return path


def test_lut_model_reproduces_analytic_steady(lut_path):
    cfg = config.load(overrides=OLD_SWEEP)
    am = AnalyticForceModel(cfg)
    lm = LutForceModel(lutfile.read(lut_path))
    sw = cfg["sweep"]
    assert lm.x_range == (sw["strokes"][0], sw["strokes"][-1])
    assert lm.dp_range == (sw["pressure_drops"][0], sw["pressure_drops"][-1])
    for q in (20, 40, 60):
        a = steady.solve(cfg, am, q * LPM)
        b = steady.solve(cfg, lm, q * LPM)
        assert b.x == pytest.approx(a.x, rel=1e-9) and b.p == pytest.approx(a.p, rel=1e-9)


def test_lut_transient_counts_clamps(lut_path):
    cfg = config.load(overrides=OLD_SWEEP)
    lm = LutForceModel(lutfile.read(lut_path), clamp=True)
    # a step to a high flow: the stroke leaves the table (0.1..0.85 mm) on its way to the upper stop (below
    # the first stroke the near-closed law answers for any dp: closing no longer leaves the table)
    tr = transient.simulate(cfg, lm, 0.02, q_in=inputs.Step(0.005, 30 * LPM, 100 * LPM))
    assert tr.clamped > 0
    strict = LutForceModel(lutfile.read(lut_path))
    from valvelut.errors import OutOfTableError

    with pytest.raises(OutOfTableError):
        transient.simulate(cfg, strict, 0.02, q_in=inputs.Step(0.005, 30 * LPM, 100 * LPM))


def test_clamps_of_a_model_for_another_oil_are_counted_on_the_model(lut_path):
    """A model adapted to another viscosity (a copy looked up at the equivalent pressure drop) counts
    its clamped queries on the model the caller holds: the loop and `simulate --set
    fluid.viscosity=...` report them (before, the copy's count was lost)."""
    cfg = config.load(overrides=OLD_SWEEP)
    lm = LutForceModel(lutfile.read(lut_path), clamp=True)
    thick = config.apply_overrides(cfg, {"fluid.viscosity": 4 * cfg["fluid"]["viscosity"]}, "test")
    m = forces.adapt(lm, thick)
    assert m is not lm
    m.force(0.5e-3, 5e5)  # equivalent dp 5/16 bar: below the table's 4 bar
    assert lm.clamped == 1 and m.clamped == 1
    lm.clamped = 0
    assert m.clamped == 0
    steady.characteristic(thick, lm, np.array([30.0]) * LPM)
    assert lm.clamped > 0


def main_(capsys, *args):
    from valvelut.cli import main

    rc = main(list(args))
    o = capsys.readouterr()
    return rc, o.out, o.err


def test_simulate_cli_with_lut(lut_path, tmp_path, capsys):
    out = tmp_path / "c.csv"
    rc, _, err = main_(capsys, "simulate", "--lut", str(lut_path), "--q-lpm", "20,40", "--out", str(out))
    assert rc == 0, err
    rows = list(csv.DictReader(io.StringIO(out.read_text())))
    cfg = config.load(overrides=OLD_SWEEP)
    a = steady.solve(cfg, AnalyticForceModel(cfg), 40 * LPM)
    assert float(rows[1]["p_bar"]) == pytest.approx(a.p / 1e5, rel=1e-6)
    # out of the table: one-line error, exit 2, no file
    out2 = tmp_path / "d.csv"
    rc, _, err = main_(capsys, "simulate", "--lut", str(lut_path), "--q-lpm", "200", "--out", str(out2))
    assert rc == 2 and "outside the table" in err and not out2.exists()
    assert len(err.strip().splitlines()) == 1
    # viscosity effect through --set (Reynolds mapping: looked up at dp (nu_lut/nu)^2)
    rc, _, err = main_(capsys, "simulate", "--lut", str(lut_path), "--q-lpm", "40", "--set", "fluid.viscosity=26e-6")
    assert rc == 0, err


def test_reference_lut_characteristic():
    """The committed luts/reference_prv.h5: the default simulate path, direct = pseudo-dynamic."""
    assert config.REFERENCE_LUT.is_file(), f"{config.REFERENCE_LUT}: the committed reference LUT is missing"
    cfg = config.load(overrides=OLD_SWEEP)
    lm = LutForceModel(lutfile.read(config.REFERENCE_LUT), clamp=True)
    for q in (30.0, 49.6):
        a = steady.solve(cfg, lm, q * LPM)
        b = steady.solve(cfg, lm, q * LPM, method="pseudo-dynamic")
        assert a.status == "open"
        assert b.p == pytest.approx(a.p, rel=1e-3) and b.x == pytest.approx(a.x, rel=1e-3)


def test_simulate_band_from_the_lut_uncertainty(lut_path, tmp_path):
    """valvelut simulate --band: p_band_bar / x_band_mm are the largest deviations of the characteristic
    with Cd and force perturbed by +-2u (u = 1 % in this table): positive, about 2 % of the opening
    pressure's flow-dependent part at most, and equal to steady.characteristic_band's."""
    import csv

    from valvelut.cli import main

    out = tmp_path / "b.csv"
    assert main(["simulate", "--lut", str(lut_path), "--q-lpm", "20,40,60", "--band", "--out", str(out)]) == 0
    rows = list(csv.DictReader(open(out)))
    assert [float(r["q_lpm"]) for r in rows] == [20, 40, 60]
    pb = np.array([float(r["p_band_bar"]) for r in rows])
    xb = np.array([float(r["x_band_mm"]) for r in rows])
    assert np.all(pb > 0) and np.all(xb > 0)
    cfg = config.load(overrides=OLD_SWEEP)
    t = lutfile.read(lut_path)
    b = steady.characteristic_band(cfg, t.axes["stroke"], t.axes["pressure_drop"], t.tables["cd"],
                                   t.tables["force_axial"], 0.02, 0.02, [q * LPM for q in (20, 40, 60)], t.valve)
    np.testing.assert_allclose(pb, b["p_band"] / 1e5, rtol=1e-6)
    np.testing.assert_allclose(xb, b["x_band"] / 1e-3, rtol=1e-6)
    # 2 % on Cd moves the stroke by about 2 % at a given flow (x ~ 1/Cd): the band says so
    x = np.array([float(r["x_true_mm"]) for r in rows])
    assert np.all((xb / x > 0.01) & (xb / x < 0.04))
    assert main(["simulate", "--model", "analytic", "--q-lpm", "20", "--band"]) == 2
