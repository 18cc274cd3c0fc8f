"""Known answers of valve networks (issue 23): each network is a valve file written as TOML, loaded by
``valvelut.config.load`` and built by ``valvelut.lumped.network.build``; every result is compared with its
closed-form answer.

    two volumes and an orifice   sqrt(dp(t)) = sqrt(dp0) - k t / 2, k = Cd A sqrt(2/rho) (1/C1 + 1/C2);
                                 final pressure (C1 p1 + C2 p2) / (C1 + C2)
    water hammer                 quarter-wave frequency c / 4L of a pipe from a reservoir to a closed end,
                                 c = sqrt(B_eff / rho) (also with a flexible wall); measured (eigenvalues):
                                 N = 1: -10.0 %, 2: -2.55 %, 5: -0.41 %, 10: -0.10 %, 20: -0.03 %, 40: -0.01 %
                                 (the closed end's own volume is 1e-9 m3: the pipe's end half-segments are held
                                 by its end nodes; before that fix +27 %, +10.6 %, +5.1 %, +2.5 %, +1.3 % at
                                 N = 2, 5, 10, 20, 40)
    Coulomb oscillator           turning points lose 2 F_d / k each half cycle (4 F_d / k a cycle), half
                                 period pi sqrt(m/k), stuck for good inside |k (x - x_eq)| <= F_s
    two oscillators in one network, impacts with restitution, laminar gap, orifice law, junction split,
    diaphragm area and its breakaway branches 2 F_s / A_eff apart, stops, the fluid spring of a piston,
    pipe friction (Hagen-Poiseuille, Blasius), a variable orifice with its flow force, wrong references
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from valvelut import config
from valvelut.errors import ConfigError
from valvelut.lumped.forces import DP_REG
from valvelut.lumped.friction import REST_HI, REST_LO, STICK
from valvelut.lumped.network import build, hybrid, links, steady
from valvelut.lumped.network.model import diaphragm_area


def load_net(tmp_path, toml: str, name: str = "valve.toml"):
    path = tmp_path / name
    path.write_text(toml, encoding="utf-8")
    return build.network(config.load(path))


def cap_state(net, node: str) -> int:
    """Index in the state vector of capacity node ``node``'s pressure."""
    return net.ip0 + net.cap_nodes.index(net.index(node))


# ---- 1. two volumes joined by an orifice: the exact blow-down -------------------------------------------
RHO, B = 1000.0, 1.0e9
V1, V2, P1, P2 = 1.0e-3, 0.5e-3, 50.0e5, 10.0e5
CD, AREA = 0.7, 1.0e-6

BLOWDOWN = f"""
fluid = {{ density = {RHO}, bulk_modulus = {B}, air_fraction = 0.0 }}
[v1]
kind = "node"
volume = {V1}
[v2]
kind = "node"
volume = {V2}
[orf]
kind = "orifice"
from = "v1"
to = "v2"
area = {AREA}
discharge_coefficient = {CD}
"""


def test_two_volumes_blow_down_exactly(tmp_path):
    net = load_net(tmp_path, BLOWDOWN)
    assert net.state_names() == ["p_v1", "p_v2"]
    c1, c2 = V1 / B, V2 / B
    assert net.capacity(net.index("v1"), P1) == pytest.approx(c1, rel=1e-15)
    k = CD * AREA * math.sqrt(2.0 / RHO) * (1.0 / c1 + 1.0 / c2)
    dp0 = P1 - P2
    t_empty = 2.0 * math.sqrt(dp0) / k  # 42.6 ms: sqrt(dp) reaches 0
    y0 = np.zeros(net.size)
    y0[cap_state(net, "v1")], y0[cap_state(net, "v2")] = P1, P2
    r = hybrid.simulate(net, 2.0 * t_empty, y0, dt_out=t_empty / 400, rtol=1e-9, atol=np.full(2, 1e-4))
    dp = r.out["p_v1"] - r.out["p_v2"]
    exact = np.maximum(math.sqrt(dp0) - 0.5 * k * r.t, 0.0) ** 2
    big = exact > 1e4  # where the regularised sqrt is the sqrt (relative 25 / dp^2 < 1e-7)
    assert big.sum() > 300
    err = np.max(np.abs(dp[big] - exact[big]) / exact[big])
    assert err < 1e-4, err  # measured 1.5e-7 (the final pressures: 4e-16)
    # mass conservation: both volumes end at the common pressure
    p_end = (c1 * P1 + c2 * P2) / (c1 + c2)
    assert r.out["p_v1"][-1] == pytest.approx(p_end, rel=1e-6)
    assert r.out["p_v2"][-1] == pytest.approx(p_end, rel=1e-6)
    assert abs(dp[-1]) < 1e-3 * DP_REG


