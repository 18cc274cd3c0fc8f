"""The table provider that computes tables on demand: the workflow run for the valve asked about.

:class:`WorkflowTables` implements :class:`valvelut.tables.TableProvider` for the lumped side:
``table_for(cfg)`` returns the table of ``cfg``'s flow path from its working folder when it was made
before (the committed ``luts/<name>.h5``, the workflow's ``results/<name>/<name>.h5`` or an on-demand
``luts/<name>-<cfd hash>.h5``), else it writes ``cfg`` as a valve file, runs
the Snakemake workflow for it (:func:`valvelut.pipeline.workflow.run_workflow`: geometry, meshes,
the OpenFOAM sweep, post-processing, the LUT) and reads the table it wrote.  Only the sections
the CFD depends on (fluid, geometry, sweep, mesh, solver: the cfd hash) decide whether a table can
be reused, so a spring or friction change never reruns a case.
"""
from __future__ import annotations

from pathlib import Path

from valvelut import config, lutfile
from valvelut.errors import CaseFailedError
from valvelut.valve import check_same_geometry

from .workflow import run_workflow


class WorkflowTables:
    """Tables made on demand by the workflow in ``workdir`` (``cores`` for Snakemake)."""

    def __init__(self, workdir: str | Path, cores: int = 2, log=None):
        self.workdir = Path(workdir).resolve()
        self.cores = int(cores)
        self.log = log or (lambda msg: None)

    def path_for(self, cfg: dict) -> Path:
        """Where the table of ``cfg`` is kept: ``luts/<valve name>-<cfd hash>.h5`` under the work folder."""
        return self.workdir / "luts" / f"{cfg['valve']['name']}-{config.cfd_hash(cfg)}.h5"

    def existing(self, cfg: dict) -> Path | None:
        """A table already made for ``cfg``'s CFD sections: the committed ``luts/<name>.h5``, else
        ``results/<name>/<name>.h5`` (what ``valvelut run`` writes), when its cfd hash is ``cfg``'s, else
        :meth:`path_for` when it exists."""
        name = cfg["valve"]["name"]
        for default in (self.workdir / "luts" / f"{name}.h5", self.workdir / "results" / name / f"{name}.h5"):
            if default.is_file() and lutfile.file_attribute(default, "cfd_hash") == config.cfd_hash(cfg):
                return default
        out = self.path_for(cfg)
        return out if out.is_file() else None

    def table_for(self, cfg: dict, fill: str | None = None) -> lutfile.Lut:
        found = self.existing(cfg)
        out = found or self.path_for(cfg)
        if found is None:
            self.workdir.mkdir(parents=True, exist_ok=True)
            valve = self.workdir / "results" / cfg["valve"]["name"] / f"valve-{config.cfd_hash(cfg)}.toml"
            valve.parent.mkdir(parents=True, exist_ok=True)
            config.write_valve(valve, cfg, ["valve written by valvelut for an on-demand CFD table"])
            self.log(f"table for {cfg['valve']['name']} (cfd hash {config.cfd_hash(cfg)}): running the workflow "
                     f"in {self.workdir}")
            code = run_workflow(valve, self.workdir, cores=self.cores, lut=out, extra=["--until", "lut", "-q"])
            if code != 0 or not out.is_file():
                raise CaseFailedError(f"{valve}: the workflow for the on-demand table failed (snakemake exit {code}); "
                                      f"its logs are under {self.workdir / 'results'}")
        lut = lutfile.read(out, fill=fill)
        check_same_geometry(cfg, lut.valve, out)
        return lut

    def __repr__(self) -> str:
        return f"WorkflowTables({str(self.workdir)!r})"
