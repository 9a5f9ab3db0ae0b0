"""The on-board relay (Raspberry Pi): the Arduino's serial port <-> the PC over TCP.

It forwards, it never decides: host frames go to the MCU whole (split at the ``0x00``
delimiter, so nothing the relay adds can land inside one), MCU bytes go to the PC as they
come.  The only frame it ever writes itself is the safe state — zero duty, drivers
disabled — when the PC link drops (connection closed or reset, or silent for
``pc_timeout_s``) and when it stops.  The MCU's own watchdog would zero the motors 50 ms
later anyway; the relay does not wait for it.
"""

from __future__ import annotations

import select
import socket
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

from .protocol import Command, encode
from .transport import LinkError, SerialTransport, TcpTransport

__all__ = ["RelayStats", "run_relay"]

_ZERO = Command((0, 0, 0, 0), (0, 0, 0, 0), False)


@dataclass
class RelayStats:
    """What the relay did."""

    frames_to_mcu: int = 0
    bytes_to_pc: int = 0
    connections: int = 0
    link_drops: int = 0
    zero_commands: int = 0
    ended: str = ""


def run_relay(
    serial: SerialTransport,
    listen: tuple[str, int],
    stop: threading.Event,
    *,
    pc_timeout_s: float = 0.1,
    connect_grace_s: float = 10.0,
    log: Callable[[str], None] = lambda _msg: None,
    ready: Callable[[tuple[str, int]], None] | None = None,
) -> RelayStats:
    """Bridge ``serial`` and one TCP client at a time until ``stop`` is set.

    Parameters
    ----------
    serial : SerialTransport
        The MCU's port (or a pty from ``imrac virtual-device``).
    listen : (host, port)
        Where the PC connects (port 0: any free port, reported to ``ready``).
    stop : threading.Event
        Set by SIGTERM/SIGINT.
    pc_timeout_s : float
        Silence from the PC (once it has sent its first byte) after which its link counts as
        dropped.
    connect_grace_s : float
        Longest wait for a connected PC's first byte (it may still be starting up).
    log : callable
        One line per connection event.
    ready : callable, optional
        Called with the bound address once listening.
    """
    stats = RelayStats()
    seq = 0x8000  # the relay's own frames are recognisable in the MCU's ack_seq

    def zero(reason: str) -> None:
        nonlocal seq
        try:
            serial.write(encode(_ZERO, seq))
            stats.zero_commands += 1
        except LinkError:
            pass
        seq = 0x8000 | ((seq + 1) & 0x7FFF)
        log(f"relay: {reason}: motors zeroed")

    server = socket.create_server(listen, reuse_port=False)
    server.setblocking(False)
    addr = server.getsockname()[:2]
    log(f"relay: listening on {addr[0]}:{addr[1]}, serial {serial.description}")
    if ready is not None:
        ready((str(addr[0]), int(addr[1])))
    client: TcpTransport | None = None
    pending = bytearray()
    last_pc = 0.0
    talking = False  # the silence timeout runs from the PC's first byte

    def drop(reason: str) -> None:
        nonlocal client
        if client is not None:
            client.close()
            client = None
        pending.clear()
        stats.link_drops += 1
        zero(f"PC link lost ({reason})")

    try:
        while not stop.is_set():
            fds: list[int] = [server.fileno(), serial.fileno()]
            if client is not None:
                fds.append(client.fileno())
            try:
                ready_fds, _, _ = select.select(fds, [], [], 0.01)
            except InterruptedError:
                continue
            now = time.monotonic()
            if server.fileno() in ready_fds:
                try:
                    sock, peer = server.accept()
                except BlockingIOError:
                    sock = None
                if sock is not None:
                    if client is None:
                        client = TcpTransport.from_socket(sock, f"tcp://{peer[0]}:{peer[1]}")
                        stats.connections += 1
                        last_pc = now
                        talking = False
                        log(f"relay: PC connected from {peer[0]}:{peer[1]}")
                    else:  # one controller at a time
                        sock.close()
                        log(f"relay: refused a second PC from {peer[0]}:{peer[1]}")
            if serial.fileno() in ready_fds:
                try:
                    data = serial.read(0.0)
                except LinkError as exc:
                    stats.ended = f"serial lost: {exc}"
                    log(f"relay: {stats.ended}")
                    break
                if data and client is not None:
                    try:
                        client.write(data)
                        stats.bytes_to_pc += len(data)
                    except LinkError as exc:
                        drop(str(exc))
            if client is not None and client.fileno() in ready_fds:
                try:
                    data = client.read(0.0)
                except LinkError as exc:
                    drop(str(exc))
                    continue
                if data:
                    last_pc = now
                    talking = True
                    pending += data
                    end = pending.rfind(b"\x00")
                    if end >= 0:
                        whole = bytes(pending[: end + 1])
                        del pending[: end + 1]
                        try:
                            serial.write(whole)
                        except LinkError as exc:
                            stats.ended = f"serial lost: {exc}"
                            log(f"relay: {stats.ended}")
                            break
                        stats.frames_to_mcu += whole.count(b"\x00")
                    if len(pending) > 4096:  # a PC sending garbage without delimiters
                        pending.clear()
            if client is not None and talking and now - last_pc > pc_timeout_s:
                drop(f"silent for {pc_timeout_s * 1e3:.0f} ms")
            elif client is not None and not talking and now - last_pc > connect_grace_s:
                drop(f"connected but silent for {connect_grace_s:g} s")
    finally:
        if client is not None:
            client.close()
        zero("relay stopping")
        server.close()
        if not stats.ended:
            stats.ended = "stopped"
    return stats
