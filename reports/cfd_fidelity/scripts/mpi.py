import sys, time, json; sys.path.insert(0, '/work/main')
import valvelut.config as vc
from valvelut.pipeline import study
G19 = {"geometry.seat_diameter": 0.019, "geometry.poppet_diameter": 0.026, "geometry.chamber_diameter": 0.038, "spring.preload": 227.0}
out = {}
for n in (1, 2):
    cfg = vc.load(overrides={**G19, "solver.turbulence": "kOmegaSST", "mesh.refinement": 2.0, "solver.processes": n, "solver.max_iterations": 300, "solver.min_iterations": 300})
    t0 = time.time()
    pt = study.run_point(cfg, 0.85e-3, 15e5, study.RESULTS / "mpi" / f"np{n}", reuse=False)
    out[n] = {"wall": pt["wall_time"], "cpu_per_rank": pt["cpu_time"] / n, "iterations": pt["iterations"], "cd": pt["cd"], "force": pt["force_axial"]}
    print(n, out[n], flush=True)
study._write_json('/work/main/reports/cfd_fidelity/mpi.json', out)
