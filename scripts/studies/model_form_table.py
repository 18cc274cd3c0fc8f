"""A copy of luts/reference_prv.h5 moved along the model-form direction: Cd and flow divided by
(1 + lam * d_cd(Re)), the axial and pressure force by (1 + lam * d_force(Re)), with the signed
differences of the steady table from the transient laminar time means (the reference valve's
`uncertainty.model_study`, cases/reference_prv/studies/model_form_gap14.json) interpolated in log gap
Re.  lam = 1: the table on the laminar time means.

    .venv/bin/python scripts/studies/model_form_table.py 1 lam1.h5
    valvelut loop --measured data/prv_static_dalla_vedova.csv --lut lam1.h5 --model-uncertainty off
"""
from __future__ import annotations

import argparse
import json
import shutil

import h5py
import numpy as np

from valvelut import config
from valvelut import lutfile


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("lam", type=float, nargs="?", default=1.0, help="how far along the model-form direction (1: laminar)")
    ap.add_argument("out", nargs="?", help="the LUT written (default lam<LAM>.h5 in the working directory)")
    ap.add_argument("--valve", help="the valve whose model study is used (default: the reference valve)")
    ap.add_argument("--lut", default=str(config.REFERENCE_LUT), help="the table moved (default: the committed LUT)")
    a = ap.parse_args(argv)
    out = a.out or f"lam{a.lam:g}.h5"
    terms = sorted((r["steady"]["re_gap"], r["d_cd_steady"], r["d_force_steady"])
                   for r in json.load(open(config.load(a.valve)["uncertainty"]["model_study"]))["points"])
    lre = np.log([t[0] for t in terms])
    table = lutfile.read(a.lut)
    lre_table = np.log(table.tables["re_gap"])
    d_cd = np.interp(lre_table, lre, [t[1] for t in terms])
    d_force = np.interp(lre_table, lre, [t[2] for t in terms])
    shutil.copy(a.lut, out)
    with h5py.File(out, "r+") as f:
        for name in ("cd", "flow_rate"):
            f[name][...] = table.tables[name] / (1 + a.lam * d_cd)
        for name in ("force_axial", "force_pressure"):
            f[name][...] = table.tables[name] / (1 + a.lam * d_force)
    print(out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
