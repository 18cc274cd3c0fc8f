"""CFD side of valvelut: geometry, meshing, OpenFOAM cases, running, post-processing, LUT writing.

Heavy imports (pyvista, PyFoam, trimesh) live in the submodules that need them,
so ``valvelut.pipeline.lut`` can be used by the lumped model without VTK.
"""
