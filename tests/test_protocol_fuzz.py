"""Property tests of the wire protocol: arbitrary bytes never crash the decoder, nothing is
accepted without a matching CRC, and corrupted frames are never taken for other messages.

Bit numbering of the bursts is the UART's: bit ``b`` of a frame is bit ``b % 8`` (LSB first) of
byte ``b // 8``, the order in which the bits leave the serial port (start and stop bits aside),
which is also the order in which the reflected CRC-16/X-25 reads them. So bit ``b`` is bit ``b``
of ``int.from_bytes(frame, "little")``.
"""

from __future__ import annotations

import itertools
import struct

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from imrac.hw.protocol import (
    VERSION,
    Command,
    FrameReader,
    Heartbeat,
    Message,
    Packet,
    ProtocolError,
    Status,
    cobs_decode,
    cobs_encode,
    crc16,
    decode,
    encode,
)

FUZZ = settings(
    max_examples=500,
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.too_slow],
)

u8 = st.integers(0, 255)
bit = st.integers(0, 1)
seqs = st.integers(0, 0xFFFF)
quad_duty = st.tuples(u8, u8, u8, u8)
quad_dir = st.tuples(bit, bit, bit, bit)
i32 = st.integers(-(2**31), 2**31 - 1)

commands = st.builds(Command, quad_duty, quad_dir, st.booleans())
statuses = st.builds(
    Status,
    st.integers(0, 2**32 - 1),
    seqs,
    st.integers(0, 0xFFFF),
    st.tuples(i32, i32, i32, i32),
    quad_duty,
    quad_dir,
)
messages: st.SearchStrategy[Message] = st.one_of(st.just(Heartbeat()), commands, statuses)


def _segments(stream: bytes) -> list[bytes]:
    """The complete (delimited) frames of a byte stream."""
    return stream.split(b"\x00")[:-1]


@st.composite
def near_frames(draw: st.DrawFn) -> bytes:
    """Stuffed frames with a correct CRC over random header and payload: they reach every
    check after the CRC (version, type, length, field values)."""
    version = draw(st.sampled_from([VERSION, VERSION, 0, 2, 255]))
    mtype = draw(st.sampled_from([0x01, 0x02, 0x81, 0x00, 0x03, 0x80, 0xFF]))
    seq = draw(seqs)
    size = draw(st.sampled_from([0, 9, 32, 1, 8, 10, 31, 33]))
    payload = draw(st.binary(min_size=size, max_size=size))
    body = struct.pack("<BBH", version, mtype, seq) + payload
    raw = body + struct.pack("<H", crc16(body))
    return cobs_encode(raw) + b"\x00"


streams = st.one_of(
    st.binary(max_size=300),
    st.lists(st.one_of(st.binary(max_size=40), near_frames()), max_size=8).map(b"".join),
    st.lists(
        st.one_of(st.builds(encode, messages, seqs), near_frames(), st.binary(max_size=20)),
        max_size=6,
    ).map(b"".join),
)


def _chunked(data: bytes, cuts: list[int]) -> list[bytes]:
    points = sorted({c % (len(data) + 1) for c in cuts} | {0, len(data)})
    return [data[a:b] for a, b in itertools.pairwise(points)]


# --------------------------------------------------------------- (a) never anything else


@FUZZ
@given(data=streams, cuts=st.lists(st.integers(0, 400), max_size=10))
def test_reader_only_returns_packets_or_protocol_errors(data: bytes, cuts: list[int]) -> None:
    reader = FrameReader()
    items: list[Packet | ProtocolError] = []
    for chunk in _chunked(data, cuts):
        result = reader.feed(chunk)
        assert isinstance(result, list)
        items += result
    assert all(isinstance(x, Packet | ProtocolError) for x in items)
    # One entry per complete non-empty frame, whatever the chunking.
    assert len(items) == sum(1 for seg in _segments(data) if seg)
    whole = FrameReader().feed(data)
    assert [type(x) for x in items] == [type(x) for x in whole]
    assert [x for x in items if isinstance(x, Packet)] == [
        x for x in whole if isinstance(x, Packet)
    ]


@FUZZ
@given(data=st.one_of(st.binary(max_size=120), near_frames()))
def test_decode_returns_a_packet_or_raises_protocol_error(data: bytes) -> None:
    try:
        packet = decode(data)
    except ProtocolError as exc:
        assert str(exc).startswith(exc.kind.value + ": ")
    else:
        assert isinstance(packet, Packet)


# --------------------------------------------------- (b) accepted means canonical + CRC


