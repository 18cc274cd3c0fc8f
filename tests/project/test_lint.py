"""ruff and mypy pass on the core package (configuration in pyproject.toml)."""
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from valvelut import paths

ROOT = paths.checkout_root()
pytestmark = pytest.mark.skipif(ROOT is None, reason="needs the source checkout")
BIN = Path(sys.executable).parent


def _tool(name: str) -> str:
    exe = BIN / name
    if exe.exists():
        return str(exe)
    found = shutil.which(name)
    assert found, f"{name} is not installed (pip install -e '.[test]')"
    return found


def test_ruff_passes_on_the_core():
    r = subprocess.run([_tool("ruff"), "check", "valvelut"], cwd=ROOT, capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr


def test_mypy_passes_on_the_core():
    r = subprocess.run([_tool("mypy"), "valvelut"], cwd=ROOT, capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr


def test_the_package_ships_its_type_marker():
    assert (ROOT / "valvelut" / "py.typed").is_file()
