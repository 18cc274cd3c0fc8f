#!/bin/bash
# Make the mesh family with 28 cells across the gap (mesh.cells_across_gap = 14 at refinement 2) the
# reference valve's mesh (docs/cfd_fidelity.md 2a, 6): every study the table's uncertainty is built
# from must be of that family (pipeline.study.check_family refuses any other), so this runs only when
# they exist:
#   cases/reference_prv/studies/mesh_study_gap14.json   valvelut study mesh --set mesh.cells_across_gap=14 ...
#   cases/reference_prv/studies/path_study_gap14.json   valvelut study path results/bench_gap14/reference_prv.h5
#                                                      --valve results/bench_gap14/valve.toml --points all ...
#   reports/cfd_fidelity/gap14/transient*.json          valvelut study transient --valve results/bench_gap14/valve.toml
#                                                      (the seven points of the model-form study, section 3b)
# The 8 x 5 sweep itself is the benchmark's (results/bench_gap14, bench/bench_sweep.py): its cases
# are reused (hard links), so the workflow only rebuilds the LUT, the plots and the characteristic.
# The merged model-form study is written to cases/reference_prv/studies/model_form_gap14.json.
#   usage: bash scripts/studies/adopt_gap14.sh
set -euo pipefail
cd "$(git rev-parse --show-toplevel)"
V=.venv/bin/valvelut
G=reports/cfd_fidelity/gap14
S=cases/reference_prv/studies
for f in $S/mesh_study_gap14.json $S/path_study_gap14.json \
         $G/transient_calibration.json $G/transient.json $G/transient_high.json $G/transient_collapse.json; do
    [ -s "$f" ] || { echo "adopt_gap14: $f missing (run its study first)" >&2; exit 1; }
done
$V study merge $G/transient_calibration.json $G/transient.json $G/transient_high.json $G/transient_collapse.json \
    --out $S/model_form_gap14.json

.venv/bin/python - <<'EOF'
import re
from pathlib import Path
p = Path("cases/reference_prv.toml")
s = p.read_text()
if "cells_across_gap" not in s:
    s = re.sub(r"\n\[mesh\]\n(#[^\n]*\n)*refinement = 2.0\n",
               "\n[mesh]\n# 20,496 cells, 28 across the gap (the family of cells_across_gap = 14 at refinement 2): on one\n"
               "# flow state every GCI of Cd and force is <= 2 % at the six studied points, its Cd at 0.85 mm within\n"
               "# 0.4 % of the 4x finer mesh of the 20-cell family (docs/cfd_fidelity.md 2a)\n"
               "cells_across_gap = 14\nrefinement = 2.0\n", s, count=1)
    assert "cells_across_gap = 14" in s, "the [mesh] section of cases/reference_prv.toml is not as expected"
head, sep, _ = s.partition("\n[uncertainty]\n")
assert sep, "no [uncertainty] section in cases/reference_prv.toml"
s = head + sep + """# every study below is of this mesh family (pipeline.study.check_family refuses any other); they are
# this valve's data of record, next to it in reference_prv/studies/ (paths relative to this file)
# three-mesh study (refinement 2.83 / 2 / 1.41 at 0.1, 0.45, 0.85 mm x 4, 15 bar): the GCI of the
# refinement-2 mesh goes into the LUT's per-point uncertainty (docs/cfd_fidelity.md 2a)
mesh_study = "reference_prv/studies/mesh_study_gap14.json"
# no fourth (4x finer) mesh of this family yet: its refinement-2 Cd at 0.85 mm is within 0.06-0.36 %
# of the 20-cell family's refinement-4 mesh (docs/cfd_fidelity.md 2a, mesh variants)
fine_mesh_study = ""
# every table point solved again from rest (`valvelut study path --points all`): where the table's
# value differs (two steady states) that goes into its uncertainty (docs/cfd_fidelity.md 2b)
path_study = "reference_prv/studies/path_study_gap14.json"
# transient laminar (pimpleFoam) time means against the table's steady kOmegaSST at Re 290-2,100
# (`valvelut study transient` at seven points, merged with `valvelut study merge`): the model-form
# term, in log Re (docs/cfd_fidelity.md 3b)
model_study = "reference_prv/studies/model_form_gap14.json"
"""
p.write_text(s)
EOF

HASH=$(.venv/bin/python -c "from valvelut import config; print(config.cfd_hash(config.load('cases/reference_prv.toml')))")
SRC=results/bench_gap14/results/reference_prv/cfd-$HASH
DST=results/reference_prv/cfd-$HASH
[ -d "$SRC" ] || { echo "adopt_gap14: $SRC missing: the benchmark's sweep is not of this valve (hash $HASH)" >&2; exit 1; }
if [ ! -d "$DST" ]; then mkdir -p results/reference_prv && cp -al "$SRC" "$DST"; fi
$V run --cores 2
$V inspect luts/reference_prv.h5