def _assert_canonical(frame: bytes, packet: Packet) -> None:
    again = encode(packet.message, packet.seq)
    assert again == (frame if frame.endswith(b"\x00") else frame + b"\x00")


@FUZZ
@given(data=st.one_of(near_frames(), st.binary(max_size=80), st.builds(encode, messages, seqs)))
def test_every_accepted_frame_re_encodes_to_the_same_bytes(data: bytes) -> None:
    try:
        packet = decode(data)
    except ProtocolError:
        return
    _assert_canonical(data, packet)


@FUZZ
@given(data=streams)
def test_every_packet_the_reader_accepts_is_one_of_the_frames(data: bytes) -> None:
    frames = {seg + b"\x00" for seg in _segments(data)}
    for item in FrameReader().feed(data):
        if isinstance(item, Packet):
            assert encode(item.message, item.seq) in frames


@FUZZ
@given(msg=messages, seq=seqs)
def test_valid_frames_round_trip(msg: Message, seq: int) -> None:
    frame = encode(msg, seq)
    assert b"\x00" not in frame[:-1] and frame[-1:] == b"\x00"
    assert decode(frame) == Packet(seq, msg)
    assert FrameReader().feed(b"\x00" + frame) == [Packet(seq, msg)]


# ------------------------------------------------------------ (c) corruption is caught


def _flip(frame: bytes, start: int, pattern: int, length: int) -> bytes:
    """XOR ``pattern`` (``length`` bits) into ``frame`` from bit ``start``, in UART bit order."""
    assert 0 <= pattern < 1 << length and start + length <= len(frame) * 8
    return (int.from_bytes(frame, "little") ^ (pattern << start)).to_bytes(len(frame), "little")


def _assert_rejected(original: Packet, corrupted: bytes) -> None:
    assert corrupted != encode(original.message, original.seq)
    try:
        got = decode(corrupted)
    except ProtocolError:
        pass
    else:
        raise AssertionError(f"corrupted frame {corrupted.hex()} accepted as {got}")
    # On the wire: the corrupted bytes (terminated, should the delimiter itself have been hit),
    # then a good frame, which the reader must still find.
    follow = Packet((original.seq + 1) & 0xFFFF, Heartbeat())
    items = FrameReader().feed(corrupted + b"\x00" + encode(follow.message, follow.seq))
    packets = [x for x in items if isinstance(x, Packet)]
    assert packets[-1:] == [follow]
    assert all(p == original for p in packets[:-1]), packets


@st.composite
def bursts(draw: st.DrawFn, frame_len: int, max_len: int) -> tuple[int, int, int]:
    """A burst: first and last flipped bits ``length - 1`` apart, any bits between."""
    length = draw(st.integers(1, min(max_len, frame_len * 8)))
    start = draw(st.integers(0, frame_len * 8 - length))
    inner = draw(st.integers(0, (1 << max(length - 2, 0)) - 1)) if length > 2 else 0
    pattern = 1 | (1 << (length - 1)) | (inner << 1)
    return start, pattern, length


@FUZZ
@given(msg=messages, seq=seqs, data=st.data())
def test_a_single_bit_flip_is_never_accepted(msg: Message, seq: int, data: st.DataObject) -> None:
    frame = encode(msg, seq)
    b = data.draw(st.integers(0, len(frame) * 8 - 1))
    _assert_rejected(Packet(seq, msg), _flip(frame, b, 1, 1))


def _code_bytes(frame: bytes) -> set[int]:
    """Offsets of the COBS code bytes of a stuffed frame (delimiter excluded)."""
    out, i = set(), 0
    while i < len(frame) - 1:
        out.add(i)
        i += frame[i]
    return out


@settings(FUZZ, max_examples=1500)
@given(msg=messages, seq=seqs, data=st.data())
def test_bursts_up_to_16_bits_in_the_raw_frame_are_caught_by_the_crc(
    msg: Message, seq: int, data: st.DataObject
) -> None:
    """The CRC's own guarantee, for every message type: any burst of 1..16 bits (UART order)
    in the unstuffed ``version .. crc16`` bytes leaves a CRC mismatch."""
    raw = cobs_decode(encode(msg, seq)[:-1])
    start, pattern, length = data.draw(bursts(len(raw), 16))
    bad = _flip(raw, start, pattern, length)
    assert crc16(bad[:-2]) != int.from_bytes(bad[-2:], "little")
    assert crc16(bad) != crc16(raw)  # i.e. not the "good FCS" residue


