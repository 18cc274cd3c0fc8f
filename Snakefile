# valvelut workflow: valve definition -> geometry -> wedge mesh -> steady OpenFOAM cases
# -> post-processing -> HDF5 LUT -> LUT plots and lumped steady characteristic.
#
#   snakemake --cores 2                                  # reference valve
#   snakemake --cores 2 --config valve=cases/my.toml     # another valve
#   snakemake --report report.html                       # HTML report: LUT plots, characteristic
#   snakemake --profile profiles/slurm                   # on a SLURM cluster (resources per rule)
#
# The sweep is computed in Python from the validated valve file. CFD results live under
# results/<name>/cfd-<hash>/ where <hash> covers only the CFD-relevant sections
# (fluid, geometry, sweep, mesh, solver): a change of spring, damping or friction reruns
# the characteristic only, never a CFD case. Every shell line is a `valvelut` command a
# person can copy and rerun.

import os
from pathlib import Path
from snakemake.exceptions import WorkflowError
from snakemake.utils import validate
from valvelut.pipeline.plots import FIGURES
from valvelut import config as vconfig
from valvelut.errors import config_error_line

configfile: str(Path(workflow.basedir) / "workflow" / "config.yaml")
try:  # keys, types and defaults: workflow/config.schema.yaml
    validate(config, "workflow/config.schema.yaml")
except WorkflowError as e:
    raise WorkflowError(config_error_line(e)) from None

VALVE = str(Path(config["valve"]))
CFG = vconfig.load(VALVE)
NAME = CFG["valve"]["name"]
HASH = vconfig.cfd_hash(CFG)
CFD = f"results/{NAME}/cfd-{HASH}"
NX = len(CFG["sweep"]["strokes"])
NP = len(CFG["sweep"]["pressure_drops"])
IX = [f"{i:02d}" for i in range(NX)]
JP = [f"{j:02d}" for j in range(NP)]
LUT = config.get("lut") or f"luts/{NAME}.h5"
Q_LPM = ",".join(str(q) for q in config["q_lpm"])

PLOTS = f"results/{NAME}/plots"
PLOT_FILES = [f"{PLOTS}/{png}" for png in FIGURES]  # what valvelut inspect --plot writes

report: "workflow/report/workflow.rst"

# Software of every rule (used with --software-deployment-method conda; ignored otherwise):
# the Python side from the environment file, valvelut itself installed from this source tree
# by its post-deploy script, OpenFOAM from the machine.
ENV = "workflow/envs/valvelut.yaml"
os.environ.setdefault("VALVELUT_SOURCE", str(Path(workflow.basedir).resolve()))

wildcard_constraints:
    ix=r"\d\d",
    jp=r"\d\d",


rule all:
    input:
        LUT,
        f"results/{NAME}/characteristic.csv",
        PLOT_FILES,


rule geometry:
    conda:
        ENV
    output:
        f"{CFD}/x{{ix}}/geometry/geometry.json",
    params:
        cfd=HASH,
        valve=VALVE,
    priority: (NP + 2) * NX  # geometry and meshes first (cheap): otherwise the strokes meshed first run
    # their whole chains while the others wait for a mesh job of priority 0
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
    priority: (NP + 2) * NX  # cheap; its stroke's solves cannot start without it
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


INIT = CFG["solver"]["initial_fields"]
XS = CFG["sweep"]["strokes"]
# initial_fields = neighbours: stroke i starts from stroke i-1 where they are close enough
MORPH_FROM_PREVIOUS = {i for i in range(1, NX) if XS[i] / XS[i - 1] <= CFG["solver"]["neighbour_stroke_ratio"]}


