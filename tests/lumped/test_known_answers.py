"""Known answers of the lumped model, pinned as absolute values (issue 22, item 8).

Every answer is computed here from the reference valve's parameters written out as literals (the
values of cases/reference_prv.toml and the schema's defaults), with formulas of this file, never
with the code's own helpers: cracking pressure F0 / (pi/4 d^2), the orifice law Q = Cd A sqrt(2 dp/rho)
at a held stroke, the force on a closed seat p A_seat, the spring law F0 + k x in the steady balance,
the saturation flow, and the capacity V/B dp/dt of a closed valve filling.  The tolerances are far
below the effect of a 1 % change in any parameter that enters an answer, and
``test_one_percent_fails`` proves it: each entering parameter raised by 1 % (through the valve's
``--set`` names) moves the code's answer away from the pinned one by more than the tolerance.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import brentq

import valvelut as vl
from valvelut.lumped import forces, steady
from valvelut.lumped.balance import Poppet

LPM = 1.0 / 60000.0
# ------------------------------------------------------------------ the reference valve, as literals
D = 21.3e-3  # geometry.seat_diameter [m]
F0 = 285.0  # spring.preload [N]
K = 9150.0  # spring.stiffness [N/m]
RHO = 900.0  # fluid.density [kg/m3]
B = 1.5e9  # fluid.bulk_modulus [Pa]
V = 1e-5  # hydraulics.volume [m3] (schema default)
CD = 0.61  # forces.discharge_coefficient (analytic model)
THETA = math.radians(69.0)  # forces.jet_angle_deg
A_LEAK, CD_LEAK = 1e-9, 0.61  # hydraulics.leakage_area [m2], leak_discharge_coefficient
X_MAX = 1.0e-3  # poppet.stroke_max [m]

A_SEAT = math.pi / 4.0 * D ** 2  # sharp seat: the area inside the contact line
P_CRACK = F0 / A_SEAT  # cracking pressure [Pa]


def ref_area(x):
    """The seed paper's orifice reference area A(x) = pi d x."""
    return math.pi * D * x


def q_orifice(x, dp):
    """Seat flow + seat leak at a held stroke: (Cd pi d x + Cd_l A_l) sqrt(2 dp / rho)."""
    return (CD * ref_area(x) + CD_LEAK * A_LEAK) * math.sqrt(2.0 * dp / RHO)


def f_analytic(x, dp):
    """Seed eq. (3)-(4): F = dp A_seat - 2 Cd cos(theta) pi d x dp."""
    return dp * (A_SEAT - 2.0 * CD * math.cos(THETA) * ref_area(x))


def steady_analytic(q):
    """Independent steady point (x, p) of the analytic model at inlet flow q: flow law + F(x, dp) = F0 + k x."""
    def dp_of(x):
        return 0.5 * RHO * (q / (CD * ref_area(x) + CD_LEAK * A_LEAK)) ** 2

    x = brentq(lambda x: f_analytic(x, dp_of(x)) - F0 - K * x, 1e-12, X_MAX, xtol=1e-18, rtol=1e-14)
    return x, dp_of(x)


def saturation_analytic():
    dp = (F0 + K * X_MAX) / (A_SEAT - 2.0 * CD * math.cos(THETA) * ref_area(X_MAX))
    return q_orifice(X_MAX, dp)


def filling_pressure(q, t_end, n=20000):
    """Closed valve filling from p = 0: (V/B) dp/dt = q - Cd_l A_l sqrt(2 p/rho), classical RK4."""
    c = CD_LEAK * A_LEAK * math.sqrt(2.0 / RHO)

    def rhs(p):
        return B / V * (q - c * math.sqrt(max(p, 0.0)))

    p, h = 0.0, t_end / n
    for _ in range(n):
        k1 = rhs(p)
        k2 = rhs(p + 0.5 * h * k1)
        k3 = rhs(p + 0.5 * h * k2)
        k4 = rhs(p + h * k3)
        p += h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    return p


# ------------------------------------------------------------------ the code's answers
def _valve(values):
    return vl.load_valve(values=values)


def crack_lut(values):
    """Inlet pressure of the steady characteristic (committed LUT) at 0.002 l/min: the cracking pressure."""
    return float(vl.characteristic(_valve(values), None, q=[0.002 * LPM]).p[0])


