"""Lumped quasi-dynamic poppet model driven by CFD look-up tables or the seed papers' formulas.

Modules (public APIs in their docstrings; no heavy imports at package import):

- ``lumped.forces``    ForceModel protocol, LutForceModel (from_arrays / LUT), AnalyticForceModel, adapt
- ``lumped.steady``    solve, characteristic, orifice_pressure, saturation_flow, outflow (units: m, Pa, m3/s)
- ``lumped.dynamics``  simulate (hybrid transients), pseudo_dynamic (seed scheme), bulk_modulus, Transient
- ``lumped.friction``  Borello dry-friction logic (eq. 6), mode codes
- ``lumped.inputs``    Constant, Step, Ramp, PiecewiseLinear, updown (input signals of time)
- ``lumped.stability`` linearise, critical_damping, stability_map, loop_widths
- ``lumped.plots``     PNG plots; ``lumped.commands`` the simulate / transient / stability subcommands
- closed loop (other owner): ``lumped.effects``, ``lumped.loop``, ``lumped.synth``, ``lumped.measured``
"""
