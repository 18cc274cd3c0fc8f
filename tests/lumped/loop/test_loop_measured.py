"""Measured CSV contract: columns, units, one-line errors naming file/line/column/value, ordering."""
import numpy as np
import pytest

from valvelut.lumped.measured import parse_csv, read_csv
from valvelut.errors import ValveLutError
from conftest import SEED_DATA

SEED = str(SEED_DATA / "prv_static_dalla_vedova.csv")


def test_seed_table_reads_in_si_units():
    d = read_csv(SEED)
    assert d.n == 4 and not d.is_time_series and d.direction is None
    # sorted by flow, original line numbers kept
    assert np.all(np.diff(d.q) > 0)
    assert list(d.rows) == [5, 4, 3, 2]
    assert d.q[0] == pytest.approx(9.96 / 60000)
    assert d.p[0] == pytest.approx(8.40e5)
    assert d.x[0] == pytest.approx(0.2903e-3)


@pytest.mark.parametrize("text,needle", [
    ("q_lpm,x_mm\n1,0.3\n", "missing column p_bar"),
    ("q_lpm,p_bar,x_mm\n1,abc,0.3\n", "line 2: column p_bar: 'abc' is not a number"),
    ("q_lpm,p_bar,x_mm\n1,nan,0.3\n", "line 2: column p_bar: 'nan' is not a finite number"),
    ("q_lpm,p_bar,x_mm\n1,2,0.3\n-1,2,0.3\n", "line 3: column q_lpm: -1 is negative"),
    ("q_lpm,p_bar,x_mm\n1,2,\n", "line 2: column x_mm is empty"),
    ("q_lpm,p_bar,x_mm\n1,2\n", "line 2: 2 fields, the header has 3"),
    ("q_lpm,p_bar,x_mm\n1,2,0\n", "no row with the valve open"),
    ("q_lpm,p_bar,x_mm\n10,8.4,0.3\n20,0,0.4\n", "line 3: column p_bar is 0 with 20 l/min"),
    ("q_lpm,p_bar,x_mm,direction\n1,2,0.3,sideways\n", "column direction: 'sideways' is not up or down"),
    ("q_lpm,p_bar,x_mm,t_s\n1,2,0.3,0\n1,2,0.3,0\n", "column t_s: time 0 s repeats line 2"),
    ("q_lpm,p_bar,x_mm,q_lpm\n1,2,0.3,1\n", "appears twice"),
    ("", "empty file"),
    ("q_lpm,p_bar,x_mm\n", "no data rows"),
    ("q_lpm,p_bar,x_mm\n1,inf,0.3\n", "not a finite number"),
])
def test_bad_rows_are_refused_with_one_line(text, needle):
    with pytest.raises(ValveLutError) as ei:
        parse_csv(text, "bench.csv")
    msg = str(ei.value)
    assert needle in msg and "bench.csv" in msg and "\n" not in msg


def test_a_file_without_a_stroke_column_is_a_pq_characteristic():
    d = parse_csv("q_lpm;p_bar;direction\n30;10,1;up\n10;8,4;up\n20;9,0;down\n", "pq.csv")
    assert d.n == 3 and not d.has_x and np.all(np.isnan(d.x))
    assert list(d.q * 60000) == pytest.approx([10, 30, 20]) and d.p[0] == pytest.approx(8.4e5)
    assert d.to_csv_text().splitlines()[0] == "q_lpm,p_bar,direction"  # written back without x
    assert parse_csv("q_lpm,p_bar,x_mm\n1,2,0.3\n", "a.csv").has_x


def test_missing_file(tmp_path):
    with pytest.raises(ValveLutError, match="not found"):
        read_csv(tmp_path / "nope.csv")


def test_unsorted_branches_duplicates_comments_extra_columns():
    text = ("# bench run 3\nQ_LPM , p_bar, x_mm, direction, note\n"
            "30,10,0.4,down,a\n10,8,0.2,UP,b\n\n30,10.1,0.41,up,c\n10,8.1,0.21,up,d\n20,9,0.3,down,e\n")
    d = parse_csv(text, "x.csv")
    assert list(d.direction) == ["up", "up", "up", "down", "down"]
    assert list(d.q * 60000) == pytest.approx([10, 10, 30, 20, 30])
    assert d.has_branches
    assert d.extra["note"] == ["b", "d", "c", "e", "a"]
    assert any("repeated point" in n for n in d.notes)  # two points at 10 l/min up: kept
    assert any("sorted" in n for n in d.notes)


def test_time_series_sorted_by_time_zero_allowed():
    d = parse_csv("t_s,q_lpm,p_bar,x_mm\n0.002,20,9,0.1\n0,20,0,0\n0.001,20,5,0\n", "ts.csv")
    assert d.is_time_series and list(d.t) == [0, 0.001, 0.002]
    assert d.x[0] == 0


def test_csv_round_trip(tmp_path):
    d = parse_csv("q_lpm,p_bar,x_mm,direction\n10,8,0.2,up\n20,9,0.3,down\n", "a.csv")
    d.write_csv(tmp_path / "b.csv")
    e = read_csv(tmp_path / "b.csv")
    assert np.allclose(e.q, d.q) and np.allclose(e.p, d.p) and list(e.direction) == list(d.direction)


from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

