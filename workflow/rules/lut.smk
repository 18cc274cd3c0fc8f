# The LUT: every point of the sweep, with the uncertainty terms of the studies the valve names
# ([uncertainty]: mesh, start path, finer mesh, model form; inputs, so a new study rebuilds the LUT).


rule lut:
    conda:
        ENV
    input:
        points=PLAN.point_files(),
        mesh_study=[PLAN.study_files["mesh_study"]] if "mesh_study" in PLAN.study_files else [],
        path_study=[PLAN.study_files["path_study"]] if "path_study" in PLAN.study_files else [],
        fine_mesh_study=[PLAN.study_files["fine_mesh_study"]] if "fine_mesh_study" in PLAN.study_files else [],
        model_study=[PLAN.study_files["model_study"]] if "model_study" in PLAN.study_files else [],
    output:
        LUT,
    params:
        cfd=HASH,
        valve=VALVE,
    threads: 1
    resources:
        mem_mb=1000,
        runtime=5,
    log:
        f"{CFD}/logs/lut.log",
    benchmark:
        f"{CFD}/benchmarks/lut.tsv"
    shell:
        "valvelut cfd lut --valve {params.valve} --out {output} {input.points} > {log} 2>&1"
