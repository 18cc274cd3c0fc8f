# valvelut workflow: valve definition -> geometry -> wedge mesh -> steady OpenFOAM cases
# -> post-processing -> HDF5 LUT -> LUT plots and lumped steady characteristic.
#
#   snakemake --cores 2                                  # reference valve
#   snakemake --cores 2 --config valve=cases/my.toml     # another valve
#   snakemake --report report.html                       # HTML report: LUT plots, characteristic
#   snakemake --profile profiles/slurm                   # on a SLURM cluster (resources per rule)
#
# The sweep is computed in Python from the validated valve file (valvelut.pipeline.plan). CFD
# results live under results/<name>/cfd-<hash>/ where <hash> covers only the CFD-relevant sections
# (fluid, geometry, sweep, mesh, solver): a change of spring, damping or friction reruns the
# characteristic only, never a CFD case. Every shell line is a `valvelut` command a person can copy
# and rerun. The wiring is workflow/Snakefile (also what an installed wheel runs: valvelut run),
# the rules are workflow/rules/*.smk.

include: "workflow/Snakefile"
# an included file's rules never set the default target (the including file's first rule would):
# the default is the wiring's `all`, as when workflow/Snakefile is run itself
workflow.default_target = "all"
