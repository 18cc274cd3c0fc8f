"""Where valvelut finds its own files: the one place (no ``__file__`` arithmetic elsewhere).

The reference valve, its data of record (the study files it names), the case template, the
committed LUT and the Snakemake workflow ship as package data (``valvelut.cases``,
``valvelut.luts``, ``valvelut.workflow``, mapped from the top-level folders ``cases/``, ``luts/``
and ``workflow/`` of a checkout), so they are found the same way from an editable checkout and
from a wheel installed with ``pip install .``.

Generated output (results, study cases, reports) is never written into the package: it goes
under the working directory unless a command is told otherwise.
"""
from __future__ import annotations

import os
from functools import cache
from importlib import resources
from pathlib import Path


@cache
def _package_dir(name: str) -> Path:
    return Path(str(resources.files(f"valvelut.{name}")))


def cases_dir() -> Path:
    """Folder of the shipped valve definitions (``cases/`` in a checkout)."""
    return _package_dir("cases")


def reference_valve() -> Path:
    """The committed reference valve, ``cases/reference_prv.toml``."""
    return cases_dir() / "reference_prv.toml"


def reference_lut() -> Path:
    """The committed LUT of the reference valve, ``luts/reference_prv.h5``."""
    return _package_dir("luts") / "reference_prv.h5"


def committed_lut(name: str) -> Path:
    """The committed LUT of the valve named ``name`` (``luts/<name>.h5``: the reference valve and the
    examples); the reference LUT when there is none (a command then refuses it for another geometry,
    saying how to get the valve's own table)."""
    path = _package_dir("luts") / f"{name}.h5"
    return path if name and path.is_file() else reference_lut()


def case_template() -> Path:
    """The OpenFOAM case template (``cases/template``: fvSchemes, fvSolution)."""
    return cases_dir() / "template"


def workflow_dir() -> Path:
    """The Snakemake workflow folder (``workflow/``: rules, config, schema, report)."""
    return _package_dir("workflow")


def snakefile() -> Path:
    """The Snakefile that ``valvelut run`` hands to Snakemake: the checkout's top-level one when
    there is a checkout, else the packaged ``workflow/Snakefile``."""
    root = checkout_root()
    if root is not None:
        return root / "Snakefile"
    return workflow_dir() / "Snakefile"


@cache
def checkout_root() -> Path | None:
    """The source checkout the package runs from (editable install), or None for an installed wheel.

    A checkout is recognised by ``pyproject.toml`` and ``Snakefile`` next to the ``cases`` folder."""
    root = cases_dir().resolve().parent
    if (root / "pyproject.toml").is_file() and (root / "Snakefile").is_file():
        return root
    return None


def study_results_dir() -> Path:
    """Where ``valvelut study`` puts its cases: ``$VALVELUT_STUDY_DIR`` or ``results/study`` under the
    checkout (under the working directory for an installed wheel)."""
    env = os.environ.get("VALVELUT_STUDY_DIR")
    if env:
        return Path(env)
    return (checkout_root() or Path.cwd()) / "results" / "study"


def study_report_dir() -> Path:
    """Where ``valvelut study`` writes its JSON records by default: ``reports/cfd_fidelity`` of the
    checkout (of the working directory for an installed wheel)."""
    return (checkout_root() or Path.cwd()) / "reports" / "cfd_fidelity"


def relative_to_checkout(path: str | os.PathLike) -> str:
    """``path`` relative to the checkout when it lies inside it (reports stay portable), else as given
    but resolved."""
    p = Path(path).resolve()
    root = checkout_root()
    if root is not None:
        try:
            return str(p.relative_to(root))
        except ValueError:
            pass
    return str(p)
