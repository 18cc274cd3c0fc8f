"""Two-parameter alternatives to the stroke offset on the seed Table 3 (held stroke, the reference CFD
table): the offset with an outlet line resistance R held at a series of values, and the offset with
a stroke gain (screw pitch error: reported x = g * true x + s), both fitted on the pressure error,
in-sample and leaving one point out.  What they show: neither brings the point at 0.464 mm (+9 to
+10 % in p) in line, so no smooth two-parameter stroke or outlet law on this table reaches the 1 %
leave-one-out goal.

    .venv/bin/python scripts/studies/two_parameter_stroke.py [MEASURED.csv]
"""
import copy
import sys
from pathlib import Path

import numpy as np
from scipy.optimize import minimize

from valvelut.lumped import measured, steady
from valvelut.lumped.loop.problem import Problem
from valvelut.lumped.forces import LutForceModel
from valvelut import config, lutfile, paths

cfg = config.load()
model = LutForceModel(lutfile.read(config.REFERENCE_LUT))
model.clamp = True
# the measured data: the first argument, default the project's copy of the seed table (data/)
data = measured.read_csv(sys.argv[1] if len(sys.argv) > 1 else
                         (paths.checkout_root() or Path.cwd()) / "data" / "prv_static_dalla_vedova.csv")
prob = Problem(data=data, model=model, mode="held-stroke", cfg0=cfg)
ALL = np.arange(data.n)


def err_offset_r(s, r, idx=ALL):
    c = copy.deepcopy(cfg)
    c["sensor"]["stroke_offset"], c["outlet"]["line_resistance"] = s, r
    p, _ = prob.predict(c, idx=idx, want_x=False)
    return p / data.p[idx] - 1


def err_offset_gain(s, g, idx=ALL):
    xt = (data.x[idx] - s) / g
    p = np.atleast_1d(steady.orifice_pressure(cfg, model, data.q[idx], xt))
    return p / data.p[idx] - 1


def pct(e):
    return 100 * np.sqrt(np.mean(np.square(e)))


print("offset + outlet line resistance R (fitted offset, in-sample):")
for r in (0.0, 1e10, 5e10, 1e11, 2e11):
    b = minimize(lambda v: np.sum(err_offset_r(v[0] * 1e-3, r) ** 2), [0.17], method="Nelder-Mead")
    e = err_offset_r(b.x[0] * 1e-3, r)
    print(f"  R {r:8.1e} Pa s2/m6 ({r * 1e-6 / 1e5:4.2f} bar at 60 l/min): s {b.x[0]:.4f} mm, p rms {pct(e):5.2f} %, "
          f"per point {np.round(100 * e, 2)}")

print("offset + stroke gain (reported x = g * true x + s):")
fit = lambda idx: minimize(lambda v: np.sum(err_offset_gain(v[0] * 1e-3, v[1], idx) ** 2), [0.17, 1.0],
                           method="Nelder-Mead").x
v = fit(ALL)
e = err_offset_gain(v[0] * 1e-3, v[1])
print(f"  all points: s {v[0]:.4f} mm, g {v[1]:.4f}: p rms {pct(e):.2f} %, per point {np.round(100 * e, 2)}")
loo = []
for i in ALL:
    v = fit(np.delete(ALL, i))
    loo.append(err_offset_gain(v[0] * 1e-3, v[1], np.array([i]))[0])
print(f"  leave-one-out: p rms {pct(loo):.2f} %, per point {np.round(100 * np.array(loo), 2)}")
