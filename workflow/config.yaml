# Workflow configuration (override with: snakemake --config valve=cases/other.toml).
# Every key is declared, with its type, meaning and default, in workflow/config.schema.yaml;
# an unknown key or a wrong type is an error.
# valve: the valve definition (TOML, validated by valvelut.config)
valve: cases/reference_prv.toml
# lut: where the LUT is written; empty = results/<valve name>/<valve name>.h5 (never the committed luts/)
lut: ""
# q_lpm: flows [l/min] of the steady characteristic printed at the end; [auto]: four flows whose
# steady points lie inside the valve's table (valvelut simulate --q-lpm auto), for any valve
q_lpm: [auto]
