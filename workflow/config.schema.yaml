# JSON schema of the workflow configuration (workflow/config.yaml, snakemake --config KEY=VALUE).
# Checked by validate() in the Snakefile right after configfile: an unknown key or a value of the
# wrong type stops the workflow with an error naming the key. The valve parameters themselves are
# declared and validated in valvelut/config.py (valvelut config --schema), not here.
$schema: "https://json-schema.org/draft/2020-12/schema"
description: valvelut workflow configuration
type: object
additionalProperties: false
properties:
  valve:
    type: string
    minLength: 1
    description: valve definition (TOML, validated by valvelut.config); relative paths are relative to the working directory
    default: cases/reference_prv.toml
  lut:
    type: [string, "null"]
    description: where the LUT (HDF5) is written; empty (or lut= on the command line) = results/<valve name>/<valve name>.h5 (the committed luts/<valve name>.h5 is never written)
    default: ""
  q_lpm:
    type: array
    minItems: 1
    items:  # --config q_lpm=[20,30] gives strings: a number or a string holding a number
      description: a flow > 0 [l/min]
      anyOf:
        - type: number
          exclusiveMinimum: 0
        - type: string
          pattern: "^[+]?([0-9]+[.]?[0-9]*|[.][0-9]+)([eE][-+]?[0-9]+)?$"
        - const: auto
    description: flows [l/min] of the steady characteristic (results/<name>/characteristic.csv); [auto] = four
      flows whose steady points lie inside the valve's table
    default: [auto]
required: [valve, lut, q_lpm]
