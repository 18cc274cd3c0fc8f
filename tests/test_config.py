"""Valve definition loading: defaults, validation, --set overrides, CFD hash."""
import math

import pytest

from valvelut import config
from valvelut.errors import ValveLutError


def test_reference_valve_loads_with_si_values():
    cfg = config.load()
    assert cfg["fluid"]["density"] == 900.0
    assert cfg["fluid"]["viscosity"] == pytest.approx(25e-6)
    assert cfg["spring"]["stiffness"] == 9150.0
    assert cfg["poppet"]["mass"] == 0.01
    assert cfg["damping"]["viscous"] == 50.0
    assert len(cfg["sweep"]["strokes"]) >= 6 and len(cfg["sweep"]["pressure_drops"]) >= 4
    assert max(cfg["sweep"]["strokes"]) < 1e-3


@pytest.mark.parametrize("key", ["fluid.density", "fluid.viscosity", "spring.stiffness", "spring.preload",
                                 "poppet.mass", "damping.viscous", "friction.static", "friction.dynamic",
                                 "outlet.pressure"])
def test_design_md_set_keys_are_accepted(key):
    section, name = key.split(".")
    value = 1.0 if key != "friction.dynamic" else 0.0
    cfg = config.load(overrides=[f"{key}={value}"])
    assert cfg[section][name] == value


def test_unknown_set_key_is_an_error_naming_it():
    with pytest.raises(ValveLutError, match="spring.stiffnes"):
        config.load(overrides=["spring.stiffnes=1"])


@pytest.mark.parametrize("text,match", [("spring.stiffness=-3", "spring.stiffness"),
                                        ("spring.stiffness=abc", "spring.stiffness"),
                                        ("fluid.density=nan", "fluid.density"),
                                        ("fluid.viscosity=0", "fluid.viscosity"),
                                        ("poppet.mass=inf", "poppet.mass"),
                                        ("spring.stiffness", "KEY=VALUE")])
def test_bad_values_are_one_line_errors(text, match):
    with pytest.raises(ValveLutError, match=match) as exc:
        config.load(overrides=[text])
    assert "\n" not in str(exc.value)


def test_unknown_key_in_file(tmp_path):
    p = tmp_path / "v.toml"
    p.write_text("[spring]\nstifness = 3\n")
    with pytest.raises(ValveLutError, match="spring.stifness"):
        config.load(p)


def test_unknown_section_and_malformed_file(tmp_path):
    p = tmp_path / "v.toml"
    p.write_text("[springs]\nstiffness = 3\n")
    with pytest.raises(ValveLutError, match="springs"):
        config.load(p)
    p.write_text("[spring\nstiffness = 3\n")
    with pytest.raises(ValveLutError, match="malformed"):
        config.load(p)
    with pytest.raises(ValveLutError, match="not found"):
        config.load(tmp_path / "missing.toml")


def test_inconsistent_geometry_is_refused():
    with pytest.raises(ValveLutError, match="poppet_diameter"):
        config.load(overrides=["geometry.poppet_diameter=0.01"])
    with pytest.raises(ValveLutError, match="sweep.strokes"):
        config.load(overrides=["sweep.strokes=0.1e-3,2e-3"])
    with pytest.raises(ValveLutError, match="increasing"):
        config.load(overrides=["sweep.strokes=0.3e-3,0.2e-3"])
    with pytest.raises(ValveLutError, match="friction.dynamic"):
        config.load(overrides=["friction.static=1", "friction.dynamic=2"])


def test_cfd_hash_ignores_lumped_parameters():
    base = config.load()
    assert config.cfd_hash(base) == config.cfd_hash(config.load(overrides=["spring.stiffness=1000",
                                                                          "damping.viscous=3",
                                                                          "friction.static=2"]))
    assert config.cfd_hash(base) != config.cfd_hash(config.load(overrides=["geometry.seat_diameter=0.015"]))
    assert config.cfd_hash(base) != config.cfd_hash(config.load(overrides=["fluid.viscosity=3e-5"]))


def test_schema_every_parameter_documented():
    for row in config.describe():
        assert row["doc"], row["key"]
        d = row["default"]
        if isinstance(d, float):
            assert math.isfinite(d)


def test_written_valve_names_its_mesh_study_relative_to_itself(tmp_path):
    """A resolved valve carries the mesh study as an absolute path; write_valve puts it back relative to
    the written file, so the file still loads after the folder moves with its study."""
    import shutil

    (tmp_path / "a" / "studies").mkdir(parents=True)
    (tmp_path / "a" / "studies" / "ms.json").write_text("{}")
    cfg = config.load()
    cfg["uncertainty"]["mesh_study"] = str(tmp_path / "a" / "studies" / "ms.json")
    config.write_valve(tmp_path / "a" / "v.toml", cfg, ["test"])
    assert 'mesh_study = "studies/ms.json"' in (tmp_path / "a" / "v.toml").read_text()
    shutil.move(tmp_path / "a", tmp_path / "b")
    assert config.load(tmp_path / "b" / "v.toml")["uncertainty"]["mesh_study"] == str(tmp_path / "b" / "studies" / "ms.json")
