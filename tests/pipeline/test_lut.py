"""valvelut.pipeline.lut: HDF5/CF LUT writing, reading with checks, summary, export; valvelut.pipeline.lut_cli."""
from __future__ import annotations

import argparse
import csv
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from valvelut.pipeline import lut as L
from valvelut.pipeline import lut_cli
from valvelut import config
from valvelut.errors import ValveLutError
from valvelut import lutexport, lutfile
from conftest import ROOT as REPO

RHO = 900.0
D = 16e-3


# ----------------------------------------------------------------------------- helpers

def make_cfg(strokes=None, dps=None) -> dict:
    """The reference valve with a 6 x 4 sweep (the tests' shapes do not follow the valve file's sweep)."""
    over = {"sweep.strokes": list(strokes if strokes is not None else [0.1e-3, 0.25e-3, 0.4e-3, 0.55e-3, 0.7e-3, 0.85e-3]),
            "sweep.pressure_drops": list(dps if dps is not None else [6e5, 9e5, 12e5, 15e5])}
    return config.apply_overrides(config.load(), over)


def synth_point(x: float, dp: float, status: str = "converged") -> dict:
    """A plausible point dict (keys of docs/architecture.md); values are smooth in x and dp."""
    cd = 0.6 + 100.0 * x + 1e-8 * dp  # linear in stroke: linear fill is exact
    q = cd * math.pi * D * x * math.sqrt(2 * dp / RHO)
    a_seat = math.pi * (D / 2) ** 2
    fa = dp * a_seat * (0.9 - 200.0 * x)
    return {
        "stroke": x, "pressure_drop": dp, "pressure_drop_actual": dp * 1.002,
        "flow_rate": q, "flow_imbalance": 1e-5, "cd": cd,
        "force_axial": fa, "force_pressure": fa * 0.98, "force_viscous": fa * 0.02,
        "flow_force": dp * a_seat - fa, "jet_angle": 60.0 + 1e4 * x, "p_min": -2e5 - 0.1 * dp,
        "status": status, "converged": status != "failed",
        "iterations": 321, "wall_time": 12.5, "cells": 4350,
        "residual_p": 2e-4, "residual_U": 3e-5,
        "spread_flow": 1e-4, "spread_force": 2e-4, "spread_cd": 1e-4,
        "uncertainty_cd": 0.012, "uncertainty_force": 0.029,
        "turbulence": "laminar" if dp < 1e6 else "kOmegaSST",
        "re_gap": 2 * q / (math.pi * D * 25e-6),
    }


def make_points(cfg: dict, failed=(), missing=(), averaged=()) -> list[dict]:
    """Points of the whole sweep; ``failed``/``missing``/``averaged`` are (i, j) grid indices."""
    pts = []
    for i, x in enumerate(cfg["sweep"]["strokes"]):
        for j, dp in enumerate(cfg["sweep"]["pressure_drops"]):
            if (i, j) in missing:
                continue
            status = "failed" if (i, j) in failed else "averaged" if (i, j) in averaged else "converged"
            p = synth_point(x, dp, status)
            if status == "failed":
                p["cd"] = float("nan")  # what post.py may deliver for a diverged case
            pts.append(p)
    return pts


EXTRA = {"openfoam_version": "OpenFOAM v1912 (test)", "command": "pytest tests/pipeline/test_lut.py"}


@pytest.fixture
def cfg():
    return make_cfg()


@pytest.fixture
def lut_file(tmp_path, cfg):
    path = tmp_path / "t.h5"
    L.write(path, make_points(cfg), cfg, EXTRA)
    return path


@pytest.fixture
def holey_file(tmp_path, cfg):
    path = tmp_path / "holey.h5"
    L.write(path, make_points(cfg, failed=[(2, 1)], missing=[(0, 3)]), cfg, EXTRA)
    return path


def leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.endswith(".tmp"))


# ----------------------------------------------------------------------------- round trip