def crack_analytic(values):
    return float(vl.characteristic(_valve(values), "analytic", q=[0.002 * LPM]).p[0])


def closed_force_lut_valve(values):
    """Force on the closed seat at 8 bar of a LUT model whose table's valve carries ``values``."""
    lut = vl.open_lut().raw
    cfg = _valve(values).config
    model = forces.LutForceModel.from_arrays(lut.axes["stroke"], lut.axes["pressure_drop"], lut.tables["cd"],
                                             lut.tables["force_axial"], cfg)
    return float(model.force(0.0, 8e5))


def closed_force_analytic(values):
    return float(vl.force_model(_valve(values), "analytic").force(0.0, 8e5))


def held_stroke_pressure(values):
    """Inlet pressure that pushes 20 l/min through the analytic orifice held at 0.4 mm."""
    return float(steady.orifice_pressure(_valve(values).config, vl.force_model(_valve(values), "analytic"),
                                         20 * LPM, 0.4e-3))


def steady_p(values):
    return float(vl.characteristic(_valve(values), "analytic", q=[20 * LPM]).p[0])


def steady_x(values):
    return float(vl.characteristic(_valve(values), "analytic", q=[20 * LPM]).x[0])


def saturation(values):
    v = _valve(values)
    return float(steady.saturation_flow(v.config, vl.force_model(v, "analytic")))


def spring_force(values):
    return float(Poppet.from_config(_valve(values).config).spring(0.4e-3))


def filling(values):
    """Inlet pressure after 0.2 ms of 1 l/min into the closed valve (below cracking: it stays shut)."""
    tr = vl.transient(_valve(values), "analytic", q_in=vl.Constant(1 * LPM), t_end=2e-4, x0=0.0, p0=0.0,
                      rtol=1e-10, dt_out=1e-5)
    assert np.all(tr.x == 0.0) and tr.p[-1] < P_CRACK
    return float(tr.p[-1])


# name: (code's answer, pinned value, the literal it must be, relative tolerance, entering --set names)
X_20 = steady_analytic(20 * LPM)
CASES = {
    "cracking_lut": (crack_lut, P_CRACK, 799826.47, 1e-4, ["spring.preload"]),
    "cracking_analytic": (crack_analytic, P_CRACK, 799826.47, 1e-4, ["spring.preload", "geometry.seat_diameter"]),
    "closed_force_lut": (closed_force_lut_valve, 8e5 * A_SEAT, 285.06183, 1e-6, ["geometry.seat_diameter"]),
    "closed_force_analytic": (closed_force_analytic, 8e5 * A_SEAT, 285.06183, 1e-6, ["geometry.seat_diameter"]),
    "held_stroke_orifice": (held_stroke_pressure,
                            0.5 * RHO * (20 * LPM / (CD * ref_area(0.4e-3) + CD_LEAK * A_LEAK)) ** 2, 187542.18, 1e-6,
                            ["geometry.seat_diameter", "fluid.density", "forces.discharge_coefficient"]),
    "steady_pressure_20lpm": (steady_p, X_20[1], 817605.41, 1e-6,
                              ["spring.preload", "spring.stiffness", "geometry.seat_diameter", "fluid.density",
                               "forces.discharge_coefficient", "forces.jet_angle_deg"]),
    "steady_stroke_20lpm": (steady_x, X_20[0], 1.9156666e-4, 1e-6,
                            ["spring.preload", "spring.stiffness", "geometry.seat_diameter", "fluid.density",
                             "forces.discharge_coefficient", "forces.jet_angle_deg"]),
    "saturation_flow": (saturation, saturation_analytic(), 1.8248321e-3, 1e-6,
                        ["spring.preload", "spring.stiffness", "geometry.seat_diameter", "fluid.density",
                         "forces.discharge_coefficient", "forces.jet_angle_deg", "poppet.stroke_max"]),
    "spring_law": (spring_force, F0 + K * 0.4e-3, 288.66, 1e-9, ["spring.preload", "spring.stiffness"]),
    "filling_capacity": (filling, filling_pressure(1 * LPM, 2e-4), 499593.46, 1e-5,
                         ["fluid.bulk_modulus", "hydraulics.volume"]),
}

