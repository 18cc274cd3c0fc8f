"""Bad rows (issue 25, item 2): data made by the model, one or two rows spoiled in the CSV text (a mistyped
pressure, a stroke off by a factor of ten, a row with two columns swapped).  From 10 rows on, the spoiled
rows are named with their line numbers, left out, and the rest is explained; mode detection and the fit
do not flip; clean data name no row; with fewer rows the report says that a bad row cannot be told from
an effect (docs/closed_loop.md, "Suspect rows")."""
import json

import pytest

from valvelut.cli import main
from valvelut.lumped import effects as fx
from valvelut.lumped import measured, synth
from valvelut.lumped.loop import run_loop
from valvelut.lumped.loop.summary import markdown_summary, suspect_lines

pytestmark = pytest.mark.valve("test-valve")

NOISE = 0.002


@pytest.fixture(scope="module")
def model(cfg):
    return synth.reynolds_table_model(cfg)


def transpose(text: str) -> str:
    """A typing slip: the digits on either side of the decimal point swapped ('7.8123' -> '8.7123')."""
    i = text.index(".")
    return text[:i - 1] + text[i + 1] + "." + text[i - 1] + text[i + 2:]


def decimal_slip(text: str) -> str:
    """A stroke off by a factor of ten ('0.3456' -> '0.03456')."""
    return text.replace(".", ".0", 1)


def spoiled(tmp_path, cfg, model, n, edits, effect=None, size=None, mode="spring", seed=0, branches=False,
            swap=None):
    """The model's data (``n`` rows, 0.2 % noise) written as CSV, the fields of ``edits`` {data index: (column,
    change)} changed in the text, read back; ``swap``: (data index, column, column) swapped in that row.
    The data index i is on line i + 2 of the file (header on line 1)."""
    data, _ = synth.generate(cfg, model, effect, size, mode=mode, n=n, branches=branches, noise=NOISE, seed=seed)
    lines = data.to_csv_text().splitlines()
    head = lines[0].split(",")
    for i, (col, change) in edits.items():
        f = lines[i + 1].split(",")
        f[head.index(col)] = change(f[head.index(col)])
        lines[i + 1] = ",".join(f)
    if swap:
        i, a, b = swap
        f = lines[i + 1].split(",")
        f[head.index(a)], f[head.index(b)] = f[head.index(b)], f[head.index(a)]
        lines[i + 1] = ",".join(f)
    path = tmp_path / "bench.csv"
    path.write_text("\n".join(lines) + "\n")
    return measured.read_csv(path), lines


def field(lines, line_no, col):
    return float(lines[line_no - 1].split(",")[lines[0].split(",").index(col)])


def named(rep):
    return [r["row"] for r in rep["suspect_rows"]["rows"]]


def test_one_mistyped_pressure_among_12_is_named_and_the_rest_explained(tmp_path, cfg, model):
    data, lines = spoiled(tmp_path, cfg, model, 12, {5: ("p_bar", transpose)})
    assert field(lines, 7, "p_bar") / data.p[5] * 1e5 == pytest.approx(1.0)  # line 7 holds the slip
    rep = run_loop(data, model, cfg).report
    sr = rep["suspect_rows"]
    assert rep["mode"] == "spring" and sr["screened"] is True
    assert named(rep) == [7]
    row = sr["rows"][0]
    assert row["column"] == "p_bar" and row["value"] == pytest.approx(field(lines, 7, "p_bar"))
    assert abs(row["off_noise_units"]) > 20  # a slip of ~10 % at ~0.2 % noise
    # the rest is the model with nothing changed: nothing selected, explained, on 11 points
    assert rep["selected"] is None and rep["unexplained"] is False and rep["n_points"] == 11
    assert sr["without"]["unexplained"] is False
    assert sr["with"]["unexplained"] is True and sr["with"]["n_points"] == 12  # the row alone decided before
    assert rep["selected_reason"].startswith("Suspect row(s) left out of the fit: line 7")
    lines_out = suspect_lines(rep)
    assert lines_out[0].startswith("line 7: p_bar") and "left out" in lines_out[0]
    assert lines_out[1].startswith("without them: nothing selected, explained")
    assert lines_out[2].startswith("with them: nothing selected, unexplained")
    assert "**Suspect rows:**" in markdown_summary(rep) and "- line 7: p_bar" in markdown_summary(rep)


def test_a_row_with_swapped_columns_does_not_flip_the_mode(tmp_path, cfg, model):
    """Flow and pressure typed into each other's column: with that row the fluid force the data imply
    changes far more than a spring's would (held stroke detected); the screen names it before mode
    detection, and the rest is the spring data it is."""
    data, _ = spoiled(tmp_path, cfg, model, 14, {}, swap=(6, "q_lpm", "p_bar"))
    rep = run_loop(data, model, cfg).report
    sr = rep["suspect_rows"]
    assert rep["mode"] == "spring"
    assert named(rep) == [8]
    assert sr["with"]["mode_detected"] == "held-stroke"  # what one row did before
    assert sr["mode_pre_screen"] == [8]  # so the first run left it out
    assert "with them the mode detected would be held-stroke" in rep["selected_reason"]
    assert rep["selected"] is None and rep["unexplained"] is False


