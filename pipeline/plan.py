"""The sweep plan of a valve: what the workflow runs, where, from what, and in which order.

One function, :func:`plan`, computes from a loaded valve (``valvelut.config.load``) everything the
Snakefile, the studies and the benchmarks need to know about the sweep:

- the strokes and pressure drops, and the CFD folder ``results/<name>/cfd-<hash>`` (the hash covers
  only the CFD-relevant sections, so a change of spring or damping reruns no case);
- one :class:`Case` per (stroke index, pressure-drop index): its folder, the finished case it starts
  from (``solver.initial_fields``) and its priority;
- the chains (the cases that wait for one another) and the points that start a chain;
- the priorities of the cheap jobs (geometry, mesh, post) against the solves;
- the study files the valve names (``[uncertainty]``), inputs of the LUT.

Folder names are relative to the workflow's working directory (the Snakefile's, ``valvelut run
--directory``); index tags are two digits (``x03``, ``dp01``).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from valvelut import config as vconfig

CHAINED_KINDS = ("previous_dp", "neighbours")  # solver.initial_fields that chain the pressure drops of a stroke


def tag(i: int) -> str:
    """The two-digit index tag of a stroke or pressure drop in folder and job names (``03``)."""
    return f"{int(i):02d}"


@dataclass(frozen=True)
class Case:
    """One steady case of the sweep: stroke ``ix`` (index into ``Plan.strokes``), pressure drop
    ``jp``; ``init``: the (ix, jp) of the finished case it starts from, or None (from rest or a
    coarse-mesh start); ``priority``: Snakemake's priority of its solve job."""
    ix: int
    jp: int
    stroke: float
    pressure_drop: float
    init: tuple[int, int] | None
    priority: int


@dataclass(frozen=True)
class Plan:
    """The sweep plan of one valve (:func:`plan`)."""
    name: str
    cfd_hash: str
    strokes: tuple[float, ...]
    pressure_drops: tuple[float, ...]
    initial_fields: str
    cases: tuple[Case, ...]
    study_files: dict  # {uncertainty key: path} of the studies the valve names (non-empty only)

    # ---------------------------------------------------------------------- folders
    @property
    def results(self) -> str:
        """``results/<name>``: the valve's outputs other than the LUT."""
        return f"results/{self.name}"

    @property
    def cfd(self) -> str:
        """``results/<name>/cfd-<hash>``: the CFD cases, logs and benchmarks."""
        return f"{self.results}/cfd-{self.cfd_hash}"

    def stroke_dir(self, ix: int | str) -> str:
        return f"{self.cfd}/x{tag(ix)}"

    def case_dir(self, ix: int | str, jp: int | str) -> str:
        """The case folder of (ix, jp): ``solve.json``, ``point.json``, the OpenFOAM case."""
        return f"{self.stroke_dir(ix)}/dp{tag(jp)}"

    def default_lut(self) -> str:
        """``results/<name>/<name>.h5``: where the workflow writes the LUT unless told otherwise (untracked:
        a run never touches the committed ``luts/<name>.h5``; ``valvelut inspect NEW --compare OLD``)."""
        return f"{self.results}/{self.name}.h5"

    # ---------------------------------------------------------------------- the sweep
    @property
    def nx(self) -> int:
        return len(self.strokes)

    @property
    def np(self) -> int:
        return len(self.pressure_drops)

    @property
    def stroke_tags(self) -> list[str]:
        return [tag(i) for i in range(self.nx)]

    @property
    def dp_tags(self) -> list[str]:
        return [tag(j) for j in range(self.np)]

    def case(self, ix: int | str, jp: int | str) -> Case:
        return self.cases[int(ix) * self.np + int(jp)]

    @property
    def chained(self) -> bool:
        """True if the pressure drops of a stroke start one from the other (solver.initial_fields)."""
        return self.initial_fields in CHAINED_KINDS

    def chains(self) -> list[list[Case]]:
        """The cases in chains: each case follows the one it starts from; a chain's first case starts
        from rest or from a coarse-mesh start (with ``neighbours``, a stroke's chain is continued by
        the next stroke's where that starts from it)."""
        nexts: dict[tuple[int, int], list[Case]] = {}
        for c in self.cases:
            if c.init is not None:
                nexts.setdefault(c.init, []).append(c)
        out = []
        for head in (c for c in self.cases if c.init is None):
            chain, todo = [], [head]
            while todo:
                c = todo.pop(0)
                chain.append(c)
                todo.extend(nexts.get((c.ix, c.jp), []))
            out.append(chain)
        return out

    def points(self) -> list[tuple[float, float]]:
        """(stroke, pressure drop) of every case, stroke by stroke."""
        return [(c.stroke, c.pressure_drop) for c in self.cases]

    def first_points(self) -> list[tuple[float, float]]:
        """(stroke, first pressure drop) of every stroke: the points no chain along a stroke reaches
        (they start from rest, from the coarse mesh or from the neighbouring stroke); what a
        start-path study solves again from rest."""
        return [(x, self.pressure_drops[0]) for x in self.strokes]

    # ---------------------------------------------------------------------- job order
    @property
    def mesh_priority(self) -> int:
        """Geometry and meshes first (cheap): otherwise the strokes meshed first run their whole chains
        while the others wait for a mesh job of lower priority."""
        return (self.np + 2) * self.nx

    @property
    def post_priority(self) -> int:
        """Above every solve: a finished case is post-processed at once (a bad one shows early)."""
        return (self.np + 1) * self.nx

    def solve_priority(self, ix: int | str, jp: int | str) -> int:
        return self.case(ix, jp).priority

    # ---------------------------------------------------------------------- inputs of the rules
    def solve_inputs(self, ix: int | str, jp: int | str) -> dict[str, str]:
        """The stroke's mesh and, if the case starts from another one, that case's ``solve.json``."""
        c = self.case(ix, jp)
        ins = {"mesh": f"{self.stroke_dir(ix)}/mesh/mesh.json"}
        if c.init is not None:
            ins["init"] = f"{self.case_dir(*c.init)}/solve.json"
        return ins

    def point_files(self) -> list[str]:
        return [f"{self.case_dir(c.ix, c.jp)}/point.json" for c in self.cases]


