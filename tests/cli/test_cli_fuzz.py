"""Fuzzing the command line (issue 22, item 8): random valid and invalid valve files (TOML), measured CSV
files and ``--set`` values through ``valvelut.cli.main`` in-process.

Every outcome is a result (exit 0, output on stdout) or ONE error line ``valvelut: error: ...`` on stderr
with exit 2 (the user's mistake) or 3 (a failed computation); never a traceback, never another exit
code.  Warnings and notes may come before it, one line each, every one starting ``valvelut: ``.
``tests/core/test_fuzz.py`` does the same at the library level (the loader and the CSV reader); its
grammar-built documents are reused here, mixed with small changes to valid files so that many examples
reach the computation.
"""
from __future__ import annotations

import sys
from pathlib import Path

import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from support.fuzzing import csv_documents, set_items, toml_documents, values

from valvelut import cli, config

CHEAP = settings(max_examples=60, deadline=None, derandomize=True,
                 suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
LOOP = settings(max_examples=10, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])

PARAMS = [f"{s}.{k}" for s, ps in config.SCHEMA.items() for k in ps]
NUMERIC = [f"{s}.{k}" for s, ps in config.SCHEMA.items() for k, d in ps.items()
           if isinstance(getattr(d, "default", None), float)] or PARAMS


def run(capsys, argv: list[str], count: bool = True) -> tuple[int, str, str]:
    """Run the CLI; check the outcome contract; return (exit code, stdout, stderr).  ``count``: an event per
    exit code (``pytest --hypothesis-show-statistics`` shows how many examples reach a result)."""
    capsys.readouterr()
    rc = cli.main(argv)
    if count:
        event(f"exit {rc}")
    out, err = capsys.readouterr()
    assert "Traceback" not in err and "Traceback" not in out
    assert rc in (0, 2, 3), (argv, rc, err)
    lines = err.splitlines()
    assert all(line.startswith("valvelut: ") for line in lines), (argv, err)
    errors = [line for line in lines if line.startswith("valvelut: error: ")]
    if rc == 0:
        assert not errors, (argv, err)
    else:
        assert len(errors) == 1 and lines[-1] == errors[0] and len(errors[0]) > len("valvelut: error: "), \
            (argv, err)
    return rc, out, err


# --------------------------------------------------------------------------- inputs

# a --set item: the library fuzzer's items, and a valid name with a number, maybe a unit, maybe nonsense
numbers = st.one_of(st.floats(allow_nan=True, allow_infinity=True).map(repr), st.floats(-1e3, 1e3).map("{:.4g}".format),
                    st.integers(-10, 10 ** 6).map(str))
units = st.sampled_from(["", "bar", "Pa", "N", "mm", "m", "cSt", "l/min", "kg", "degC", "furlong", " bar", "bar bar"])
set_values = st.one_of(
    set_items,
    st.tuples(st.sampled_from(NUMERIC), numbers, units).map(lambda t: f"{t[0]}={t[1]}{t[2]}"),
)
q_lpm = st.one_of(
    st.lists(st.floats(0.5, 60).map("{:.3g}".format), min_size=1, max_size=3).map(",".join),
    st.sampled_from(["auto", "", ",", "10,,20", "-10", "0", "nan", "inf", "1e9", "ten", "10 l/min", "1e-30"]),
    st.text(max_size=8),
)


@st.composite
def valve_files(draw):
    """A valve file: grammar-built TOML, or a minimal valid one with a few parameters set (valid or not)."""
    if draw(st.booleans()):
        return draw(toml_documents())
    name = draw(st.sampled_from(["fuzz", "", "a b", "x" * 80, "reference_prv"]))
    lines = ["[valve]", f'name = "{name}"']
    for key, val in draw(st.dictionaries(st.sampled_from(PARAMS), st.one_of(values, numbers), max_size=3)).items():
        section, _, k = key.partition(".")
        lines += [f"[{section}]", f"{k} = {val}"]
    return "\n".join(lines) + "\n"


