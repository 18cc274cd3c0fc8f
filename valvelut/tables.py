"""Where the lumped side gets its CFD tables: the table-provider interface (core).

The lumped model and the closed loop ask a :class:`TableProvider` for the table of a valve
(``table_for(cfg)``), never a CFD module: the core defines the interface, the pipeline implements
the provider that computes tables on demand (:class:`valvelut.pipeline.tables.WorkflowTables`,
which runs the Snakemake sweep for a valve whose table does not exist yet), and the command line
injects the one the user chose (``--lut FILE`` -> :class:`FileTables`, ``--lut auto`` -> the
workflow).  So ``valvelut.lumped`` never imports ``valvelut.pipeline``.
"""
from __future__ import annotations

from pathlib import Path
from typing import Protocol, runtime_checkable

from . import lutfile
from .valve import check_same_geometry


@runtime_checkable
class TableProvider(Protocol):
    """Gives the CFD table (a :class:`valvelut.lutfile.Lut`) computed for the flow path of ``cfg``."""

    def table_for(self, cfg: dict, fill: str | None = None) -> lutfile.Lut: ...


class FileTables:
    """A table that exists as a file: read, and refused when it was computed for another geometry.

    ``fill`` ("nearest" / "linear") fills failed CFD points along the stroke (see
    :func:`valvelut.lutfile.read`)."""

    def __init__(self, path: str | Path):
        self.path = Path(path)

    def table_for(self, cfg: dict, fill: str | None = None) -> lutfile.Lut:
        lut = lutfile.read(self.path, fill=fill)
        check_same_geometry(cfg, lut.valve, self.path)
        return lut

    def __repr__(self) -> str:
        return f"FileTables({str(self.path)!r})"
