"""The compiled fast evaluation of a network equals the straightforward one (issue 23, item 5).

``Network.evaluate`` / ``rhs`` / ``active`` / ``outputs`` (``valvelut.lumped.network.fast``) against
``Network.evaluate_reference`` / ``rhs_reference`` (pressures -> flows -> net_inflow -> forces over numpy
arrays) at random states, to 1e-12 relative (of each vector's largest magnitude): the relief valve as a
network (its table, with and without a junction port), and a small network of two moving parts with a
2-segment pipe, a junction of volume 0, a table orifice with the transient flow force, a laminar gap,
a diaphragm and entrained air.
"""
from __future__ import annotations

import copy
import pickle
import types

import numpy as np
import pytest

from valvelut import config, paths
from valvelut.lumped import forces, inputs
from valvelut.lumped.network import build, hybrid, links, steady

REL = 1e-12
LPM = 1.0 / 60000.0

SMALL_PARTS = {
    "supply": {"kind": "pressure", "pressure": 30e5},
    "tank": {"kind": "pressure", "pressure": 0.0},
    "line": {"kind": "pipe", "from": "supply", "to": "a", "length": 0.5, "diameter": 6e-3, "segments": 2,
             "local_loss": 1.0, "wall_compliance": 1e-9, "roughness": 20e-6},
    "a": {"kind": "node", "volume": 4e-6},
    "seat": {"kind": "lut_orifice", "from": "a", "to": "j", "part": "plug", "transient_flow_force": True,
             "damping_length": 0.01, "leakage_area": 1e-8},
    "j": {"kind": "node", "volume": 0.0},
    "out": {"kind": "orifice", "from": "j", "to": "tank", "area": 2e-5},
    "gap": {"kind": "laminar_gap", "from": "a", "to": "c"},
    "pilot": {"kind": "orifice", "from": "j", "to": "c", "part": "spool", "diameter": 2e-3, "overlap": 0.05e-3,
              "flow_force": True, "leak_coefficient": 1e-13, "opens": "down"},
    "c": {"kind": "node", "volume": 2e-6},
    "drain": {"kind": "orifice", "from": "c", "to": "tank", "area": 1e-6, "discharge_coefficient": 0.7},
    "leakin": {"kind": "flow_source", "into": "j", "flow": 1e-6},
    "plug": {"kind": "moving", "mass": 0.01, "stroke_max": 1.5e-3, "spring": {"stiffness": 3e4, "preload": 40.0},
               "damping": {"viscous": 150.0}, "friction": {"static": 3.0, "dynamic": 2.0}, "pressures": {"c": -2e-5}},
    "spool": {"kind": "moving", "mass": 0.02, "stroke_max": 1e-3, "spring": {"stiffness": 1e4, "preload": 5.0},
              "diaphragm_diameter": 20e-3, "diaphragm_centre_diameter": 10e-3, "diaphragm_front": "c",
              "diaphragm_back": "j", "pressures": {"a": 1e-6}, "force": {"constant": 2.0}, "damping": {"viscous": 50.0}},
}


@pytest.fixture(scope="module")
def model():
    return forces.load_model(types.SimpleNamespace(lut=None, model="lut"), config.load())


def small_network(model, air=0.0, junction_volume=0.0):
    raw = config.load_raw(paths.reference_valve())
    raw.update(copy.deepcopy(SMALL_PARTS))
    raw["j"]["volume"] = junction_volume
    raw.setdefault("fluid", {})["air_fraction"] = air
    return build.network(config.resolve(raw), model)


def relief_network(model, line_resistance=0.0):
    cfg = config.load(overrides={"friction.static": 3.0, "friction.dynamic": 2.0,
                                 "outlet.line_resistance": line_resistance, "hydraulics.leakage_area": 1e-8})
    return build.network(cfg, model)


def random_state(net, rng):
    y = np.zeros(net.size)
    for i, p in enumerate(net.parts):
        y[2 * i] = rng.uniform(p.law.stroke_min, p.law.stroke_max)
        y[2 * i + 1] = rng.normal() * 0.05 * (rng.uniform() > 0.2)
    y[net.ip0:net.iq0] = rng.uniform(-0.5e5, 45e5, net.iq0 - net.ip0)
    y[net.iq0:] = rng.normal(size=net.size - net.iq0) * 1e-4
    return y