def write(path: Path, text: str) -> str:
    path.write_text(text, encoding="utf-8", errors="surrogatepass")
    return str(path)


def set_args(items: list[str]) -> list[str]:
    return [f"--set={item}" for item in items]  # the = form: a value starting with '-' is not an option


# --------------------------------------------------------------------------- commands

@CHEAP
@given(valve_files(), st.lists(set_values, max_size=3))
def test_config(tmp_path, capsys, text, items):
    rc, out, _ = run(capsys, ["config", "--valve", write(tmp_path / "v.toml", text), *set_args(items)])
    if rc == 0:
        assert out.lstrip().startswith("{") and '"valve"' in out


@CHEAP
@given(st.lists(set_values, min_size=1, max_size=3))
def test_config_reference_set(capsys, items):
    rc, out, _ = run(capsys, ["config", *set_args(items)])
    if rc == 0:
        assert '"geometry"' in out


@CHEAP
@given(st.one_of(st.just(None), valve_files()), q_lpm, st.lists(set_values, max_size=2),
       st.sampled_from(["analytic", "lut"]), st.sampled_from(["direct", "pseudo-dynamic"]))
def test_simulate(tmp_path, capsys, text, q, items, model, method):
    argv = ["simulate", f"--q-lpm={q}", "--model", model, *set_args(items)]
    if text is not None:
        argv += ["--valve", write(tmp_path / "v.toml", text)]
    if method == "pseudo-dynamic":  # the seed's scheme is slower: keep its examples few and flows real
        if not all(c.isdigit() or c in ".," for c in q) or "," in q:
            return
        argv += ["--method", method]
    rc, out, _ = run(capsys, argv)
    if rc == 0:
        rows = out.strip().splitlines()
        assert rows[0].startswith("q_lpm,p_bar,x_mm") and len(rows) >= 2


@CHEAP
@given(st.lists(set_values, min_size=1, max_size=2))
def test_simulate_reference_lut_set(capsys, items):
    """The committed table with random --set values: a geometry or fluid the table does not fit is refused."""
    rc, out, _ = run(capsys, ["simulate", "--q-lpm=20", *set_args(items)])
    if rc == 0:
        assert out.startswith("q_lpm,") and out.count("\n") == 2


SEED_ROWS = ["q_lpm,p_bar,x_mm", "9.96,8.40,0.2903", "29.96,10.22,0.464", "49.6,12.09,0.629"]


@st.composite
def measured_files(draw):
    """A measured CSV: grammar-built, or the 3-row seed file with a cell replaced."""
    if draw(st.booleans()):
        return draw(csv_documents())
    rows = [r.split(",") for r in SEED_ROWS]
    i, j = draw(st.integers(1, 3)), draw(st.integers(0, 2))
    rows[i][j] = draw(st.one_of(numbers, st.sampled_from(["", "nan", "1.3e6", "290", "-1", "abc"])))
    return "\n".join(",".join(r) for r in rows) + "\n"


@LOOP
@given(measured_files(), st.lists(set_values, max_size=1))
def test_loop(tmp_path, capsys, text, items):
    csv = write(tmp_path / "m.csv", text)
    rep = tmp_path / "rep.json"
    rep.unlink(missing_ok=True)
    rc, _, _ = run(capsys, ["loop", "--measured", csv, "--model", "analytic", "--loo", "off", "--workers", "1",
                            "--report", str(rep), *set_args(items)])
    assert rep.is_file() == (rc == 0)  # a report only for a result, nothing half-written


def test_contract_catches_a_traceback(capsys, monkeypatch):
    """The checker fails on what the contract forbids (so the tests above can fail)."""
    monkeypatch.setattr(cli, "main", lambda argv: print("Traceback (most recent call last):", file=sys.stderr) or 1)
    with pytest.raises(AssertionError):
        run(capsys, ["config"], count=False)
    monkeypatch.setattr(cli, "main", lambda argv: print("valvelut: error: a\nvalvelut: error: b",
                                                        file=sys.stderr) or 2)
    with pytest.raises(AssertionError):
        run(capsys, ["config"], count=False)
