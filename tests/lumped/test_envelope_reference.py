"""Issue 21: the reference valve with its own committed LUT and default arguments stays inside the table
(no clamping, strict mode: a query outside would exit 2) in the three dynamic commands the issue names,
and for the oils of its envelope (ISO VG 32-46, 30-60 degC).  These fail on the table before issue 21
(0.1-0.85 mm x 4-15 bar)."""
import json

import numpy as np
import pytest

from valvelut import config, lutfile
from valvelut.lumped.forces import LutForceModel

DERIVED_HASH = config.cfd_hash(config.load(overrides=["sweep.strokes=", "sweep.pressure_drops="]))


def test_committed_lut_is_the_envelopes_table():
    """The committed LUT is the envelope's table (cfd hash b214825409b5: docs/reference_valve.md); the
    tests below are about that table."""
    assert config.REFERENCE_LUT.is_file(), f"{config.REFERENCE_LUT}: the committed reference LUT is missing"
    assert lutfile.file_attribute(config.REFERENCE_LUT, "cfd_hash") == DERIVED_HASH == "b214825409b5"

VG32_60C, VG46_30C = 15.2e-6, 75.3e-6  # m2/s, docs/reference_valve.md (ISO 3448 + ASTM D341)


def main_(capsys, *args):
    from valvelut.cli import main

    rc = main(list(args))
    o = capsys.readouterr()
    return rc, o.out, o.err


def test_the_committed_table_is_the_envelopes():
    cfg = config.load()
    m = LutForceModel(lutfile.read(config.REFERENCE_LUT))
    assert m.x_range == (cfg["sweep"]["strokes"][0], cfg["poppet"]["stroke_max"])
    assert m.dp_range == (cfg["sweep"]["pressure_drops"][0], cfg["sweep"]["pressure_drops"][-1])
    assert lutfile.file_attribute(config.REFERENCE_LUT, "cfd_hash") == config.cfd_hash(cfg)


def test_transient_sweep_at_40_lpm_stays_in_the_table(tmp_path, capsys):
    out = tmp_path / "s.csv"
    rc, _, err = main_(capsys, "transient", "--input", "sweep", "--q-lpm", "40", "--out", str(out))
    assert rc == 0, err
    assert "clamped=0" in err
    x = np.loadtxt(out, delimiter=",", skiprows=1, usecols=2)
    assert x.max() == pytest.approx(config.load()["poppet"]["stroke_max"] * 1e3)  # it reaches the upper stop


@pytest.mark.parametrize("nu", [None, VG32_60C, VG46_30C])
def test_step_20_to_40_lpm_with_its_overshoot_stays_in_the_table(tmp_path, capsys, nu):
    out = tmp_path / "t.csv"
    extra = [] if nu is None else ["--set", f"fluid.viscosity={nu}"]
    rc, _, err = main_(capsys, "transient", "--input", "step", "--q-lpm", "20,40", "--t-end", "0.03", "--out",
                       str(out), *extra)
    assert rc == 0, err
    assert "clamped=0" in err
    p = np.loadtxt(out, delimiter=",", skiprows=1, usecols=4)
    if nu is None:
        assert p.max() > 15.0  # the overshoot crosses the old table's 15 bar edge


@pytest.mark.slow  # 11-29 s: moved from the default run (issue 23 keeps it within 15 minutes)
def test_stability_map_stays_in_the_table(tmp_path, capsys):
    out = tmp_path / "m.json"
    # the default operating points and map flow; the map's lightest-damped corner (where it chatters near the
    # seat) and one damped cell, to keep the test short (the full default map: docs/reference_valve.md)
    rc, so, err = main_(capsys, "stability", "--map", "--frictions", "0,0.5", "--dampings", "0,60",
                        "--out", str(out))
    assert rc == 0, err
    res = json.loads(out.read_text())
    assert all(p["clamped"] == 0 for p in res["points"])
    assert res["map"]["clamped"] == [[0, 0], [0, 0]]
    assert any(p["source"] == "law" for p in res["points"])  # 1-5 l/min: below the first CFD stroke, said so
    assert "(near-closed law)" in so
    # and the table reaches the upper stop (the old one ended at 0.85 mm)
    m = LutForceModel(lutfile.read(config.REFERENCE_LUT))
    assert m.x_range[1] == config.load()["poppet"]["stroke_max"]


@pytest.mark.parametrize("nu", [VG32_60C, 32e-6, 46e-6, VG46_30C])
def test_envelope_oils_steady_inside_and_a_thicker_oil_refused(capsys, nu):
    rc, out, err = main_(capsys, "simulate", "--q-lpm", "1,10,40,65", "--set", f"fluid.viscosity={nu}")
    assert rc == 0, err
    assert "clamped" in out.splitlines()[0] and all(r.split(",")[10] == "0" for r in out.splitlines()[1:])
    rc, _, err = main_(capsys, "simulate", "--q-lpm", "40", "--set", "fluid.viscosity=1.2e-4")
    assert rc == 2 and "fluid.viscosity" in err and "cSt" in err and len(err.strip().splitlines()) == 1
