"""The stability map classifies chattering cells instead of aborting; every option a message names exists
(issue 22, item 6).

Chattering cell: at 0.3 l/min the reference valve (near-closed law) without friction and with damping
0 N s/m is pushed open by the 1 ms +20 % flow pulse and then hits its seat again and again (impacts in the
classified tail); with 60 N s/m it settles (stable).  Found by running the cells; each takes ~1-3 s.
"""
from __future__ import annotations

import argparse
import ast
import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from valvelut import cli, config, lutfile, paths
from valvelut.errors import CaseFailedError, ValveLutError
from valvelut.lumped import inputs, stability, steady, transient
from valvelut.lumped.forces import LutForceModel

LPM = steady.LPM
ROOT = paths.checkout_root()


@pytest.fixture(scope="module")
def ref():
    return config.load(), LutForceModel(lutfile.read(config.REFERENCE_LUT))


def pulse(q):
    """The map's disturbance (``valvelut.lumped.stability`` doc): a 1 ms flow pulse of +20 % at 2 ms."""
    return inputs.PiecewiseLinear([0.002, 0.002, 0.003, 0.003], [q, 1.2 * q, 1.2 * q, q])


def run(*args):
    return subprocess.run([sys.executable, "-m", "valvelut.cli", *args], capture_output=True, text=True, timeout=600)


def test_map_with_a_chattering_cell_exits_0(tmp_path):
    out = tmp_path / "map.json"
    r = run("stability", "--q-lpm", "0.3", "--map", "--map-q-lpm", "0.3", "--frictions", "0,0.5",
            "--dampings", "0,60", "--t-end", "0.03", "--out", str(out))
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert lines[1] == "map at q=0.3 l/min (rows friction [0.0, 0.5] N, columns damping [0.0, 60.0] N s/m):"
    assert lines[2].split() == ["F=0:", "chattering", "stable"]
    assert lines[3].split() == ["F=0.5:", "stable", "stable"]
    res = json.loads(out.read_text())["map"]
    assert res["classes"] == [["chattering", "stable"], ["stable", "stable"]]
    assert "Traceback" not in r.stderr


def test_map_cell_at_max_events_is_chattering_not_an_error(ref):
    cfg, m = ref
    # the chattering cell of the test above has more than 30 events: with max_events=30 the run stops there
    res = stability.stability_map(cfg, m, 0.3 * LPM, [0.0], [0.0, 60.0], t_end=0.03, max_events=30)
    assert res["classes"] == [["chattering", "stable"]]
    cf = config.apply_overrides(cfg, {"damping.viscous": 0.0})
    with pytest.raises(ValveLutError, match=r"\(max_events=30\); the poppet chatters: raise --max-events "
                                            r"\(max_events\), shorten --t-end or add damping"):
        transient.simulate(cf, m, 0.03, q_in=pulse(0.3 * LPM), max_events=30)
    tr = transient.simulate(cf, m, 0.03, q_in=pulse(0.3 * LPM))  # the whole run: 323 events
    assert tr.count("impact_lo") > 100 and stability.classify(tr, 0.6 * 0.03) == "chattering"


def test_event_cascade_in_a_cell_is_chattering(ref, monkeypatch):
    cfg, m = ref
    real = transient.simulate

    def cascading(cf, model, t_end, **kw):
        if cf["damping"]["viscous"] == 0.0:
            raise transient.EventCascadeError("transient: event cascade (Zeno) at t = 0.01 s")
        return real(cf, model, t_end, **kw)

    monkeypatch.setattr(stability.transient, "simulate", cascading)
    res = stability.stability_map(cfg, m, 10 * LPM, [1.0], [0.0, 60.0], t_end=0.01)
    assert res["classes"][0][0] == "chattering" and res["clamped"][0][0] == 0
    lw = stability.loop_widths(cfg, m, 20 * LPM, [1.0], 0.0, 30 * LPM, 10 * LPM, t_ramp=0.05)
    assert lw["classes"] == ["chattering"] and np.isnan(lw["width_pa"][0])
    assert issubclass(transient.EventCascadeError, CaseFailedError)  # outside a map: one line, exit 3 (failed run)


def test_transient_max_events_option(tmp_path):
    r = run("transient", "--q-lpm", "0.3,0.36", "--input", "step", "--t-start", "0.002", "--t-end", "0.03",
            "--set", "damping.viscous=0", "--max-events", "30", "--out", str(tmp_path / "t.csv"))
    assert r.returncode == 3 and "Traceback" not in r.stderr  # a failed computation (--keep-partial keeps it)
    assert r.stderr.strip().splitlines()[-1].startswith("valvelut: error: transient: ")
    assert "(max_events=30); the poppet chatters: raise --max-events (max_events), shorten --t-end or add damping" in r.stderr
    assert not (tmp_path / "t.csv").exists()
    r = run("transient", "--q-lpm", "20", "--input", "constant", "--t-end", "0.001", "--max-events", "0")
    assert r.returncode == 2 and "--max-events must be >= 1, got 0" in r.stderr


