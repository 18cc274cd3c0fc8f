"""The CFD study files a valve file names (``uncertainty.mesh_study``, ``path_study``,
``fine_mesh_study``, ``model_study``): relative to the valve file, resolved when it loads, checked
only where a LUT is built.

Only building a LUT reads them (``valvelut cfd lut``, ``valvelut run`` and the workflow's lut rule,
``--lut auto``): their uncertainty terms go into the table, and a table carries them from then on.
The lumped side (simulate, transient, stability, loop, synth, config, geometry, inspect, export)
never needs them, so a valve file copied elsewhere without its studies still loads and computes; a
command that builds a LUT says which file is missing and what to do (:func:`check`).
"""
from __future__ import annotations

import os
from pathlib import Path

from .errors import ConfigError, DataFileError

UNCERTAINTY_FILES = ("mesh_study", "path_study", "fine_mesh_study", "model_study")  # keys of [uncertainty]


def resolve(cfg: dict, valve: Path) -> None:
    """Study files named relative to the valve file ``valve`` made absolute (in place; not checked)."""
    for key in UNCERTAINTY_FILES:
        study = cfg["uncertainty"][key]
        if "\x00" in study:
            raise ConfigError(f"uncertainty.{key}: a file name cannot hold a NUL character, got {study!r}")
        if study and not Path(study).is_absolute():
            cfg["uncertainty"][key] = str((Path(valve).parent / study).resolve())


def relative(cfg: dict, valve: str | Path) -> dict:
    """A copy of ``cfg`` whose absolute study paths are relative to the valve file ``valve`` (to write it)."""
    out = {**cfg, "uncertainty": dict(cfg.get("uncertainty", {}))}
    for key in UNCERTAINTY_FILES:
        study = out["uncertainty"].get(key)
        if study and Path(study).is_absolute():
            out["uncertainty"][key] = os.path.relpath(study, Path(valve).resolve().parent)
    return out


def check(cfg: dict, valve: str | Path | None = None) -> None:
    """Every study file the valve names exists; a missing one is a one-line DataFileError naming the
    key, the file (relative to the valve file ``valve`` when it lies beside it) and what to do."""
    for key in UNCERTAINTY_FILES:
        study = cfg["uncertainty"][key]
        if not study or Path(study).is_file():
            continue
        shown, where = study, ""
        if valve is not None:
            rel = os.path.relpath(study, Path(valve).resolve().parent)
            if not rel.startswith(".."):
                shown, where = rel, f" (relative to {valve})"
        raise DataFileError(f"uncertainty.{key}: {shown} not found{where}; copy the study files with the valve "
                            f"file or set uncertainty.{key} = \"\" (--set uncertainty.{key}=) to build the LUT "
                            f"without that term")
