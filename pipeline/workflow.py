"""Running the Snakemake workflow for a valve file (``valvelut run``) and asking it for a table.

``run_workflow`` builds the one ``snakemake`` command line (the packaged or checkout Snakefile,
``--rerun-incomplete``, the stale-lock clean-up after a crash) that ``valvelut run`` and the table
provider :class:`valvelut.pipeline.tables.WorkflowTables` both use.
"""
from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path

from valvelut import config, paths
from valvelut.errors import ValveLutError

from .uncertainty import uncertainty_studies


def other_snakemake_running(workdir: Path) -> bool:
    """True if a snakemake process (not this one) works in ``workdir``: then its lock is real."""
    for proc in Path("/proc").glob("[0-9]*"):
        if int(proc.name) == os.getpid():
            continue
        try:
            argv = [a.decode(errors="replace") for a in (proc / "cmdline").read_bytes().split(b"\0") if a]
            cwd = os.readlink(proc / "cwd")
        except OSError:
            continue
        is_snakemake = any(Path(a).name == "snakemake" for a in argv) or "snakemake" in argv[1:3]
        if is_snakemake and "--unlock" not in argv and (cwd == str(workdir) or str(workdir) in argv):
            return True
    return False


def run_workflow(valve: Path, workdir: Path, cores: int = 2, lut: Path | None = None, dry_run: bool = False,
                 extra: Sequence[str] = (), capture: bool = False) -> int:
    """Run the workflow for the valve file ``valve`` in ``workdir``; returns snakemake's exit status.

    Resumable: after a crash or ``kill -9`` the next run removes the stale lock (when no other
    snakemake works in the folder), reruns incomplete jobs and keeps finished cases.  ``extra``:
    further snakemake arguments (a ``--config`` among them is merged with the valve's).
    """
    cfg = config.load(valve)  # validate before starting, with the studies the LUT step will use
    config.check_study_files(cfg, valve)
    if any(cfg["uncertainty"][k] for k in config.UNCERTAINTY_FILES):
        uncertainty_studies(cfg)
    base = [sys.executable, "-m", "snakemake", "--snakefile", str(paths.snakefile()), "--directory", str(workdir)]
    locks = workdir / ".snakemake" / "locks"
    if not dry_run and locks.is_dir() and any(locks.iterdir()):
        if other_snakemake_running(workdir):  # a busy folder (the user's, not a bad file or option): a plain
            # ValveLutError, exit 2 (valvelut/errors.py names it as the example)
            raise ValveLutError(f"{workdir}: another snakemake run is working in this folder")
        subprocess.run(base + ["--unlock", "--config", f"valve={valve}"], capture_output=True, cwd=workdir)
    cmd = base + ["--cores", str(cores), "--rerun-incomplete"]
    extra = list(extra)
    conf = [f"valve={valve}"] + ([f"lut={Path(lut).resolve()}"] if lut else [])
    if "--config" in extra:  # merge with the user's --config values
        i = extra.index("--config")
        j = i + 1
        while j < len(extra) and not extra[j].startswith("-"):
            j += 1
        conf += extra[i + 1:j]
        del extra[i:j]
    cmd += ["--config", *conf]
    if dry_run:
        cmd.append("-n")
    cmd += extra
    # the rules' shell lines call `valvelut ...`: the environment this one runs from comes first on
    # PATH, so `.venv/bin/valvelut run` works without activating the environment
    env = dict(os.environ)
    env["PATH"] = str(Path(sys.executable).parent) + os.pathsep + env.get("PATH", "")
    if capture:
        return subprocess.run(cmd, cwd=workdir, env=env, capture_output=True, text=True).returncode
    return subprocess.call(cmd, cwd=workdir, env=env)
