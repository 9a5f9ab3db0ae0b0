"""Wire protocol between the host and the exoskeleton's microcontroller (Arduino Mega 2560).

A frame on the wire is ``COBS(version | type | seq | payload | crc16) 0x00``:

- ``version`` (u8) is :data:`VERSION`; ``type`` (u8) is a :class:`MsgType`; ``seq`` (u16,
  little-endian) is the sender's sequence number;
- ``crc16`` (u16, little-endian) is CRC-16/X-25, the HDLC/PPP FCS-16 of RFC 1662 (:func:`crc16`),
  over ``version`` up to the end of the payload; it reads bits LSB first, in the UART's order,
  so it detects every error burst of up to 16 line bits in the unstuffed frame (see
  :func:`crc16` for the limit that stuffing sets);
- the whole is COBS-stuffed (:func:`cobs_encode`) so that ``0x00`` only ever delimits frames.

Host → MCU: :class:`Command` (duty and direction per motor, enable flag) and :class:`Heartbeat`.
MCU → host: :class:`Status` (timestamp, encoder counts, fault flags, applied command).
Simulated device → host: :class:`Tick` (its simulated time; a real MCU never sends it). The
layout is specified in ``docs/protocol.md``; ``firmware/imrac_exo/protocol.cpp`` is the C++
twin of this module, and both are checked against ``tests/vectors/protocol_vectors.json``.

Examples
--------
>>> frame = encode(Heartbeat(), seq=7)
>>> frame.hex()
'0401020703d51800'
>>> decode(frame)
Packet(seq=7, message=Heartbeat())
"""

from __future__ import annotations

import binascii
import struct
from dataclasses import dataclass
from enum import IntEnum, IntFlag, StrEnum
from typing import Final, TypeAlias, TypeVar

from ..errors import DeviceError

__all__ = [
    "HEADER_LEN",
    "JOINTS",
    "MAX_FRAME_LEN",
    "NUM_MOTORS",
    "VERSION",
    "Command",
    "ErrorKind",
    "Fault",
    "FrameReader",
    "Heartbeat",
    "Message",
    "MsgType",
    "Packet",
    "ProtocolError",
    "Status",
    "Tick",
    "cobs_decode",
    "cobs_encode",
    "crc16",
    "decode",
    "encode",
    "frame_len",
]

VERSION: Final = 1
"""Protocol version carried in every frame; a receiver rejects any other value."""

NUM_MOTORS: Final = 4
"""Motors (and encoders), in the order of :data:`JOINTS`."""

JOINTS: Final = ("left_hip", "left_knee", "right_hip", "right_knee")
"""Joint order of every per-motor field."""

HEADER_LEN: Final = 4
"""``version | type | seq`` bytes before the payload."""

CRC_LEN: Final = 2

MAX_FRAME_LEN: Final = 64
"""Most stuffed bytes (delimiter excluded) a :class:`FrameReader` buffers before it discards the
frame as too long; the largest valid frame has 39."""

Quad: TypeAlias = tuple[int, int, int, int]


class MsgType(IntEnum):
    """Message type byte. Bit 7 set: MCU → host."""

    COMMAND = 0x01
    HEARTBEAT = 0x02
    STATUS = 0x81
    TICK = 0x82


class Fault(IntFlag):
    """Bits of :attr:`Status.faults`. Bits 5..15 are reserved (sent as zero, kept if received)."""

    WATCHDOG = 0x0001
    """No valid COMMAND within the watchdog timeout: outputs forced to zero duty."""
    ESTOP = 0x0002
    """E-stop input active: outputs forced to zero duty."""
    BAD_CRC = 0x0004
    """At least one frame with a bad CRC arrived since the previous STATUS."""
    BAD_FRAME = 0x0008
    """At least one frame failed for another reason (COBS, length, version, type, value)."""
    OVERCURRENT = 0x0010
    """Reserved for a current sensor; the current firmware never sets it."""


