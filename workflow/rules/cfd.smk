# The CFD cases: one geometry and one wedge mesh per stroke, one steady case per stroke and pressure
# drop, each post-processed into a point. Folders, chains and priorities: valvelut.pipeline.plan.


rule geometry:
    conda:
        ENV
    output:
        f"{CFD}/x{{ix}}/geometry/geometry.json",
    params:
        cfd=HASH,
        valve=VALVE,
    priority: PLAN.mesh_priority  # geometry and meshes first (cheap): otherwise the strokes meshed first
    # run their whole chains while the others wait for a mesh job of lower priority
    threads: 1
    resources:
        mem_mb=500,
        runtime=5,
    log:
        f"{CFD}/logs/geometry_x{{ix}}.log",
    benchmark:
        f"{CFD}/benchmarks/geometry_x{{ix}}.tsv"
    shell:
        "valvelut cfd geometry --valve {params.valve} --stroke-index {wildcards.ix} "
        "--out $(dirname {output}) > {log} 2>&1"


rule mesh:
    conda:
        ENV
    input:
        f"{CFD}/x{{ix}}/geometry/geometry.json",
    output:
        f"{CFD}/x{{ix}}/mesh/mesh.json",
    params:
        cfd=HASH,
        valve=VALVE,
    priority: PLAN.mesh_priority  # cheap; its stroke's solves cannot start without it
    threads: 1
    resources:
        mem_mb=1000,
        runtime=10,
    log:
        f"{CFD}/logs/mesh_x{{ix}}.log",
    benchmark:
        f"{CFD}/benchmarks/mesh_x{{ix}}.tsv"
    shell:
        "valvelut cfd mesh --valve {params.valve} --stroke-index {wildcards.ix} "
        "--out $(dirname {output}) > {log} 2>&1"


rule solve:
    conda:
        ENV
    input:
        # the stroke's mesh and the finished case this one starts from (solver.initial_fields)
        unpack(lambda wildcards: PLAN.solve_inputs(wildcards.ix, wildcards.jp)),
    output:
        f"{CFD}/x{{ix}}/dp{{jp}}/solve.json",
    params:
        cfd=HASH,
        valve=VALVE,
        init=lambda wildcards, input: vplan.init_option(input.init if "init" in input.keys() else None),
    # pressure drop by pressure drop, the larger strokes first within one
    priority: lambda wildcards: PLAN.solve_priority(wildcards.ix, wildcards.jp)
    threads: 1
    resources:
        mem_mb=2000,
        runtime=60,
    log:
        f"{CFD}/logs/solve_x{{ix}}_dp{{jp}}.log",
    benchmark:
        f"{CFD}/benchmarks/solve_x{{ix}}_dp{{jp}}.tsv"
    shell:
        "valvelut cfd solve --valve {params.valve} --mesh $(dirname {input.mesh}) --dp-index {wildcards.jp} "
        "{params.init} --out $(dirname {output}) > {log} 2>&1"


rule post:
    conda:
        ENV
    input:
        f"{CFD}/x{{ix}}/dp{{jp}}/solve.json",
    output:
        f"{CFD}/x{{ix}}/dp{{jp}}/point.json",
    params:
        cfd=HASH,
        valve=VALVE,
    priority: PLAN.post_priority  # above every solve: a finished case is post-processed at once
    threads: 1
    resources:
        mem_mb=1000,
        runtime=10,
    log:
        f"{CFD}/logs/post_x{{ix}}_dp{{jp}}.log",
    benchmark:
        f"{CFD}/benchmarks/post_x{{ix}}_dp{{jp}}.tsv"
    shell:
        "valvelut cfd post --valve {params.valve} --case $(dirname {input}) --out {output} > {log} 2>&1"
