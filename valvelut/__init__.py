"""valvelut: valve geometry -> OpenFOAM look-up tables -> lumped poppet model -> closed loop with data.

The public Python API (provisional until the subsystem-network model lands) is re-exported here
from :mod:`valvelut.api` and imported on first use, so ``import valvelut`` and the CLI stay fast::

    import valvelut as vl
    lut = vl.open_lut()
    ch = vl.characteristic(vl.load_valve(), lut, q=[20 / 6e4])
"""
from __future__ import annotations

from typing import Any

__version__ = "0.1.0"

_API = ("LookupTable", "ValveDefinition", "open_lut", "load_valve", "force_model", "characteristic",
        "transient", "closed_loop", "LoopResult", "Valve", "Step", "Ramp", "Constant", "PiecewiseLinear")
__all__ = ["__version__", *_API]


def __getattr__(name: str) -> Any:
    if name in _API:
        from . import api

        return getattr(api, name)
    raise AttributeError(f"module 'valvelut' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_API))
