"""The LUT flags (``valvelut.flags``: cavitation, averaged, not converged) at the points a lumped result used.

Public API (stable)::

    model_flags(model, cfg, x, dp) -> {name: valvelut.flags.FlagHits}
        flags set at the table points that the queries (true stroke x [m], drop dp [Pa] at the valve's
        oil) interpolate from; {} for a model without a table (analytic, or built from arrays)
    with_flag_column(rows, hits) -> rows with a last column ``flags`` (``;``-joined names, "" if none)

A model for another oil reads the table at the equivalent drop dp' = dp * model.dp_scale()
(``valvelut.lumped.forces``), so the cells are looked up there.
"""
from __future__ import annotations

import numpy as np

from valvelut import flags

from .forces import adapt


def model_flags(model, cfg: dict, x, dp) -> dict:
    lut = getattr(model, "lut", None)
    if lut is None or not hasattr(lut, "tables"):
        return {}
    m = adapt(model, cfg)
    x = np.atleast_1d(np.asarray(x, dtype=float))
    dpl = np.abs(np.atleast_1d(np.asarray(dp, dtype=float))) * m.dp_scale()
    return flags.flags_at(lut, x, dpl)


def with_flag_column(rows: list[dict], hits: dict) -> list[dict]:
    return [dict(r, flags=f) for r, f in zip(rows, flags.row_flags(hits, len(rows)))]
