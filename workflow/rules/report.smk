# What the report (snakemake --report) shows: the lumped model's steady characteristic from the LUT,
# and the plots of the LUT.


rule characteristic:
    conda:
        ENV
    input:
        lut=LUT,
        valve=VALVE,
    output:
        report(f"{PLAN.results}/characteristic.csv", category="Characteristic", labels={"valve": NAME},
               caption=str(WF / "report" / "characteristic.rst")),
    params:
        q_lpm=Q_LPM,
    threads: 1
    resources:
        mem_mb=1000,
        runtime=10,
    log:
        f"{PLAN.results}/logs/characteristic.log",
    benchmark:
        f"{PLAN.results}/benchmarks/characteristic.tsv"
    shell:
        "valvelut simulate --valve {input.valve} --lut {input.lut} --q-lpm {params.q_lpm} "
        "--out {output} > {log} 2>&1"


rule plots:
    conda:
        ENV
    input:
        LUT,
    output:
        **{Path(png).stem: report(png, category="LUT plots", labels={"valve": NAME, "figure": Path(png).stem},
                                  caption=str(WF / "report" / "plots.rst")) for png in PLOT_FILES},
    threads: 1
    resources:
        mem_mb=1000,
        runtime=5,
    log:
        f"{PLAN.results}/logs/plots.log",
    benchmark:
        f"{PLAN.results}/benchmarks/plots.tsv"
    shell:
        "valvelut inspect {input} --plot $(dirname {output.cd}) > {log} 2>&1"
