"""Lumped quasi-dynamic poppet model driven by CFD look-up tables or the seed papers' formulas.

Modules (public APIs in their docstrings; no heavy imports at package import):

- ``valvelut.lumped.forces``    ForceModel protocol, LutForceModel (from_arrays / LUT), AnalyticForceModel, adapt
- ``valvelut.lumped.balance``   Poppet (spring law F0 + k x, mass law, damping, stops), branch_friction, SteadyPoint
- ``valvelut.lumped.hydraulics`` outflow, leak_flow, outlet_pressure, dp_for_flow, bulk_modulus, Hydraulics (capacity)
- ``valvelut.lumped.steady``    solve, characteristic, orifice_pressure, saturation_flow (units: m, Pa, m3/s)
- ``valvelut.lumped.pseudo``    pseudo_dynamic (the seed paper's scheme; also steady.solve(method="pseudo-dynamic"))
- ``valvelut.lumped.transient`` simulate (hybrid transients of the relief valve as a network), Transient
- ``valvelut.lumped.transient``  old import path: re-exports simulate, Transient, pseudo_dynamic, bulk_modulus
- ``valvelut.lumped.friction``  Borello dry-friction logic (eq. 6), mode codes
- ``valvelut.lumped.inputs``    Constant, Step, Ramp, PiecewiseLinear, updown (input signals of time)
- ``valvelut.lumped.stability`` linearise, critical_damping, stability_map, loop_widths
- ``valvelut.lumped.lutflags``  model_flags (LUT flags at the points a result used), with_flag_column
- ``valvelut.lumped.plots``     PNG plots; ``valvelut.lumped.commands`` the simulate / transient / stability subcommands
- closed loop (other owner): ``valvelut.lumped.effects``, ``valvelut.lumped.loop``, ``valvelut.lumped.synth``, ``valvelut.lumped.measured``
"""
