import sys; sys.path.insert(0, '/work/main')
import valvelut.config as vc
from valvelut.pipeline import study
cfg = vc.load(overrides={"solver.turbulence": "auto", "solver.re_turbulent": 1000.0, "solver.max_iterations": 3000, "geometry.seat_diameter": 0.019, "geometry.poppet_diameter": 0.026, "geometry.chamber_diameter": 0.038, "spring.preload": 227.0})
pts = [(0.1e-3, 6e5), (0.1e-3, 15e5), (0.85e-3, 15e5), (0.85e-3, 6e5), (0.4e-3, 15e5)]
study.mesh_study(cfg, pts, out='/work/main/reports/cfd_fidelity/mesh_study.json')
