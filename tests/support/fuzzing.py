"""The grammar the fuzz tests build their inputs from: TOML valve documents with the schema's sections
and keys, ``--set`` items, and measured CSV documents with the contract's columns (tests/core/test_fuzz.py,
tests/cli/test_cli_fuzz.py)."""
from __future__ import annotations

import json
import math

from hypothesis import strategies as st

from valvelut import config
from valvelut.errors import ValveLutError
from valvelut.lumped import measured


def only_user_errors(fn, *args, **kw):
    """Run fn; a ValveLutError must be one line and name something; any other exception fails the test."""
    try:
        return fn(*args, **kw)
    except ValveLutError as exc:
        msg = str(exc)
        assert msg and "\n" not in msg
        return None


# ----------------------------------------------------------------------------- valve files (TOML)

SECTIONS = list(config.SCHEMA)
KEYS = sorted({k for s in config.SCHEMA.values() for k in s})


def toml_str(s: str) -> str:
    return json.dumps(s)  # a JSON string is a valid TOML basic string


def toml_float(v: float) -> str:
    if math.isnan(v):
        return "nan"
    if math.isinf(v):
        return "inf" if v > 0 else "-inf"
    return repr(v)


scalars = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(toml_float),
    st.integers(-(2 ** 63), 2 ** 63 - 1).map(str),
    st.integers(10 ** 300, 10 ** 400).map(str),  # TOML has no integer limit in tomllib: beyond float range
    st.booleans().map(lambda b: "true" if b else "false"),
    st.text(max_size=12).map(toml_str),
    st.sampled_from(["1979-05-27", "07:32:00", "1979-05-27T07:32:00Z", "0x1F", "1_000", "+1e-3", "-0.0"]),
)
values = st.recursive(scalars, lambda inner: st.one_of(
    st.lists(inner, max_size=4).map(lambda xs: "[" + ", ".join(xs) + "]"),
    st.dictionaries(st.sampled_from(KEYS + ["x", "y"]), inner, max_size=3).map(
        lambda d: "{" + ", ".join(f"{k} = {v}" for k, v in d.items()) + "}"),
), max_leaves=6)
names = st.one_of(st.sampled_from(KEYS), st.from_regex(r"[A-Za-z_][A-Za-z0-9_-]{0,8}", fullmatch=True))
section_names = st.one_of(st.sampled_from(SECTIONS), st.from_regex(r"[A-Za-z_][A-Za-z0-9_]{0,8}", fullmatch=True))


@st.composite
def toml_documents(draw):
    lines = []
    for _ in range(draw(st.integers(0, 4))):
        sec = draw(section_names)
        lines.append(draw(st.sampled_from([f"[{sec}]", f"[[{sec}]]", f"{sec} = {draw(values)}"])))
        for key, val in draw(st.dictionaries(names, values, max_size=4)).items():
            lines.append(f"{key} = {val}")
    return "\n".join(lines) + draw(st.sampled_from(["", "\n", "\n# comment\n", "\x00", " = 3\n"]))


set_items = st.one_of(
    st.text(max_size=30),
    st.tuples(st.sampled_from([f"{s}.{k}" for s, ps in config.SCHEMA.items() for k in ps] + ["a.b", "fluid", ""]),
              st.one_of(st.text(max_size=12), st.floats().map(repr), st.sampled_from(["[1,2]", "1,,2", "true", "nan"])))
    .map(lambda kv: f"{kv[0]}={kv[1]}"),
)


COLUMNS = list(measured.REQUIRED + measured.OPTIONAL) + ["note", "Q_LPM", " p_bar ", ""]
cells = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.floats(0.01, 100).map(lambda v: f"{v:.4g}"),
    st.integers(-5, 100).map(str),
    st.sampled_from(["", " ", "nan", "inf", "-0", "up", "down", "UP", "sideways", '"1,5"', '"', "1e400", "0x10",
                     "١٢", "\ufeff3", "#", "1;2"]),
    st.text(max_size=6),
)


@st.composite
def csv_documents(draw):
    header = draw(st.lists(st.sampled_from(COLUMNS), min_size=1, max_size=6))
    n = len(header)
    rows = draw(st.lists(st.lists(cells, min_size=max(n - 1, 0), max_size=n + 1), max_size=8))
    sep = draw(st.sampled_from(["\n", "\r\n", "\r"]))
    lines = [",".join(header)] + [",".join(r) for r in rows]
    if draw(st.booleans()):
        lines.insert(draw(st.integers(0, len(lines))), draw(st.sampled_from(["", "# comment", "   "])))
    return draw(st.sampled_from(["", "\ufeff"])) + sep.join(lines) + draw(st.sampled_from(["", sep]))