class ErrorKind(StrEnum):
    """Why a frame was rejected; the C++ codec uses the same classification, in this order."""

    COBS = "cobs"
    """Stuffing invalid: a zero byte inside the frame or a block running past its end."""
    LENGTH = "length"
    """Fewer than 6 bytes, a payload of the wrong length for its type, or a frame longer than
    :data:`MAX_FRAME_LEN`."""
    CRC = "crc"
    """CRC mismatch."""
    VERSION = "version"
    """Version byte is not :data:`VERSION`."""
    TYPE = "type"
    """Unknown message type."""
    VALUE = "value"
    """A field out of its domain: direction not 0/1, or a reserved COMMAND flag set."""


class ProtocolError(DeviceError, ValueError):
    """A received frame was rejected.

    Parameters
    ----------
    kind : ErrorKind
        Classification of the failure.
    detail : str
        Human-readable explanation.

    Attributes
    ----------
    kind : ErrorKind
        Classification of the failure.
    """

    def __init__(self, kind: ErrorKind, detail: str) -> None:
        super().__init__(f"{kind.value}: {detail}")
        self.kind = kind


def _quad(name: str, values: tuple[int, ...], lo: int, hi: int) -> None:
    if len(values) != NUM_MOTORS:
        raise ValueError(f"{name} needs {NUM_MOTORS} values, got {len(values)}")
    for v in values:
        if not isinstance(v, int) or isinstance(v, bool) or not lo <= v <= hi:
            raise ValueError(f"{name} values must be integers in [{lo}, {hi}], got {v!r}")


@dataclass(frozen=True, slots=True)
class Command:
    """Host → MCU: motor command for the four joints (type ``0x01``, 9-byte payload).

    Parameters
    ----------
    duty : tuple of 4 int
        PWM duty per motor, 0..255 (255 = full supply voltage).
    direction : tuple of 4 int
        Direction bit per motor: 0 = positive voltage, 1 = negative.
    enable : bool
        Flags bit 0. False disables the drivers: the MCU applies zero duty whatever ``duty``
        says (this is the protocol's DISABLE; there is no separate message).
    """

    duty: Quad
    direction: Quad
    enable: bool

    def __post_init__(self) -> None:
        _quad("duty", self.duty, 0, 255)
        _quad("direction", self.direction, 0, 1)


@dataclass(frozen=True, slots=True)
class Heartbeat:
    """Host → MCU: keep-alive and status poll without a new command (type ``0x02``, no payload).

    It does not refresh the motor watchdog; only a valid :class:`Command` does.
    """


@dataclass(frozen=True, slots=True)
class Status:
    """MCU → host: state report, sent once per valid host frame (type ``0x81``, 32-byte payload).

    Parameters
    ----------
    t_us : int
        MCU timestamp in microseconds (u32, wraps after about 71.6 minutes).
    ack_seq : int
        ``seq`` of the last valid host frame (u16); gives the round-trip latency.
    faults : int
        :class:`Fault` bits (u16).
    counts : tuple of 4 int
        Encoder counts per joint (i32).
    duty : tuple of 4 int
        Duty actually applied per motor, 0..255 (zero under any fault or when disabled).
    direction : tuple of 4 int
        Direction bit actually applied per motor.
    """

    t_us: int
    ack_seq: int
    faults: int
    counts: Quad
    duty: Quad
    direction: Quad

    def __post_init__(self) -> None:
        for name, v, hi in (("t_us", self.t_us, 2**32 - 1), ("ack_seq", self.ack_seq, 0xFFFF)):
            if not isinstance(v, int) or not 0 <= v <= hi:
                raise ValueError(f"{name} must be an integer in [0, {hi}], got {v!r}")
        if not isinstance(self.faults, int) or not 0 <= self.faults <= 0xFFFF:
            raise ValueError(f"faults must be an integer in [0, 65535], got {self.faults!r}")
        _quad("counts", self.counts, -(2**31), 2**31 - 1)
        _quad("duty", self.duty, 0, 255)
        _quad("direction", self.direction, 0, 1)


