#!/usr/bin/env bash
# Runs once inside the freshly created conda environment (Snakemake's post-deploy hook):
# installs valvelut itself, without dependencies (the environment file has them), from the
# source tree of the workflow being run. The Snakefile exports VALVELUT_SOURCE.
set -euo pipefail
: "${VALVELUT_SOURCE:?the Snakefile exports VALVELUT_SOURCE (the source tree of the workflow)}"
python -m pip install --no-deps --no-build-isolation -e "$VALVELUT_SOURCE"
