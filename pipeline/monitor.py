"""Following a running solver: incremental readers of the function-object ``.dat`` files
(:class:`CaseReader`), the one polling loop of every stop rule (:func:`monitor`), the log readers
(iterations, CPU time, residuals), and the time folders a run leaves (:func:`drop_incomplete_times`,
:func:`keep_solution`).
"""
from __future__ import annotations

import re
import shutil
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from valvelut.pipeline import foam
from valvelut.pipeline.casedir import solution_times, time_value
from valvelut.pipeline.stoprules import Verdict


STOP_GRACE = 60.0  # s to wait for simpleFoam to honour stopAt writeNow before terminating it
POLL = 0.2  # s between reads of the .dat files
# function object name -> (file, column) ; the monitor's series names
FO_FORCES = "forces"
SERIES = {
    "flow_in": ("flowInlet", "surfaceFieldValue.dat", "sum(phi)", -1.0),
    "flow_out": ("flowOutlet", "surfaceFieldValue.dat", "sum(phi)", 1.0),
    "p_in": ("pInlet", "surfaceFieldValue.dat", "areaAverage(p)", 1.0),
    "p_out": ("pOutlet", "surfaceFieldValue.dat", "areaAverage(p)", 1.0),
    "force_z": (FO_FORCES, "force.dat", "total_z", 1.0),
    # lateral force: zero on the wedge and the quarter body by symmetry, the side load of an
    # eccentric poppet on a half or full 3-D body (valvelut.pipeline.snappy)
    "force_x": (FO_FORCES, "force.dat", "total_x", 1.0),
    "force_y": (FO_FORCES, "force.dat", "total_y", 1.0),
    "force_pressure_z": (FO_FORCES, "force.dat", "pressure_z", 1.0),
    "force_viscous_z": (FO_FORCES, "force.dat", "viscous_z", 1.0),
    "p_min": ("pMinMax", "fieldMinMax.dat", "min(p)", 1.0),
    "p_max": ("pMinMax", "fieldMinMax.dat", "max(p)", 1.0),
}
REQUIRED = ("flow_in", "flow_out", "p_in", "p_out", "force_z")