def test_round_trip_values_units_attrs(lut_file, cfg):
    lut = lutfile.read(lut_file)
    np.testing.assert_array_equal(lut.axes["stroke"], cfg["sweep"]["strokes"])
    np.testing.assert_array_equal(lut.axes["pressure_drop"], cfg["sweep"]["pressure_drops"])
    assert lut.shape == (6, 4)
    for i, x in enumerate(cfg["sweep"]["strokes"]):
        for j, dp in enumerate(cfg["sweep"]["pressure_drops"]):
            p = synth_point(x, dp)
            for name in ("cd", "force_axial", "force_pressure", "force_viscous", "flow_force", "flow_rate",
                         "jet_angle", "p_min", "pressure_drop_actual", "re_gap", "flow_imbalance", "wall_time",
                         "residual_p", "residual_U", "spread_flow", "spread_force", "spread_cd",
                         "uncertainty_cd", "uncertainty_force"):
                assert lut.tables[name][i, j] == p[name], name
            assert lut.tables["iterations"][i, j] == 321
            assert lut.tables["cells"][i, j] == 4350
            assert lut.tables["turbulence"][i, j] == lutfile.TURBULENCE_CODES[p["turbulence"]]
    assert lut.converged.all() and lut.converged.dtype == bool
    assert (lut.tables["status"] == lutfile.STATUS_CODES["converged"]).all()
    assert lut.units["stroke"] == "m" and lut.units["pressure_drop"] == "Pa"
    assert lut.units["cd"] == "1" and lut.units["force_axial"] == "N" and lut.units["flow_rate"] == "m3 s-1"
    assert lut.units["jet_angle"] == "degree" and lut.units["wall_time"] == "s"
    # 1-D tables over stroke
    x = np.asarray(cfg["sweep"]["strokes"])
    np.testing.assert_allclose(lut.per_stroke["reference_area"], math.pi * cfg["geometry"]["seat_diameter"] * x)
    np.testing.assert_allclose(lut.per_stroke["gap"], x * math.sin(math.radians(45.0)))
    assert lut.units["reference_area"] == "m2" and lut.units["gap"] == "m"
    # attributes
    a = lut.attrs
    assert a["Conventions"] == "CF-1.8"
    assert "reference_prv" in a["title"]
    assert a["source"].startswith("valvelut ") and "OpenFOAM v1912 (test)" in a["source"]
    assert a["history"].endswith("pytest tests/pipeline/test_lut.py") and a["history"][:4].isdigit()
    # the valve as written, its study files relative to the working folder: no path of this machine
    assert a["valve"] == L.portable_config(cfg)
    assert not any(str(v).startswith("/") for v in a["valve"]["uncertainty"].values())
    assert a["sweep"] == cfg["sweep"]
    assert a["cfd_hash"] == config.cfd_hash(cfg)
    assert a["git_commit"] == "unknown" or len(a["git_commit"]) == 40
    assert a["date_created"].endswith("Z")
    assert lut.valve == L.portable_config(cfg)  # the study files as written: relative, no path of this machine
    assert lut.filled == [] and not lut.filled_mask.any()


def test_masks_for_failed_and_missing_points(holey_file, cfg):
    lut = lutfile.read(holey_file, allow_holes=True)
    assert not lut.converged[2, 1] and not lut.converged[0, 3]
    assert lut.converged.sum() == 22
    assert lut.tables["status"][2, 1] == lutfile.STATUS_CODES["failed"]
    assert lut.tables["status"][0, 3] == lutfile.STATUS_CODES["missing"]
    for name in lutfile.RESULT_TABLES:
        assert np.isnan(lut.tables[name][2, 1]) and np.isnan(lut.tables[name][0, 3]), name
    # diagnostics of a failed case are kept (they say why it failed), absent ones are fill values
    assert lut.tables["iterations"][2, 1] == 321 and lut.tables["iterations"][0, 3] == -1
    assert lut.tables["turbulence"][0, 3] == -1
    assert sorted(lut.holes) == sorted([(cfg["sweep"]["strokes"][2], cfg["sweep"]["pressure_drops"][1]),
                                        (cfg["sweep"]["strokes"][0], cfg["sweep"]["pressure_drops"][3])])
    with h5py.File(holey_file) as f:
        assert f["converged"].dtype == np.int8
        assert np.isnan(f["cd"].attrs["_FillValue"])
        assert f["status"].attrs["flag_meanings"].split() == list(lutfile.STATUS_CODES)
        assert list(f["status"].attrs["flag_values"]) == list(lutfile.STATUS_CODES.values())


def test_averaged_points_count_as_converged(tmp_path, cfg):
    path = tmp_path / "avg.h5"
    L.write(path, make_points(cfg, averaged=[(1, 1)]), cfg, EXTRA)
    lut = lutfile.read(path)
    assert lut.converged.all() and lut.tables["status"][1, 1] == lutfile.STATUS_CODES["averaged"]


def test_point_order_does_not_matter(tmp_path, cfg):
    pts = make_points(cfg)
    L.write(tmp_path / "a.h5", pts, cfg, EXTRA)
    L.write(tmp_path / "b.h5", list(reversed(pts)), cfg, EXTRA)
    a, b = lutfile.read(tmp_path / "a.h5"), lutfile.read(tmp_path / "b.h5")
    for name in a.tables:
        np.testing.assert_array_equal(a.tables[name], b.tables[name])


def test_openfoam_version_taken_lazily(tmp_path, cfg, monkeypatch):
    from valvelut.pipeline import foam

    monkeypatch.setattr(foam, "version", lambda: "OpenFOAM vTEST")
    path = tmp_path / "v.h5"
    L.write(path, make_points(cfg), cfg)
    lut = lutfile.read(path)
    assert "OpenFOAM vTEST" in lut.attrs["source"] and lut.attrs["openfoam_version"] == "OpenFOAM vTEST"


