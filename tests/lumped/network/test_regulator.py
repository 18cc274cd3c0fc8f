"""Seed b's thrust regulator as a network (cases/thrust_regulator.toml): regulation, hysteresis law, trade-off.

The slow studies (the oscillation threshold by three methods, the stability map, the 1 s input transient)
are in test_regulator_slow.py.
"""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from valvelut import cli, paths
from valvelut.lumped.network import model, regulation, steady

VALVE = paths.cases_dir() / "thrust_regulator.toml"  # the ``reg`` fixture (conftest.py) studies it


def test_the_regulator_is_seed_bs_decomposition(reg):
    net = reg.net()
    assert net.part_names == ["control_element", "diaphragm"]
    kinds = {p["kind"] for p in reg.cfg["parts"].values()}
    assert kinds == {"pressure", "pipe", "node", "orifice", "lut_orifice", "moving"}
    assert reg.part == "diaphragm" and reg.command == "sense" and reg.output == "out1"
    # the diaphragm's effective area pi (D^2 + D d + d^2) / 12 with D = 40 mm, d = 25 mm
    assert model.diaphragm_area(40e-3, 25e-3) == pytest.approx(math.pi * (1600 + 1000 + 625) * 1e-6 / 12, rel=1e-12)
    assert regulation.effective_area(net, "diaphragm", "sense") == pytest.approx(8.4430e-4, rel=1e-4)
    # the control element's passage is this valve's own CFD table
    lut = next(lk for lk in net.links if lk.name == "control")
    assert lut.model.seat_area == pytest.approx(math.pi * 8e-3 ** 2, rel=1e-9)


def test_regulation_characteristic_against_inlet_pressure_and_saturation(reg):
    ps = np.array([16, 20, 24, 28, 40, 60]) * 1e5
    rows = reg.characteristic(ps)
    status = [r.status for r in rows]
    assert status[:3] == ["saturated"] * 3 and status[3:] == ["open"] * 3
    assert all(r.at[0] == "hi" for r in rows[:3])  # the control element fully open: regulation lost
    cmd = np.array([r.out["p_sense"] for r in rows]) / 1e5
    assert cmd[3:] == pytest.approx([14.747, 15.000, 15.206], abs=2e-3)  # held within 0.46 bar over 28-60 bar
    assert np.all(np.diff(cmd[:3]) > 2.0)  # saturated: the command follows the inlet


def test_regulation_characteristic_against_flow(reg):
    qs = np.array([20.0, 50.0, 70.0]) / 6e4
    rows = reg.characteristic_flow(qs)
    for q, r in zip(qs, rows):
        assert r.out["q_orifice2"] == pytest.approx(q, rel=1e-8)
        assert r.status == "open"
    cmd = [r.out["p_sense"] / 1e5 for r in rows]
    assert cmd == pytest.approx([15.129, 15.000, 14.868], abs=2e-3)  # droop 0.26 bar over 50 l/min


def test_hysteresis_law_on_the_steady_branches(reg):
    """At the same output the diaphragm's balance differs by +-F_s only: the branches are 2 F_s / A_eff apart."""
    from scipy.optimize import brentq

    net = reg.command_circuit()
    level = 20e5

    def out_at(pc, b):
        net.set_signal("sense", pc)
        return steady.solve(net, branch=["none", b]).out["p_out1"] - level

    pu = brentq(lambda pc: out_at(pc, "up"), 14.4e5, 16e5, xtol=1e-4)
    pd = brentq(lambda pc: out_at(pc, "down"), 14.4e5, 16e5, xtol=1e-4)
    assert abs(pu - pd) == pytest.approx(2 * 30.0 / 8.4430e-4, rel=1e-5)


def test_tracking_error_grows_with_friction(reg):
    ps = np.linspace(0.8, 1.5, 4) * reg.p_nominal
    bands = [reg.tracking_band(f, ps) for f in (5.0, 15.0, 30.0)]
    assert bands[0] < bands[1] < bands[2]
    # the band in the output is the command band 2 F / A_eff times the output/command gain (~1.35 here)
    assert bands[2] / bands[0] == pytest.approx(6.0, rel=0.05)


def test_frictionless_linearisation_is_unstable_and_nominal_friction_sticks(reg):
    e, w = reg.linear()
    assert e.real > 0 and 400 < w < 600  # an oscillatory loop mode (~75 Hz) the dry friction must hold
    osc, amp = reg.oscillates(reg.friction, 0.15)  # the kick decays: its swing shrinks from one third to the next
    assert not osc and amp < 0.5 * reg.kick()


def test_regulator_cli_characteristic_json(tmp_path, capsys):
    out = tmp_path / "r.json"
    rc = cli.main(["regulator", "--valve", str(VALVE), "--characteristic", "--p-bar", "20,40", "--q-lpm", "50",
                   "--out", str(out)])
    assert rc == 0
    res = json.loads(out.read_text())["characteristic"]
    assert res["status"] == ["saturated", "open"]
    assert res["command_bar"][1] == pytest.approx(15.0, abs=2e-3)
    assert res["flow_output_bar"][0] == pytest.approx(20.185, abs=2e-3)  # out1 at 50 l/min through the load
    text = capsys.readouterr().out
    assert "p_supply_bar,p_out1_bar,p_sense_bar,status,at" in text


def test_regulator_cli_errors_are_one_line(tmp_path, capsys):
    assert cli.main(["regulator", "--valve", str(VALVE)]) == 2
    assert "name a study" in capsys.readouterr().err
    assert cli.main(["regulator", "--characteristic"]) == 2  # the relief valve has no parts
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "valve built from parts" in err[0]
    assert cli.main(["regulator", "--valve", str(VALVE), "--characteristic", "--out", str(tmp_path / "x.csv")]) == 2
    assert "extension" in capsys.readouterr().err
