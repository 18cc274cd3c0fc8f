#!/usr/bin/env bash
# Install what is missing on a fresh Debian machine: OpenFOAM (Debian's openfoam
# package, v1912) through apt-get, and the Python environment (.venv) with
# valvelut installed in editable mode. Safe to run again: it skips what is there.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"

SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi

if ! command -v simpleFoam >/dev/null 2>&1 || [ ! -f /usr/share/openfoam/etc/controlDict ]; then
  echo "[setup] installing OpenFOAM (Debian package openfoam)"
  export DEBIAN_FRONTEND=noninteractive
  $SUDO apt-get update -qq || true
  $SUDO apt-get install -y -qq openfoam >/dev/null
fi

PY="${PYTHON:-python3}"
if [ ! -x .venv/bin/python ]; then
  echo "[setup] creating .venv"
  "$PY" -m venv .venv
fi
STAMP=.venv/.valvelut-installed
if [ ! -f "$STAMP" ] || [ pyproject.toml -nt "$STAMP" ]; then
  echo "[setup] installing the Python environment"
  .venv/bin/python -m pip install -q --upgrade pip >/dev/null 2>&1 || true
  .venv/bin/python -m pip install -q -e ".[test]" 2>&1 | grep -v -E "^WARNING: Location|^$" || true
  .venv/bin/python -c "import valvelut, numpy, scipy, h5py, trimesh, pyvista, PyFoam, snakemake, matplotlib, gmsh, shapely, ezdxf, pint" 
  touch "$STAMP"
fi
export PATH="$ROOT/.venv/bin:$PATH"
export WM_PROJECT_DIR=/usr/share/openfoam