def test_extra_attrs_written(tmp_path, cfg):
    path = tmp_path / "x.h5"
    L.write(path, make_points(cfg), cfg, {**EXTRA, "mesh_study": {"gci_cd": 0.01}, "comment2": "hello"})
    lut = lutfile.read(path)
    assert json.loads(lut.attrs["mesh_study"]) == {"gci_cd": 0.01} and lut.attrs["comment2"] == "hello"


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.lists(st.floats(min_value=-1e6, max_value=1e6, allow_nan=False), min_size=6, max_size=6),
       st.integers(1, 3), st.integers(1, 3))
def test_round_trip_property(tmp_path, values, ns, nd):
    cfg = make_cfg(strokes=[1e-4 * (k + 1) for k in range(ns)], dps=[1e5 * (k + 1) for k in range(nd)])
    pts = make_points(cfg)
    for k, p in enumerate(pts):
        p["force_axial"] = values[k % len(values)]
    path = tmp_path / "prop.h5"
    L.write(path, pts, cfg, EXTRA)
    lut = lutfile.read(path)
    got = [lut.tables["force_axial"][i, j] for i in range(ns) for j in range(nd)]
    assert got == [p["force_axial"] for p in pts]


# ----------------------------------------------------------------------------- xarray / CF

def test_xarray_opens_with_units(lut_file, holey_file):
    import xarray as xr
    import h5netcdf  # noqa: F401 - the engine xarray opens the LUT with
    with xr.open_dataset(lut_file, engine="h5netcdf") as ds:
        assert ds.sizes["stroke"] == 6 and ds.sizes["pressure_drop"] == 4
        assert "stroke" in ds.coords and "pressure_drop" in ds.coords
        assert ds["stroke"].attrs["units"] == "m" and ds["pressure_drop"].attrs["units"] == "Pa"
        assert ds["stroke"].attrs["long_name"] and ds["stroke"].attrs["axis"] == "X"
        assert ds["cd"].dims == ("stroke", "pressure_drop")
        assert ds["force_axial"].attrs["units"] == "N"
        assert ds["reference_area"].dims == ("stroke",)
        assert ds.attrs["Conventions"] == "CF-1.8"
        for name in lutfile.TABLES:
            assert "units" in ds[name].attrs and "long_name" in ds[name].attrs, name
        sel = ds["cd"].sel(stroke=ds["stroke"][1], pressure_drop=9e5)
        assert float(sel) == pytest.approx(synth_point(float(ds["stroke"][1]), 9e5)["cd"])
    with xr.open_dataset(holey_file, engine="h5netcdf") as ds:
        assert np.isnan(ds["cd"].values[2, 1])  # _FillValue decoded
        assert int(ds["converged"].values[2, 1]) == 0


def test_no_heavy_imports():
    code = ("import sys, valvelut.pipeline.lut; bad = [m for m in ('vtk', 'pyvista', 'PyFoam', 'trimesh', 'scipy', "
            "'matplotlib') if m in sys.modules]; sys.exit(1 if bad else 0)")
    r = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr


def test_file_is_small(lut_file):
    assert lut_file.stat().st_size < 200_000


def test_large_tables_are_compressed(tmp_path):
    cfg = make_cfg(strokes=np.linspace(1e-5, 1e-3, 40).tolist(), dps=np.linspace(1e5, 2e6, 30).tolist())
    path = tmp_path / "big.h5"
    L.write(path, make_points(cfg), cfg, EXTRA)
    with h5py.File(path) as f:
        assert f["cd"].compression == "gzip"
    assert lutfile.read(path).shape == (40, 30)


# ----------------------------------------------------------------------------- write errors

def test_unknown_point_is_error(tmp_path, cfg):
    pts = make_points(cfg) + [synth_point(0.3e-3, 6e5)]
    with pytest.raises(ValveLutError, match=r"stroke=0.0003 m.*not on the sweep"):
        L.write(tmp_path / "u.h5", pts, cfg, EXTRA)
    pts = make_points(cfg) + [synth_point(0.25e-3, 7e5)]
    with pytest.raises(ValveLutError, match=r"pressure_drop 700000 is not on the sweep"):
        L.write(tmp_path / "u.h5", pts, cfg, EXTRA)
    assert not (tmp_path / "u.h5").exists() and leftovers(tmp_path) == []


def test_duplicate_point_is_error(tmp_path, cfg):
    pts = make_points(cfg)
    pts.append(dict(pts[3]))
    with pytest.raises(ValveLutError, match="duplicate"):
        L.write(tmp_path / "d.h5", pts, cfg, EXTRA)
    assert not (tmp_path / "d.h5").exists()


