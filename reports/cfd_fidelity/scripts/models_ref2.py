import sys; sys.path.insert(0, '/work/main')
import valvelut.config as vc
from valvelut.pipeline import study
G19 = {"geometry.seat_diameter": 0.019, "geometry.poppet_diameter": 0.026, "geometry.chamber_diameter": 0.038, "spring.preload": 227.0}
m = sys.argv[1]
cfg = vc.load(overrides={**G19, "mesh.refinement": 2.0, "solver.max_iterations": 1500})
study.model_study(cfg, [(0.25e-3, 9e5)], out=f'/work/main/reports/cfd_fidelity/models_ref2_{m}.json', models=(m,),
                  root=study.RESULTS / "models_ref2")