# the values every parameter has in the reference valve (what +1 % is taken of)
NOMINAL = {"spring.preload": F0, "spring.stiffness": K, "geometry.seat_diameter": D, "fluid.density": RHO,
           "forces.discharge_coefficient": CD, "forces.jet_angle_deg": 69.0, "poppet.stroke_max": X_MAX,
           "fluid.bulk_modulus": B, "hydraulics.volume": V}


def test_literals_are_the_reference_valve():
    """The literals above are the reference valve's (so the pinned answers are its answers)."""
    valve = vl.load_valve()
    for key, value in NOMINAL.items():
        assert valve[key] == pytest.approx(value, rel=1e-12), key
    assert valve["hydraulics.leakage_area"] == A_LEAK and valve["hydraulics.leak_discharge_coefficient"] == CD_LEAK
    assert valve["outlet.pressure"] == 0.0 and valve["outlet.line_resistance"] == 0.0
    assert valve["hydraulics.leak_coefficient"] == 0.0 and valve["fluid.air_fraction"] == 0.0
    assert vl.open_lut().valve["geometry.seat_diameter"] == D


def test_pinned_numbers():
    """The independent formulas give the numbers of the docs (8.00 bar cracking, 285.06 N at 8 bar...)."""
    assert P_CRACK == pytest.approx(285.0 / (math.pi / 4 * 0.0213 ** 2), rel=1e-15)
    for name, (_, pinned, literal, _tol, _) in CASES.items():
        if literal is not None:
            assert pinned == pytest.approx(literal, rel=1e-7), name
    assert 0 < X_20[0] < X_MAX and P_CRACK < X_20[1] < 1.2 * P_CRACK


@pytest.mark.parametrize("name", sorted(CASES))
def test_known_answer(name):
    code, pinned, _, tol, _ = CASES[name]
    assert code({}) == pytest.approx(pinned, rel=tol)


@pytest.mark.parametrize("name,key", [(n, k) for n in sorted(CASES) for k in CASES[n][4]])
def test_one_percent_fails(name, key):
    """+1 % on a parameter that enters the answer moves it outside the pinned answer's tolerance."""
    code, pinned, _, tol, _ = CASES[name]
    got = code({key: NOMINAL[key] * 1.01})
    assert abs(got / pinned - 1.0) > tol, f"{name}: {key} + 1 % gives {got!r}, within {tol} of {pinned!r}"


def test_characteristic_approaches_cracking():
    """The steady characteristic falls to F0 / A_seat as the flow goes to zero (LUT and analytic)."""
    q = np.array([0.002, 0.01, 0.05, 0.2]) * LPM
    for lut in (None, "analytic"):
        ch = vl.characteristic(vl.load_valve(), lut, q=q)
        excess = ch.p / P_CRACK - 1.0
        assert np.all(excess > 0) and np.all(np.diff(excess) > 0), (lut, excess)
        assert excess[0] < 1e-4 and excess[1] < 1e-3
        assert ch.status == ["open"] * 4


def test_closed_force_lut_is_p_times_seat_area():
    """The committed table's model gives p A_seat on the closed seat at every pressure."""
    model = vl.force_model(vl.load_valve(), None)
    for p in (1e5, 5e5, 8e5, 20e5):
        assert float(model.force(0.0, p)) == pytest.approx(p * A_SEAT, rel=1e-9)


def test_lut_grid_orifice():
    """At a grid node the LUT model's flow is the table's Cd times pi d x sqrt(2 dp / rho) and its force the
    table's force (the spline passes through its nodes)."""
    lut = vl.open_lut()
    model = vl.force_model(vl.load_valve(), lut)
    xs, ps = lut.axes["stroke"], lut.axes["pressure_drop"]
    cd, fa = lut["cd"], lut["force_axial"]
    for i, j in ((0, 0), (3, 2), (7, 5), (5, 4)):
        q = cd[i, j] * math.pi * D * xs[i] * math.sqrt(2.0 * ps[j] / RHO)
        assert float(model.flow(xs[i], ps[j])) == pytest.approx(q, rel=1e-8)
        assert float(model.force(xs[i], ps[j])) == pytest.approx(fa[i, j], rel=1e-8)