# ---- 2. water hammer: the quarter-wave frequency c / 4L ---------------------------------------------------
L_PIPE, D_PIPE, B_W = 2.0, 0.01, 2.2e9
P_TANK = 5.0e5


def pipe_valve(n: int, wall: float) -> str:
    return f"""
fluid = {{ density = {RHO}, bulk_modulus = {B_W}, viscosity = 1.0e-6, air_fraction = 0.0 }}
[tank]
kind = "pressure"
pressure = {P_TANK}
[end]
kind = "node"
volume = 1.0e-9
[line]
kind = "pipe"
from = "tank"
to = "end"
length = {L_PIPE}
diameter = {D_PIPE}
segments = {n}
wall_compliance = {wall}
"""


def quarter_wave(wall: float) -> float:
    return links.wave_speed(B_W, RHO, wall) / (4.0 * L_PIPE)


def lowest_frequency(net, y) -> float:
    ev = steady.eigen(net, y)
    return float(np.min(np.abs(ev.imag[ev.imag > 0]))) / (2.0 * math.pi)


@pytest.mark.parametrize("wall", [0.0, 1.0e-9])  # 1e-9 1/Pa: a hose, c = 829 m/s instead of 1483 m/s
def test_quarter_wave_frequency_needs_enough_segments(tmp_path, wall):
    assert links.wave_speed(B_W, RHO) == pytest.approx(math.sqrt(B_W / RHO), rel=1e-14)
    assert links.wave_speed(B_W, RHO, wall) == pytest.approx(1.0 / math.sqrt(RHO * (1 / B_W + wall)), rel=1e-14)
    f0 = quarter_wave(wall)
    err = {}
    for n in (1, 2, 5, 20, 40):
        net = load_net(tmp_path, pipe_valve(n, wall), f"pipe{n}.toml")
        st = steady.solve(net)
        assert st.status == "open"
        assert st.out["p_end"] == pytest.approx(P_TANK, rel=1e-12)  # no flow: the reservoir's pressure
        err[n] = lowest_frequency(net, st.y) / f0 - 1.0
    # measured: -10.0 %, -2.55 %, -0.41 %, -0.03 %, -0.01 % (the same with the flexible wall)
    assert abs(err[1]) > 0.05 and abs(err[2]) > 0.02
    assert abs(err[5]) < 0.01 and abs(err[20]) < 0.002 and abs(err[40]) < 0.001
    assert abs(err[40]) < abs(err[20]) < abs(err[5]) < abs(err[2]) < abs(err[1])


def zero_crossings(t, s, band):
    """Times where s crosses 0 between excursions beyond +-band (linear interpolation; ringing ignored)."""
    out, side, cand = [], 0, None
    for j in range(1, t.size):
        if s[j - 1] * s[j] < 0:
            cand = t[j - 1] - s[j - 1] * (t[j] - t[j - 1]) / (s[j] - s[j - 1])
        now = 1 if s[j] > band else (-1 if s[j] < -band else 0)
        if now and now != side:
            if side:
                out.append(cand)
            side = now
    return np.array(out)


