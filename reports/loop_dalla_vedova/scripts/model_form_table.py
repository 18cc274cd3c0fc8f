"""A copy of luts/reference_prv.h5 moved along the model-form direction: Cd and flow divided by
(1 + lam * d_cd(Re)), the axial and pressure force by (1 + lam * d_force(Re)), with the signed
differences of the steady table from the transient laminar time means (the reference valve's
`uncertainty.model_study`, reports/cfd_fidelity/gap14/model_form.json) interpolated in log gap Re.  lam = 1: the table on the laminar time means.

    .venv/bin/python reports/loop_dalla_vedova/scripts/model_form_table.py 1 /tmp/lam1.h5
    valvelut loop --measured ../shared/data/prv_static_dalla_vedova.csv --lut /tmp/lam1.h5 --model-uncertainty off
"""
import json
import shutil
import sys

import h5py
import numpy as np

from valvelut import config
from valvelut import lutfile

lam = float(sys.argv[1]) if len(sys.argv) > 1 else 1.0
out = sys.argv[2] if len(sys.argv) > 2 else f"/tmp/lam{lam:g}.h5"
src = "luts/reference_prv.h5"
terms = sorted((r["steady"]["re_gap"], r["d_cd_steady"], r["d_force_steady"])
               for r in json.load(open(config.load()["uncertainty"]["model_study"]))["points"])
lre = np.log([t[0] for t in terms])
table = lutfile.read(src)
lre_table = np.log(table.tables["re_gap"])
d_cd = np.interp(lre_table, lre, [t[1] for t in terms])
d_force = np.interp(lre_table, lre, [t[2] for t in terms])
shutil.copy(src, out)
with h5py.File(out, "r+") as f:
    for name in ("cd", "flow_rate"):
        f[name][...] = table.tables[name] / (1 + lam * d_cd)
    for name in ("force_axial", "force_pressure"):
        f[name][...] = table.tables[name] / (1 + lam * d_force)
print(out)
