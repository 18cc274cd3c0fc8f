"""LUT flags where users look (issue 22, item 5): ``valvelut.flags``, ``simulate``, ``inspect`` and the plots.

The reference LUT (8 strokes 0.099-1 mm x 6 drops 0.665-57.8 bar) flags cavitation (p_min_abs below the
vapour pressure) at 35 of its 48 points (every drop from 3.97 bar; 1.62 bar at the three smallest strokes)
and two time-averaged points at 1 mm (9.69 and 23.7 bar).  The expected counts are recomputed here from
the table's own flag grids and axes, not copied from the code under test.
"""
import csv
import dataclasses
import io
import json
import subprocess
import sys

import numpy as np
import pytest

from valvelut import config, flags, lutfile

REF = config.REFERENCE_LUT


@pytest.fixture(scope="module")
def lut():
    return lutfile.read(REF, allow_holes=True)


def run(*args):
    return subprocess.run([sys.executable, "-m", "valvelut.cli", *args], capture_output=True, text=True, timeout=300)


def test_reference_table_flags(lut):
    cav = lut.tables["cavitation"] == 1
    assert int(cav.sum()) == 35 and not cav[:, 0].any() and cav[:, 2:].all()
    assert cav[:3, 1].all() and not cav[3:, 1].any()
    m = flags.flag_masks(lut)
    assert set(m) == {"cavitation", "averaged"}  # every point converged: no not_converged flag
    np.testing.assert_array_equal(m["cavitation"], cav)
    assert [tuple(ij) for ij in np.argwhere(m["averaged"])] == [(7, 3), (7, 4)]


def test_cell_points_are_the_corners_of_the_cell(lut):
    xs, ps = lut.stroke, lut.pressure_drop
    c = flags.cell_points(lut, [0.5 * (xs[2] + xs[3]), 0.5 * xs[0], 2 * xs[-1]],
                          [0.5 * (ps[0] + ps[1]), ps[3], 10 * ps[-1]])
    assert c.shape == (3, 4, 2)
    assert sorted(map(tuple, c[0])) == [(2, 0), (2, 1), (3, 0), (3, 1)]
    assert sorted(map(tuple, c[1])) == [(0, 3), (0, 4), (1, 3), (1, 4)]  # below the first stroke: the first cell
    assert sorted(map(tuple, c[2])) == [(6, 4), (6, 5), (7, 4), (7, 5)]  # outside: the edge cell


def test_flags_at_counts_flagged_table_points(lut):
    xs, ps = lut.stroke, lut.pressure_drop
    x = [0.5 * (xs[0] + xs[1]), 0.5 * (xs[4] + xs[5])]
    dp = [0.5 * (ps[0] + ps[1])] * 2
    hits = flags.flags_at(lut, x, dp)
    assert set(hits) == {"cavitation"}
    h = hits["cavitation"]
    assert h.n_used == 8 and sorted(h.points) == sorted([(float(xs[0]), float(ps[1])), (float(xs[1]), float(ps[1]))])
    assert list(h.rows) == [True, False]
    assert flags.row_flags(hits, 2) == ["cavitation", ""]
    assert flags.note_lines(hits) == [
        "valvelut: note: cavitation flagged at 2 of the 8 table points these results interpolate (p_min below "
        "the vapour pressure: single-phase CFD there, forces may be off)"]
    # the averaged points at 1 mm, 9.69-23.7 bar
    hits = flags.flags_at(lut, [0.9e-3], [15e5])
    assert set(hits) == {"cavitation", "averaged"}
    assert hits["averaged"].points == [(1e-3, float(ps[3])), (1e-3, float(ps[4]))]


def test_not_converged_flag(lut):
    conv = lut.converged.copy()
    conv[4, 2] = False
    t = dataclasses.replace(lut, converged=conv, tables={k: v for k, v in lut.tables.items() if k != "cavitation"})
    assert set(flags.flag_masks(t)) == {"averaged", "not_converged"}
    hits = flags.flags_at(t, [0.15e-3, lut.stroke[4]], [1e5, lut.pressure_drop[2]])
    assert set(hits) == {"not_converged"}
    assert hits["not_converged"].points == [(float(lut.stroke[4]), float(lut.pressure_drop[2]))]
    assert list(hits["not_converged"].rows) == [False, True]
    no = dataclasses.replace(lut, tables={k: v for k, v in lut.tables.items() if k not in ("cavitation", "status")})
    assert flags.flags_at(no, [0.3e-3], [5e5]) == {}
    assert flags.table_lines(no) == ["flags                  none set (cavitation, averaged, not_converged)"]


def _expected(lut, rows, nu_ratio2):
    """Cells by hand: stroke interval and equivalent drop dp' = dp (nu_lut / nu)^2 interval of each row."""
    xs, ps = lut.stroke, lut.pressure_drop
    cav = lut.tables["cavitation"] == 1
    used, per_row = set(), []
    for r in rows:
        x, dpl = float(r["x_true_mm"]) * 1e-3, float(r["dp_bar"]) * 1e5 * nu_ratio2
        i = min(max(int(np.searchsorted(xs, x, side="right")) - 1, 0), len(xs) - 2)
        j = min(max(int(np.searchsorted(ps, dpl, side="right")) - 1, 0), len(ps) - 2)
        cell = {(i, j), (i + 1, j), (i, j + 1), (i + 1, j + 1)}
        used |= cell
        per_row.append(any(cav[a, b] for a, b in cell))
    return sum(cav[a, b] for a, b in used), len(used), per_row