def close(a, b) -> float:
    """|a - b| relative to the largest magnitude of a (0 for equal zero vectors)."""
    a, b = np.atleast_1d(np.asarray(a, float)), np.atleast_1d(np.asarray(b, float))
    scale = float(np.max(np.abs(a), initial=0.0))
    return float(np.max(np.abs(a - b), initial=0.0)) / scale if scale > 0 else float(np.max(np.abs(b), initial=0.0))


def close_each(a, b, floor: float) -> float:
    """Largest |a_i - b_i| / max(|a_i|, floor max|a|): every element on its own scale."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    den = np.maximum(np.abs(a), floor * max(float(np.max(np.abs(a), initial=0.0)), 1e-300))
    return float(np.max(np.abs(a - b) / den, initial=0.0))


def close_rhs(net, a, b) -> float:
    """The right-hand sides compared per block: each part's x' and v', the node pressures, the pipe flows."""
    blocks = [[k] for k in range(2 * net.n_parts)] + [list(range(net.ip0, net.iq0)), list(range(net.iq0, net.size))]
    return max(close(np.asarray(a)[g], np.asarray(b)[g]) for g in blocks if g)


def compare_at_random_states(net, n=60, seed=3):
    """Worst relative difference fast vs reference at n random states and input times.  A junction's
    Newton starts at the last root found (its tolerance shows in forces through dp/dt): each fast result
    is compared with a reference evaluation made right after it, at its root."""
    rng = np.random.default_rng(seed)
    worst = 0.0
    for _ in range(n):
        y, t = random_state(net, rng), rng.uniform(0.0, 0.05)
        signs = rng.choice([-1.0, 0.0, 1.0], size=net.n_parts).tolist()
        for _ in range(3):  # from the last random state's root to this one's
            net.evaluate_reference(t, y)
        new = net.evaluate(t, y)
        ref = net.evaluate_reference(t, y)
        worst = max(worst, close(ref[0], new[0]), close_each(ref[1], new[1], 1e-9), close_each(ref[2], new[2], 1e-6),
                    close(ref[3], new[3]))
        fast = net.rhs(signs)(t, y)
        worst = max(worst, close_rhs(net, net.rhs_reference(signs)(t, y), fast))
        for i in range(net.n_parts):
            h = net.active(t, y, i)
            worst = max(worst, close(net.evaluate_reference(t, y)[3][i], h))
        out = net.outputs(t, y)
        ref = net.evaluate_reference(t, y)
        for k, name in enumerate(net.node_names):
            if "." not in name:
                worst = max(worst, abs(out[f"p_{name}"] - ref[0][k]) / max(np.max(np.abs(ref[0])), 1.0))
        for j, lk in enumerate(net.links):
            worst = max(worst, abs(out[f"q_{lk.name}"] - ref[1][j]) / max(np.max(np.abs(ref[1])), 1e-300))
    return worst


def test_relief_network_fast_equals_reference(model):
    net = relief_network(model)
    assert [type(lk).__name__ for lk in net.links] == ["LutOrifice", "Orifice"]
    assert compare_at_random_states(net) <= REL


def test_relief_network_with_a_junction_port(model):
    net = relief_network(model, line_resistance=2e11)
    assert net.junctions == [net.index("port")]
    assert compare_at_random_states(net) <= REL


@pytest.mark.parametrize("air", [0.0, 0.02])
@pytest.mark.parametrize("junction_volume", [0.0, 1e-6])
def test_two_part_network_with_pipe_and_junction(model, air, junction_volume):
    """With the junction (its Newton between generated functions) and with node j given a volume."""
    net = small_network(model, air, junction_volume)
    assert net.n_parts == 2 and len(net.junctions) == (junction_volume == 0) and len(net.inertial) == 2
    assert {type(lk).__name__ for lk in net.links} == {"PipeSegment", "LutOrifice", "Orifice", "LaminarGap"}
    assert compare_at_random_states(net) <= REL
    assert "def ev(" in net.compiled().source or net.junctions


