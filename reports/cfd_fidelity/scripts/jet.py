import sys; sys.path.insert(0, '/work/main')
import valvelut.config as vc
from valvelut.pipeline import study
out = []
for x in (2e-3, 4e-3):
    cfg = vc.load(overrides={"geometry.seat_diameter": 0.019, "geometry.poppet_diameter": 0.026, "geometry.chamber_diameter": 0.038, "poppet.stroke_max": 6e-3, "sweep.strokes": [x], "solver.turbulence": "kOmegaSST",
                             "mesh.refinement": 1.0, "solver.max_iterations": 1500})
    pt = study.run_point(cfg, x, 6e5, study.RESULTS / "jet" / study._tag(x, 6e5))
    out.append(study._slim(pt)); print(x, pt['status'], pt['iterations'], pt['cd'], pt['jet_angle'], flush=True)
    study._write_json('/work/main/reports/cfd_fidelity/jet_angle.json', {"points": out})
