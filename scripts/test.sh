#!/usr/bin/env bash
# Test command: install what is missing, then run the test suite (real OpenFOAM on
# small meshes included; the long CFD tests are marked slow: scripts/test.sh -m slow).
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
source "$ROOT/scripts/setup.sh"
cd "$ROOT"
exec python -m pytest -q "$@"