def solve_inputs(wc):
    """The stroke's mesh and the finished case this one starts from (solver.initial_fields):
    previous_dp / neighbours: the previous pressure drop of the stroke (solution scaled), so the
    pressure drops of a stroke are a chain and the strokes run in parallel; neighbours: the first
    pressure drop of a stroke from the previous stroke's (copied cell by cell) where the strokes are
    within solver.neighbour_stroke_ratio."""
    ins = {"mesh": f"{CFD}/x{wc.ix}/mesh/mesh.json"}
    i, j = int(wc.ix), int(wc.jp)
    if INIT in ("previous_dp", "neighbours") and j > 0:
        ins["init"] = f"{CFD}/x{wc.ix}/dp{j - 1:02d}/solve.json"
    elif INIT == "neighbours" and j == 0 and i in MORPH_FROM_PREVIOUS:
        ins["init"] = f"{CFD}/x{i - 1:02d}/dp00/solve.json"
    return ins


def solve_priority(wc):
    """Order of the ready cases on the cores: pressure drop by pressure drop (a chain's next case is
    ready by the time the others of its level are done, so no core waits at the end for the last
    stroke's chain), and within one, the larger strokes first (their oscillating jet makes them the
    slowest cases: longest job first keeps the last ones short)."""
    return (NP - int(wc.jp)) * NX + int(wc.ix)


def init_option(wc, input):
    return f"--init-from {Path(input.init).parent}" if "init" in input.keys() else ""


rule solve:
    conda:
        ENV
    input:
        unpack(solve_inputs),
    output:
        f"{CFD}/x{{ix}}/dp{{jp}}/solve.json",
    params:
        cfd=HASH,
        valve=VALVE,
        init=init_option,
    priority: solve_priority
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
    priority: (NP + 1) * NX  # above every solve: a finished case is post-processed at once (a bad one shows early)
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


MESH_STUDY = CFG["uncertainty"]["mesh_study"]  # GCI of this mesh -> the LUT's uncertainty (absolute path)
PATH_STUDY = CFG["uncertainty"]["path_study"]  # start-path differences -> the LUT's uncertainty
FINE_MESH_STUDY = CFG["uncertainty"]["fine_mesh_study"]  # table mesh vs a finer mesh -> floor of the mesh term
MODEL_STUDY = CFG["uncertainty"]["model_study"]  # steady model vs transient laminar time means -> model-form term
if MESH_STUDY or PATH_STUDY or FINE_MESH_STUDY or MODEL_STUDY:  # refuse a study of another valve now, not at the LUT
    from valvelut.pipeline import study as _study
    from valvelut.errors import ValveLutError

    try:
        _study.uncertainty_studies(CFG)
    except ValveLutError as e:
        raise WorkflowError(f"{VALVE}: {e}") from None


rule lut:
    conda:
        ENV
    input:
        points=expand(f"{CFD}/x{{ix}}/dp{{jp}}/point.json", ix=IX, jp=JP),
        mesh_study=[MESH_STUDY] if MESH_STUDY else [],
        path_study=[PATH_STUDY] if PATH_STUDY else [],
        fine_mesh_study=[FINE_MESH_STUDY] if FINE_MESH_STUDY else [],
        model_study=[MODEL_STUDY] if MODEL_STUDY else [],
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


rule characteristic:
    conda:
        ENV
    input:
        lut=LUT,
        valve=VALVE,
    output:
        report(f"results/{NAME}/characteristic.csv", category="Characteristic", labels={"valve": NAME},
               caption="workflow/report/characteristic.rst"),
    params:
        q_lpm=Q_LPM,
    threads: 1
    resources:
        mem_mb=1000,
        runtime=10,
    log:
        f"results/{NAME}/logs/characteristic.log",
    benchmark:
        f"results/{NAME}/benchmarks/characteristic.tsv"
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
                                  caption="workflow/report/plots.rst") for png in PLOT_FILES},
    threads: 1
    resources:
        mem_mb=1000,
        runtime=5,
    log:
        f"results/{NAME}/logs/plots.log",
    benchmark:
        f"results/{NAME}/benchmarks/plots.tsv"
    shell:
        "valvelut inspect {input} --plot $(dirname {output.cd}) > {log} 2>&1"
