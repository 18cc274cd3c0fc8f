#!/usr/bin/env bash
# Main job: install what is missing, run the Snakemake workflow for the committed
# reference valve (geometry -> mesh -> OpenFOAM sweep -> LUT -> lumped model), and
# print the steady characteristic (inlet pressure and stroke against flow).
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
source "$ROOT/scripts/setup.sh"
cd "$ROOT"
start=$(date +%s)
valvelut run --cores "${CORES:-2}" -- "$@"
echo "[reference] workflow wall time: $(( $(date +%s) - start )) s"
echo "[reference] steady characteristic of the reference valve (results/reference_prv/characteristic.csv):"
python - <<'PY'
import csv
rows = list(csv.reader(open("results/reference_prv/characteristic.csv")))
w = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
for r in rows:
    print("  ".join(c.rjust(n) for c, n in zip(r, w)))
PY
