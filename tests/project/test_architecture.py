"""The layers of valvelut, enforced on the source (ast; no import is executed).

    top: the CLI (valvelut.cli, valvelut.cli_args and the command modules that implement its
         subcommands: pipeline.lut_cli, pipeline.study_cli, lumped.commands, lumped.loop.cli)
         and the public API (valvelut.api)                                  may import anything
    valvelut.pipeline              valvelut.lumped                          never import each other
    core: valvelut (its __init__ re-exports the API lazily), .config, .errors, .io, .paths,
          .lutfile, .lutexport, .valve, .tables

Checked over every import of the project's own modules, function-local ones included:
no upward import, no import between pipeline and lumped, no import cycle, no private name
(``_x``) taken from another module, and no function-local import of a project module inside the
core or the two middle layers (only the top is lazy, so that ``valvelut --help`` starts fast).
"""
from __future__ import annotations

import ast
import sys
from collections import defaultdict
from pathlib import Path

import pytest

from valvelut import paths

ROOT = paths.checkout_root()
if ROOT is not None:  # the one cycle finder, shared with scripts/code_metrics.py
    sys.path.insert(0, str(ROOT / "scripts"))
from code_metrics import cycles  # noqa: E402

pytestmark = pytest.mark.skipif(ROOT is None, reason="needs the source checkout")

# folder -> dotted package (the setuptools package-dir of pyproject.toml)
FOLDERS = {"valvelut": "valvelut", "pipeline": "valvelut.pipeline", "lumped": "valvelut.lumped"}
TOP = ("valvelut.cli", "valvelut.cli_args", "valvelut.api", "valvelut.__main__",
       # the command modules: argument handling and output of one subcommand each, imported on dispatch
       "valvelut.pipeline.lut_cli", "valvelut.pipeline.study_cli", "valvelut.lumped.commands",
       "valvelut.lumped.loop.cli")


def _modules() -> dict[str, Path]:
    mods = {}
    for folder, pkg in FOLDERS.items():
        for f in sorted((ROOT / folder).rglob("*.py")):
            rel = f.relative_to(ROOT / folder).with_suffix("")
            parts = [p for p in rel.parts]
            if parts[-1] == "__init__":
                parts = parts[:-1]
            name = ".".join([pkg, *parts]) if parts else pkg
            mods[name] = f
    return mods


MODULES = _modules()


def layer(mod: str) -> str:
    if any(mod == t or mod.startswith(t + ".") for t in TOP):
        return "top"
    for pkg in ("valvelut.pipeline", "valvelut.lumped"):
        if mod == pkg or mod.startswith(pkg + "."):
            return pkg.split(".")[1]
    return "core"


ALLOWED = {"core": {"core"}, "pipeline": {"core", "pipeline"}, "lumped": {"core", "lumped"},
           "top": {"core", "pipeline", "lumped", "top"}}


def _resolve(mod: str, node: ast.ImportFrom) -> str:
    if not node.level:
        return node.module or ""
    is_pkg = MODULES[mod].name == "__init__.py"
    base = mod.split(".")
    base = base if is_pkg else base[:-1]
    base = base[: len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def _target(name: str) -> str | None:
    """The project module ``name`` is, or lies in (a name imported from a module)."""
    while name:
        if name in MODULES:
            return name
        name = name.rpartition(".")[0]
    return None


def _imports(mod: str):
    """(target module, line, local?, private names) for every project import of ``mod``."""
    tree = ast.parse(MODULES[mod].read_text())
    top_level = {id(n) for n in tree.body}
    for n in tree.body:  # imports under a top-level `if TYPE_CHECKING:` / try count as top level
        if isinstance(n, (ast.If, ast.Try)):
            top_level |= {id(c) for c in ast.walk(n)}
    out = []
    aliases: dict[str, str] = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                t = _target(a.name)
                if t:
                    out.append((t, node.lineno, id(node) not in top_level, []))
                    aliases[a.asname or a.name.split(".")[0]] = t if a.asname else a.name.split(".")[0]
        elif isinstance(node, ast.ImportFrom):
            base = _resolve(mod, node)
            for a in node.names:
                full = f"{base}.{a.name}"
                t = _target(full) if full in MODULES else _target(base)
                if not t:
                    continue
                private = [a.name] if (full not in MODULES and a.name.startswith("_")
                                       and not a.name.startswith("__")) else []
                out.append((t, node.lineno, id(node) not in top_level, private))
                if full in MODULES:
                    aliases[a.asname or a.name] = full
    for node in ast.walk(tree):  # module._private attribute use
        if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id in aliases
                and node.attr.startswith("_") and not node.attr.startswith("__")):
            t = aliases[node.value.id]
            if t in MODULES and t != mod:
                out.append((t, node.lineno, False, [node.attr]))
    return [o for o in out if o[0] != mod]


