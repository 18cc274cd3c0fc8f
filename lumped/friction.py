"""Borello dry-friction logic (seed paper eq. (6)) with true stick, no smoothing.

    FF = h              if v = 0 and |h| <= FS     (stick: friction balances the active force)
    FF = FS sgn(h)      if v = 0 and |h| >  FS     (breakaway instant)
    FF = FD sgn(v)      if v != 0                  (slip)

h is the active force (everything but friction and stop reactions) [N], v the velocity [m/s],
FS the static and FD the dynamic friction force [N].  The hybrid simulator
(``valvelut.lumped.transient.simulate``) uses :func:`stays` to decide, at v = 0, whether the poppet
sticks (or stays at a stop), and :func:`breakaway_sign` for the direction it slides off; the
thrust-regulator paper's eq. (19) is the same logic.

At a stop the stop reaction adds to friction: at the seat (``where="lo"``) the poppet stays
while h <= FS (h < 0 is carried by the seat), at the upper stop (``"hi"``) while h >= -FS.
"""
from __future__ import annotations

import math

STICK = 0
SLIDE = 1
REST_LO = 2  # resting on the seat
REST_HI = 3  # resting on the upper stop

MODE_NAMES = {STICK: "stick", SLIDE: "slide", REST_LO: "rest_seat", REST_HI: "rest_max"}


def borello(h: float, v: float, fs: float, fd: float) -> float:
    """Friction force FF of eq. (6) [N] (it acts as -FF on the poppet)."""
    if v != 0.0:
        return fd * math.copysign(1.0, v)
    if abs(h) <= fs:
        return h
    return fs * math.copysign(1.0, h)


def stays(h: float, fs: float, where: str | None = None) -> bool:
    """True if a poppet at rest (v = 0) with active force h stays put (stick or at a stop)."""
    if where == "lo":
        return h <= fs
    if where == "hi":
        return h >= -fs
    return abs(h) <= fs


def breakaway_sign(h: float) -> float:
    """Direction (+1 opening, -1 closing) in which a released poppet starts to slide."""
    return 1.0 if h > 0 else -1.0