@dataclass(frozen=True, slots=True)
class Tick:
    """Simulated device → host: its simulated time after a lock-step period (type ``0x82``,
    14-byte payload).

    A simulated device (the virtual exoskeleton behind a pty, the emulated microcontroller)
    in lock-step mode advances its time by exactly one period per host frame it receives and
    then sends a TICK: the host's loop waits for it instead of a wall-clock deadline, so the
    plant never runs on while the host is descheduled.  Its arrival is how the host learns that
    the device runs on simulated time.  Real firmware never sends it (and refuses it as an
    unknown type if it ever receives one).

    Parameters
    ----------
    t_us : int
        The device's simulated time, µs since it started (u64: does not wrap).
    period_us : int
        Simulated time one host frame advances (u32), µs; the host's control period must match.
    ack_seq : int
        ``seq`` of the host frame whose period this TICK ends (u16): the host knows that every
        reply to the frames it sent so far has been sent once the TICK of its last one is in.
    """

    t_us: int
    period_us: int
    ack_seq: int

    def __post_init__(self) -> None:
        for name, v, hi in (
            ("t_us", self.t_us, 2**64 - 1), ("period_us", self.period_us, 2**32 - 1),
            ("ack_seq", self.ack_seq, 0xFFFF),
        ):  # fmt: skip
            if not isinstance(v, int) or isinstance(v, bool) or not 0 <= v <= hi:
                raise ValueError(f"{name} must be an integer in [0, {hi}], got {v!r}")


Message: TypeAlias = Command | Heartbeat | Status | Tick
_M = TypeVar("_M", Command, Status, Tick)


@dataclass(frozen=True, slots=True)
class Packet:
    """A decoded frame: the sender's sequence number and the message.

    Parameters
    ----------
    seq : int
        Sequence number, 0..65535.
    message : Command or Heartbeat or Status or Tick
        The message.
    """

    seq: int
    message: Message


_PAYLOAD_LEN: Final = {
    MsgType.COMMAND: 9, MsgType.HEARTBEAT: 0, MsgType.STATUS: 32, MsgType.TICK: 14,
}  # fmt: skip
_TICK = struct.Struct("<QIH")
_STATUS = struct.Struct("<IHH4i8B")
_COMMAND = struct.Struct("<9B")
_HEAD = struct.Struct("<BBH")


_REV8: Final = bytes(int(f"{i:08b}"[::-1], 2) for i in range(256))
"""``_REV8[b]``: byte ``b`` with its bits in reverse order."""


def crc16(data: bytes) -> int:
    """CRC-16/X-25 (also CRC-16/IBM-SDLC): the FCS-16 of HDLC and of PPP, RFC 1662 appendix C.2.

    Poly 0x1021 reflected (0x8408: bits are taken LSB first, as a UART sends them), init
    0xFFFF, refin and refout true, xorout 0xFFFF; check value 0x906E for ``b"123456789"`` (the
    CRC catalogue's "check"). A frame carries the CRC
    low byte first, which puts its bits on the line in the order the register holds them, so
    every error burst of up to 16 bits in the unstuffed frame, in line order, is detected (a
    burst over a COBS code byte is not such a burst: see ``docs/protocol.md``). Running the
    register (without the final xor) over the data and then the two CRC bytes leaves RFC 1662's
    "good FCS" residue 0xF0B8, so ``crc16(data + crc_bytes)`` is ``0xF0B8 ^ 0xFFFF``.

    Parameters
    ----------
    data : bytes
        Bytes to check.

    Returns
    -------
    int
        The CRC, 0..65535.

    Examples
    --------
    >>> hex(crc16(b"123456789"))
    '0x906e'
    >>> hex(crc16(b"123456789" + (0x906E).to_bytes(2, "little")) ^ 0xFFFF)
    '0xf0b8'
    """
    # A reflected CRC is the unreflected one of the bit-reversed bytes, bit-reversed: this
    # lets binascii's C implementation of the same polynomial (crc_hqx) do the work, 6x
    # faster than a table in Python.  The tests check it against a bitwise reference.
    c = binascii.crc_hqx(bytes(data).translate(_REV8), 0xFFFF)
    return ((_REV8[c & 0xFF] << 8) | _REV8[c >> 8]) ^ 0xFFFF