@pytest.mark.parametrize("wall", [0.0, 1.0e-9])
def test_water_hammer_transient_rings_at_quarter_wave(tmp_path, wall):
    """The pipe pressurised 0.1 bar above the reservoir, released: the closed end's pressure swings at c/4L."""
    f0 = quarter_wave(wall)
    measured = {}
    for n in (2, 20):
        net = load_net(tmp_path, pipe_valve(n, wall), f"hammer{n}.toml")
        y0 = steady.solve(net).y
        y0[net.ip0:net.iq0] += 1.0e4  # every capacity node of the pipe
        r = hybrid.simulate(net, 5.0 / f0, y0, dt_out=1.0 / (200 * f0))
        s = r.out["p_end"] - P_TANK
        assert s[0] == pytest.approx(1.0e4) and np.min(s) < -0.9e4  # swings to the other side
        tc = zero_crossings(r.t, s, 0.5e4)
        assert tc.size >= 9
        period = 2.0 * (tc[-1] - tc[0]) / (tc.size - 1)
        measured[n] = 1.0 / (period * f0) - 1.0
    # measured: N = 2: -1.7 %, N = 20: -0.02 %
    assert abs(measured[20]) < 0.005
    assert abs(measured[2]) > 5 * abs(measured[20])


# ---- 3. a mass on a spring with Coulomb friction -------------------------------------------------------------
M, K, FS, FD = 0.1, 1000.0, 0.45, 0.3  # omega = 100 rad/s; 2 F_d / k = 0.6 mm a half cycle, F_s / k = 0.45 mm
X_EQ, X0 = 5.0e-3, 9.0e-3


def oscillator(push: str = "force", name: str = "mass", m=M, k=K, fs=FS, fd=FD, x_eq=X_EQ) -> str:
    if push == "force":  # x_eq = F / k
        extra = f"[{name}.force]\nconstant = {k * x_eq}\n"
    else:  # the same force from a constant pressure on an area
        extra = f'[tank]\nkind = "pressure"\npressure = 5.0e4\n[{name}.pressures]\ntank = {k * x_eq / 5.0e4}\n'
    return f"""
[{name}]
kind = "moving"
mass = {m}
stroke_min = 0.0
stroke_max = 0.01
spring = {{ stiffness = {k}, preload = 0.0 }}
friction = {{ static = {fs}, dynamic = {fd} }}
{extra}"""


def turning_points(m, k, fs, fd, x_eq, x0) -> list:
    """(t, x) of the analytic turning points: amplitude a_n = a_0 - 2 n F_d / k on alternate sides, each half
    period pi sqrt(m/k) later, until k a_n <= F_s (stuck for good)."""
    turns, a, n = [], x0 - x_eq, 0
    while True:
        turns.append((n * math.pi * math.sqrt(m / k), x_eq + (-1) ** n * a))
        if k * a <= fs:
            return turns
        a -= 2.0 * fd / k
        n += 1


def check_turns(events, turns, rel=1e-6):
    assert [e["kind"] for e in events] == ["breakaway"] + ["reverse"] * (len(turns) - 2) + ["stick"]
    for e, (t_a, x_a) in zip(events, turns):
        assert e["x"] == pytest.approx(x_a, rel=rel)  # measured 5e-8
        assert e["t"] == pytest.approx(t_a, rel=rel, abs=1e-12)


@pytest.mark.parametrize("push", ["force", "pressure"])
def test_coulomb_oscillator_turning_points_and_rest(tmp_path, push):
    net = load_net(tmp_path, oscillator(push))
    assert net.state_names() == ["x_mass", "v_mass"]
    r = hybrid.simulate(net, 0.4, np.array([X0, 0.0]), rtol=1e-8, atol=np.array([1e-13, 1e-10]))
    turns = turning_points(M, K, FS, FD, X_EQ, X0)
    assert len(turns) == 7 and turns[-1][1] == pytest.approx(5.4e-3, rel=1e-12)
    check_turns(r.events, turns)
    # per cycle 4 F_d / k of amplitude
    amps = [abs(e["x"] - X_EQ) for e in r.events]
    for a0, a2 in zip(amps, amps[2:]):
        assert a0 - a2 == pytest.approx(4.0 * FD / K, rel=1e-4)
    # stuck for good at the last turning point, inside the band |k (x - x_eq)| <= F_s
    assert r.modes[0, -1] == STICK and r.y[1, -1] == 0.0
    assert r.y[0, -1] == pytest.approx(turns[-1][1], rel=1e-6)
    assert abs(K * (r.y[0, -1] - X_EQ)) <= FS
    assert r.t[-1] == pytest.approx(0.4)


