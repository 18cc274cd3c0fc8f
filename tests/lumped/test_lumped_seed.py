"""Seed paper (Dalla Vedova et al.) parameters at the flows of Table 3: characteristic with errors.

Table 1 parameters (k = 9150 N/m, c = 50 N s/m, m = 0.01 kg; dt 1e-6 s for 0.1 s in the
pseudo-dynamic scheme) are the reference valve's defaults.  The errors against the measured
points are printed (``pytest -s``) in the papers' form 100 |model - measured| / measured, both
for the spring-loaded characteristic and for the held-stroke orifice points of the bench
(``steady.orifice_pressure`` at the measured stroke).  The reference valve (d = 21.3 mm, preload
285 N: cases/reference_prv.toml) stands in for the paper's unpublished Fig. 4, so the errors are
not small; they are pinned (the analytic model's answers at the four flows, to 1e-4, and the
errors to 0.01 percentage points), so any change of the model, the valve or the data shows.
The seed's data are the project's own copy (data/prv_static_dalla_vedova.csv, data/README.md).
"""
import csv

import pytest

from valvelut.lumped import steady
from valvelut.lumped.forces import AnalyticForceModel
from valvelut import config
from conftest import SEED_DATA

DATA = SEED_DATA / "prv_static_dalla_vedova.csv"
LPM = steady.LPM


def seed_table(cfg, model):
    rows = []
    with DATA.open() as f:
        for r in csv.DictReader(f):
            q, p, x = float(r["q_lpm"]), float(r["p_bar"]), float(r["x_mm"])
            d = steady.solve(cfg, model, q * LPM)
            s = steady.solve(cfg, model, q * LPM, method="pseudo-dynamic", tol=0.0)
            ph = steady.orifice_pressure(cfg, model, q * LPM, x * 1e-3) / 1e5
            rows.append({"q_lpm": q, "p_exp": p, "x_exp": x, "p_sim": d.p / 1e5, "x_sim": d.x_sensor * 1e3,
                         "err_p": 100 * abs(d.p / 1e5 - p) / p, "err_x": 100 * abs(d.x_sensor * 1e3 - x) / x,
                         "p_pseudo": s.p / 1e5, "x_pseudo": s.x * 1e3,
                         "p_held": ph, "err_p_held": 100 * abs(ph - p) / p})
    return rows


# (q_lpm, p_sim bar, x_sim mm, err_p %, err_x %) of the analytic model on the reference valve
PINNED = [(64.97, 8.582269, 0.6074308, 36.71, 18.79), (49.6, 8.442416, 0.4675522, 30.17, 25.67),
          (29.96, 8.265249, 0.2854216, 19.13, 38.49), (9.96, 8.086581, 0.0959191, 3.73, 66.96)]


def test_seed_parameters_characteristic_with_errors():
    assert DATA.is_file(), f"{DATA}: the seed's measured data are part of the project (data/README.md)"
    cfg = config.load()
    assert (cfg["spring"]["stiffness"], cfg["damping"]["viscous"], cfg["poppet"]["mass"]) == (9150.0, 50.0, 0.01)
    rows = seed_table(cfg, AnalyticForceModel(cfg))
    print("\nq_lpm  p_exp  p_sim  err_p%  x_exp   x_sim   err_x%  | held stroke: p_sim err_p%")
    for r in rows:
        print(f"{r['q_lpm']:6.2f} {r['p_exp']:6.2f} {r['p_sim']:6.3f} {r['err_p']:6.1f}  {r['x_exp']:.4f} "
              f"{r['x_sim']:.4f} {r['err_x']:6.1f}  | {r['p_held']:6.3f} {r['err_p_held']:6.1f}")
        # the seed's own scheme gives the same answer as the direct solve
        assert r["p_pseudo"] == pytest.approx(r["p_sim"], rel=1e-3)
        assert r["x_pseudo"] == pytest.approx(r["x_sim"], rel=1e-3)
    assert len(rows) == 4
    for r, (q, p_sim, x_sim, err_p, err_x) in zip(rows, PINNED):
        assert r["q_lpm"] == q
        assert r["p_sim"] == pytest.approx(p_sim, rel=1e-6) and r["x_sim"] == pytest.approx(x_sim, rel=1e-6)
        assert r["err_p"] == pytest.approx(err_p, abs=0.01) and r["err_x"] == pytest.approx(err_x, abs=0.01)
        # above the cracking pressure F0 / A_seat = 7.998 bar, below the measured point
        assert 285.0 / (3.141592653589793 / 4 * 0.0213 ** 2) / 1e5 < r["p_sim"] < r["p_exp"]