def test_stability_clamp_reports_its_count():
    r = run("stability", "--q-lpm", "400", "--clamp", "--map", "--map-q-lpm", "400", "--frictions", "0",
            "--dampings", "50")
    assert r.returncode == 0, r.stderr
    assert "CLAMPED" in r.stdout.splitlines()[0]
    cell = [ln for ln in r.stdout.splitlines() if ln.startswith("  clamped LUT queries per cell: F=0: ")]
    assert len(cell) == 1 and int(cell[0].rsplit(" ", 1)[1]) > 0
    warn = [ln for ln in r.stderr.splitlines() if ln.startswith("valvelut: warning: ")]
    assert len(warn) == 1 and "LUT queries clamped to the table edge" in warn[0]
    n = int(warn[0].split()[2])
    assert n > int(cell[0].rsplit(" ", 1)[1])  # the map cell's queries and the operating point's
    r = run("stability", "--q-lpm", "400")
    assert r.returncode == 2 and "--clamp" in r.stderr  # without --clamp: refused, naming the option


# ------------------------------------------------------------------ every option a message names exists

def _options(parser: argparse.ArgumentParser) -> set[str]:
    out = set()
    for a in parser._actions:  # argparse has no public walk of the sub-parsers
        out.update(s for s in a.option_strings if s.startswith("--"))
        if isinstance(a, argparse._SubParsersAction):
            for p in a.choices.values():
                out |= _options(p)
    return out


OPTIONS = _options(cli.build_parser())
SCHEMA_KEYS = {f"{s}.{k}" for s, sec in config.SCHEMA.items() for k in sec}
OPT = re.compile(r"(?<![\w-])(--[a-z][a-z0-9-]*)")
VERB = re.compile(r"\b(?:raise|lower|increase|set|shorten)\s+(--[a-z0-9-]+|[a-z]\w*(?:\.\w+)?)")
KEY = re.compile(r"\b([a-z_]+)\.([a-z_]+)\b")
FILE_SUFFIXES = {"json", "toml", "h5", "csv", "png", "txt", "stl", "msh", "py", "vtk", "foam"}  # mesh.json: a file
EXTERNAL = {"--allow-run-as-root", "--oversubscribe", "--porcelain", "--untracked-files", "--unlock", "--until",
            "--upgrade"}  # options of mpirun, git, snakemake, pip named in commands/messages


def problems(text: str) -> list[str]:
    """Names in a message that are no option of valvelut and no valve key (an empty list: all exist)."""
    bad = [o for o in OPT.findall(text) if o not in OPTIONS and o not in EXTERNAL]
    for w in VERB.findall(text):
        if w.startswith("--"):
            continue  # checked above
        if ("_" in w or "." in w) and w not in SCHEMA_KEYS:
            bad.append(w)
    bad += [f"{s}.{k}" for s, k in KEY.findall(text)
            if s in config.SCHEMA and f"{s}.{k}" not in SCHEMA_KEYS and k not in FILE_SUFFIXES]
    return bad


def test_problems_finds_a_made_up_option():
    assert problems("the poppet chatters: raise max_events or shorten t_end") == ["max_events", "t_end"]
    assert problems("use --max-event") == ["--max-event"]
    assert problems("set fluid.viscosty") == ["fluid.viscosty", "fluid.viscosty"]
    assert problems("raise --max-events (max_events) or shorten --t-end; or use --clamp, fluid.viscosity") == []
    assert problems("raise the flows") == [] and problems("wrote mesh.json") == []


def _message_texts(path: Path):
    """Texts of the string literals in ``raise ...`` statements and ``print(...)`` calls (f-strings with
    their placeholders dropped), with the line number."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    for node in ast.walk(tree):
        if isinstance(node, ast.Raise) or (isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
                                           and node.func.id == "print"):
            parts = []
            for sub in ast.walk(node):
                if isinstance(sub, ast.Constant) and isinstance(sub.value, str):
                    parts.append(sub.value)
            if parts:
                yield node.lineno, " ".join(parts)


@pytest.mark.skipif(ROOT is None, reason="needs the source checkout")
def test_every_option_a_message_names_exists():
    assert {"--max-events", "--clamp", "--t-end", "--model", "--lut", "--fill", "--set"} <= OPTIONS
    found, bad = 0, []
    for folder in ("valvelut", "lumped", "pipeline"):
        for f in sorted((ROOT / folder).rglob("*.py")):
            for line, text in _message_texts(f):
                if OPT.search(text) or VERB.search(text):
                    found += 1
                bad += [f"{f.relative_to(ROOT)}:{line}: {p}" for p in problems(text)]
    assert found > 30  # the check saw the messages
    assert bad == []
