"""CFD fidelity studies: mesh convergence (Richardson extrapolation, Roache's GCI), honest averaging of
oscillating steady cases, laminar versus kOmegaSST, the Reynolds-number collapse, the interpolation
error between strokes and the cavitation flag.  See docs/cfd_fidelity.md for the results.

Pure-numpy parts (unit-tested on analytic sequences, no OpenFOAM):

- :func:`gci` -- three-grid study after Roache / Celik et al. (J. Fluids Eng. 130, 078001, 2008):
  observed order p from the fixed-point iteration, extrapolated value, approximate and extrapolated
  relative errors, GCI of each mesh (Fs = 1.25), convergence type (monotone / oscillatory / divergent).
- :func:`integrated_autocorrelation_time`, :func:`mean_sem`, :func:`mser_start` -- the standard error
  of the mean of an autocorrelated iteration history (Sokal's automatic window) and the start of its
  stationary part (MSER-5 truncation).  An oscillating steady case is then reported as the mean of its
  stationary part with the standard error of that mean, and it can be stopped as soon as that error
  is small (:func:`judge_mean`), instead of after a fixed iteration budget.
- :func:`cavitation` -- minimum absolute pressure against the oil's vapour pressure.
- :func:`interpolation_error` -- leave-one-out error of the stroke interpolation of a table.

OpenFOAM parts (:func:`run_point`, :func:`mesh_study`, :func:`model_study`, ...) drive
:mod:`valvelut.pipeline.mesh`, :mod:`valvelut.pipeline.solve` and :mod:`valvelut.pipeline.post` and write small JSON results.

This module is the public face of the studies; the code lives in :mod:`valvelut.pipeline.gci` (GCI,
least squares), :mod:`valvelut.pipeline.stats` (standard errors, MSER, time means),
:mod:`valvelut.pipeline.stoprules` (the running-mean rule), :mod:`valvelut.pipeline.runner` (running a
case), :mod:`valvelut.pipeline.studyrun` (one study point), :mod:`valvelut.pipeline.meshstudy`,
:mod:`valvelut.pipeline.modelstudy`, :mod:`valvelut.pipeline.snappystudy`,
:mod:`valvelut.pipeline.pathstudy`, :mod:`valvelut.pipeline.transient` (the studies),
:mod:`valvelut.pipeline.family` and :mod:`valvelut.pipeline.uncertainty` (checking studies against a
valve and attaching their uncertainty terms to the LUT points).
"""
from __future__ import annotations

from valvelut.pipeline.family import (GCI_FAMILY_IGNORE, MALFORMED, PATH_START_KEYS, check_family, check_same_family,
                                      check_table_mesh, family_diff, gci_family)  # noqa: F401
from valvelut.pipeline.gci import (FS_THREE_GRID, FS_TWO_GRID, cell_size, gci, gci_for_mesh, GciResult,
                                   lsq_uncertainty, observed_order)  # noqa: F401
from valvelut.pipeline.initial import (init_from_solution, map_fields)  # noqa: F401
from valvelut.pipeline.meshstudy import (GCI_QUANTITIES, MESH_STUDY_POINTS, REFINEMENTS, gci_table, lsq_table,
                                         merge_mesh_studies, mesh_study, multi_mesh_uncertainty)  # noqa: F401
from valvelut.pipeline.modelstudy import (MODEL_STUDY_POINTS, RE_TURBULENT_RECOMMENDED, model_rule_check, model_study,
                                          model_table, plot_cd_re, re_collapse)  # noqa: F401
from valvelut.pipeline.monitor import cpu_time  # noqa: F401
from valvelut.pipeline.pathstudy import (path_points, path_study)  # noqa: F401
from valvelut.pipeline.runner import (KEEP_SOLUTIONS, run_case, run_transient, window_record)  # noqa: F401
from valvelut.pipeline.snappystudy import compare_3d  # noqa: F401
from valvelut.pipeline.stats import (drift, integrated_autocorrelation_time, mean_sem, mser_start, series_stats,
                                     stationary_stats, time_mean_stats, uniform_series)  # noqa: F401
from valvelut.pipeline.stoprules import (judge_mean, judge_mean_drift, mean_limits, MeanLimits, replay)  # noqa: F401
from valvelut.pipeline.studyrun import (KEEP, MESH_SPEC, REPORT_DIR, RESULTS, cavitation, map_cases, mesh_is_current,
                                        p_min_absolute, point_extra, point_tag, run_point, slim, state_check,
                                        with_overrides, write_json)  # noqa: F401
from valvelut.pipeline.transient import (TRANSIENT_KEEP, merge_transient_studies, plot_transient, transient_point,
                                         transient_study)  # noqa: F401
from valvelut.pipeline.uncertainty import (MODEL_RE_GROUP, attach_fine_mesh, attach_model, attach_path,
                                           attach_studies, attach_uncertainty, check_model_study, check_path_study,
                                           default_gci, fine_mesh_deviation, interpolation_error,
                                           mesh_uncertainty_grid, model_form_terms, suggest_strokes,
                                           uncertainty_studies)  # noqa: F401

# the names scripts and tests used before the split
_mesh_is_current, _MALFORMED, _tag, _slim, _write_json, _with = (mesh_is_current, MALFORMED, point_tag, slim,
                                                               write_json, with_overrides)