pos = st.floats(min_value=1e-3, max_value=1e3, allow_nan=False, allow_infinity=False)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(pos, pos, pos, st.sampled_from(["up", "down"])), min_size=1, max_size=20))
def test_any_valid_table_reads_sorted_and_round_trips(rows):
    text = "q_lpm,p_bar,x_mm,direction\n" + "".join(f"{q!r},{p!r},{x!r},{d}\n" for q, p, x, d in rows)
    m = parse_csv(text, "h.csv")
    assert m.n == len(rows)
    b = np.array([0 if s == "up" else 1 for s in m.direction])
    assert np.all(np.diff(b) >= 0)  # up branch first
    for k in (0, 1):
        assert np.all(np.diff(m.q[b == k]) >= 0)  # sorted by flow within a branch
    # every input row is in the result, with its line number
    for i, (q, p, x, d) in enumerate(rows):
        j = int(np.flatnonzero(m.rows == i + 2)[0])
        assert m.q[j] * 60000 == pytest.approx(q) and m.p[j] / 1e5 == pytest.approx(p)
        assert m.x[j] * 1e3 == pytest.approx(x) and m.direction[j] == d
    again = parse_csv(m.to_csv_text(), "again.csv")
    assert np.allclose(again.q, m.q, rtol=1e-5) and list(again.direction) == list(m.direction)


@pytest.mark.parametrize("sep", [";", "\t"])
def test_semicolon_or_tab_separated_with_decimal_commas(sep):
    """A spreadsheet export with another separator (and, then, decimal commas) reads the same as the
    comma file; text columns are carried along unchanged."""
    rows = [("64,97", "13,56", "0,748", "run 1, valve A"), ("9.96", "8,40", "0.2903", "run 2")]
    text = "\ufeff" + sep.join(["q_lpm", "p_bar", "x_mm", "note"]) + "\r\n" + \
        "".join(sep.join(r) + "\r\n" for r in rows)
    d = parse_csv(text, "eu.csv")
    assert list(d.q * 60000) == pytest.approx([9.96, 64.97])
    assert list(d.p / 1e5) == pytest.approx([8.40, 13.56])
    assert list(d.x * 1e3) == pytest.approx([0.2903, 0.748])
    assert d.extra["note"] == ["run 2", "run 1, valve A"]
    with pytest.raises(ValveLutError, match="line 2: column p_bar: '1,2,3' is not a number"):
        parse_csv(sep.join(["q_lpm", "p_bar", "x_mm"]) + "\n1;1,2,3;0,3\n".replace(";", sep), "eu.csv")


@pytest.mark.parametrize("flows,expected", [
    ([10, 20, 30, 40, 30, 20, 10], ["up"] * 4 + ["down"] * 3),         # a loop in time order
    ([40, 30, 20, 10, 20, 30], ["down"] * 4 + ["up"] * 2),             # started from the top
    ([10, 20, 30, 30, 20, 10], ["up"] * 4 + ["down"] * 2),             # the peak read twice: still rising
    ([10, 20, 30, 20, 10, 20, 30, 20, 10], ["up"] * 3 + ["down"] * 2 + ["up"] * 2 + ["down"] * 2),  # two sweeps
])
def test_branches_inferred_from_the_row_order_of_a_loop(flows, expected):
    from valvelut.lumped.measured import infer_branches

    assert list(infer_branches(np.array(flows, float))) == expected


@pytest.mark.parametrize("flows", [
    [64.97, 49.6, 29.96, 9.96],                 # the seed table, typed from the top: one branch
    [10, 20, 30, 40, 50, 60],                   # monotone
    [30, 10, 50, 20, 60, 40, 15, 55],           # randomised order: many short runs
    [10, 20, 30, 40, 50, 20, 30],               # two repeats at the end: a run of one step
])
def test_no_branches_inferred_from_other_orders(flows):
    from valvelut.lumped.measured import infer_branches

    assert infer_branches(np.array(flows, float)) is None


def test_a_loop_without_direction_column_is_read_as_two_branches():
    text = "q_lpm,p_bar,x_mm\n10,8.6,0.2\n20,8.8,0.3\n30,9.0,0.4\n20,8.5,0.31\n10,8.3,0.21\n"
    d = parse_csv(text, "loop.csv")
    assert d.has_branches and list(d.direction) == ["up", "up", "up", "down", "down"]
    assert any("taken from the row order" in n for n in d.notes)
    seed = read_csv(SEED)
    assert seed.direction is None and not any("row order" in n for n in seed.notes)


def test_closed_valve_rows_are_left_out_with_a_note():
    """A characteristic logged from below cracking: rows with no flow or no stroke (the valve shut)
    have no percent error; they are left out of the fit and listed, the open rows are read."""
    text = ("q_lpm,p_bar,x_mm\n0,5.0,0\n0,7.9,0\n0.5,8.1,0\n10,8.4,0.29\n30,10.2,0.46\n"
            "50,12.1,0.63\n")
    d = parse_csv(text, "crack.csv")
    assert d.n == 3 and list(d.rows) == [5, 6, 7]
    note = next(n for n in d.notes if "closed-valve" in n)
    assert "3 closed-valve row(s)" in note and "line(s) 2, 3, 4" in note
    # time series keep their zeros (a valve that starts closed)
    ts = parse_csv("t_s,q_lpm,p_bar,x_mm\n0,0,0,0\n0.001,10,8.4,0.29\n", "step.csv")
    assert ts.n == 2 and not ts.notes