def test_two_coulomb_oscillators_in_one_network_keep_their_own_events(tmp_path):
    b = dict(m=0.05, k=3000.0, fs=1.0, fd=0.8, x_eq=4e-3)  # omega 245 rad/s, 8 turning points
    net = load_net(tmp_path, oscillator(name="a") + oscillator(name="b", **b))
    assert net.part_names == ["a", "b"]
    r = hybrid.simulate(net, 0.4, np.array([X0, 0.0, 8e-3, 0.0]), rtol=1e-8, atol=np.array([1e-13, 1e-10] * 2))
    check_turns([e for e in r.events if e["part"] == "a"], turning_points(M, K, FS, FD, X_EQ, X0))
    check_turns([e for e in r.events if e["part"] == "b"], turning_points(x0=8e-3, **b))
    assert list(r.modes[:, -1]) == [STICK, STICK]
    assert r.y[2, -1] == pytest.approx(turning_points(x0=8e-3, **b)[-1][1], rel=1e-6)  # 3.733 mm


def test_bouncing_on_a_stop_with_restitution(tmp_path):
    """A mass pushed onto its lower stop by a constant force: each impact returns e times the velocity, the
    hops last 2 e |v| m / F, and it comes to rest on the stop (rest_lo)."""
    m, f, e, x0 = 0.1, 1.0, 0.5, 5e-3
    net = load_net(tmp_path, f"""
[ball]
kind = "moving"
mass = {m}
stroke_min = 0.0
stroke_max = 0.01
restitution = {e}
[ball.force]
constant = {-f}
""")
    r = hybrid.simulate(net, 0.2, np.array([x0, 0.0]), rtol=1e-10, atol=np.array([1e-14, 1e-12]))
    g = f / m
    t, v = math.sqrt(2 * x0 / g), -math.sqrt(2 * g * x0)
    impacts = [ev for ev in r.events if ev["kind"] == "impact_lo"]
    assert len(impacts) >= 8
    for ev in impacts[:8]:
        assert ev["t"] == pytest.approx(t, rel=1e-9)
        assert ev["v_before"] == pytest.approx(v, rel=1e-6)
        assert ev["v_after"] == pytest.approx(-e * ev["v_before"], rel=1e-12)
        t, v = t + 2 * e * abs(v) / g, e * v
    t_rest = math.sqrt(2 * x0 / g) * (1 + 2 * e / (1 - e))  # the sum of all hops
    assert r.events[-1]["kind"] == "rest_lo" and r.events[-1]["t"] == pytest.approx(t_rest, rel=1e-3)
    assert r.modes[0, -1] == REST_LO and r.y[0, -1] == 0.0 and r.y[1, -1] == 0.0


# ---- 4. laminar gap, orifice law, junction split, diaphragm, stops, references --------------------------------
def test_laminar_gap_pressure_and_filling(tmp_path):
    rho, nu, q = 870.0, 3.2e-5, 2.0e-6
    d, h, length, vol, bulk, p_tank = 0.02, 15e-6, 8e-3, 2.0e-5, 1.6e9, 1.0e5
    net = load_net(tmp_path, f"""
fluid = {{ density = {rho}, viscosity = {nu}, bulk_modulus = {bulk}, air_fraction = 0.0 }}
[supply]
kind = "flow_source"
into = "chamber"
flow = {q}
[chamber]
kind = "node"
volume = {vol}
[tank]
kind = "pressure"
pressure = {p_tank}
[gap]
kind = "laminar_gap"
from = "chamber"
to = "tank"
diameter = {d}
clearance = {h}
length = {length}
""")
    g = math.pi * d * h ** 3 / (12.0 * rho * nu * length)  # Q / dp [m3/s/Pa]
    st = steady.solve(net)
    assert st.status == "open"
    assert st.out["p_chamber"] == pytest.approx(p_tank + q / g, rel=1e-9)  # 9.3 bar above the tank
    assert st.out["q_gap"] == pytest.approx(q, rel=1e-9)
    # filling from the tank's pressure: p - p_tank = (q / g) (1 - exp(-g t / C))
    tau = (vol / bulk) / g
    assert steady.eigen(net, st.y)[0].real == pytest.approx(-1.0 / tau, rel=1e-6)  # the linearisation: -g / C
    y0 = np.zeros(net.size)
    y0[cap_state(net, "chamber")] = p_tank
    r = hybrid.simulate(net, 5 * tau, y0, dt_out=tau / 20, rtol=1e-9, atol=np.full(1, 1e-3))
    exact = p_tank + q / g * (1.0 - np.exp(-r.t / tau))
    assert np.max(np.abs(r.out["p_chamber"] - exact)) < 1e-6 * q / g


