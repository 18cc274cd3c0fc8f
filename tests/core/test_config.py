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
    # issue 21: the table runs up to the upper stop (it ended at 0.85 mm, below stroke_max = 1 mm, before)
    assert max(cfg["sweep"]["strokes"]) <= cfg["poppet"]["stroke_max"]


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


# ----------------------------------------------------------------------------- valve-file format version

def _valve_file(tmp_path, valve_lines: str):
    """The reference valve (written out here, its study files named relative to the copy) with its
    [valve] section replaced by ``valve_lines``."""
    p = tmp_path / "v.toml"
    config.write_valve(p, config.load(), ["copy of the reference valve"])
    head, _, rest = p.read_text().partition("[valve]\n")
    body = rest[rest.index("\n[") + 1:]  # the sections after [valve]
    p.write_text(f"{head}[valve]\n{valve_lines}\n\n{body}")
    return p


def test_format_version_is_declared_in_the_schema():
    rows = {r["key"]: r for r in config.describe()}
    assert rows["valve.format_version"]["default"] == config.VALVE_FORMAT == 1
    assert rows["valve.format_version"]["doc"]
    assert config.load()["valve"]["format_version"] == 1
    assert "format_version = 1" in config.REFERENCE_VALVE.read_text().split("[fluid]")[0]


def test_a_file_without_format_version_is_format_1(tmp_path):
    p = _valve_file(tmp_path, 'name = "old"')
    assert config.load(p)["valve"]["format_version"] == 1
    assert config.check_format({"spring": {"stiffness": 1.0}}) == 1


def test_format_version_1_is_accepted_and_written(tmp_path):
    p = _valve_file(tmp_path, 'name = "v1"\nformat_version = 1')
    cfg = config.load(p)
    assert cfg["valve"]["format_version"] == 1
    out = tmp_path / "w.toml"
    config.write_valve(out, cfg, ["test"])
    assert "format_version = 1" in out.read_text()
    assert config.load(out) == cfg  # loads back to the same values


def test_a_newer_format_is_refused_in_one_line_saying_to_upgrade_valvelut(tmp_path):
    # a newer file may carry keys this code does not know: the version is what is reported
    p = _valve_file(tmp_path, 'name = "future"\nformat_version = 2\nnew_key = 3')
    with pytest.raises(ValveLutError, match=r"valve\.format_version = 2 is newer.*upgrade valvelut") as exc:
        config.load(p)
    assert "\n" not in str(exc.value) and str(p) in str(exc.value)
    with pytest.raises(ValveLutError, match="format_version = 2 is newer"):
        config.load(overrides=["valve.format_version=2"])


@pytest.mark.parametrize("value,match", [("0", "must be >= 1"), ("1.5", "expected an integer"),
                                         ('"one"', "expected a number")])
def test_a_bad_format_version_is_refused(tmp_path, value, match):
    p = _valve_file(tmp_path, f'name = "bad"\nformat_version = {value}')
    with pytest.raises(ValveLutError, match=rf"valve\.format_version.*{match}"):
        config.load(p)


def test_a_retired_format_is_refused_with_how_to_upgrade_the_file(tmp_path, monkeypatch):
    """When format 2 arrives and format 1 is no longer read, a format-1 file gets the upgrade line."""
    p = _valve_file(tmp_path, 'name = "v1"\nformat_version = 1')
    monkeypatch.setattr(config, "VALVE_FORMAT", 2)
    monkeypatch.setattr(config, "VALVE_FORMAT_OLDEST", 2)
    monkeypatch.setitem(config.VALVE_FORMAT_UPGRADES, 1, "rename x to y, then set format_version = 2")
    with pytest.raises(ValveLutError, match=r"format_version = 1 is no longer supported.*formats 2\.\.2.*"
                                            r"upgrade the file: rename x to y, then set format_version = 2") as exc:
        config.load(p)
    assert "\n" not in str(exc.value)
    assert config.check_format({"valve": {"format_version": 2}}) == 2


def test_every_retired_format_says_how_to_upgrade():
    for v in range(1, config.VALVE_FORMAT_OLDEST):
        assert config.VALVE_FORMAT_UPGRADES.get(v), v


def test_format_version_does_not_change_the_cfd_hash(tmp_path):
    """The [valve] section is outside the CFD hash: the reference valve keeps the hash of its shipped LUT."""
    import h5py

    assert "valve" not in config.CFD_SECTIONS
    ref = config.load()
    without = config.load(_valve_file(tmp_path, 'name = "reference_prv"'))
    assert config.cfd_hash(ref) == config.cfd_hash(without)
    with h5py.File(config.REFERENCE_LUT, "r") as f:
        assert config.cfd_hash(ref) == f.attrs["cfd_hash"]
