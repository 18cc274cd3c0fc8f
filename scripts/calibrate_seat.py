"""How the reference valve's seat diameter was chosen (docs/reference_valve.md).

Held-stroke orifice data (Q, p, x) fix the product Cd(x, dp) * d * (x - x0) = Q / (pi sqrt(2 p / rho)).
With Cd taken from a CFD table (its dependence on stroke and pressure drop), a least-squares fit gives
the seat diameter d that matches the data's flow area and the stroke x0 at which flow starts.
Cd is assumed to depend on d only weakly (through the Reynolds number), so one iteration
(CFD at a guessed d -> fit -> CFD at the fitted d) suffices.

    python scripts/calibrate_seat.py [--lut luts/reference_prv.h5] [--measured data/...csv]
"""
import argparse
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares

from valvelut.lumped.forces import LutForceModel
from valvelut.lumped.measured import read_csv
from valvelut import config, lutfile, paths

ROOT = paths.checkout_root() or Path.cwd()


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--lut", default=str(config.REFERENCE_LUT))
    ap.add_argument("--measured", default=str(ROOT / "data" / "prv_static_dalla_vedova.csv"))
    args = ap.parse_args()
    table = lutfile.read(args.lut)
    model = LutForceModel(table, clamp=True)
    rho = table.valve["fluid"]["density"]
    d_lut = table.valve["geometry"]["seat_diameter"]
    data = read_csv(args.measured)
    q, p, x = data.q, data.p, data.x
    g = q / (np.pi * np.sqrt(2 * p / rho))  # = Cd d (x - x0)

    def resid(th):
        d, x0 = th
        cd = np.array([model.coefficients(xi - x0, pi)[0] for xi, pi in zip(x, p)]).ravel()
        return (cd * d * (x - x0) - g) / g

    fit = least_squares(resid, [d_lut, 0.1e-3])
    d, x0 = fit.x
    print(f"LUT seat diameter {d_lut * 1e3:.2f} mm; fitted d = {d * 1e3:.2f} mm, flow starts at x0 = {x0 * 1e3:.3f} mm")
    print("relative flow residuals [%]:", np.round(100 * resid(fit.x), 2))
    print("as the data report it (x0 = 0): Cd*d [mm] =", np.round(g / x * 1e3, 2))


if __name__ == "__main__":
    main()