def cobs_encode(data: bytes) -> bytes:
    """Consistent Overhead Byte Stuffing, canonical form, without the trailing delimiter.

    Parameters
    ----------
    data : bytes
        Raw bytes (any values).

    Returns
    -------
    bytes
        Stuffed bytes containing no zero; ``len(data) + 1`` bytes for ``len(data) < 254``.

    Examples
    --------
    >>> cobs_encode(bytes([0x11, 0x22, 0x00, 0x33])).hex()
    '0311220233'
    """
    if len(data) < 0xFE:
        # Every frame of this protocol: each zero-free run becomes one block (code = its
        # length + 1), the zeros are implied between blocks; bytes.split finds them in C.
        fast = bytearray()
        for part in data.split(b"\x00"):
            fast.append(len(part) + 1)
            fast += part
        return bytes(fast)
    out = bytearray(b"\x00")
    code_at = 0
    code = 1
    n = len(data)
    for i, b in enumerate(data):
        if b == 0:
            out[code_at] = code
            code_at = len(out)
            out.append(0)
            code = 1
            continue
        out.append(b)
        code += 1
        if code == 0xFF and i + 1 < n:
            out[code_at] = code
            code_at = len(out)
            out.append(0)
            code = 1
    out[code_at] = code
    return bytes(out)


def cobs_decode(data: bytes) -> bytes:
    """Undo :func:`cobs_encode` (input without the delimiter).

    Parameters
    ----------
    data : bytes
        Stuffed bytes.

    Returns
    -------
    bytes
        The raw bytes.

    Raises
    ------
    ProtocolError
        Kind ``cobs`` if ``data`` contains a zero byte or a block runs past its end.

    Examples
    --------
    >>> cobs_decode(bytes.fromhex("0311220233")).hex()
    '11220033'
    """
    n = len(data)
    if n < 0xFF and 0 not in data:
        # No block can be full (code 0xFF) in under 255 bytes, so every code byte but the
        # first stands for one zero: overwrite them in place.
        buf = bytearray(data)
        i = 0
        while i < n:
            code = buf[i]
            if i + code > n:
                raise ProtocolError(
                    ErrorKind.COBS, f"block at offset {i} needs {code - 1} bytes, {n - i - 1} left"
                )
            buf[i] = 0
            i += code
        return bytes(buf[1:])
    out = bytearray()
    i = 0
    has_zero = 0 in data
    while i < n:
        code = data[i]
        if code == 0:
            raise ProtocolError(ErrorKind.COBS, f"zero byte at offset {i} inside a frame")
        end = i + code
        if end > n:
            raise ProtocolError(
                ErrorKind.COBS, f"block at offset {i} needs {code - 1} bytes, {n - i - 1} left"
            )
        if has_zero and 0 in data[i + 1 : end]:
            raise ProtocolError(ErrorKind.COBS, f"zero byte inside block at offset {i}")
        out += data[i + 1 : end]
        i = end
        if code != 0xFF and i < n:
            out.append(0)
    return bytes(out)


def _payload(msg: Message) -> tuple[MsgType, bytes]:
    if isinstance(msg, Command):
        pairs = [x for d, r in zip(msg.duty, msg.direction, strict=True) for x in (d, r)]
        return MsgType.COMMAND, _COMMAND.pack(*pairs, 1 if msg.enable else 0)
    if isinstance(msg, Heartbeat):
        return MsgType.HEARTBEAT, b""
    if isinstance(msg, Status):
        pairs = [x for d, r in zip(msg.duty, msg.direction, strict=True) for x in (d, r)]
        body = _STATUS.pack(msg.t_us, msg.ack_seq, msg.faults, *msg.counts, *pairs)
        return MsgType.STATUS, body
    if isinstance(msg, Tick):
        return MsgType.TICK, _TICK.pack(msg.t_us, msg.period_us, msg.ack_seq)
    raise TypeError(f"not a protocol message: {msg!r}")