def test_simulate_notes_and_flags_column(lut):
    """An oil of 70 cSt reads the 25 cSt table at dp' = dp (25/70)^2 ~ 1 bar: the small strokes cavitate
    there (1.62 bar column), the large ones do not."""
    r = run("simulate", "--q-lpm", "5,10,20,40,60", "--set", "fluid.viscosity=70e-6")
    assert r.returncode == 0, r.stderr
    rows = list(csv.DictReader(io.StringIO(r.stdout)))
    assert list(rows[0])[:11] == ["q_lpm", "p_bar", "x_mm", "x_true_mm", "dp_bar", "p_out_bar", "direction",
                                  "method", "status", "source", "clamped"]
    assert list(rows[0])[-1] == "flags"
    n_flag, n_used, per_row = _expected(lut, rows, (25.0 / 70.0) ** 2)
    assert (n_flag, n_used) == (3, 14)
    assert [row["flags"] for row in rows] == ["cavitation" if f else "" for f in per_row]
    assert [row["flags"] for row in rows] == ["cavitation"] * 3 + ["", ""]
    notes = [ln for ln in r.stderr.splitlines() if "flagged" in ln]
    assert notes == ["valvelut: note: cavitation flagged at 3 of the 14 table points these results interpolate "
                     "(p_min below the vapour pressure: single-phase CFD there, forces may be off)"]


def test_simulate_reference_oil_all_cavitating(lut):
    r = run("simulate", "--q-lpm", "20,40")
    assert r.returncode == 0, r.stderr
    rows = list(csv.DictReader(io.StringIO(r.stdout)))
    n_flag, n_used, _ = _expected(lut, rows, 1.0)
    assert [row["flags"] for row in rows] == ["cavitation", "cavitation"]
    assert f"valvelut: note: cavitation flagged at {n_flag} of the {n_used} table points" in r.stderr
    assert (n_flag, n_used) == (8, 8)  # 8.3-8.7 bar: the 3.97-9.69 bar cells, every corner cavitates


def test_simulate_analytic_has_no_flags():
    r = run("simulate", "--q-lpm", "20", "--model", "analytic")
    assert r.returncode == 0, r.stderr
    rows = list(csv.DictReader(io.StringIO(r.stdout)))
    assert rows[0]["flags"] == "" and "flagged" not in r.stderr


def test_inspect_prints_flag_counts(lut):
    r = run("inspect", str(REF))
    assert r.returncode == 0, r.stderr
    n = int((lut.tables["cavitation"] == 1).sum())
    lines = r.stdout.splitlines()
    i = lines.index("flags")
    assert lines[i + 1].split()[:3] == ["cavitation", f"{n}/48", "points"] and "vapour pressure" in lines[i + 1]
    assert lines[i + 2].strip() == ("strokes 0.099, 0.138, 0.192, 0.267, 0.371, 0.516, 0.719, 1 mm; "
                                    "dp 1.62, 3.97, 9.69, 23.7, 57.8 bar")
    assert lines[i + 3].split()[:3] == ["averaged", "2/48", "points"]
    assert lines[i + 4].strip() == "at (1 mm, 9.69 bar), (1 mm, 23.7 bar)"
    j = run("inspect", str(REF), "--json")
    d = json.loads(j.stdout)["flags"]
    assert d["cavitation"]["count"] == n and d["averaged"]["count"] == 2
    assert d["averaged"]["points"] == [{"stroke": 1e-3, "pressure_drop": float(lut.pressure_drop[3])},
                                       {"stroke": 1e-3, "pressure_drop": float(lut.pressure_drop[4])}]


def test_lut_plots_mark_flagged_points(lut, tmp_path):
    from valvelut.pipeline import plots

    plt = plots.pyplot()
    fig, ax = plt.subplots()
    ok = np.ones(lut.shape, dtype=bool)
    handles = plots.mark_flags(ax, lut, lut.stroke * 1e3, lut.tables["cd"], ok)
    assert [h.get_label() for h in handles] == ["cavitation flagged (35 points)", "averaged flagged (2 points)"]
    assert all(h.get_markerfacecolor() == "none" for h in handles)  # hollow markers
    marked = [ln for ln in ax.lines if ln.get_markerfacecolor() == "none"]
    assert [len(ln.get_xdata()) for ln in marked] == [35, 2]
    cav = np.argwhere(lut.tables["cavitation"] == 1)
    np.testing.assert_allclose(np.sort(marked[0].get_ydata()), np.sort(lut.tables["cd"][cav[:, 0], cav[:, 1]]))
    plt.close(fig)
    written = plots.plot_lut(lut, tmp_path / "p")
    assert [p.name for p in written] == ["cd.png", "force.png", "jet_angle.png", "uncertainty.png"]


def test_simulate_plot_marks_flagged_points(tmp_path):
    from valvelut.lumped import plots as lplots

    png = tmp_path / "char.png"
    r = run("simulate", "--q-lpm", "5,10,20,40,60", "--set", "fluid.viscosity=70e-6", "--plot", str(png))
    assert r.returncode == 0, r.stderr
    assert png.stat().st_size > 10000 and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    rows = list(csv.DictReader(io.StringIO(r.stdout)))
    sel = lplots.flagged_rows(rows)
    assert list(sel) == ["cavitation"] and sel["cavitation"].tolist() == [True, True, True, False, False]
    two = lplots.flagged_rows([{"flags": "cavitation;averaged"}, {"flags": "averaged"}, {"flags": ""}])
    assert {k: v.tolist() for k, v in two.items()} == {"averaged": [True, True, False],
                                                       "cavitation": [True, False, False]}