@settings(FUZZ, max_examples=1500)
@given(msg=messages, seq=seqs, data=st.data())
def test_wire_bursts_up_to_16_bits_are_never_accepted(
    msg: Message, seq: int, data: st.DataObject
) -> None:
    """Bursts of 1..16 bits (UART order) in the stuffed frame, delimiter included, for every
    message type. A burst that reaches a COBS code byte moves an implied zero, which is then no
    longer a short burst of the raw frame (see the next test). Such bursts are drawn too and must
    not crash the decoder, but they are caught only with high probability (an exhaustive search
    over 17 frames of all types found 2 accepted among 79 million bursts), so rejection is
    asserted for bursts clear of the code bytes."""
    frame = encode(msg, seq)
    start, pattern, length = data.draw(bursts(len(frame), 16))
    bad = _flip(frame, start, pattern, length)
    touched = {b // 8 for b in range(start, start + length) if pattern >> (b - start) & 1}
    if touched & _code_bytes(frame):
        try:
            decode(bad)
        except ProtocolError:
            pass
        return
    _assert_rejected(Packet(seq, msg), bad)


def test_a_burst_over_a_cobs_code_byte_can_escape_the_crc() -> None:
    """The limit of the guarantee, pinned so that no document claims more: a 15-bit burst over
    the seq high byte, duty 0 and the COBS code byte after it turns this COMMAND into another
    valid one, because the moved zero makes a 47-bit error in the raw frame."""
    msg = Command((255, 128, 1, 0), (0, 1, 0, 1), True)
    frame = encode(msg, 0x1234)
    assert frame.hex() == "0601013412ff0480010101050101873500"
    assert 6 in _code_bytes(frame)
    bad = _flip(frame, 34, 0x4A43, 15)
    assert decode(bad) == Packet(0x1E34, Command((214, 128, 1, 0), (0, 1, 1, 1), True))


def _reader_accepts(stream: bytes) -> bool:
    """Whether a fresh :class:`FrameReader` would accept any frame of ``stream + 0x00``: the
    reader splits at each ``0x00`` and decodes each non-empty piece (none is long enough to
    overflow here). Much cheaper than the reader itself, for the exhaustive search below."""
    for piece in stream.split(b"\x00"):
        if piece:
            try:
                decode(piece)
            except ProtocolError:
                continue
            return True
    return False


def test_every_burst_up_to_16_bits_on_a_heartbeat_is_rejected() -> None:
    """All 1,638,399 error bursts of 1..16 bits (UART bit order) anywhere in one HEARTBEAT frame,
    delimiter included, are rejected, by ``decode`` and by a reader (a hit delimiter is then
    restored by the next frame's leading ``0x00``).

    Seq 256 is the frame the review broke with the former CRC-16/CCITT-FALSE: a 13-bit burst
    (bytes 4..6 XOR ``04 84 40``) and, in UART order, a 15-bit one (``98 b1 02``) both turned it
    into another valid heartbeat."""
    seq = 256
    frame = encode(Heartbeat(), seq)
    n = len(frame) * 8
    value = int.from_bytes(frame, "little")
    size = len(frame)
    for mask in ("048440", "98b102"):
        bad = bytearray(frame)
        for i, m in enumerate(bytes.fromhex(mask)):
            bad[4 + i] ^= m
        _assert_rejected(Packet(seq, Heartbeat()), bytes(bad))
    tried = 0
    for length in range(1, 17):
        ends = 1 | (1 << (length - 1))
        inners = range(1 << (length - 2)) if length > 2 else range(1)
        for start in range(n - length + 1):
            for inner in inners:
                pattern = ends | (inner << 1)
                bad = (value ^ (pattern << start)).to_bytes(size, "little")
                tried += 1
                if _reader_accepts(bad):
                    _assert_rejected(Packet(seq, Heartbeat()), bad)  # fails, with a message
    assert tried == sum((n - k + 1) * (1 << max(k - 2, 0)) for k in range(1, 17))


def test_exhaustive_bit_flips_and_short_bursts_on_a_command() -> None:
    msg = Command((255, 128, 1, 0), (1, 0, 1, 0), True)
    frame = encode(msg, 0x1234)
    n = len(frame) * 8
    for length in (1, 2, 3):
        for start in range(n - length + 1):
            for inner in range(1 << max(length - 2, 0)):
                pattern = 1 | (1 << (length - 1)) | (inner << 1 if length > 2 else 0)
                _assert_rejected(Packet(0x1234, msg), _flip(frame, start, pattern, length))