@pytest.mark.parametrize("junction_volume", [0.0, 1e-6])
def test_other_link_kinds_are_called_through_their_methods(model, junction_volume):
    """A link class the fast path does not know (here a subclass of Orifice) is called, not inlined."""
    class Bent(links.Orifice):
        def flow(self, dp, x):
            return 1.01 * super().flow(dp, x)

    net = small_network(model, 0.0, junction_volume)
    net.links[net.links.index(next(lk for lk in net.links if lk.name == "pilot"))].__class__ = Bent
    net.recompile()
    assert compare_at_random_states(net, n=20) <= REL
    y = random_state(net, np.random.default_rng(5))
    j = [lk.name for lk in net.links].index("pilot")
    assert net.evaluate(0.0, y)[1][j] == pytest.approx(1.01 * links.Orifice.flow(net.links[j], *pilot_args(net, y)),
                                                       rel=1e-12)


def pilot_args(net, y):
    lk = next(lk for lk in net.links if lk.name == "pilot")
    P = net.evaluate_reference(0.0, y)[0]
    return P[lk.a] - P[lk.b], y[2 * lk.part]


def test_memo_follows_signals(model):
    """The memoised last evaluation is not reused after the inputs change."""
    net = small_network(model)
    y = random_state(net, np.random.default_rng(7))
    p1 = net.evaluate(0.01, y)[0][net.index("supply")]
    net.set_signal("supply", 35e5)
    assert p1 == 30e5 and net.evaluate(0.01, y)[0][net.index("supply")] == 35e5


def test_a_network_pickles_without_its_generated_code(model):
    net = small_network(model, 0.0, 1e-6)
    y = random_state(net, np.random.default_rng(11))
    h = net.evaluate(0.01, y)[3]
    other = pickle.loads(pickle.dumps(net))
    assert np.array_equal(other.evaluate(0.01, y)[3], h) and "def ev(" in other.compiled().source


def test_two_part_transient_equal_on_both_paths(model):
    """A short transient of the small network (breakaway, stick, breakaway): both paths give the same samples.
    (Node j gets a volume here: a junction's Newton starts at the last root, so its tolerance, 1e-13 of the
    flows, makes the two paths' histories differ by far more than round-off in dp/dt of a small node.)"""
    net = small_network(model, junction_volume=1e-6)
    net.set_signal("supply", 30e5)
    y0 = steady.solve(net).y
    net.set_signal("supply", inputs.PiecewiseLinear([0.0005, 0.0005, 0.002, 0.002], [30e5, 40e5, 40e5, 25e5]))
    runs = []
    for fast in (False, True):
        net.fast = fast
        runs.append(hybrid.simulate(net, 0.004, np.array(y0), dt_out=2e-5))
    net.fast = True
    a, b = runs
    assert a.t.shape == b.t.shape and np.array_equal(a.t, b.t)
    kinds = [e["kind"] for e in b.events]
    assert [e["kind"] for e in a.events] == kinds == ["breakaway", "stick", "breakaway"]
    for k in a.out:
        assert close(a.out[k], b.out[k]) <= REL, k
    assert b.nfev > 0 and b.njev >= 1


def test_outputs_equal_on_both_paths(model):
    net = small_network(model, 0.0, 1e-6)
    y = random_state(net, np.random.default_rng(13))
    net.fast = False
    a = net.outputs(0.01, y)
    net.fast = True
    b = net.outputs(0.01, y)
    assert list(a) == list(b) and all(type(a[k]) is type(b[k]) for k in a)
    assert all(close(a[k], b[k]) <= REL for k in a)


def test_changed_constants_are_seen(model):
    """A caller changing a link's or part's constants (as regulation.sweep_flow scales a load orifice's area):
    evaluate / outputs / rhs follow at once, active after a recompile (hybrid.simulate recompiles)."""
    for volume in (0.0, 1e-6):
        net = small_network(model, 0.0, volume)
        y = random_state(net, np.random.default_rng(17))
        q0 = net.outputs(0.01, y)["q_drain"]
        h0 = net.active(0.01, y, 0)
        drain = next(lk for lk in net.links if lk.name == "drain")
        drain.area0 *= 2.0
        net.parts[0].f_const += 5.0
        ref = net.evaluate_reference(0.01, y)
        j = net.links.index(drain)
        assert net.outputs(0.01, y)["q_drain"] == pytest.approx(ref[1][j], rel=1e-12) != pytest.approx(q0)
        assert close(ref[3], net.evaluate(0.01, y)[3]) <= REL and net.active(0.01, y, 0) != pytest.approx(h0)
        assert close_rhs(net, net.rhs_reference([1.0, 1.0])(0.01, y), net.rhs([1.0, 1.0])(0.01, y)) <= REL