def encode(msg: Message, seq: int) -> bytes:
    """Encode one message as a complete wire frame.

    Parameters
    ----------
    msg : Command or Heartbeat or Status or Tick
        The message.
    seq : int
        Sequence number, 0..65535 (the caller increments it modulo 65536).

    Returns
    -------
    bytes
        The COBS-stuffed frame including the trailing ``0x00`` delimiter.

    Raises
    ------
    ValueError
        If ``seq`` is out of range.
    TypeError
        If ``msg`` is not a protocol message.

    Examples
    --------
    >>> len(encode(Command((0, 0, 0, 0), (0, 0, 0, 0), enable=False), seq=0))
    17
    """
    if not isinstance(seq, int) or not 0 <= seq <= 0xFFFF:
        raise ValueError(f"seq must be an integer in [0, 65535], got {seq!r}")
    mtype, payload = _payload(msg)
    body = _HEAD.pack(VERSION, mtype, seq) + payload
    raw = body + struct.pack("<H", crc16(body))
    return cobs_encode(raw) + b"\x00"


def frame_len(msg_type: MsgType) -> int:
    """Bytes on the wire for one frame of a type (stuffing and delimiter included).

    Parameters
    ----------
    msg_type : MsgType
        Message type.

    Returns
    -------
    int
        ``HEADER_LEN + payload + CRC_LEN + 1`` (COBS, below 254 raw bytes) ``+ 1`` (delimiter).

    Examples
    --------
    >>> [frame_len(t) for t in MsgType]
    [17, 8, 40, 22]
    """
    return HEADER_LEN + _PAYLOAD_LEN[msg_type] + CRC_LEN + 2


def _quad_of(values: tuple[int, ...]) -> Quad:
    return (values[0], values[1], values[2], values[3])


def decode(frame: bytes) -> Packet:
    """Decode one wire frame.

    Parameters
    ----------
    frame : bytes
        A stuffed frame, with or without its single trailing ``0x00``.

    Returns
    -------
    Packet
        Sequence number and message.

    Raises
    ------
    ProtocolError
        Checked in this order: ``length`` (over :data:`MAX_FRAME_LEN` stuffed bytes),
        ``cobs`` (bad stuffing), ``length`` (under 6 raw bytes),
        ``crc``, ``version``, ``type``, ``length`` (payload size wrong for the type), ``value``.

    Examples
    --------
    >>> decode(bytes.fromhex("0401020703d51900"))
    Traceback (most recent call last):
    ...
    imrac.hw.protocol.ProtocolError: crc: received 0x19d5, computed 0x18d5
    """
    data = bytes(frame)
    if data.endswith(b"\x00"):
        data = data[:-1]
    if len(data) > MAX_FRAME_LEN:
        raise ProtocolError(ErrorKind.LENGTH, f"{len(data)} stuffed bytes, at most {MAX_FRAME_LEN}")
    raw = cobs_decode(data)
    if len(raw) < HEADER_LEN + CRC_LEN:
        raise ProtocolError(
            ErrorKind.LENGTH, f"{len(raw)} bytes, need at least {HEADER_LEN + CRC_LEN}"
        )
    received = raw[-2] | (raw[-1] << 8)
    computed = crc16(raw[:-2])
    if received != computed:
        raise ProtocolError(ErrorKind.CRC, f"received {received:#06x}, computed {computed:#06x}")
    version, type_byte, seq = _HEAD.unpack_from(raw)
    if version != VERSION:
        raise ProtocolError(ErrorKind.VERSION, f"version {version}, expected {VERSION}")
    try:
        mtype = MsgType(type_byte)
    except ValueError:
        raise ProtocolError(ErrorKind.TYPE, f"unknown message type {type_byte:#04x}") from None
    payload = raw[HEADER_LEN:-CRC_LEN]
    if len(payload) != _PAYLOAD_LEN[mtype]:
        raise ProtocolError(
            ErrorKind.LENGTH,
            f"{mtype.name} payload of {len(payload)} bytes, expected {_PAYLOAD_LEN[mtype]}",
        )
    msg: Message
    if mtype is MsgType.HEARTBEAT:
        msg = Heartbeat()
    elif mtype is MsgType.TICK:
        t_us, period_us, ack = _TICK.unpack(payload)
        msg = _trusted(Tick, t_us=t_us, period_us=period_us, ack_seq=ack)
    elif mtype is MsgType.COMMAND:
        fields = _COMMAND.unpack(payload)
        flags = fields[8]
        if flags & 0xFE:
            raise ProtocolError(ErrorKind.VALUE, f"reserved COMMAND flag bits set: {flags:#04x}")
        direction = fields[1:8:2]
        if max(direction) > 1:
            raise ProtocolError(ErrorKind.VALUE, f"direction values must be 0 or 1: {direction}")
        # Every other field is in its domain by the struct format (u8 duty): no re-check.
        msg = _trusted(
            Command, duty=_quad_of(fields[0:8:2]), direction=_quad_of(direction),
            enable=bool(flags),
        )  # fmt: skip
    else:
        f = _STATUS.unpack(payload)
        direction = f[8:16:2]
        if max(direction) > 1:
            raise ProtocolError(ErrorKind.VALUE, f"direction values must be 0 or 1: {direction}")
        msg = _trusted(
            Status, t_us=f[0], ack_seq=f[1], faults=f[2], counts=_quad_of(f[3:7]),
            duty=_quad_of(f[7:15:2]), direction=_quad_of(direction),
        )  # fmt: skip
    return Packet(seq, msg)


