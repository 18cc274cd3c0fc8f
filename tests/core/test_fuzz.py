"""Fuzzing the two user-file readers: the valve-file loader (``valvelut.config.load``, with ``--set``
overrides) and the measured-data CSV reader (``valvelut.lumped.measured``).  Whatever the input, they either
return a result or raise :class:`ValveLutError` with a one-line message; nothing else escapes.

Inputs are random bytes, random text, and text built from the files' own grammar (TOML sections and
keys of the schema with values of every TOML type, CSV headers with the contract's columns and
cells of numbers, specials and junk), so that most examples get past the parser into the checks.
"""
from __future__ import annotations

import math

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from support.fuzzing import csv_documents, only_user_errors, set_items, toml_documents

from valvelut import config
from valvelut.errors import ValveLutError
from valvelut.lumped import measured

FUZZ = settings(max_examples=150, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])


@FUZZ
@given(toml_documents())
def test_valve_loader_on_toml_like_text(tmp_path, text):
    path = tmp_path / "valve.toml"
    path.write_text(text, encoding="utf-8", errors="surrogatepass")
    cfg = only_user_errors(config.load, path)
    if cfg is not None:
        assert set(cfg) == set(config.SCHEMA) | {"parts"}  # the sections and the network's parts (none here)


@FUZZ
@given(st.one_of(st.binary(max_size=300), st.text(max_size=300).map(lambda s: s.encode("utf-8", "surrogatepass"))))
def test_valve_loader_on_random_bytes(tmp_path, data):
    path = tmp_path / "valve.toml"
    path.write_bytes(data)
    only_user_errors(config.load, path)


@FUZZ
@given(st.lists(set_items, min_size=1, max_size=4))
def test_set_overrides(items):
    cfg = only_user_errors(config.load, None, items)
    if cfg is not None:
        assert set(cfg) == set(config.SCHEMA) | {"parts"}  # the sections and the network's parts (none here)


# ----------------------------------------------------------------------------- measured CSV

@FUZZ
@given(csv_documents())
def test_csv_reader_on_csv_like_text(text):
    m = only_user_errors(measured.parse_csv, text, "fuzz.csv")
    if m is not None:
        assert m.n >= 1 and len(m.q) == len(m.p) == len(m.x) == len(m.rows)
        assert all(math.isfinite(v) and v >= 0 for v in [*m.q, *m.p, *m.x])


@FUZZ
@given(st.one_of(st.binary(max_size=300), st.text(max_size=300).map(lambda s: s.encode("utf-8", "surrogatepass"))))
def test_csv_reader_on_random_bytes(tmp_path, data):
    path = tmp_path / "m.csv"
    path.write_bytes(data)
    only_user_errors(measured.read_csv, path)


def test_fuzz_finds_the_error_path():
    """Sanity: the helper does let non-user errors through."""
    with pytest.raises(ZeroDivisionError):
        only_user_errors(lambda: 1 / 0)


@pytest.mark.parametrize("text", [
    "[fluid]\ndensity = " + "9" * 400,  # integer beyond the float range (was OverflowError)
    "[sweep]\nstrokes = [1e-4, " + "9" * 400 + "]",
    "[fluid]\ndensity = " + "[" * 5000 + "]" * 5000,  # nesting beyond tomllib's recursion (was RecursionError)
    "[fluid]\ndensity = " + "{a=" * 3000 + "1" + "}" * 3000,
])
def test_valve_loader_former_crashers(tmp_path, text):
    path = tmp_path / "valve.toml"
    path.write_text(text)
    with pytest.raises(ValveLutError):
        config.load(path)


def test_csv_reader_former_crasher():
    with pytest.raises(ValveLutError, match="line 2: not a CSV row"):  # was _csv.Error (field size limit)
        measured.parse_csv("q_lpm,p_bar,x_mm\n" + "a" * 200000 + "\n", "big.csv")