def test_orifice_flow_is_odd_and_smooth_at_zero(tmp_path):
    net = load_net(tmp_path, BLOWDOWN)
    orf = net.links[0]
    k = CD * AREA * math.sqrt(2.0 / RHO)
    for dp in (1e-3, 1.0, 10.0, 1e3, 1e6):
        assert orf.flow(-dp, 0.0) == -orf.flow(dp, 0.0)
    assert orf.flow(0.0, 0.0) == 0.0
    # far from 0: the orifice law, relative error 25 / dp^2 of the regularisation
    assert orf.flow(1e6, 0.0) == pytest.approx(k * math.sqrt(1e6), rel=1e-10)
    assert orf.flow(1e4, 0.0) == pytest.approx(k * 1e2, rel=1e-6)
    # at 0: a finite slope k / sqrt(DP_REG), the same from both sides (no kink)
    slope0 = k / math.sqrt(DP_REG)
    for h in (1e-2, 1e-4):
        assert orf.flow(h, 0.0) / h == pytest.approx(slope0, rel=1e-5)
        assert orf.flow(-h, 0.0) / -h == pytest.approx(slope0, rel=1e-5)
    # through the network: the flow at the nodes' pressures
    y = np.array([2.0e5 + 1.0, 2.0e5])
    assert net.flows(y, net.pressures(0.0, y))[0] == pytest.approx(orf.flow(1.0, 0.0), rel=1e-12)


JUNCTION = """
fluid = { density = 850.0, air_fraction = 0.0 }
[supply]
kind = "flow_source"
into = "inlet"
flow = 1.0e-4
[inlet]
kind = "node"
volume = 1.0e-5
[feed]
kind = "orifice"
from = "inlet"
to = "j"
area = 2.0e-5
discharge_coefficient = 0.8
[j]
kind = "node"
volume = 0.0
[tank]
kind = "pressure"
pressure = 2.0e5
[o1]
kind = "orifice"
from = "j"
to = "tank"
area = 2.0e-6
discharge_coefficient = 0.6
[o2]
kind = "orifice"
from = "j"
to = "tank"
area = 5.0e-6
discharge_coefficient = 0.7
"""


def test_junction_splits_the_flow(tmp_path):
    net = load_net(tmp_path, JUNCTION)
    assert net.state_names() == ["p_inlet"]  # the junction j has no state
    q, rho = 1.0e-4, 850.0
    c1, c2 = 0.6 * 2.0e-6, 0.7 * 5.0e-6
    dp_j = 0.5 * rho * (q / (c1 + c2)) ** 2  # 1.92 bar
    dp_feed = 0.5 * rho * (q / (0.8 * 2.0e-5)) ** 2
    st = steady.solve(net)
    assert st.status == "open"
    assert st.out["p_j"] == pytest.approx(2.0e5 + dp_j, rel=1e-8)
    assert st.out["p_inlet"] == pytest.approx(2.0e5 + dp_j + dp_feed, rel=1e-8)
    assert st.out["q_o1"] == pytest.approx(q * c1 / (c1 + c2), rel=1e-8)
    assert st.out["q_o2"] == pytest.approx(q * c2 / (c1 + c2), rel=1e-8)
    # a transient (the junction solved at every instant) settles on the same state
    y0 = np.array([2.0e5])
    r = hybrid.simulate(net, 0.05, y0, dt_out=1e-3)
    assert r.out["p_j"][-1] == pytest.approx(st.out["p_j"], rel=1e-6)
    assert np.allclose(r.out["q_o1"] + r.out["q_o2"], r.out["q_feed"], rtol=1e-10, atol=1e-15)