def start_of(cfg: dict, i: int, j: int) -> tuple[int, int] | None:
    """The case (i', j') that case (i, j) starts from (``solver.initial_fields``): previous_dp /
    neighbours: the previous pressure drop of the stroke (solution scaled), so the pressure drops of a
    stroke are a chain and the strokes run in parallel; neighbours: the first pressure drop of a
    stroke from the previous stroke's (copied cell by cell) where x_i / x_(i-1) <=
    ``solver.neighbour_stroke_ratio``; rest (or the first case of a chain): None."""
    kind = cfg["solver"]["initial_fields"]
    xs = cfg["sweep"]["strokes"]
    if kind in CHAINED_KINDS and j > 0:
        return (i, j - 1)
    if kind == "neighbours" and j == 0 and i > 0 and xs[i] / xs[i - 1] <= cfg["solver"]["neighbour_stroke_ratio"]:
        return (i - 1, 0)
    return None


def solve_priority(nx: int, np_: int, i: int, j: int) -> int:
    """Order of the ready cases on the cores: pressure drop by pressure drop (a chain's next case is
    ready by the time the others of its level are done, so no core waits at the end for the last
    stroke's chain), and within one, the larger strokes first (their oscillating jet makes them the
    slowest cases: longest job first keeps the last ones short)."""
    return (np_ - j) * nx + i


def plan(cfg: dict) -> Plan:
    """The sweep plan of the loaded valve ``cfg`` (:class:`Plan`)."""
    xs = tuple(float(x) for x in cfg["sweep"]["strokes"])
    dps = tuple(float(p) for p in cfg["sweep"]["pressure_drops"])
    cases = tuple(Case(i, j, x, dp, start_of(cfg, i, j), solve_priority(len(xs), len(dps), i, j))
                  for i, x in enumerate(xs) for j, dp in enumerate(dps))
    studies = {k: cfg["uncertainty"][k] for k in vconfig.UNCERTAINTY_FILES if cfg["uncertainty"][k]}
    return Plan(name=cfg["valve"]["name"], cfd_hash=vconfig.cfd_hash(cfg), strokes=xs, pressure_drops=dps,
                initial_fields=cfg["solver"]["initial_fields"], cases=cases, study_files=studies)


def init_option(init_input: str | None) -> str:
    """The ``--init-from CASE`` option of ``valvelut cfd solve`` for the ``solve.json`` of the case a
    solve starts from (empty when it starts from rest)."""
    return f"--init-from {Path(init_input).parent}" if init_input else ""
