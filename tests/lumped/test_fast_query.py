"""Issue 23 item 5: the scalar LUT query on one flat bicubic coefficient tuple per cell
(``LutForceModel.query_path = "cells"``, ``valvelut.lumped.spline.CellPair``) is the same interpolant as
the array path (``coefficients``, ``flow``, ``force``) and as the per-point loop before it (``"loop"``):
to 1e-12 relative against the array path, to the last bit against the loop, at random points, on the
grid nodes, next to every edge, below the first stroke (the near-closed law), outside the table
(clamped), for another oil and with the law's band applied; it counts clamped and seat-band queries
as before and refuses a query outside the table with the same message; and a relief-valve transient
gives the same trajectory on both paths.  No timing here (bench/bench_lumped.py measures)."""
import numpy as np
import pytest

from valvelut import config, lutfile
from valvelut.errors import OutOfTableError
from valvelut.lumped import inputs, steady, transient
from valvelut.lumped.forces import AnalyticForceModel, LutForceModel
from valvelut.lumped.spline import CellPair, TensorSpline

LPM = steady.LPM
REL = 1e-12


@pytest.fixture(scope="module")
def cfg():
    return config.load()


@pytest.fixture(scope="module")
def ref(cfg):
    """The committed reference LUT (luts/reference_prv.h5), clamping."""
    return LutForceModel(lutfile.read(config.REFERENCE_LUT), clamp=True)


def table(cfg, nx=8, np_=6, method="cubic"):
    """A LUT-type table of nx x np_ points from the analytic model, mildly varied in x and dp."""
    xs = np.linspace(0.05e-3, 1.0e-3, nx) ** 1.1 / 1.0e-3 ** 0.1
    ps = np.geomspace(1e5, 60e5, np_)
    am = AnalyticForceModel(cfg)
    X, P = np.meshgrid(xs, ps, indexing="ij")
    cd = 0.61 * (1 + 0.05 * X / xs[-1]) * (1 + 0.01 * P / ps[-1]) + 0.02 * np.sin(7 * X / xs[-1]) * np.cos(3 * P / ps[-1])
    f = am.force(X, P) * (1 + 0.02 * P / ps[-1])
    return LutForceModel.from_arrays(xs, ps, cd, f, cfg, clamp=True, method=method)