def _trusted(cls: type[_M], **fields: object) -> _M:
    """A message from fields already known to be in range (decoded by their struct formats),
    without ``__post_init__``'s checks: they cost more than the rest of a decode."""
    obj = object.__new__(cls)
    for name, value in fields.items():
        object.__setattr__(obj, name, value)
    return obj


class FrameReader:
    """Split a byte stream into frames and decode them, resynchronising after garbage.

    Bytes are buffered up to each ``0x00``; the buffered frame is then decoded. Empty frames
    (consecutive delimiters) are skipped silently, so a sender may prefix frames with ``0x00``
    to flush a half-received frame. A frame longer than :data:`MAX_FRAME_LEN` is discarded up
    to the next delimiter and reported once as a ``length`` error.

    Examples
    --------
    >>> reader = FrameReader()
    >>> out = reader.feed(b"\\x12\\x34" + encode(Heartbeat(), 1)[:5])
    >>> out
    []
    >>> out = reader.feed(encode(Heartbeat(), 1)[5:] + encode(Heartbeat(), 2))
    >>> [type(x).__name__ for x in out]
    ['ProtocolError', 'Packet']
    """

    def __init__(self) -> None:
        self._buf = bytearray()
        self._overflow = False

    def feed(self, data: bytes) -> list[Packet | ProtocolError]:
        """Consume bytes and return what they completed.

        Parameters
        ----------
        data : bytes
            Any number of received bytes.

        Returns
        -------
        list of Packet or ProtocolError
            One entry per completed non-empty frame, in arrival order.
        """
        out: list[Packet | ProtocolError] = []
        start = 0
        while True:
            end = data.find(b"\x00", start)
            chunk = data[start:] if end < 0 else data[start:end]
            if not self._overflow:
                self._buf += chunk
                if len(self._buf) > MAX_FRAME_LEN:
                    self._overflow = True
                    self._buf.clear()
            if end < 0:
                return out
            if self._overflow:
                out.append(
                    ProtocolError(ErrorKind.LENGTH, f"frame longer than {MAX_FRAME_LEN} bytes")
                )
            elif self._buf:
                try:
                    out.append(decode(bytes(self._buf)))
                except ProtocolError as exc:
                    out.append(exc)
            self._buf.clear()
            self._overflow = False
            start = end + 1
