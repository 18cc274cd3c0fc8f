"""Old import path of the transient simulator, kept for callers outside the lumped core.

The former ``valvelut.lumped.dynamics`` is split (issue 20): the poppet's force balance is
``valvelut.lumped.balance``, the inlet capacity, leakage and bypass ``valvelut.lumped.hydraulics``,
the seed paper's scheme ``valvelut.lumped.pseudo`` and the hybrid transients
``valvelut.lumped.transient``.  New code imports those; this module only re-exports their public
names for ``valvelut.lumped.loop`` and ``tests/test_loop_time.py`` until they are pointed at
``valvelut.lumped.transient``.
"""
from __future__ import annotations

from .hydraulics import bulk_modulus
from .pseudo import pseudo_dynamic
from .transient import Transient, simulate

__all__ = ["Transient", "bulk_modulus", "pseudo_dynamic", "simulate"]
