"""Package data: the Snakemake workflow, its configuration, schema and report (valvelut.paths)."""
