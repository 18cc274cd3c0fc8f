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
