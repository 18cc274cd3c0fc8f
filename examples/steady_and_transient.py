"""Steady characteristic of the reference valve and of a stiffer spring, then a flow step.

    python examples/steady_and_transient.py
"""
import numpy as np

import valvelut as vl

LPM = 1 / 6e4  # 1 l/min in m3/s
lut = vl.open_lut()
valve = vl.load_valve()
stiffer = valve.with_values({"spring.stiffness": 1.2 * valve["spring.stiffness"]})
q = np.array([10.0, 20.0, 30.0, 40.0]) * LPM
for name, v in (("reference", valve), ("stiffer spring", stiffer)):
    ch = vl.characteristic(v, lut, q=q)
    print(name)
    for qi, p, x, s in zip(q / LPM, ch.p / 1e5, ch.x * 1e3, ch.status):
        print(f"  {qi:5.1f} l/min  p {p:7.3f} bar  x {x:6.4f} mm  {s}")

tr = vl.transient(valve, lut, q_in=vl.Step(2e-3, 20 * LPM, 30 * LPM), t_end=0.02, dt_out=5e-5)
print(f"step 20 -> 30 l/min: peak {tr.p.max() / 1e5:.3f} bar, end {tr.p[-1] / 1e5:.3f} bar, "
      f"x end {tr.x[-1] * 1e3:.4f} mm, {len(tr.events)} events")
