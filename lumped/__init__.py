"""Lumped quasi-dynamic poppet model driven by CFD look-up tables or the seed papers' formulas.

Modules (public APIs in their docstrings; no heavy imports at package import):

- ``valvelut.lumped.forces``    ForceModel protocol, LutForceModel (from_arrays / LUT), AnalyticForceModel, adapt
- ``valvelut.lumped.steady``    solve, characteristic, orifice_pressure, saturation_flow, outflow (units: m, Pa, m3/s)
- ``valvelut.lumped.dynamics``  simulate (hybrid transients), pseudo_dynamic (seed scheme), bulk_modulus, Transient
- ``valvelut.lumped.friction``  Borello dry-friction logic (eq. 6), mode codes
- ``valvelut.lumped.inputs``    Constant, Step, Ramp, PiecewiseLinear, updown (input signals of time)
- ``valvelut.lumped.stability`` linearise, critical_damping, stability_map, loop_widths
- ``valvelut.lumped.plots``     PNG plots; ``valvelut.lumped.commands`` the simulate / transient / stability subcommands
- closed loop (other owner): ``valvelut.lumped.effects``, ``valvelut.lumped.loop``, ``valvelut.lumped.synth``, ``valvelut.lumped.measured``
"""
