"""Shared fixtures and the valves the tests run on.

``cfg`` is the resolved valve of a test module, chosen by the module's ``valve`` marker::

    pytestmark = pytest.mark.valve("test-valve", {"hydraulics.volume": 2e-4})

- ``reference`` (no marker): ``cases/reference_prv.toml``;
- ``test-valve``: the 16 mm seat / 22 mm poppet valve the closed-loop tests were calibrated on;
- ``test-geometry``: the same geometry with every other key from the reference valve, fully
  given (the geometry and mesh tests).

The optional second argument holds ``--set`` overrides (SI) applied on top.
"""
from __future__ import annotations

from pathlib import Path

import pytest

from valvelut import config, paths

ROOT = paths.checkout_root()
SEED_DATA = Path(__file__).resolve().parents[1] / "data"  # the project's copy of the seed data

TEST_VALVE = {"geometry": {"seat_diameter": 16e-3, "poppet_diameter": 22e-3, "chamber_diameter": 32e-3},
              "spring": {"stiffness": 9150.0, "preload": 150.0}}
TEST_GEOMETRY = {"geometry.seat_diameter": 16e-3, "geometry.poppet_diameter": 22e-3,
                 "geometry.chamber_diameter": 32e-3, "geometry.inlet_length": 16e-3,
                 "geometry.chamber_length": 20e-3, "geometry.cone_half_angle_deg": 45.0,
                 "geometry.stem_diameter": 0.0}


def pytest_configure(config):
    config.addinivalue_line("markers", "valve(name, overrides=None): the valve of the module's cfg fixture "
                                       "(reference, test-valve, test-geometry) with --set overrides")


def valve_config(name: str = "reference", overrides: dict | None = None) -> dict:
    """The resolved config of one of the tests' valves (see the module docstring)."""
    if name == "reference":
        cfg = config.load()
    elif name == "test-valve":
        cfg = config.resolve(TEST_VALVE, "test valve")
    elif name == "test-geometry":
        cfg = config.load(overrides=TEST_GEOMETRY)
    else:
        raise ValueError(f"valve marker: unknown valve {name!r}")
    return config.apply_overrides(cfg, overrides) if overrides else cfg


@pytest.fixture(scope="module")
def cfg(request):
    marker = request.node.get_closest_marker("valve")
    if marker is None:
        return valve_config()
    return valve_config(*marker.args, **marker.kwargs)


THRUST_REGULATOR = paths.cases_dir() / "thrust_regulator.toml"


@pytest.fixture(scope="module")
def reg():
    """The thrust regulator's studies (cases/thrust_regulator.toml over its committed table)."""
    import types

    from valvelut.lumped import forces
    from valvelut.lumped.network import studies

    c = config.load(THRUST_REGULATOR)
    return studies.Regulator(c, forces.load_model(types.SimpleNamespace(lut=None, model="lut"), c))