D_OUT, D_CEN, KD, F0, K_SP = 40e-3, 20e-3, 500.0, 200.0, 2.0e4


def diaphragm_valve(p_cmd: float, p_back: float) -> str:
    return f"""
[cmd]
kind = "pressure"
pressure = {p_cmd}
[back]
kind = "pressure"
pressure = {p_back}
[dia]
kind = "moving"
mass = 0.05
stroke_min = 0.0
stroke_max = 2.0e-3
diaphragm_diameter = {D_OUT}
diaphragm_centre_diameter = {D_CEN}
diaphragm_front = "cmd"
diaphragm_back = "back"
diaphragm_stiffness = {KD}
spring = {{ stiffness = {K_SP}, preload = {F0} }}
damping = {{ viscous = 5.0 }}
"""


def test_diaphragm_effective_area_force_balance(tmp_path):
    a_eff = math.pi * (D_OUT ** 2 + D_OUT * D_CEN + D_CEN ** 2) / 12.0  # 7.33 cm2
    assert diaphragm_area(D_OUT, D_CEN) == pytest.approx(a_eff, rel=1e-15)
    assert diaphragm_area(D_OUT, D_OUT) == pytest.approx(math.pi * D_OUT ** 2 / 4, rel=1e-15)  # a piston
    p_cmd, p_back = 4.0e5, 1.0e5
    net = load_net(tmp_path, diaphragm_valve(p_cmd, p_back))
    assert net.parts[0].a_eff == pytest.approx(a_eff, rel=1e-15)
    st = steady.solve(net)
    assert st.status == "open" and st.at == ["free"]
    x = st.out["x_dia"]
    assert x == pytest.approx(((p_cmd - p_back) * a_eff - F0) / (K_SP + KD), rel=1e-9)  # 1.0 mm
    assert (p_cmd - p_back) * a_eff == pytest.approx(F0 + (K_SP + KD) * x, rel=1e-9)


def test_diaphragm_breakaway_branches_are_2_fs_over_a_eff_apart(tmp_path):
    """The steady branches with static friction F_s: x = ((p_f - p_b) A_eff - F0 -+ F_s) / k (up / down), so
    at one stroke the command pressures of the two branches differ by 2 F_s / A_eff (the hysteresis law)."""
    fs, p_cmd, p_back = 6.0, 4.0e5, 1.0e5
    toml = diaphragm_valve(p_cmd, p_back) + f"[dia.friction]\nstatic = {fs}\ndynamic = {0.8 * fs}\n"
    net = load_net(tmp_path, toml)
    a_eff, kk = diaphragm_area(D_OUT, D_CEN), K_SP + KD
    x = {}
    for branch, sign in (("up", 1.0), ("down", -1.0)):
        st = steady.solve(net, branch=[branch])
        assert st.status == "open"
        x[branch] = st.out["x_dia"]
        assert x[branch] == pytest.approx(((p_cmd - p_back) * a_eff - F0 - sign * fs) / kk, rel=1e-9)
        assert st.out["h_dia"] == pytest.approx(sign * fs, rel=1e-9)
    assert x["down"] - x["up"] == pytest.approx(2.0 * fs / kk, rel=1e-9)
    # the same stroke on both branches: p_up - p_down = 2 F_s / A_eff (163.7 mbar here)
    p_up = (F0 + kk * x["up"] + fs) / a_eff + p_back
    p_down = (F0 + kk * x["up"] - fs) / a_eff + p_back
    assert p_up == pytest.approx(p_cmd, rel=1e-12)
    assert p_up - p_down == pytest.approx(2.0 * fs / a_eff, rel=1e-12)
    net.set_signal("cmd", p_down)
    assert steady.solve(net, branch=["down"]).out["x_dia"] == pytest.approx(x["up"], rel=1e-9)


