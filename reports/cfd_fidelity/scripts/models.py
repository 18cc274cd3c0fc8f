import sys; sys.path.insert(0, '/work/main')
import valvelut.config as vc
from valvelut.pipeline import study
cfg = vc.load(overrides={"solver.max_iterations": 3000, "solver.min_iterations": 200})
pts = [(0.55e-3, 9e5), (0.1e-3, 6e5), (0.25e-3, 9e5), (0.85e-3, 15e5), (0.85e-3, 6e5)]
study.model_study(cfg, pts, out='/work/main/reports/cfd_fidelity/models.json')