@pytest.mark.parametrize("key,value,match", [
    ("cd", float("nan"), "cd must be finite"),
    ("force_axial", "12 N", "force_axial is not a number"),
    ("status", "diverged", "status 'diverged'"),
    ("turbulence", "LES", "turbulence 'LES'"),
    ("iterations", 3.5, "iterations must be a whole number"),
])
def test_bad_value_is_error_naming_point(tmp_path, cfg, key, value, match):
    pts = make_points(cfg)
    pts[7][key] = value
    with pytest.raises(ValveLutError, match=match) as exc:
        L.write(tmp_path / "b.h5", pts, cfg, EXTRA)
    assert "stroke=0.00025 m, pressure_drop=1.5e+06 Pa" in str(exc.value)
    assert "\n" not in str(exc.value)


def test_missing_key_at_converged_point(tmp_path, cfg):
    pts = make_points(cfg)
    del pts[0]["flow_rate"]
    with pytest.raises(ValveLutError, match="missing flow_rate"):
        L.write(tmp_path / "m.h5", pts, cfg, EXTRA)


def test_contradicting_status(tmp_path, cfg):
    pts = make_points(cfg)
    pts[0]["converged"] = False
    with pytest.raises(ValveLutError, match="contradicts"):
        L.write(tmp_path / "c.h5", pts, cfg, EXTRA)


def test_atomic_write_leaves_no_file(tmp_path, cfg, monkeypatch):
    """A bad point found while the temp file is open: no final file, no temp file."""
    seen = []
    real = L.grid_points

    def spy(points, cfg_):
        seen.append(leftovers(tmp_path))  # the temp file exists while the points are checked
        return real(points, cfg_)

    monkeypatch.setattr(L, "grid_points", spy)
    pts = make_points(cfg)
    pts[-1]["cd"] = float("inf")
    with pytest.raises(ValveLutError):
        L.write(tmp_path / "a.h5", pts, cfg, EXTRA)
    assert len(seen) == 1 and len(seen[0]) == 1
    assert not (tmp_path / "a.h5").exists()
    assert list(tmp_path.iterdir()) == []


def test_atomic_write_keeps_old_file(lut_file, cfg, monkeypatch):
    before = lut_file.read_bytes()

    def boom(*a, **k):
        raise OSError("disk full")

    monkeypatch.setattr(lutfile, "write_table", boom)
    with pytest.raises(OSError):
        L.write(lut_file, make_points(cfg), cfg, EXTRA)
    assert lut_file.read_bytes() == before
    assert leftovers(lut_file.parent) == []


def test_write_into_missing_folder(tmp_path, cfg):
    with pytest.raises(ValveLutError, match="does not exist"):
        L.write(tmp_path / "nope" / "x.h5", make_points(cfg), cfg, EXTRA)


def test_written_file_is_readable_by_others(lut_file):
    umask = os.umask(0)
    os.umask(umask)
    assert lut_file.stat().st_mode & 0o777 == 0o666 & ~umask


# ----------------------------------------------------------------------------- read errors

def test_missing_file(tmp_path):
    with pytest.raises(ValveLutError, match="not found"):
        lutfile.read(tmp_path / "absent.h5")


def test_random_bytes(tmp_path):
    path = tmp_path / "junk.h5"
    path.write_bytes(np.random.default_rng(1).bytes(5000))
    with pytest.raises(ValveLutError, match="junk.h5: not a readable LUT file") as exc:
        lutfile.read(path)
    assert "\n" not in str(exc.value)


def test_empty_file(tmp_path):
    path = tmp_path / "empty.h5"
    path.write_bytes(b"")
    with pytest.raises(ValveLutError, match="not a readable LUT file"):
        lutfile.read(path)


@pytest.mark.parametrize("fraction", [0.1, 0.5, 0.9, 0.99])
def test_truncated_file(lut_file, fraction):
    data = lut_file.read_bytes()
    lut_file.write_bytes(data[: int(len(data) * fraction)])
    with pytest.raises(ValveLutError, match=str(lut_file.name)) as exc:
        lutfile.read(lut_file)
    assert "\n" not in str(exc.value)


def test_not_a_lut_but_hdf5(tmp_path):
    path = tmp_path / "other.h5"
    with h5py.File(path, "w") as f:
        f["something"] = [1, 2, 3]
    with pytest.raises(ValveLutError, match="missing axis stroke"):
        lutfile.read(path)


def _edit(path, fn):
    with h5py.File(path, "r+") as f:
        fn(f)


def test_wrong_axis_units(lut_file):
    _edit(lut_file, lambda f: f["stroke"].attrs.__setitem__("units", "mm"))
    with pytest.raises(ValveLutError, match=r"stroke is in 'mm', expected 'm'"):
        lutfile.read(lut_file)


