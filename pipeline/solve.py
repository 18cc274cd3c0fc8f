"""One CFD point: set up a steady pressure-driven simpleFoam case on a valve wedge and run it under
a convergence monitor.

``setup(cfg, mesh_dir, dp, case_dir)`` copies ``constant/polyMesh`` (and ``mesh.json``) from
``mesh_dir`` and writes ``0/``, ``constant/`` and ``system/`` through :func:`valvelut.pipeline.foam.write_dict`.
``run(cfg, case_dir)`` starts simpleFoam, follows the function-object ``.dat`` files while they grow,
stops the run cleanly once the integrals have settled, and writes ``case_dir/solve.json``.

Boundary conditions (kinematic pressure p/rho, incompressible): inlet p fixed at
(outlet.pressure + dp)/rho with U ``pressureInletOutletVelocity``; outlet p fixed at
outlet.pressure/rho with U ``inletOutlet``; walls (poppet, seat, chamber) no-slip; front/back wedge;
axis empty.  The forces function object uses ``rho rhoInf; rhoInf = fluid.density`` and
``pRef = outlet.pressure``, so forces are in N and gauge with respect to the outlet.

Numerics (measured on this machine, see shared/DESIGN.md): SIMPLEC (``consistent yes``), p
relaxation ``solver.relax_p`` (1), U ``solver.relax_U`` (0.9), linearUpwind for U, GAMG for p.

Turbulence rule (``solver.turbulence``):
    ``laminar`` / ``kOmegaSST`` are used as given.  ``auto`` estimates the flow from the orifice law
    with Cd = 0.7 on the seed paper's reference area A = pi d x,
        Q_est = 0.7 * pi d x * sqrt(2 dp / rho),
    and the gap Reynolds number Re = 2 Q_est / (pi d nu) = 1.4 x sqrt(2 dp/rho) / nu; it picks
    ``kOmegaSST`` when Re > ``solver.re_turbulent`` and ``laminar`` otherwise.  The choice and the
    estimate are stored in ``case_dir/case.json``.  kOmegaSST inlet values come from a turbulence
    intensity ``solver.turbulence_intensity`` and mixing length ``solver.turbulence_length_fraction``
    * d (``turbulentIntensityKineticEnergyInlet``, ``turbulentMixingLengthFrequencyInlet``); walls
    use kqR/omega/nutk wall functions.

Convergence (judged on integrals, not residuals: laminar residuals stall near 1e-4 while the
integrals are steady): past ``solver.min_iterations``, when the inlet flow, the area-averaged
inlet-outlet pressure difference and the axial poppet force each have a relative max-min spread
below ``solver.tolerance`` over the last ``solver.window`` iterations, the monitor sets
``stopAt writeNow`` in controlDict (OpenFOAM re-reads it, ``runTimeModifiable``) -> ``converged``.
At ``solver.max_iterations`` (or the wall-clock limit ``solver.timeout``) without settling the last
window is averaged: ``averaged`` when every
spread is below ``solver.max_spread``, else ``failed``.  Divergence -> ``failed`` with a reason:
NaN/inf in a monitored value, a solver crash (floating point exception, non-zero exit), a flow
imbalance |in-out|/in above ``solver.max_imbalance`` that keeps growing, or an absurd force
(|F| > 100 * dp * chamber cross-section) or pressure (|p| > 1000 * (dp + |p_out|)).
A settled or averaged case whose window-mean flow imbalance exceeds 5 % is failed too.
A failed case is a recorded outcome, not an exception; a missing mesh or case is a ValveLutError.

The monitor reads the .dat files (flushed every iteration; a crash can lose the last row, so the
iteration count also comes from the log).  ``solver.processes`` > 1 decomposes the case
(``method simple`` along x: Debian's scotch/metis are stubs), runs ``mpirun -np N`` and
reconstructs the last time; on small wedges one process is faster.

Measured (reference valve, 45 deg cone, 19 mm seat, laminar, 12 bar): mesh.refinement 0.4
(1,108 cells) converges in 350-700 iterations (3-13 s); refinement 1 (4,460 cells) keeps a 1-6 %
iteration-to-iteration spread of the flow (unsteady separated jet) and is window-averaged, with
window means within 0.3 % of the coarse ones.

This module is the public face of one CFD point; the code lives in
:mod:`valvelut.pipeline.case` (set-up, dictionaries, boundary conditions),
:mod:`valvelut.pipeline.initial` (initial fields), :mod:`valvelut.pipeline.monitor` (the polling loop,
.dat and log readers, time folders), :mod:`valvelut.pipeline.stoprules` (window and running-mean
rules), :mod:`valvelut.pipeline.stats` (spreads, means, standard errors) and
:mod:`valvelut.pipeline.runner` (the runner of the sweep and the studies).
"""
from __future__ import annotations

from valvelut.pipeline.case import (C_MU, CD_ESTIMATE, TEMPLATE, TRANSIENT_SCHEMES, check_transient,  # noqa: F401
                                    choose_turbulence, gap_reynolds_estimate, make_transient, setup,
                                    wedge_scale, write_control_dict)
from valvelut.pipeline.casedir import (clean_results, latest_time, mesh_info, read_boundary,  # noqa: F401
                                       solution_times, time_value)
from valvelut.pipeline.initial import (BINARY, INTERNAL_FIELD, cell_centres_rz, cell_map,  # noqa: F401
                                       initialise_from, to_ascii, usable_source)
from valvelut.pipeline.monitor import (FO_FORCES, POLL, REQUIRED, SERIES, STOP_GRACE, CaseReader,  # noqa: F401
                                       DatFile, MonitorEnd, drop_incomplete_times, final_residuals, fo_file,
                                       keep_solution, last_log_time, monitor, request_stop)
from valvelut.pipeline.runner import decompose, run, run_case, run_window  # noqa: F401
from valvelut.pipeline.stats import spread, window_means, window_spreads  # noqa: F401
from valvelut.pipeline.stoprules import (FINAL_IMBALANCE, FORCE_LIMIT_FACTOR, PRESSURE_LIMIT_FACTOR,  # noqa: F401
                                         Limits, Verdict, final_verdict, judge)

# the names tests and scripts used before the split
_solution_times, _latest_time, _last_log_time, _fo_file = solution_times, latest_time, last_log_time, fo_file
_clean_results, _decompose, _BINARY, _INTERNAL = clean_results, decompose, BINARY, INTERNAL_FIELD