# the one allowed exception: the package's PEP 562 ``__getattr__`` re-exports the public API on first
# use (``valvelut.open_lut``), so ``import valvelut`` stays light and the API stays on top
LAZY_REEXPORTS = {("valvelut", "valvelut.api")}
GRAPH = {m: [i for i in _imports(m) if (m, i[0]) not in LAZY_REEXPORTS] for m in MODULES}


def _where(mod, line):
    return f"{MODULES[mod].relative_to(ROOT)}:{line}"


def test_no_upward_import_and_pipeline_and_lumped_are_independent():
    bad = [f"{_where(m, line)}: {layer(m)} module {m} imports {t} ({layer(t)})"
           for m, imps in GRAPH.items() for t, line, _, _ in imps if layer(t) not in ALLOWED[layer(m)]]
    assert not bad, "\n".join(bad)


def test_no_private_name_is_imported_across_modules():
    bad = [f"{_where(m, line)}: {m} uses {t}.{', '.join(p)}"
           for m, imps in GRAPH.items() for t, line, _, p in imps if p]
    assert not bad, "\n".join(bad)


def test_no_function_local_import_of_a_project_module_below_the_top():
    bad = [f"{_where(m, line)}: {m} imports {t} inside a function"
           for m, imps in GRAPH.items() if layer(m) != "top" for t, line, local, _ in imps if local
           and not _is_parent_package(t, m)]
    assert not bad, "\n".join(bad)


def _is_parent_package(t: str, m: str) -> bool:
    return m.startswith(t + ".") and MODULES[t].name == "__init__.py"


def _cycles() -> list[list[str]]:
    """Import cycles (strongly connected components of more than one module), over all imports; an
    import of a package's own ``__init__`` by its submodules is not an edge (Python runs it first)."""
    edges = defaultdict(set)
    for m, imps in GRAPH.items():
        for t, *_ in imps:
            if not _is_parent_package(t, m):
                edges[m].add(t)
    return cycles(MODULES, edges)


def test_the_import_graph_has_no_cycle():
    assert not _cycles(), "import cycles: " + "; ".join(" <-> ".join(c) for c in _cycles())


def test_the_checker_sees_a_cycle_an_upward_import_and_a_private_name(tmp_path, monkeypatch):
    """The rules above can fail: on a made-up graph they find each kind of violation."""
    fake = {"valvelut.config": [("valvelut.lumped.steady", 3, False, [])],
            "valvelut.lumped.steady": [("valvelut.config", 1, False, ["_x"])]}
    monkeypatch.setattr(__import__(__name__), "GRAPH", fake, raising=False)
    globals_ = globals()
    saved = globals_["GRAPH"]
    globals_["GRAPH"] = fake
    try:
        assert layer("valvelut.lumped.steady") not in ALLOWED[layer("valvelut.config")]
        assert _cycles() == [["valvelut.config", "valvelut.lumped.steady"]]
        with pytest.raises(AssertionError, match="uses valvelut.config._x"):
            test_no_private_name_is_imported_across_modules()
        with pytest.raises(AssertionError, match="core module valvelut.config imports valvelut.lumped.steady"):
            test_no_upward_import_and_pipeline_and_lumped_are_independent()
    finally:
        globals_["GRAPH"] = saved