def queries(m, n=2000, seed=0):
    """Random (x, dp) over and around the table: interior, the nodes, next to each edge, below the first
    stroke, beyond the last, outside the dp range on both sides, reverse flow, dp = 0."""
    rng = np.random.default_rng(seed)
    x0, x1 = m.x_range
    p0, p1 = m.dp_range
    s = m.dp_scale()
    xs, ps = m.stroke_axis, m.dp_axis / s
    x = list(rng.uniform(-0.05 * x1, 1.1 * x1, n))
    p = list(rng.uniform(-0.1 * p1 / s, 1.2 * p1 / s, n))
    x += list(rng.uniform(0.0, x0, n // 4))  # the near-closed band
    p += list(rng.uniform(0.0, 1.5 * p1 / s, n // 4))
    for xv in list(xs) + [x0 * (1 - 1e-15), x1 * (1 + 1e-15), x1 * (1 + 2e-12), 0.0, -1e-9]:
        for pv in list(ps) + [p0 / s * (1 + 1e-15), p1 / s * (1 - 1e-15), p0 / s * 0.5, p1 / s * 2, 0.0, -p1 / s]:
            x.append(float(xv))
            p.append(float(pv))
    return np.array(x), np.array(p)


def close(a, b, rel=REL):
    a, b = np.asarray(a, float), np.asarray(b, float)
    return np.abs(a - b) <= rel * np.maximum(np.abs(b), 1e-300) + 1e-300


def scalar(m, path, fn, x, p, *args):
    m.query_path = path
    try:
        return np.array([getattr(m, fn)(xi, pi, *args) for xi, pi in zip(x.tolist(), p.tolist())])
    finally:
        m.query_path = "cells"


@pytest.mark.parametrize("which", ["reference", "cubic", "linear", "two_points", "three_points", "other_oil", "band"])
def test_cells_is_the_array_paths_interpolant(cfg, ref, which):
    m = {"reference": lambda: ref, "cubic": lambda: table(cfg), "linear": lambda: table(cfg, method="linear"),
         "two_points": lambda: table(cfg, nx=2, np_=5), "three_points": lambda: table(cfg, nx=5, np_=3),
         "other_oil": lambda: ref.with_fluid(density=880.0, viscosity=46e-6),
         "band": lambda: table(cfg)}[which]()
    if which == "band":
        m.law_perturbation = (0.7, -0.4)
    x, p = queries(m)
    cells = scalar(m, "cells", "coeffs1", x, p, "quiet")
    loop = scalar(m, "loop", "coeffs1", x, p, "quiet")
    cd, cf = m.coefficients(x, p, "quiet")
    assert np.array_equal(cells, loop)  # the same Horner operations: the same bits
    assert np.all(close(cells[:, 0], cd)) and np.all(close(cells[:, 1], cf))
    qf = scalar(m, "cells", "qf1", x, p, "quiet")
    q, f = m.flow(x, p, "quiet"), m.force(x, p, "quiet")
    assert np.all(close(qf[:, 0], q)) and np.all(close(qf[:, 1], f))
    assert np.array_equal(qf, scalar(m, "loop", "qf1", x, p, "quiet"))
    assert np.all(close(qf[::4], scalar(m, "vector", "qf1", x[::4], p[::4], "quiet")))  # ~0.3 ms a point


def test_a_bicubic_table_is_reproduced_exactly(cfg):
    """Data cubic in x and in dp (and their product): the not-a-knot spline is that polynomial, so the
    cells path returns the polynomial itself (known answers, not a comparison of two paths)."""
    xs = np.array([0.1, 0.2, 0.35, 0.5, 0.7, 0.9]) * 1e-3
    ps = np.array([2.0, 5.0, 9.0, 14.0, 20.0]) * 1e5

    def poly(x, p):
        u, w = x / 1e-3, p / 1e6
        return 0.6 + 0.05 * u - 0.02 * u ** 3 + 0.01 * w * u * u - 0.003 * w ** 3 * u

    a = TensorSpline(xs, ps, poly(*np.meshgrid(xs, ps, indexing="ij")))
    b = TensorSpline(xs, ps, 1.0 - poly(*np.meshgrid(xs, ps, indexing="ij")) / 3)
    pair = CellPair(a, b)
    rng = np.random.default_rng(3)
    for x, p in zip(rng.uniform(xs[0], xs[-1], 500), rng.uniform(ps[0], ps[-1], 500)):
        va, vb = pair.ev(float(x), float(p))
        assert va == pytest.approx(poly(x, p), rel=1e-12) and vb == pytest.approx(1.0 - poly(x, p) / 3, rel=1e-12)
    # the first stroke's value and slope d/dx (the near-closed law's anchor)
    va, da, vb, db = pair.edge1(7e5)
    u, w = 0.1, 0.7
    assert va == pytest.approx(poly(xs[0], 7e5), rel=1e-12)
    assert da == pytest.approx((0.05 - 0.06 * u * u + 0.02 * w * u - 0.003 * w ** 3) * 1e3, rel=1e-10)
    assert vb == pytest.approx(1.0 - poly(xs[0], 7e5) / 3, rel=1e-12) and db == pytest.approx(-da / 3, rel=1e-10)
    assert pair.ev(0.35e-3, 9e5) == (pytest.approx(poly(0.35e-3, 9e5), rel=1e-13),
                                     pytest.approx(1.0 - poly(0.35e-3, 9e5) / 3, rel=1e-13))


def test_clamped_and_seat_band_counts_are_the_array_paths(ref):
    """Every clamped query is counted once, on the model and on its copies for other oils (shared
    counters); "quiet" counts nothing; below the first stroke the seat band is counted."""
    x, p = queries(ref, n=400, seed=5)
    x, p = x[p != 0], p[p != 0]
    outside = int(np.count_nonzero(ref.outside(x, p)))
    band = int(np.count_nonzero(x < ref.x_range[0]))
    assert outside > 50 and band > 50  # the sample reaches both
    counts = {}
    for path in ("cells", "loop", "vector"):
        ref.clamped = ref.seat_band = 0
        scalar(ref, path, "coeffs1", x, p, True)
        counts[path] = (ref.clamped, ref.seat_band)
        ref.clamped = ref.seat_band = 0
        scalar(ref, path, "qf1", x, p, "quiet")
        assert (ref.clamped, ref.seat_band) == (0, 0)
    ref.coefficients(x, p, True)
    assert counts["cells"] == counts["loop"] == counts["vector"] == (ref.clamped, ref.seat_band) == (outside, band)
    ref.clamped = ref.seat_band = 0
    ref.check(x, p, True)  # the transient's final check of its samples: the same counts, no values
    assert (ref.clamped, ref.seat_band) == (outside, band)
    ref.clamped = ref.seat_band = 0
    ref.check(x, p, "quiet")
    assert (ref.clamped, ref.seat_band) == (0, 0)
    with pytest.raises(OutOfTableError) as e1:
        ref.check(x, p, False)
    with pytest.raises(OutOfTableError) as e2:
        ref.coefficients(x, p, False)
    assert str(e1.value) == str(e2.value) and (ref.clamped, ref.seat_band) == (0, 0)
    oil = ref.with_fluid(viscosity=ref.viscosity * 1.3)
    ref.clamped = 0
    oil.qf1(2 * ref.x_range[1], 2e6)  # beyond the last stroke: counted on the original model
    oil.qf1(0.5 * ref.x_range[1], 1e3)  # below the dp range
    assert ref.clamped == 2 and oil.clamped == 2
    ref.clamped = ref.seat_band = 0


@pytest.mark.parametrize("x_mm,dp_bar,what", [(1.5, 20.0, "stroke"), (0.5, 0.1, "pressure drop"),
                                               (0.5, 90.0, "pressure drop"), (-0.01, 10.0, "stroke")])
def test_strict_queries_outside_the_table_raise_the_same_message(cfg, x_mm, dp_bar, what):
    m = LutForceModel(lutfile.read(config.REFERENCE_LUT))
    msgs = []
    for path in ("cells", "loop", "vector"):
        m.query_path = path
        for fn in (m.coeffs1, m.qf1):
            with pytest.raises(OutOfTableError) as e:
                fn(x_mm * 1e-3, dp_bar * 1e5)
            msgs.append(str(e.value))
    assert len(set(msgs)) == 1 and msgs[0].startswith(f"LUT query: {what} ")
    assert m.clamped == 0


def test_numpy_scalars_give_the_floats_answer(ref):
    """The integrator's states are numpy scalars: the cells path answers for them as for floats."""
    for x, p in ((3e-4, 2e6), (5e-5, 3e6), (2e-3, 1e7)):
        assert ref.qf1(np.float64(x), np.float64(p), "quiet") == ref.qf1(x, p, "quiet")
        assert all(type(v) is float for v in ref.qf1(np.float64(x), np.float64(p), "quiet"))


def test_relief_valve_transient_is_the_same_on_both_paths(cfg, ref):
    """A relief-valve transient with stick/slip and seat impacts on the reference LUT: the same samples,
    events and clamp count on the cells and loop paths (to the last bit), and its known shape."""
    c = config.load(overrides={"friction.static": 3.0, "friction.dynamic": 2.0, "poppet.restitution": 0.3})
    cmd = inputs.PiecewiseLinear([0.01, 0.01, 0.04, 0.045, 0.07, 0.07],
                                 [30 * LPM, 60 * LPM, 60 * LPM, 0.0, 0.0, 20 * LPM])
    runs = {}
    for path in ("cells", "loop"):
        ref.query_path = path
        runs[path] = transient.simulate(c, ref, 0.1, q_in=cmd)
    ref.query_path = "cells"
    a, b = runs["cells"], runs["loop"]
    assert np.array_equal(a.t, b.t) and np.array_equal(a.x, b.x) and np.array_equal(a.p, b.p)
    assert np.array_equal(a.v, b.v) and a.events == b.events and a.clamped == b.clamped
    kinds = [e["kind"] for e in a.events]
    assert kinds[:5] == ["breakaway", "stick", "breakaway", "stick", "breakaway"]  # stick/slip, then the closing
    assert "impact_lo" in kinds and "rest_lo" in kinds and "release_lo" in kinds and kinds[-1] == "stick"
    assert a.x.min() == 0.0 and a.x.max() <= c["poppet"]["stroke_max"]
    # it ends stuck at 20 l/min: between the breakaway branches (down and up) of the steady characteristic
    up, down = steady.solve(c, ref, 20 * LPM, "up"), steady.solve(c, ref, 20 * LPM, "down")
    assert down.p < a.p[-1] < up.p and up.x < a.x[-1] < down.x
    assert a.p[-1] == pytest.approx(8.3535e5, rel=1e-3) and a.p.max() == pytest.approx(19.66e5, rel=1e-2)