@pytest.mark.parametrize("p_cmd, stop", [(9.0e5, "hi"), (1.5e5, "lo")])
def test_part_pushed_past_its_stop_rests_there(tmp_path, p_cmd, stop):
    p_back = 1.0e5
    net = load_net(tmp_path, diaphragm_valve(p_cmd, p_back))
    a_eff = diaphragm_area(D_OUT, D_CEN)
    x_stop = 2.0e-3 if stop == "hi" else 0.0
    st = steady.solve(net)
    assert st.status == "saturated" and st.at == [stop]
    assert st.out["x_dia"] == x_stop
    # the stop carries the rest of the force: h = (p_f - p_b) A_eff - F0 - k x_stop
    h = (p_cmd - p_back) * a_eff - F0 - (K_SP + KD) * x_stop
    assert st.out["h_dia"] == pytest.approx(h, rel=1e-9)
    assert (h > 0) == (stop == "hi") and abs(h) > 50.0
    if stop == "hi":  # a transient from the lower stop runs up to the upper stop and stays there
        r = hybrid.simulate(net, 0.2, np.zeros(2))
        assert r.modes[0, -1] == REST_HI and r.y[0, -1] == x_stop
        assert r.count("rest_hi") == 1


def test_piston_on_a_sealed_volume_is_a_fluid_spring(tmp_path):
    """A pressure area on a capacity node displaces its volume: the chamber is a spring A^2 / C in parallel
    with the mechanical one, omega^2 = (k + A^2 B / V) / m (the sign of the displaced volume)."""
    area, vol, bulk, m, k, f0 = 2e-4, 1e-5, 1.5e9, 0.2, 1e4, -10.0
    net = load_net(tmp_path, f"""
fluid = {{ bulk_modulus = {bulk}, air_fraction = 0.0 }}
[chamber]
kind = "node"
volume = {vol}
[piston]
kind = "moving"
mass = {m}
stroke_min = 0.0
stroke_max = 0.01
spring = {{ stiffness = {k}, preload = {f0} }}
pressures = {{ chamber = {area} }}
""")
    y = np.array([1e-3, 0.0, (f0 + k * 1e-3) / area])  # an equilibrium: p A = F0 + k x
    assert np.allclose(net.rhs([1.0])(0.0, y), 0.0, atol=1e-9)
    ev = steady.eigen(net, y)
    omega = float(np.max(ev.imag))
    assert omega == pytest.approx(math.sqrt((k + area * area * bulk / vol) / m), rel=1e-6)  # 5482 rad/s
    assert np.max(np.abs(ev.real)) < 1e-6 * omega  # no damping in the model: a neutral oscillation


@pytest.mark.parametrize("regime", ["laminar", "turbulent"])
def test_pipe_steady_flow_hagen_poiseuille_and_blasius(tmp_path, regime):
    rho, d, length, n = 870.0, 4e-3, 1.5, 4
    area = math.pi * d * d / 4.0
    if regime == "laminar":  # Re 19: Q = pi d^4 dp / (128 mu L)
        nu, dp = 4e-5, 2e4
        q = math.pi * d ** 4 * dp / (128.0 * rho * nu * length)
    else:  # Re 4000: dp = 0.3164 Re^-0.25 (L/d) rho v^2 / 2
        nu, v = 1e-6, 1.0
        q = v * area
        dp = 0.3164 * (v * d / nu) ** -0.25 * (length / d) * rho * v * v / 2.0
    net = load_net(tmp_path, f"""
fluid = {{ density = {rho}, viscosity = {nu} }}
[a]
kind = "pressure"
pressure = {1e5 + dp}
[b]
kind = "pressure"
pressure = 1e5
[line]
kind = "pipe"
from = "a"
to = "b"
length = {length}
diameter = {d}
segments = {n}
""")
    st = steady.solve(net)
    assert st.status == "open"
    for i in range(n):
        assert st.out[f"q_line[{i}]"] == pytest.approx(q, rel=1e-9)
    for i in range(1, n):  # the drop is linear along the pipe
        assert st.y[cap_state(net, f"line.{i}")] == pytest.approx(1e5 + dp * (1 - i / n), rel=1e-9)


