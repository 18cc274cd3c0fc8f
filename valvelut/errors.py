"""User-facing errors: a small hierarchy, every message one line.

Every error a user can cause is raised as a :class:`ValveLutError` subclass with a one-line
message that names the offending key/column/file and value; the CLI (``valvelut/cli.py``
``main``) prints it on stderr without a traceback and exits with the class's ``exit_code``:

- :class:`ConfigError` (2): a bad valve file, ``--set`` item, key, value or command-line option;
- :class:`DataFileError` (2): a data file (measured CSV, LUT, JSON point/study file, case folder)
  missing, unreadable or of the wrong kind;
- :class:`OutOfTableError` (2): a LUT query outside the tabulated range;
- :class:`CaseFailedError` (3): a computation failed (a CFD case diverged or crashed, a mesh failed
  its checks, a solver did not converge): not the user's fault, but no result either.

A plain :class:`ValveLutError` (2) is any other error the user caused (e.g. a busy work folder).
``except ValveLutError`` catches all of them.
"""
from __future__ import annotations

from typing import Any

EXIT_USER = 2  # exit status of an error the user caused
EXIT_FAILED = 3  # exit status of a computation that failed


class ValveLutError(ValueError):
    """An error the user can act on; its message is one line."""

    exit_code = EXIT_USER

    def __init__(self, msg: str):
        super().__init__(" ".join(str(msg).split()))


class ConfigError(ValveLutError):
    """A bad valve file, ``--set`` item, parameter key or value, or command-line option value."""


class DataFileError(ValveLutError):
    """A data file (measured CSV, LUT, JSON, case folder) missing, unreadable or not what it should be."""


class OutOfTableError(ValveLutError):
    """A LUT query outside the tabulated range."""


class CaseFailedError(ValveLutError):
    """A computation failed: an OpenFOAM case diverged, crashed or never settled, a mesh failed its
    checks, a solver did not converge.  Not a user error: exit status 3."""

    exit_code = EXIT_FAILED


def config_error_line(exc: BaseException, what: str = "config") -> str:
    """One line for a JSON-schema validation error, naming the key and the bad value.

    ``exc`` is a ``jsonschema.ValidationError`` or an exception raised while handling one (as
    ``snakemake.utils.validate`` raises it); anything else gives ``str(exc)`` on one line.
    """
    err: Any = exc  # a jsonschema.ValidationError once found (duck-typed: no jsonschema import here)
    while err is not None and not hasattr(err, "validator"):
        err = err.__cause__ or err.__context__
    if err is None:
        return " ".join(str(exc).split())
    key = "".join(f"[{p}]" if isinstance(p, int) else (f".{p}" if i else str(p))
                  for i, p in enumerate(err.absolute_path))
    if err.validator == "additionalProperties" and isinstance(err.instance, dict):
        allowed = list(err.schema.get("properties", {}))
        unknown = [k for k in err.instance if k not in allowed]
        where = f"{what} {key}" if key else what
        return f"{where}: unknown key {', '.join(map(repr, unknown))} (allowed: {', '.join(allowed)})"
    text = err.message
    if err.validator in ("anyOf", "oneOf") and isinstance(err.schema, dict) and err.schema.get("description"):
        text = f"{err.instance!r} is not {err.schema['description']}"
    msg = f"{what} {key}: {text}" if key else f"{what}: {text}"
    return " ".join(msg.split())