def test_wrong_table_units(lut_file):
    _edit(lut_file, lambda f: f["force_axial"].attrs.__setitem__("units", "kN"))
    with pytest.raises(ValveLutError, match=r"force_axial is in 'kN', expected 'N'"):
        lutfile.read(lut_file)


def test_unit_aliases_accepted(lut_file):
    _edit(lut_file, lambda f: f["flow_rate"].attrs.__setitem__("units", "m3/s"))
    assert lutfile.read(lut_file).units["flow_rate"] == "m3 s-1"


def test_missing_units(lut_file):
    _edit(lut_file, lambda f: f["cd"].attrs.__delitem__("units"))
    with pytest.raises(ValveLutError, match="cd has no units"):
        lutfile.read(lut_file)


def test_missing_table(lut_file):
    _edit(lut_file, lambda f: f.__delitem__("force_axial"))
    with pytest.raises(ValveLutError, match="missing table force_axial"):
        lutfile.read(lut_file)


def test_axis_not_increasing(lut_file):
    def fn(f):
        a = f["pressure_drop"][()]
        a[2] = a[1]
        f["pressure_drop"][...] = a
    _edit(lut_file, fn)
    with pytest.raises(ValveLutError, match="pressure_drop is not strictly increasing"):
        lutfile.read(lut_file)


def test_nan_at_converged_point(lut_file):
    def fn(f):
        a = f["flow_rate"][()]
        a[1, 2] = np.nan
        f["flow_rate"][...] = a
    _edit(lut_file, fn)
    with pytest.raises(ValveLutError, match=r"flow_rate has NaN at converged point.*0.25 mm, 12 bar"):
        lutfile.read(lut_file)


def test_bad_valve_attribute(lut_file):
    _edit(lut_file, lambda f: f.attrs.__setitem__("valve", "{not json"))
    with pytest.raises(ValveLutError, match="attribute valve is not valid JSON"):
        lutfile.read(lut_file)
    _edit(lut_file, lambda f: f.attrs.__setitem__("valve", json.dumps({"spring": {"colour": 1}})))
    with pytest.raises(ValveLutError, match="spring.colour"):
        lutfile.read(lut_file)


def test_bad_fill_argument(lut_file):
    with pytest.raises(ValveLutError, match="fill='cubic'"):
        lutfile.read(lut_file, fill="cubic")


# ----------------------------------------------------------------------------- holes

def test_hole_refused(holey_file):
    with pytest.raises(ValveLutError, match=r"2 failed/missing point\(s\).*fill=") as exc:
        lutfile.read(holey_file)
    assert "0.4 mm, 9 bar" in str(exc.value) and "0.1 mm, 15 bar" in str(exc.value)


def test_hole_filled_linear(holey_file, cfg):
    lut = lutfile.read(holey_file, fill="linear")
    xs, dps = cfg["sweep"]["strokes"], cfg["sweep"]["pressure_drops"]
    assert lut.filled == sorted([(xs[0], dps[3]), (xs[2], dps[1])])
    assert lut.filled_mask[2, 1] and lut.filled_mask[0, 3] and lut.filled_mask.sum() == 2
    assert not lut.converged[2, 1]  # still reported as not converged
    # cd is linear in stroke: the interior hole is filled exactly
    assert lut.tables["cd"][2, 1] == pytest.approx(synth_point(xs[2], dps[1])["cd"], rel=1e-12)
    # an end hole takes the nearest end value (no extrapolation)
    assert lut.tables["cd"][0, 3] == pytest.approx(synth_point(xs[1], dps[3])["cd"], rel=1e-12)
    for name in lutfile.RESULT_TABLES:
        assert np.isfinite(lut.tables[name]).all(), name


def test_hole_filled_nearest(holey_file, cfg):
    lut = lutfile.read(holey_file, fill="nearest")
    xs, dps = cfg["sweep"]["strokes"], cfg["sweep"]["pressure_drops"]
    p1, p3 = synth_point(xs[1], dps[1]), synth_point(xs[3], dps[1])
    assert lut.tables["force_axial"][2, 1] in (p1["force_axial"], p3["force_axial"])
    assert lut.tables["cd"][0, 3] == synth_point(xs[1], dps[3])["cd"]
    assert lut.fill == "nearest" and len(lut.filled) == 2


def test_fill_impossible_without_any_converged_point(tmp_path, cfg):
    path = tmp_path / "col.h5"
    L.write(path, make_points(cfg, failed=[(i, 0) for i in range(6)]), cfg, EXTRA)
    with pytest.raises(ValveLutError, match="cannot fill at pressure_drop 600000 Pa"):
        lutfile.read(path, fill="linear")


# ----------------------------------------------------------------------------- summary

