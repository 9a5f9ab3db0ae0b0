"""``--device`` strings and ``HOST:PORT`` addresses, parsed with the standard library alone
(the Raspberry Pi relay, ``imrac relay``, needs them without numpy).

:mod:`imrac.hw.device` re-exports them with the :class:`~imrac.hw.device.Device` they open.
"""

from __future__ import annotations

from ..errors import InputError
from .transport import DEFAULT_BAUD

__all__ = ["DeviceSpecError", "parse_device_spec", "parse_host_port"]


class DeviceSpecError(InputError):
    """A ``--device`` string that names no device."""


def parse_host_port(text: str, *, lowest_port: int = 1, form: str = "HOST:PORT") -> tuple[str, int]:
    """``HOST:PORT`` (IPv6 hosts in brackets) as ``(host, port)``; ValueError saying what is
    wrong (``form``: how the expected syntax is named).  ``lowest_port=0`` admits port 0
    (listen on any free port)."""
    host, colon, port_s = text.rpartition(":")
    if not colon or not host:
        raise ValueError(f"expected {form}, got {text!r}")
    try:
        port = int(port_s)
    except ValueError:
        raise ValueError(f"port {port_s!r} is not an integer") from None
    if not lowest_port <= port < 65536:
        raise ValueError(f"port must be in {lowest_port}..65535, got {port}")
    return host.strip("[]"), port


def parse_device_spec(spec: str) -> tuple[str, dict[str, object]]:
    """``"virtual"`` / ``"virtual:amiri2019"`` / ``"serial:PORT[@BAUD]"`` / ``"tcp://HOST:PORT"``.

    Returns
    -------
    kind : {"virtual", "serial", "tcp"}
    options : dict
        ``family`` (virtual), ``port`` and ``baud`` (serial), ``host`` and ``port`` (tcp).

    Examples
    --------
    >>> parse_device_spec("serial:/dev/ttyACM0@115200")
    ('serial', {'port': '/dev/ttyACM0', 'baud': 115200})
    >>> parse_device_spec("tcp://192.168.4.1:5000")
    ('tcp', {'host': '192.168.4.1', 'port': 5000})
    """
    s = spec.strip()
    if s == "virtual" or s.startswith("virtual:"):
        family = s.partition(":")[2] or "amiri2023"
        if family not in ("amiri2023", "amiri2019"):
            raise DeviceSpecError(
                f"device {spec!r}: unknown virtual family {family!r} (amiri2023|amiri2019)"
            )
        return "virtual", {"family": family}
    if s.startswith("serial:"):
        rest = s[len("serial:") :]
        port, at, baud_s = rest.rpartition("@") if "@" in rest else (rest, "", "")
        if not port:
            raise DeviceSpecError(f"device {spec!r}: serial needs a port, e.g. serial:/dev/ttyACM0")
        baud = DEFAULT_BAUD
        if at:
            try:
                baud = int(baud_s)
            except ValueError:
                raise DeviceSpecError(
                    f"device {spec!r}: baud {baud_s!r} is not an integer"
                ) from None
            if baud <= 0:
                raise DeviceSpecError(f"device {spec!r}: baud must be positive")
        return "serial", {"port": port, "baud": baud}
    if s.startswith("tcp://"):
        try:
            host, tcp_port = parse_host_port(s[len("tcp://") :], form="tcp://HOST:PORT")
        except ValueError as exc:
            raise DeviceSpecError(f"device {spec!r}: {exc}") from None
        return "tcp", {"host": host, "port": tcp_port}
    raise DeviceSpecError(
        f"unknown device {spec!r}: expected virtual, serial:PORT[@BAUD] or tcp://HOST:PORT"
    )
