"""Look at a CFD look-up table: axes, units, uncertainty, and Cd between the table points.

    python examples/inspect_lut.py [LUT.h5]
"""
import sys

import numpy as np

import valvelut as vl

lut = vl.open_lut(sys.argv[1] if len(sys.argv) > 1 else None)
print(lut)
xs, ps = lut.axes["stroke"], lut.axes["pressure_drop"]
print(f"stroke {xs[0] * 1e3:.3g}-{xs[-1] * 1e3:.3g} mm, pressure drop {ps[0] / 1e5:.3g}-{ps[-1] / 1e5:.3g} bar")
print(f"cd [{lut.units['cd']}]: {np.nanmin(lut['cd']):.4f}-{np.nanmax(lut['cd']):.4f}, "
      f"relative uncertainty up to {np.nanmax(lut.uncertainty('cd')) * 100:.2f} %")
x_mid, p_mid = 0.5 * (xs[0] + xs[1]), 0.5 * (ps[0] + ps[1])
cd_mid = lut.interpolate("cd", stroke=x_mid, pressure_drop=p_mid)
print(f"cd at {x_mid * 1e3:.4g} mm, {p_mid / 1e5:.4g} bar (between table points): {cd_mid:.4f}")
for term, u in lut.budget("cd").items():
    print(f"  {term:12s} median {np.nanmedian(u) * 100:.3f} %")