def test_summary(holey_file):
    lut = lutfile.read(holey_file, allow_holes=True)
    text = lutexport.summary(lut)
    for word in ("stroke", "pressure_drop", "[m]", "[Pa]", "cd", "force_axial", "[N]", "22/24 converged",
                 "failed 1", "missing 1", "0.4 mm, 9 bar", "uncertainty_cd", "reference_prv",
                 "OpenFOAM v1912 (test)", lut.attrs["git_commit"], lut.attrs["date_created"]):
        assert word in text, word
    d = lutexport.summary_dict(lut)
    json.dumps(d)
    assert d["converged"] == 22 and len(d["failed_points"]) == 2
    assert d["tables"]["cd"]["units"] == "1"
    assert d["uncertainty"]["uncertainty_cd"]["max"] == pytest.approx(0.012)


# ----------------------------------------------------------------------------- export

def test_export_csv(lut_file, tmp_path):
    lut = lutfile.read(lut_file)
    out = lutexport.export(lut, "csv", tmp_path / "t.csv")
    with open(out, newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 24
    cols = rows[0].keys()
    for c in ("stroke_m", "pressure_drop_Pa", "cd", "force_axial_N", "flow_rate_m3_per_s", "jet_angle_deg",
              "p_min_Pa", "reference_area_m2", "gap_m", "converged", "status", "wall_time_s"):
        assert c in cols, c
    k = 0
    for i, x in enumerate(lut.stroke):
        for j, dp in enumerate(lut.pressure_drop):
            r = rows[k]
            assert float(r["stroke_m"]) == x and float(r["pressure_drop_Pa"]) == dp
            assert float(r["cd"]) == lut.tables["cd"][i, j]
            assert float(r["force_axial_N"]) == lut.tables["force_axial"][i, j]
            assert float(r["reference_area_m2"]) == lut.per_stroke["reference_area"][i]
            assert r["status"] == "converged" and r["converged"] == "1"
            k += 1
    assert leftovers(tmp_path) == []


def test_export_csv_with_holes(holey_file, tmp_path):
    lut = lutfile.read(holey_file, allow_holes=True)
    out = lutexport.export(lut, "csv", tmp_path / "h.csv")
    rows = list(csv.DictReader(open(out, newline="")))
    hole = rows[2 * 4 + 1]
    assert hole["cd"] == "" and hole["status"] == "failed" and hole["converged"] == "0"
    assert rows[3]["status"] == "missing" and rows[3]["iterations"] == ""


def test_export_mat(holey_file, tmp_path):
    import scipy.io as sio
    lut = lutfile.read(holey_file, fill="linear")
    out = lutexport.export(lut, "mat", tmp_path / "t.mat")
    m = sio.loadmat(out, squeeze_me=True, struct_as_record=False)
    np.testing.assert_array_equal(m["bp_stroke"], lut.stroke)
    np.testing.assert_array_equal(m["bp_pressure_drop"], lut.pressure_drop)
    for name in ("cd", "force_axial", "force_pressure", "force_viscous", "flow_force", "flow_rate", "jet_angle",
                 "converged", "uncertainty_cd"):
        assert m[name].shape == (6, 4), name
        np.testing.assert_array_equal(m[name], lut.tables[name].astype(float))
    assert m["units"].bp_stroke == "m" and m["units"].bp_pressure_drop == "Pa"
    assert m["units"].force_axial == "N" and m["units"].cd == "1"
    assert m["filled"][2, 1] == 1 and m["filled"].sum() == 2
    assert "reference_prv" in m["provenance"].valve_name
    # raw (unsqueezed) shape: breakpoints are vectors, tables 2-D (Simulink n-D Lookup Table)
    raw = sio.loadmat(out)
    assert raw["bp_stroke"].size == 6 and raw["cd"].shape == (6, 4)


def test_export_bad_format_and_folder(lut_file, tmp_path):
    lut = lutfile.read(lut_file)
    with pytest.raises(ValveLutError, match="'xlsx'"):
        lutexport.export(lut, "xlsx", tmp_path / "t.xlsx")
    with pytest.raises(ValveLutError, match="does not exist"):
        lutexport.export(lut, "csv", tmp_path / "no" / "t.csv")


def test_export_atomic(lut_file, tmp_path, monkeypatch):
    lut = lutfile.read(lut_file)
    out = tmp_path / "t.csv"
    out.write_text("old")
    monkeypatch.setattr(lutexport, "_csv_text", lambda lut: (_ for _ in ()).throw(RuntimeError("midway")))
    with pytest.raises(RuntimeError):
        lutexport.export(lut, "csv", out)
    assert out.read_text() == "old" and leftovers(tmp_path) == []


# ----------------------------------------------------------------------------- CLI

def parser():
    ap = argparse.ArgumentParser(prog="valvelut")
    sub = ap.add_subparsers(dest="command", required=True)
    lut_cli.register(sub)
    return ap


def run_cli(argv):
    args = parser().parse_args(argv)
    return args.func(args)


def test_cli_inspect(holey_file, capsys):
    assert run_cli(["inspect", str(holey_file)]) == 0
    out = capsys.readouterr().out
    assert "22/24 converged" in out and "[Pa]" in out
    assert run_cli(["inspect", str(holey_file), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["converged"] == 22 and d["axes"]["stroke"]["units"] == "m"


def test_cli_inspect_errors(tmp_path):
    with pytest.raises(ValveLutError, match="not found"):
        run_cli(["inspect", str(tmp_path / "x.h5")])


def test_cli_export(lut_file, holey_file, tmp_path):
    assert run_cli(["export", str(lut_file), "--format", "csv", "-o", str(tmp_path / "a.csv")]) == 0
    assert (tmp_path / "a.csv").read_text().startswith("stroke_m,pressure_drop_Pa,")
    assert run_cli(["export", str(lut_file), "--format", "mat", "-o", str(tmp_path / "a.mat")]) == 0
    assert (tmp_path / "a.mat").stat().st_size > 0
    with pytest.raises(ValveLutError, match="failed/missing"):
        run_cli(["export", str(holey_file), "--format", "csv", "-o", str(tmp_path / "h.csv")])
    assert not (tmp_path / "h.csv").exists()
    assert run_cli(["export", str(holey_file), "--format", "mat", "--fill", "nearest",
                    "-o", str(tmp_path / "h.mat")]) == 0
    assert run_cli(["export", str(holey_file), "--format", "csv", "--fill", "none",
                    "-o", str(tmp_path / "h.csv")]) == 0


def test_cli_export_needs_format(lut_file, tmp_path):
    with pytest.raises(SystemExit):
        parser().parse_args(["export", str(lut_file), "--format", "xls", "-o", str(tmp_path / "a")])


def test_through_valvelut_cli(holey_file, tmp_path, capsys):
    from valvelut import cli
    assert cli.main(["inspect", str(holey_file)]) == 0
    assert "22/24 converged" in capsys.readouterr().out
    assert cli.main(["export", str(holey_file), "--format", "csv", "-o", str(tmp_path / "o.csv")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "holey.h5" in err and "--fill" in err
    assert not (tmp_path / "o.csv").exists()
    assert cli.main(["inspect", str(tmp_path / "none.h5")]) == 2


def test_numpy_values_in_cfg_and_points(tmp_path, cfg):
    cfg2 = json.loads(json.dumps(cfg))
    cfg2["fluid"]["density"] = np.float64(900.0)
    pts = make_points(cfg)
    pts[0] = {k: (np.float64(v) if isinstance(v, float) else v) for k, v in pts[0].items()}
    pts[0]["iterations"] = np.int64(321)
    L.write(tmp_path / "n.h5", pts, cfg2, EXTRA)
    assert lutfile.read(tmp_path / "n.h5").valve["fluid"]["density"] == 900.0


# ----------------------------------------------------------------------------- xarray / export, completed

def test_xarray_matches_read_everywhere(holey_file):
    """Every table opens in xarray on the LUT's coordinates with the values, units and flags of read()."""
    import xarray as xr
    import h5netcdf  # noqa: F401 - the engine xarray opens the LUT with
    lut = lutfile.read(holey_file, allow_holes=True)
    with xr.open_dataset(holey_file, engine="h5netcdf") as ds:
        np.testing.assert_array_equal(ds["stroke"].values, lut.stroke)
        np.testing.assert_array_equal(ds["pressure_drop"].values, lut.pressure_drop)
        assert set(ds.coords) >= {"stroke", "pressure_drop"}
        for name, a in lut.tables.items():
            v = ds[name]
            assert v.dims == ("stroke", "pressure_drop"), name
            assert lutfile.norm_unit(v.attrs["units"]) == lut.units[name], name
            got = v.values.astype(float)
            want = a.astype(float)
            if a.dtype.kind in "iu" and name not in ("converged", "status"):
                want = np.where(a < 0, np.nan, want)  # integer _FillValue -1 decodes to NaN
            np.testing.assert_array_equal(got, want, err_msg=name)
        for name, a in lut.per_stroke.items():
            assert ds[name].dims == ("stroke",)
            np.testing.assert_array_equal(ds[name].values, a)
        st = ds["status"]
        assert list(st.attrs["flag_values"]) == list(lutfile.STATUS_CODES.values())
        assert st.attrs["flag_meanings"].split() == list(lutfile.STATUS_CODES)
        for key in ("Conventions", "title", "source", "history", "valve", "sweep", "git_commit", "openfoam_version",
                    "date_created"):
            assert key in ds.attrs, key
        assert json.loads(ds.attrs["valve"]) == lut.attrs["valve"]
        # a point can be taken by its coordinates (units: m and Pa)
        x1 = float(lut.stroke[1])
        assert float(ds["cd"].sel(stroke=x1, pressure_drop=6e5)) == lut.tables["cd"][1, 0]


def test_export_mat_companion_structs(lut_file, tmp_path):
    """The .mat has one units and one long_names entry per variable, status codes and provenance."""
    import scipy.io as sio
    lut = lutfile.read(lut_file)
    m = sio.loadmat(lutexport.export(lut, "mat", tmp_path / "t.mat"), squeeze_me=True, struct_as_record=False)
    variables = [k for k in m if not k.startswith("__") and k not in ("units", "long_names", "status_codes",
                                                                       "provenance")]
    for k in variables:
        assert hasattr(m["units"], k) and hasattr(m["long_names"], k), k
    assert m["units"].flow_rate == "m3 s-1" and m["units"].jet_angle == "degree"
    assert "discharge coefficient" in m["long_names"].cd
    assert m["status_codes"].failed == 2
    p = m["provenance"]
    assert p.openfoam_version == "OpenFOAM v1912 (test)" and p.git_commit == lut.attrs["git_commit"]
    assert json.loads(p.valve)["valve"]["name"] == "reference_prv"
    assert m["reference_area"].shape == (6,)  # 1-D tables over stroke


REFERENCE_LUT = REPO / "luts" / "reference_prv.h5"


def test_reference_lut_inspect_xarray_export(tmp_path):
    import xarray as xr
    lut = lutfile.read(REFERENCE_LUT, allow_holes=True)
    text = lutexport.summary(lut)
    assert "reference_prv" in text and "OpenFOAM" in text
    with xr.open_dataset(REFERENCE_LUT, engine="h5netcdf") as ds:
        assert ds["cd"].dims == ("stroke", "pressure_drop") and ds["stroke"].attrs["units"] == "m"
    out = lutexport.export(lut, "csv", tmp_path / "ref.csv")
    assert len(out.read_text().splitlines()) == lut.converged.size + 1
    lutexport.export(lut, "mat", tmp_path / "ref.mat")


def test_reference_lut_uncertainty_is_its_budget_and_covers_the_finer_mesh():
    """The committed table's uncertainty is the quadrature sum of its terms (iterative, mesh, imbalance,
    start path, model form: valvelut.pipeline.lut.uncertainty_budget), and where the valve's finer mesh was run
    the ±2u band of Cd covers the table mesh's difference from it."""
    import valvelut.config
    import valvelut.paths

    from valvelut.pipeline import study

    lut = lutfile.read(REFERENCE_LUT, allow_holes=True)
    cfg = valvelut.config.load()
    for q in ("cd", "force"):
        b = lutfile.uncertainty_budget(lut, q)
        total = np.sqrt(sum(v ** 2 for v in b.values()))
        np.testing.assert_allclose(total, lut.tables[f"uncertainty_{q}"], rtol=1e-9)
        assert all(np.all(v >= 0) for v in b.values()) and np.all(b["mesh"] > 0) and np.all(b["model form"] > 0)
    # the studied points are not all nodes of the envelope's table (issue 21): the table and its
    # uncertainty are read at them (the LUT model's interpolation)
    from valvelut import api

    table = api.open_lut(REFERENCE_LUT)

    def at(name, r):
        return float(table.interpolate(name, r["stroke"], r["pressure_drop"]))

    if cfg["uncertainty"]["fine_mesh_study"]:
        fine = json.loads(Path(cfg["uncertainty"]["fine_mesh_study"]).read_text())
        for r in study.fine_mesh_deviation(fine, cfg["mesh"]["refinement"]):
            assert abs(r["dev_cd"]) <= 2 * at("uncertainty_cd", r)
    # the finest mesh run on this valve (refinement 4 of the 20-cell family, 71,360 cells, at 0.45 and
    # 0.85 mm x 4, 15 bar; docs/cfd_fidelity.md 2a): the table's +-2u band of Cd covers it
    fine = json.loads((Path(valvelut.paths.checkout_root()) / "reports/cfd_fidelity/mesh_study_fine.json").read_text())
    checked = 0
    for r in fine["points"]:
        k = int(np.argmax(r["refinements"]))
        assert lut.stroke[0] <= r["stroke"] <= lut.stroke[-1]
        assert lut.pressure_drop[0] <= r["pressure_drop"] <= lut.pressure_drop[-1]
        dev = at("cd", r) / float(r["cd"]["phi"][k]) - 1
        assert abs(dev) <= 2 * at("uncertainty_cd", r), (r["stroke"], r["pressure_drop"], dev)
        checked += 1
    assert checked >= 4
    text = lutexport.summary(lut)  # valvelut inspect shows the budget
    assert "uncertainty budget" in text and "model form" in text.splitlines()[-2]
    d = lutexport.summary_dict(lut)["uncertainty_budget"]
    assert set(d) == {"cd", "force"} and list(d["cd"]) == list(lutfile.UNCERTAINTY_TERMS)
