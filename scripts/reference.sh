#!/usr/bin/env bash
# Main job: install what is missing, run the Snakemake workflow for the committed
# reference valve (geometry -> mesh -> OpenFOAM sweep -> LUT -> lumped model), and
# print the steady characteristic (inlet pressure and stroke against flow).  The new LUT goes to
# results/reference_prv/reference_prv.h5 (untracked); the committed luts/reference_prv.h5 is left as it
# is, and the end of the job says how the new table differs from it (valvelut inspect NEW --compare OLD).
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
NEW=results/reference_prv/reference_prv.h5
if [ -f "$NEW" ]; then
  echo "[reference] the new LUT is $NEW; the committed luts/reference_prv.h5 is unmodified. How they differ:"
  valvelut inspect "$NEW" --compare luts/reference_prv.h5 | sed 's/^/  /'
fi