@pytest.mark.parametrize("effect,size", [("preload_error", 160.0), ("stroke_offset", 0.03e-3)])
def test_an_undeclared_effect_is_still_found_at_its_size_with_a_bad_row(tmp_path, cfg, model, effect, size):
    """A spring preload error (160 N for the declared 150 N) or a stroke sensor's zero 0.03 mm off, and one
    mistyped pressure among 14 rows.  With the row, nothing is selected (no effect makes one row ~10 %
    off); without it, the effect at its size."""
    data, _ = spoiled(tmp_path, cfg, model, 14, {4: ("p_bar", transpose)}, effect=effect, size=size)
    rep = run_loop(data, model, cfg).report
    assert rep["mode"] == "spring"
    assert named(rep) == [6]
    assert rep["selected"] == effect and rep["unexplained"] is False
    key = fx.LIBRARY[effect].params[0].key
    declared = cfg[key.split(".")[0]][key.split(".")[1]]
    assert (rep["final_params"][key] - declared) / (size - declared) == pytest.approx(1.0, abs=0.2)
    assert rep["final_norm_rms"] < 1.3
    sr = rep["suspect_rows"]
    assert sr["without"]["selected_effects"] == [effect]
    assert sr["with"]["selected"] is None and sr["with"]["unexplained"] is True


def test_two_bad_rows_among_15(tmp_path, cfg, model):
    """A mistyped pressure and a stroke off by a factor of ten: both named, the rest explained."""
    data, lines = spoiled(tmp_path, cfg, model, 15, {3: ("p_bar", transpose), 10: ("x_mm", decimal_slip)})
    rep = run_loop(data, model, cfg).report
    sr = rep["suspect_rows"]
    assert rep["mode"] == "spring"
    assert named(rep) == [5, 12]
    cols = {r["row"]: r for r in sr["rows"]}
    assert cols[5]["column"] == "p_bar" and cols[12]["column"] == "x_mm"
    assert cols[12]["value"] == pytest.approx(field(lines, 12, "x_mm"))
    assert cols[12]["model"] == pytest.approx(10 * cols[12]["value"], rel=0.02)  # the model reads it 10x
    assert rep["selected"] is None and rep["unexplained"] is False and rep["n_points"] == 13


@pytest.mark.parametrize("col,change", [("p_bar", transpose), ("x_mm", decimal_slip)])
def test_held_stroke_data_with_a_bad_reading(tmp_path, cfg, model, col, change):
    """Held stroke: p is predicted from the row's Q and x, so a stroke off by ten shows in p; the row is
    named, and the report says the bad reading may be any of the three."""
    data, _ = spoiled(tmp_path, cfg, model, 14, {8: (col, change)}, mode="held-stroke")
    rep = run_loop(data, model, cfg).report
    assert rep["mode"] == "held-stroke"
    assert named(rep) == [10]
    row = rep["suspect_rows"]["rows"][0]
    assert row["column"] == "p_bar" and "any of q_lpm, p_bar and x_mm" in row["note"]
    assert rep["selected"] is None and rep["unexplained"] is False


@pytest.mark.parametrize("mode,n,branches,seed", [("spring", 12, False, 0), ("spring", 14, False, 1),
                                                   ("spring", 14, False, 2), ("held-stroke", 14, False, 0),
                                                   ("held-stroke", 14, False, 1), ("spring", 20, True, 0),
                                                   ("spring", 20, True, 1), ("spring", 40, False, 3)])
def test_clean_data_name_no_row(tmp_path, cfg, model, mode, n, branches, seed):
    data, _ = spoiled(tmp_path, cfg, model, n, {}, mode=mode, seed=seed, branches=branches)
    rep = run_loop(data, model, cfg).report
    sr = rep["suspect_rows"]
    assert sr["screened"] is True and sr["rows"] == [] and "without" not in sr
    assert sr["statement"].startswith("no suspect row") and sr["mode_pre_screen"] == []
    assert rep["n_points"] == n and rep["selected"] is None and rep["unexplained"] is False


def test_fewer_than_10_rows_a_bad_row_cannot_be_told_from_an_effect(tmp_path, cfg, model):
    data, _ = spoiled(tmp_path, cfg, model, 8, {3: ("p_bar", transpose)})
    rep = run_loop(data, model, cfg).report
    sr = rep["suspect_rows"]
    assert sr["screened"] is False and sr["rows"] == [] and rep["n_points"] == 8  # no row dropped
    assert "8 rows (fewer than 10): a bad row cannot be told from an effect" in sr["statement"]
    assert sr["farthest"]["row"] == 5  # named as the farthest, not left out
    assert suspect_lines(rep) == [sr["statement"] + "."]
    assert "cannot be told from an effect" in markdown_summary(rep)


def test_cli_names_the_row_in_the_report_and_the_summary(tmp_path, capsys):
    csv = tmp_path / "bench.csv"
    assert main(["synth", "--model", "analytic", "--n", "14", "--out", str(csv)]) == 0
    capsys.readouterr()
    lines = csv.read_text().splitlines()
    f = lines[9].split(",")  # line 10 of the file
    f[1] = transpose(f[1])
    lines[9] = ",".join(f)
    csv.write_text("\n".join(lines) + "\n")
    rep_path, md = tmp_path / "rep.json", tmp_path / "summary.md"
    assert main(["loop", "--measured", str(csv), "--model", "analytic", "--report", str(rep_path),
                 "--summary", str(md)]) == 0
    out = capsys.readouterr().out
    assert "suspect rows: line 10: p_bar" in out
    rep = json.loads(rep_path.read_text())
    assert [r["row"] for r in rep["suspect_rows"]["rows"]] == [10]
    assert rep["unexplained"] is False and rep["selected"] is None
    assert "- line 10: p_bar" in md.read_text()
