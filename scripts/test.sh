#!/usr/bin/env bash
# Test command: install what is missing, then run the test suite (real OpenFOAM on
# small meshes included; the long CFD tests are marked slow: scripts/test.sh -m slow).
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
source "$ROOT/scripts/setup.sh"
cd "$ROOT"
# Two workers by default (this machine's 2 cores; VALVELUT_TEST_WORKERS=N or 0 to change it), each
# taking whole files (--dist loadfile: a module's fixtures are built once).
exec python -m pytest -q -n "${VALVELUT_TEST_WORKERS:-2}" --dist loadfile "$@"
