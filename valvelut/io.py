"""Atomic file output: write to a temporary file beside the target, then ``os.replace``.

A reader (or a rerun after ``kill -9``) sees either the old file or the complete new one, never
a half-written file; on an error the temporary file is removed and the target is left as it was.
Use it for every user-facing output (LUTs, reports, exports, CSV, PNG)::

    from valvelut.io import atomic_path, atomic_write

    atomic_write("out.csv", text)             # str (UTF-8) or bytes
    with atomic_path("fig.png") as tmp:       # tmp keeps the suffix, so savefig picks PNG
        fig.savefig(tmp)

Output options of the commands (``--out``, ``-o``, ``--report``, ``--summary``, ``--plot``, ``--plots``)
are checked BEFORE any work, with one rule for all of them::

    check_output_file("--out", path, (".csv",))   # a file: not a folder, no trailing slash, known suffix
    check_output_dir("--plots", path)             # a folder: not an existing file
    check_outputs(args, {"--report": (".json",)}, ("--plots",))   # several options of one command

A file option naming an existing folder or ending with '/' is refused ("--out: x/ is a folder; give a
file name (.csv)"), as is a suffix the command does not write; missing parent folders are created
when the file is written; an ancestor that is a file, or a folder without write permission, is
refused.  Both raise :class:`valvelut.errors.ConfigError` (one line, exit 2) and create nothing.
"""
from __future__ import annotations

import contextlib
import json
import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from .errors import ConfigError, DataFileError


def temp_name(path: str | Path) -> Path:
    """The temporary file for ``path``: hidden, same folder and suffix, unique per process."""
    path = Path(path)
    return path.with_name(f".{path.stem}.tmp{os.getpid()}{path.suffix}")


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path to write; on success it replaces ``path``, on an error it is removed."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = temp_name(path)
    try:
        yield tmp
        if not tmp.exists():
            raise FileNotFoundError(f"{tmp}: nothing was written for {path}")
        os.replace(tmp, path)
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()


def _check_parent(option: str, path: Path) -> None:
    """The first existing ancestor of ``path`` must be a writable folder."""
    anc = path.parent if str(path.parent) else Path(".")
    while not anc.exists() and anc != anc.parent:
        anc = anc.parent
    if anc.exists() and not anc.is_dir():
        raise ConfigError(f"{option}: {anc} is a file, not a folder, so {path} cannot be written")
    if anc.exists() and not os.access(anc, os.W_OK | os.X_OK):
        raise ConfigError(f"{option}: no permission to write in {anc}")


def check_output_file(option: str, path: str | Path | None, suffixes: tuple[str, ...] | list[str]) -> Path | None:
    """Check an output FILE option before any work (see module doc); ``None`` (option not given) passes.

    ``suffixes``: the extensions the command writes (lower case, with the dot: ``(".csv", ".h5")``)."""
    if path is None:
        return None
    text = str(path)
    want = "/".join(suffixes)
    if not text.strip():
        raise ConfigError(f"{option}: empty file name; give a file name ({want})")
    p = Path(text)
    if text.endswith(("/", os.sep)) or p.is_dir():
        raise ConfigError(f"{option}: {text} is a folder; give a file name ({want})")
    suf = p.suffix.lower()
    if suf not in suffixes:
        got = f"extension {p.suffix!r}" if suf else "no extension"
        raise ConfigError(f"{option}: {text} has {got}; this command writes {', '.join(suffixes)}")
    _check_parent(option, p)
    return p


def check_output_dir(option: str, path: str | Path | None) -> Path | None:
    """Check an output FOLDER option before any work (see module doc); ``None`` passes.  The folder
    (and its parents) may not exist yet: the command creates it when it writes."""
    if path is None:
        return None
    text = str(path)
    if not text.strip():
        raise ConfigError(f"{option}: empty folder name")
    p = Path(text)
    if p.exists() and not p.is_dir():
        raise ConfigError(f"{option}: {text} is a file; give a folder (it is created if missing)")
    _check_parent(option, p / "x")
    return p


def check_outputs(args, files: dict | None = None, dirs: tuple[str, ...] | list[str] = ()) -> None:
    """Check a command's output options before any work: ``files`` maps option -> suffixes
    (:func:`check_output_file`), ``dirs`` lists folder options (:func:`check_output_dir`); the values are
    read from ``args`` (argparse: ``--write-valve`` -> ``args.write_valve``)."""
    def value(option):
        return getattr(args, option.lstrip("-").replace("-", "_"), None)

    for option, suffixes in (files or {}).items():
        check_output_file(option, value(option), suffixes)
    for option in dirs:
        check_output_dir(option, value(option))


def atomic_write(path: str | Path, data: str | bytes, encoding: str = "utf-8") -> Path:
    """Write ``data`` (text or bytes) to ``path`` atomically (flushed to disk before the rename)."""
    path = Path(path)
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(data.encode(encoding) if isinstance(data, str) else data)
            fh.flush()
            os.fsync(fh.fileno())
    return path


def json_default(obj: Any) -> Any:
    """``json.dumps(default=...)`` for numpy scalars/arrays and paths."""
    import numpy as np

    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


def write_json(path: str | Path, data: Any) -> Path:
    """Write ``data`` as indented, key-sorted JSON, atomically."""
    return atomic_write(path, json.dumps(data, indent=2, sort_keys=True, default=json_default) + "\n")


def read_text(path: str | Path, what: str = "data file") -> str:
    """The text of a UTF-8 file (a BOM allowed); missing or not UTF-8 is one DataFileError line."""
    path = Path(path)
    if not path.is_file():
        raise DataFileError(f"{path}: {what} not found")
    try:
        return path.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError as exc:
        raise DataFileError(f"{path}: not a UTF-8 text file ({exc.reason} at byte {exc.start})") from None


def read_json(path: str | Path, what: str = "JSON file") -> Any:
    """Read a JSON file; a missing or malformed file is a one-line DataFileError naming it."""
    path = Path(path)
    if not path.is_file():
        raise DataFileError(f"{path}: {what} not found")
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise DataFileError(f"{path}: malformed {what} ({exc})") from None
