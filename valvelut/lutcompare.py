"""How one LUT differs from another (``valvelut inspect NEW --compare OLD``; the end of the main job,
``scripts/reference.sh``, compares the table it computed with the committed one).

:func:`compare` returns a dict: both paths, whether the axes are equal, the common grid (the nodes of
both axes that coincide to 1e-9 relative), per table (``cd``, ``force_axial``) the largest relative
difference |new - old| / |old| over the common points both converged at and where it is, the cfd hashes
(equal or not: the same CFD set-up) and each file's git commit and dirty flag.  :func:`text` prints it.
"""
from __future__ import annotations

from typing import Any

import numpy as np

from valvelut.lutfile import Lut

TABLES = ("cd", "force_axial")
PROVENANCE = ("cfd_hash", "git_commit", "git_dirty", "date_created")


def common_nodes(a: np.ndarray, b: np.ndarray, rtol: float = 1e-9) -> tuple[np.ndarray, np.ndarray]:
    """Indices (ia, ib) of the values of axis ``a`` that are in axis ``b`` (to ``rtol``), in order."""
    ia, ib = [], []
    for i, v in enumerate(a):
        j = np.flatnonzero(np.isclose(b, v, rtol=rtol, atol=0.0))
        if j.size:
            ia.append(i)
            ib.append(int(j[0]))
    return np.array(ia, dtype=int), np.array(ib, dtype=int)


def compare(new: Lut, old: Lut) -> dict[str, Any]:
    """``new`` against ``old`` (see the module doc); relative differences are referred to ``old``."""
    out: dict[str, Any] = {"new": str(new.path), "old": str(old.path), "axes_equal": True, "tables": {}}
    idx = {}
    for ax in ("stroke", "pressure_drop"):
        a, b = np.asarray(new.axes[ax]), np.asarray(old.axes[ax])
        if a.shape != b.shape or not np.allclose(a, b, rtol=1e-9, atol=0.0):
            out["axes_equal"] = False
        idx[ax] = common_nodes(a, b)
    (ia, ib), (ja, jb) = idx["stroke"], idx["pressure_drop"]
    out["common_grid"] = [int(ia.size), int(ja.size)]
    for name in TABLES:
        res: dict[str, Any] = {"max_rel_diff": None, "at_stroke_m": None, "at_pressure_drop_pa": None, "points": 0}
        if ia.size and ja.size and name in new.tables and name in old.tables:
            a = np.asarray(new.tables[name], dtype=float)[np.ix_(ia, ja)]
            b = np.asarray(old.tables[name], dtype=float)[np.ix_(ib, jb)]
            ok = (np.asarray(new.converged, dtype=bool)[np.ix_(ia, ja)] & np.asarray(old.converged, dtype=bool)[np.ix_(ib, jb)]
                  & np.isfinite(a) & np.isfinite(b) & (b != 0))
            if ok.any():
                rel = np.where(ok, np.abs(a - b) / np.where(ok, np.abs(b), 1.0), -1.0)
                i, j = np.unravel_index(int(np.argmax(rel)), rel.shape)
                res = {"max_rel_diff": float(rel[i, j]), "at_stroke_m": float(new.axes["stroke"][ia[i]]),
                       "at_pressure_drop_pa": float(new.axes["pressure_drop"][ja[j]]), "points": int(ok.sum())}
        out["tables"][name] = res
    for key in PROVENANCE:
        out[key] = [_attr(new, key), _attr(old, key)]
    out["cfd_hash_equal"] = out["cfd_hash"][0] == out["cfd_hash"][1]
    return out


def _attr(lut: Lut, key: str) -> str | None:
    v = lut.attrs.get(key)
    return None if v is None else str(v)


def text(d: dict[str, Any]) -> str:
    """The comparison as lines for a terminal."""
    n_x, n_p = d["common_grid"]
    lines = [f"new LUT: {d['new']}", f"old LUT: {d['old']}",
             f"axes: {'equal' if d['axes_equal'] else 'differ'} (common grid {n_x} strokes x {n_p} pressure drops)",
             f"cfd hash: {'equal' if d['cfd_hash_equal'] else 'differ'} ({d['cfd_hash'][0]} / {d['cfd_hash'][1]})"]
    for name, r in d["tables"].items():
        if r["max_rel_diff"] is None:
            lines.append(f"{name}: no common converged point")
        else:
            lines.append(f"{name}: max relative difference {100 * r['max_rel_diff']:.3g} % over {r['points']} points "
                         f"(at stroke {r['at_stroke_m'] * 1e3:.4g} mm, dp {r['at_pressure_drop_pa'] / 1e5:.4g} bar)")
    for key, label in (("git_commit", "git commit"), ("git_dirty", "git dirty"), ("date_created", "created")):
        lines.append(f"{label}: {d[key][0]} / {d[key][1]}")
    return "\n".join(lines)
