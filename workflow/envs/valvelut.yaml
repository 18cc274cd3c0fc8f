# Software of every rule of the valvelut workflow, for Snakemake's conda deployment:
#
#   snakemake --cores 2 --software-deployment-method conda
#
# The Python side only. OpenFOAM (v1912 is what valvelut's case templates are written and tested
# for) is not a conda-forge package of that version: it comes from the machine (Debian's
# `openfoam` package, installed by scripts/setup.sh, or a cluster's module) and
# pipeline/foam.py refuses to start with one line if it is missing. valvelut itself is installed
# into the environment from the workflow's own source tree by valvelut.post-deploy.sh.
#
# Keep in step with pyproject.toml's [project] dependencies (tests/pipeline/test_workflow.py checks it).
channels:
  - conda-forge
  - nodefaults
dependencies:
  - python=3.11
  - pip
  - setuptools>=77
  - numpy>=1.26
  - scipy>=1.11
  - h5py>=3.9
  - matplotlib>=3.7
  - trimesh>=4.0
  - shapely>=2.0
  - ezdxf>=1.1
  - pint>=0.23
  - pyvista>=0.43
  - snakemake-minimal>=8.0
  - pygments
  - pip:
      - PyFoam>=2023.7
      - gmsh>=4.11  # the PyPI wheel bundles the library and the Python API (conda-forge splits them: gmsh, python-gmsh)
