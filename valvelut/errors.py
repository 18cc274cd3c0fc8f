"""User-facing errors.

Every error a user can cause (bad key, bad value, bad file, query outside a
table, a diverged CFD case) is raised as :class:`ValveLutError` with a one-line
message that names the offending key/column/file and value.  The CLI prints it
on stderr and exits with status 2, without a traceback.
"""
from __future__ import annotations


class ValveLutError(ValueError):
    """An error caused by user input; its message is one line."""

    def __init__(self, msg: str):
        super().__init__(" ".join(str(msg).split()))


class OutOfTableError(ValveLutError):
    """A LUT query outside the tabulated range."""


class CaseFailedError(ValveLutError):
    """An OpenFOAM case failed (diverged, crashed, or never settled)."""


def config_error_line(exc: BaseException, what: str = "config") -> str:
    """One line for a JSON-schema validation error, naming the key and the bad value.

    ``exc`` is a ``jsonschema.ValidationError`` or an exception raised while handling one (as
    ``snakemake.utils.validate`` raises it); anything else gives ``str(exc)`` on one line.
    """
    err = exc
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
