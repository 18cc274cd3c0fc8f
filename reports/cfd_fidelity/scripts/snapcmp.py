import sys; sys.path.insert(0, '/work/main')
import valvelut.config as vc
from valvelut.pipeline import study
cfg = vc.load(overrides={"solver.turbulence": "kOmegaSST", "solver.max_iterations": 2000})
import shutil, pathlib
# reuse the mesh built by snap1.py
src = pathlib.Path('snap_bg1.0_l3'); dst = study.RESULTS / 'snappy' / 'mesh_bg1.00mm_l3' / study._tag(0.85e-3, 15e5)
if not (dst / 'mesh.json').is_file():
    dst.parent.mkdir(parents=True, exist_ok=True); shutil.copytree(src, dst, dirs_exist_ok=True)
study.compare_3d(cfg, 0.85e-3, 15e5, background=1e-3, gap_level=3, out='/work/main/reports/cfd_fidelity/snappy_3d.json')