class DatFile:
    """Incremental reader of an OpenFOAM function-object .dat file; columns by header name."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self.offset = 0
        self.columns: list[str] | None = None
        self.rows: list[list[float]] = []

    def update(self) -> int:
        """Read complete new lines; returns the number of new rows."""
        if not self.path.is_file():
            return 0
        with open(self.path, "rb") as fh:
            fh.seek(self.offset)
            data = fh.read()
        end = data.rfind(b"\n")
        if end < 0:
            return 0
        self.offset += end + 1
        new = 0
        for line in data[:end].decode(errors="replace").splitlines():
            s = line.strip()
            if not s:
                continue
            if s.startswith("#"):
                toks = [strip_group(t) for t in s.lstrip("#").split()]
                if toks and toks[0] == "Time":
                    self.columns = toks
                continue
            vals = []
            for t in s.split():
                try:
                    vals.append(float(strip_group(t)))
                except ValueError:
                    vals.append(float("nan"))
            self.rows.append(vals)
            new += 1
        return new

    def column(self, name: str) -> np.ndarray:
        if self.columns is None or name not in self.columns:
            raise KeyError(f"{self.path}: no column {name!r} (header {self.columns})")
        i = self.columns.index(name)
        return np.array([r[i] if i < len(r) else np.nan for r in self.rows], dtype=float)

    def times(self) -> np.ndarray:
        return np.array([r[0] for r in self.rows], dtype=float)


def strip_group(tok: str) -> str:
    """'(total_x' -> 'total_x', 'total_z)' -> 'total_z', 'sum(phi)' unchanged (v1912 vector groups)."""
    while tok.startswith("(") and tok.count("(") > tok.count(")"):
        tok = tok[1:]
    while tok.endswith(")") and tok.count(")") > tok.count("("):
        tok = tok[:-1]
    return tok


def fo_file(case_dir: Path, fo: str, fname: str) -> Path:
    """postProcessing/<fo>/<startTime>/<fname> (the newest start-time folder)."""
    base = case_dir / "postProcessing" / fo
    if base.is_dir():
        dirs = sorted((d for d in base.iterdir() if d.is_dir()), key=lambda d: time_value(d.name))
        if dirs:
            return dirs[-1] / fname
    return base / "0" / fname


class CaseReader:
    """All monitored series of a running or finished case, aligned on iteration number."""

    def __init__(self, case_dir: str | Path, scale: float = 1.0):
        self.case_dir = Path(case_dir)
        self.scale = scale
        self.files: dict[tuple[str, str], DatFile] = {}

    def _file(self, fo: str, fname: str) -> DatFile:
        key = (fo, fname)
        f = self.files.get(key)
        if f is None or not f.path.is_file():
            path = fo_file(self.case_dir, fo, fname)
            if f is None or path != f.path:
                f = DatFile(path)
                self.files[key] = f
        return f

    def update(self) -> None:
        for fo, fname, _, _ in SERIES.values():
            self._file(fo, fname)
        self._file("solverInfo", "solverInfo.dat")
        for f in self.files.values():
            f.update()

    def series(self) -> dict[str, np.ndarray]:
        """Iteration-aligned arrays: 'iteration' + SERIES names (flows with sign: in > 0, out > 0)."""
        cols, times = {}, {}
        for name, (fo, fname, col, sign) in SERIES.items():
            f = self._file(fo, fname)
            try:
                cols[name] = sign * f.column(col)
                times[name] = f.times()
            except KeyError:
                if name in REQUIRED:
                    return {}
        n = min(len(v) for v in cols.values()) if cols else 0
        out = {"iteration": times["flow_in"][:n] if n else np.array([])}
        for name, v in cols.items():
            out[name] = v[:n]
        return out

    def residuals(self) -> dict[str, float]:
        f = self._file("solverInfo", "solverInfo.dat")
        out = {}
        if f.columns and f.rows:
            last = f.rows[-1]
            for i, c in enumerate(f.columns):
                if c.endswith("_initial") and i < len(last):
                    out[c[: -len("_initial")]] = last[i]
        return out


def final_residuals(reader: "CaseReader") -> dict:
    """``residual_p``, ``residual_U`` and all ``residuals`` (initial ones of the last iteration or time
    step) of a run, for its solve.json.  U: the (r, z) components (Ux, Uz); the tangential Uy of a
    wedge is ~0 and its normalised residual is noise."""
    res = reader.residuals()
    res_u = [v for k, v in res.items() if k in ("Ux", "Uz")] or [v for k, v in res.items() if k.startswith("U")]
    return {"residual_p": res.get("p", float("nan")), "residual_U": max(res_u) if res_u else float("nan"),
            "residuals": res}


def request_stop(case_dir: str | Path) -> None:
    """Set ``stopAt writeNow`` in the case's controlDict (simpleFoam re-reads it and stops cleanly)."""
    path = Path(case_dir) / "system" / "controlDict"
    text = path.read_text()
    new = re.sub(r"\bstopAt\s+\w+\s*;", "stopAt writeNow;", text, count=1)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(new)
    tmp.replace(path)


@dataclass
class MonitorEnd:
    """How a monitored solver run ended (:func:`monitor`)."""
    stop_requested: bool = False  # the monitor asked the solver to write and stop (stopAt writeNow)
    killed: bool = False  # terminated: a failing verdict, or a stop not honoured within STOP_GRACE
    timed_out: bool = False  # the wall-clock limit asked for the stop
    failure: "Verdict | None" = None  # the failing verdict that ended it


