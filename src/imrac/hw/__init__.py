"""Hardware link: the host <-> microcontroller wire protocol (:mod:`imrac.hw.protocol`), the
firmware's behaviour as a model (:mod:`imrac.hw.firmware_model`) and the virtual exoskeleton
behind the protocol (:mod:`imrac.hw.virtual`).

The two names below are imported on first use (PEP 562): the relay (:mod:`imrac.hw.relay`),
the protocol and the transports run with the standard library alone (+ pyserial), as on a
Raspberry Pi without numpy.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from .firmware_model import FirmwareModel
    from .virtual import VirtualExoskeleton

__all__ = ["FirmwareModel", "VirtualExoskeleton"]

_LAZY = {"FirmwareModel": "firmware_model", "VirtualExoskeleton": "virtual"}


# Hidden from type checkers: they see the imports above, and an unknown name stays an error.
if not TYPE_CHECKING:

    def __getattr__(name: str) -> Any:
        sub = _LAZY.get(name)
        if sub is None:
            raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(f".{sub}", __name__), name)
        globals()[name] = value
        return value


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})
