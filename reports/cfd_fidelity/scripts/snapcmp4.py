import sys; sys.path.insert(0, '/work/main')
import valvelut.config as vc
from valvelut.pipeline import study
cfg = vc.load(overrides={"solver.turbulence": "kOmegaSST", "solver.max_iterations": 2000})
study.compare_3d(cfg, 0.85e-3, 15e5, background=1e-3, gap_level=4, ring_margin=0.8e-3, feature_level=3,
                 out='/work/main/reports/cfd_fidelity/snappy_3d_level4.json')