def monitor(proc, case_dir: str | Path, reader: "CaseReader", decide, timeout: float = 0.0) -> MonitorEnd:
    """Poll a running solver (``proc`` from :func:`valvelut.pipeline.foam.popen`) until it exits: every
    ``POLL`` s read its .dat files and call ``decide(series)``, which returns None (go on), "stop"
    (ask it to write its fields and stop: ``stopAt writeNow``) or a failing :class:`valvelut.pipeline.stoprules.Verdict`
    (terminate it).  A stop not honoured within ``STOP_GRACE`` s is enforced by terminating;
    ``timeout`` > 0 s of wall clock asks for the stop as well.  The one polling loop of both stop
    rules (:func:`valvelut.pipeline.runner.run_window`, :func:`valvelut.pipeline.runner.run_case`)."""
    end = MonitorEnd()
    t0 = time.time()
    asked = None
    try:
        while proc.poll() is None:
            time.sleep(POLL)
            reader.update()
            if asked is not None:
                if time.time() - asked > STOP_GRACE:
                    proc.terminate()
                    end.killed = True
                continue
            if timeout and time.time() - t0 > timeout:
                end.timed_out = True
                request_stop(case_dir)
                asked, end.stop_requested = time.time(), True
                continue
            s = reader.series()
            if not s:
                continue
            act = decide(s)
            if act == "stop":
                request_stop(case_dir)
                asked, end.stop_requested = time.time(), True
            elif isinstance(act, Verdict):
                end.failure = act
                proc.terminate()
                end.killed = True
                break
    finally:
        foam.finish(proc)
        if end.killed or proc.returncode != 0:
            # a solver terminated (or crashed) while writing leaves a half-written time folder
            drop_incomplete_times(case_dir)
    return end


END_DIVIDER = b"// " + b"*" * 73 + b" //"


def drop_incomplete_times(case_dir: str | Path) -> list[Path]:
    """Remove the solution time folders (> 0) of ``case_dir`` and of its ``processor*`` folders that
    a solver stopped mid-write left incomplete: one without a field file of the case's initial
    folder ``0`` (the fields the case solves for), or with a field file that lacks OpenFOAM's closing
    divider (cut off).  Returns the removed folders (readers would otherwise fail on them, or worse,
    start another case from a truncated field)."""
    case_dir = Path(case_dir)
    removed = []
    for root in [case_dir, *sorted(case_dir.glob("processor*"))]:
        zero = root / "0"
        if not zero.is_dir():
            continue
        need = [f.name for f in zero.iterdir() if f.is_file() and not f.name.endswith(".orig")]
        for t in solution_times(root):
            if not all(field_complete(t, name) for name in need):
                shutil.rmtree(t)
                removed.append(t)
    return removed


def field_complete(time_dir: Path, name: str) -> bool:
    f = time_dir / name
    if not f.is_file():
        return (time_dir / (name + ".gz")).is_file()  # compressed: present is all that is checked
    with open(f, "rb") as fh:
        fh.seek(max(0, f.stat().st_size - 400))
        return END_DIVIDER in fh.read()


def keep_solution(case_dir: str | Path, iteration: int | None = None) -> Path | None:
    """Leave one solution time folder in ``case_dir``: the one of ``iteration`` if it was written,
    else the latest; returns it (None when there is none)."""
    times = solution_times(Path(case_dir))
    if not times:
        return None
    chosen = times[-1]
    if iteration is not None:
        exact = [t for t in times if abs(float(t.name) - iteration) < 1e-9]
        if exact:
            chosen = exact[0]
    for t in times:
        if t != chosen:
            shutil.rmtree(t)
    return chosen


def last_log_time(log: Path) -> int:
    try:
        with open(log, "rb") as fh:
            fh.seek(max(0, Path(log).stat().st_size - 20000))
            tail = fh.read().decode(errors="replace")
    except OSError:
        return 0
    times = re.findall(r"^Time = ([0-9.eE+-]+)\s*$", tail, flags=re.M)
    return int(float(times[-1])) if times else 0


def cpu_time(case_dir: str | Path, app: str = "simpleFoam") -> float:
    """CPU seconds of the solver (the last ``ExecutionTime`` in its log; per rank for MPI runs)."""
    try:
        text = (Path(case_dir) / f"log.{app}").read_text(errors="replace")
    except OSError:
        return float("nan")
    m = re.findall(r"ExecutionTime = ([0-9.eE+-]+) s", text)
    return float(m[-1]) if m else float("nan")
