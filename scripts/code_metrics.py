"""Size and import structure of the code: modules, lines, the longest functions, project imports
(function-local ones counted apart), private names imported across modules, and import cycles.

    python scripts/code_metrics.py [ROOT] [--flat]

ROOT is a checkout (default: the working directory). ``--flat`` reads a checkout from before the
redesign, where ``pipeline`` and ``lumped`` were top-level import packages.
"""
from __future__ import annotations

import argparse
import ast
from collections import defaultdict
from pathlib import Path


def modules(root: Path, flat: bool) -> dict[str, Path]:
    folders = {"valvelut": "valvelut", "pipeline": "pipeline" if flat else "valvelut.pipeline",
               "lumped": "lumped" if flat else "valvelut.lumped"}
    out = {}
    for folder, pkg in folders.items():
        for f in sorted((root / folder).rglob("*.py")):
            rel = f.relative_to(root / folder).with_suffix("").parts
            parts = list(rel[:-1]) if rel[-1] == "__init__" else list(rel)
            out[".".join([pkg, *parts]) if parts else pkg] = f
    return out


def imports(mods: dict[str, Path]):
    def target(name):
        while name:
            if name in mods:
                return name
            name = name.rpartition(".")[0]
        return None

    edges, total, local, private, functions = defaultdict(set), 0, 0, 0, []
    for m, f in mods.items():
        tree = ast.parse(f.read_text())
        top = {id(n) for n in tree.body}
        for n in ast.walk(tree):
            if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef)):
                functions.append((n.end_lineno - n.lineno + 1, f"{f.name}:{n.name}"))
            names = []
            if isinstance(n, ast.ImportFrom):
                if n.level:
                    base = m.split(".") if f.name == "__init__.py" else m.split(".")[:-1]
                    base = base[: len(base) - (n.level - 1)]
                    b = ".".join(base + ([n.module] if n.module else []))
                else:
                    b = n.module or ""
                for a in n.names:
                    full = f"{b}.{a.name}"
                    names.append((target(full) if full in mods else target(b),
                                  a.name.startswith("_") and not a.name.startswith("__") and full not in mods))
            elif isinstance(n, ast.Import):
                names = [(target(a.name), False) for a in n.names]
            for t, priv in names:
                if t and t != m:
                    total += 1
                    local += id(n) not in top
                    private += priv
                    if not (m.startswith(t + ".") and mods[t].name == "__init__.py"):
                        edges[m].add(t)
    return edges, total, local, private, sorted(functions, reverse=True)


def cycles(mods, edges) -> list[list[str]]:
    index, low, stack, on, out, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in edges[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in mods:
        if v not in index:
            visit(v)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("root", nargs="?", default=".")
    ap.add_argument("--flat", action="store_true", help="a checkout from before the redesign")
    a = ap.parse_args(argv)
    root = Path(a.root)
    mods = modules(root, a.flat)
    edges, total, local, private, functions = imports(mods)
    sizes = sorted(((len(f.read_text().splitlines()), str(f.relative_to(root))) for f in mods.values()), reverse=True)
    print(f"modules {len(mods)}, lines {sum(s for s, _ in sizes)}")
    print(f"modules over 600 lines: {[s for s in sizes if s[0] > 600]}")
    print(f"functions over 80 lines: {[fn for fn in functions if fn[0] > 80]}")
    print(f"project imports {total}, function-local {local}, private names from another module {private}")
    print(f"cycles: {cycles(mods, edges) or 'none'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
