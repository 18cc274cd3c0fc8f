import sys
sys.path.insert(0, '/work/main')
from valvelut import config
from valvelut.pipeline import study
cfg = config.load()
rec = study.compare_3d(cfg, 0.85e-3, 15e5, gap_level=5, ring_margin=0.4e-3, feature_level=3, layers=0, processes=2,
                       root=study.RESULTS / "snappy_ref", out="/work/main/reports/cfd_fidelity/snappy_3d_ref_gap5.json")
print({k: rec[k] for k in ("d_cd", "d_force", "cpu_ratio")})
