"""Hardware link: the host <-> microcontroller wire protocol (:mod:`imrac.hw.protocol`), the
firmware's behaviour as a model (:mod:`imrac.hw.firmware_model`) and the virtual exoskeleton
behind the protocol (:mod:`imrac.hw.virtual`).

What the command line, the clinic and the runtime use of it is named below and imported on
first use (PEP 562): the relay (:mod:`imrac.hw.relay`), the device strings
(:mod:`imrac.hw.spec`), the protocol and the transports run with the standard library alone
(+ pyserial), as on a Raspberry Pi without numpy.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from .avr import CATCH_UP_CYCLES, AvrHarness, FirmwareInTheLoop, HarnessError
    from .device import Device, open_device
    from .firmware_model import FirmwareModel
    from .protocol import JOINTS
    from .relay import RelayStats, run_relay
    from .serve import FaultInjection, PtyDevice, open_pty
    from .spec import DeviceSpecError, parse_device_spec, parse_host_port
    from .transport import LinkError, SerialTransport, port_in_use
    from .virtual import VirtualExoskeleton

__all__ = [
    "CATCH_UP_CYCLES",
    "JOINTS",
    "AvrHarness",
    "Device",
    "DeviceSpecError",
    "FaultInjection",
    "FirmwareInTheLoop",
    "FirmwareModel",
    "HarnessError",
    "LinkError",
    "PtyDevice",
    "RelayStats",
    "SerialTransport",
    "VirtualExoskeleton",
    "open_device",
    "open_pty",
    "parse_device_spec",
    "parse_host_port",
    "port_in_use",
    "run_relay",
]

# name -> the module it lives in, imported on first use of the name.
_LAZY = {
    "AvrHarness": "avr",
    "CATCH_UP_CYCLES": "avr",
    "Device": "device",
    "DeviceSpecError": "spec",
    "FaultInjection": "serve",
    "FirmwareInTheLoop": "avr",
    "FirmwareModel": "firmware_model",
    "HarnessError": "avr",
    "JOINTS": "protocol",
    "LinkError": "transport",
    "PtyDevice": "serve",
    "RelayStats": "relay",
    "SerialTransport": "transport",
    "VirtualExoskeleton": "virtual",
    "open_device": "device",
    "open_pty": "serve",
    "parse_device_spec": "spec",
    "parse_host_port": "spec",
    "port_in_use": "transport",
    "run_relay": "relay",
}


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