def poppet_valve(flow_force: bool) -> str:
    """A spring-loaded poppet on a seat of area A_s, opened by the inlet's pressure, its flow through the
    variable orifice A = pi d (x - overlap) (an analytic relief valve)."""
    return f"""
fluid = {{ density = 870.0 }}
[supply]
kind = "flow_source"
into = "inlet"
flow = 5e-4
[inlet]
kind = "node"
volume = 1e-5
[tank]
kind = "pressure"
pressure = 0.0
[plug]
kind = "moving"
mass = 0.02
stroke_max = 3e-3
spring = {{ stiffness = 2e4, preload = 100.0 }}
damping = {{ viscous = 10.0 }}
pressures = {{ inlet = 1.2e-4 }}
[seat]
kind = "orifice"
from = "inlet"
to = "tank"
part = "plug"
diameter = 12e-3
overlap = 0.1e-3
discharge_coefficient = 0.65
jet_angle_deg = 69.0
flow_force = {str(flow_force).lower()}
"""


@pytest.mark.parametrize("flow_force", [False, True])
def test_variable_orifice_poppet_steady_state(tmp_path, flow_force):
    """p A_s = F0 + k x + F_flow, Q = Cd pi d (x - overlap) sqrt(2 p / rho), F_flow = rho Q^2 cos(theta) / (Cd A)."""
    from scipy.optimize import brentq

    rho, q, a_s, cd = 870.0, 5e-4, 1.2e-4, 0.65
    cos = math.cos(math.radians(69.0)) if flow_force else 0.0

    def p_of(x):
        return 0.5 * rho * (q / (cd * math.pi * 12e-3 * (x - 0.1e-3))) ** 2

    def resid(x):
        return p_of(x) * a_s - 100.0 - 2e4 * x - rho * q * q * cos / (cd * math.pi * 12e-3 * (x - 0.1e-3))

    x = brentq(resid, 0.1e-3 + 1e-7, 3e-3, xtol=1e-16, rtol=1e-15)  # 0.543 mm, 0.529 mm with the flow force
    st = steady.solve(load_net(tmp_path, poppet_valve(flow_force)))
    assert st.status == "open"
    assert st.out["x_plug"] == pytest.approx(x, rel=1e-8)
    assert st.out["p_inlet"] == pytest.approx(p_of(x), rel=1e-8)  # 9.24 bar, 9.83 bar with the flow force


@pytest.mark.parametrize("source, edit, key", [
    ("blowdown", ('to = "v2"', 'to = "v3"'), "orf.to = 'v3'"),
    ("blowdown", ('from = "v1"', 'from = "v0"'), "orf.from = 'v0'"),
    ("blowdown", ("area = ", 'part = "poppt"\ndiameter = 0.01\narea = '), "orf.part = 'poppt'"),
    ("poppet", ('part = "plug"', 'part = "plgu"'), "seat.part = 'plgu'"),
    ("oscillator", ("tank = ", "tnak = "), "mass.pressures = 'tnak'"),
    ("oscillator", ("stiffness = ", "stifness = "), "mass.spring.stifness"),
    ("oscillator", ("[tank]", "[mass.dampng]\nviscous = 1.0\n[tank]"), "mass.dampng"),
    ("diaphragm", ('diaphragm_back = "back"', 'diaphragm_back = "bak"'), "dia.diaphragm_back = 'bak'"),
    ("junction", ('into = "inlet"', 'into = "inlte"'), "supply.into = 'inlte'"),
    ("poppet", ("[plug]", "[poppet]"), "[poppet] is a section of the valve file, not a part"),
])
def test_wrong_reference_is_one_line_naming_the_key(tmp_path, source, edit, key):
    toml = {"blowdown": BLOWDOWN, "oscillator": oscillator("pressure"), "junction": JUNCTION,
            "diaphragm": diaphragm_valve(4e5, 1e5), "poppet": poppet_valve(False)}[source]
    assert edit[0] in toml
    path = tmp_path / "bad.toml"
    path.write_text(toml.replace(*edit), encoding="utf-8")
    with pytest.raises(ConfigError) as exc:
        config.load(path)
    msg = str(exc.value)
    assert "\n" not in msg and key in msg and msg.startswith(str(path))
