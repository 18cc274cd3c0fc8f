"""The public Python API (valvelut.open_lut, load_valve, characteristic, transient, closed_loop) and
the runnable scripts in examples/, run as a user would: from an empty folder."""
import re
import subprocess
import sys

import numpy as np
import pytest

import valvelut as vl
from valvelut import paths
from valvelut.errors import OutOfTableError, ValveLutError
from valvelut.lumped import forces, steady

LPM = 1 / 6e4
EXAMPLES = (paths.checkout_root() / "examples") if paths.checkout_root() else None


@pytest.fixture(scope="module")
def lut():
    return vl.open_lut()


def test_the_api_is_reexported_lazily_from_the_package():
    code = "import sys, valvelut; assert 'valvelut.api' not in sys.modules; valvelut.open_lut; " \
           "assert 'valvelut.api' in sys.modules"
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0
    with pytest.raises(AttributeError, match="no attribute 'nosuch'"):
        vl.nosuch  # noqa: B018


def test_interpolation_returns_the_table_at_its_nodes_and_refuses_outside(lut):
    xs, ps = lut.axes["stroke"], lut.axes["pressure_drop"]
    X, P = np.meshgrid(xs, ps, indexing="ij")
    for method in ("cubic", "linear"):
        np.testing.assert_allclose(lut.interpolate("cd", X, P, method=method), lut["cd"], rtol=1e-12)
    # linear interpolation halfway between two strokes is the mean of the two
    mid = lut.interpolate("force_axial", 0.5 * (xs[2] + xs[3]), ps[1], method="linear")
    assert mid == pytest.approx(0.5 * (lut["force_axial"][2, 1] + lut["force_axial"][3, 1]), rel=1e-12)
    with pytest.raises(OutOfTableError, match="stroke"):
        lut.interpolate("cd", xs[-1] * 1.01, ps[0])
    with pytest.raises(ValveLutError, match="no table 'nosuch'"):
        lut["nosuch"]
    assert lut.units["cd"] == "1" and lut.units["force_axial"] == "N"
    u = lut.uncertainty("cd")
    b = lut.budget("cd")
    np.testing.assert_allclose(np.sqrt(sum(t ** 2 for t in b.values())), u, rtol=1e-6)


def test_a_changed_valve_is_validated_and_the_original_is_left_as_it_was():
    v = vl.load_valve()
    k = v["spring.stiffness"]
    w = v.with_values({"spring.stiffness": 2 * k})
    assert w["spring.stiffness"] == 2 * k and v["spring.stiffness"] == k
    with pytest.raises(ValveLutError, match="spring.nosuch"):
        v.with_values({"spring.nosuch": 1.0})
    with pytest.raises(ValveLutError):
        v.with_values({"spring.stiffness": float("nan")})
    assert v.geometry.seat_area == pytest.approx(np.pi / 4 * 21.3e-3 ** 2, rel=1e-12)


def test_characteristic_and_transient_are_the_library_s_own(lut):
    v = vl.load_valve()
    q = np.array([10.0, 30.0]) * LPM
    ch = vl.characteristic(v, lut, q=q)
    ref = steady.characteristic(v.config, forces.LutForceModel(lut.raw), q)
    np.testing.assert_array_equal(ch.p, ref.p)
    np.testing.assert_array_equal(ch.x, ref.x)
    tr = vl.transient(v, lut, q_in=vl.Constant(30 * LPM), t_end=2e-3, dt_out=1e-4)
    assert tr.p[-1] == pytest.approx(ref.p[1], rel=1e-3)  # starts and stays at the steady point
    other = v.with_values({"geometry.seat_diameter": 20e-3})
    with pytest.raises(ValveLutError, match="geometry.seat_diameter"):
        vl.characteristic(other, lut, q=q)


@pytest.mark.skipif(EXAMPLES is None, reason="needs the source checkout")
@pytest.mark.parametrize("script", ["inspect_lut.py", "steady_and_transient.py", "closed_loop.py"])
def test_examples_run_from_an_empty_folder(script, tmp_path):
    r = subprocess.run([sys.executable, str(EXAMPLES / script), *([str(tmp_path)] if script == "closed_loop.py" else [])],
                       cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    if script == "closed_loop.py":
        assert "selected: preload_error" in r.stdout
        found, bench = map(float, re.search(r"found ([\d.]+) N, bench ([\d.]+) N", r.stdout).groups())
        assert found == pytest.approx(bench, rel=0.02)
    if script == "inspect_lut.py":
        assert "8 strokes x 6 pressure drops" in r.stdout  # the reference table over its envelope (issue 21)
