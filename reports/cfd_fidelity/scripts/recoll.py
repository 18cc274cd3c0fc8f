import sys; sys.path.insert(0, '/work/main')
import valvelut.config as vc
from valvelut.pipeline import study
G19 = {"geometry.seat_diameter": 0.019, "geometry.poppet_diameter": 0.026, "geometry.chamber_diameter": 0.038, "spring.preload": 227.0}
cfg = vc.load(overrides={**G19, "mesh.refinement": 1.0, "solver.turbulence": "auto", "solver.re_turbulent": 700.0, "solver.max_iterations": 1500})
study.re_collapse(cfg, 0.25e-3, 6e5, factors=(0.5, 1.0, 2.0), out='/work/main/reports/cfd_fidelity/re_collapse.json')
