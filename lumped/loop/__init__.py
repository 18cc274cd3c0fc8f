"""The closed loop: measured data -> residual -> effect the model lacks -> refit -> report.

``valvelut loop --measured FILE [--valve FILE] [--lut FILE [--fill nearest] | --model analytic]
[--report FILE] [--plots DIR] [--summary FILE] [--write-valve FILE] [--mode auto|spring|held-stroke|time]
[--effects a,b] [--max-effects 2] [--accuracy 0.002] [--model-uncertainty auto|off] [--set KEY=VALUE ...]``
and ``valvelut synth`` (synthetic data); see docs/closed_loop.md.

Every prediction is made by the lumped model (``valvelut.lumped.steady.characteristic`` /
``orifice_pressure``, ``valvelut.lumped.transient.simulate``); the loop has no force balance or orifice law
of its own: an effect is a change of declared config parameters (:mod:`valvelut.lumped.effects`).

1. **Mode**: ``spring`` (the poppet floats on its spring: p and x from the measured Q),
   ``held-stroke`` (the stroke is imposed, seed (a)'s spacer bench: p from the measured Q and x
   through the orifice relation, no spring; the model's stroke for the measured Q and p by inverting
   the same relation), ``time`` (a time series; the measured Q(t) is the input). ``auto``: ``time``
   with a ``t_s`` column, else ``held-stroke`` when the fluid force implied by the measured (x, p)
   changes far more than the spring force could (:func:`mode.detect_mode`).
2. **Baseline**: the declared model at the measured conditions; percent errors
   100 |model - measured| / measured per point, RMS and max.
3. **Noise** (:func:`noise.estimate_noise`): instrument accuracy (0.2 % of reading, seed b) propagated
   through the model's sensitivities, pooled, with >= 12 points per branch, with the scatter of the
   residual about a smooth curve (difference-based estimator; weights by the two estimates' relative
   variances); plus the LUT's own Cd uncertainty.
4. **Diagnosis**: every identifiable candidate is fitted with the full model (:func:`fit.fit_effects`:
   trust-region Gauss-Newton with Broyden updates in scaled parameters, weak prior), scored by AICc,
   or by the leave-one-out chi^2 for <= 12 points; its first-order signature match says which
   residual pattern pointed to it.
5. **Decision**: the best candidate is selected when it gains >= ``SELECT_MARGIN`` over the
   declared model and either fits to the noise or removes >= ``EXPLAINED_MIN`` of the residual above
   it; further effects are added greedily by the same test (``--max-effects``); when no single
   candidate explains the residual, every pair is fitted jointly and one that reaches the noise and
   beats the best single candidate by the margin is selected. ``selected: null`` when nothing earns
   its parameter (then, with a CFD table, what the data select against the instruments alone is
   reported, not adopted); ``unexplained: true`` when the residual left is significantly above the
   noise (:func:`scoring.within_noise`).
6. **Refit and report**: final errors, leave-one-out errors (small data sets), per-point table,
   plots, Markdown summary, and the fitted valve file, which ``valvelut simulate`` reads.

Modules, in the order of the pipeline (:func:`run.run_loop`, re-exported here):

- ``suspect``     the bad-row screen (robust trends, suspect rows); ``screened``  the loop run without the
  suspects and with them (``suspect_rows`` of the report)
- ``thresholds``  the decision numbers; ``mode``  mode detection (``resolve_mode``)
- ``problem``     what is fitted: data + model + mode, predictions, normalised residuals (``Problem``)
- ``noise``       the noise level; ``baseline``  the declared model at the data (``Baseline``)
- ``fit``         least squares, the one finite-difference Jacobian, signatures, parameter intervals
- ``scoring``     AICc / BIC, leave-one-out, error summaries, ``within_noise``
- ``candidates``  the first round (every effect alone, process pool for large data sets)
- ``selection``   single / pair / greedy selection, ambiguous_with, also_consistent (``Selection``)
- ``stepresponse`` step features, steady levels, capacity and damping of a time series
- ``reference``   held stroke: flow-area line, free orifice (the data alone)
- ``explain``     the reason in prose, discriminating points; ``labels`` formatting helpers
- ``report``      the JSON report; ``run``  the pipeline of named steps, ``LoopResult``
- ``plots``, ``summary`` (console and Markdown), ``model`` (the force model, the one LUT read),
  ``cli`` (``valvelut loop`` / ``valvelut synth``)

The flow input and the simulation of a time series are in :mod:`valvelut.lumped.timeseries`
(shared with :mod:`valvelut.lumped.synth`).
"""
from .run import LoopOptions, LoopResult, run_loop

__all__ = ["LoopOptions", "LoopResult", "run_loop"]
