"""Wire protocol: Python codec and the firmware's C++ codec against the same test vectors.

The vectors in ``tests/vectors/protocol_vectors.json`` are produced by :func:`build_vectors`
below; regenerate them after a deliberate protocol change with::

    .venv/bin/python tests/test_protocol.py --write

:func:`test_vector_file_is_current` fails if the file and the generator disagree. The CRC is
pinned independently of the codec's table: the catalogue check value of CRC-16/X-25, RFC 1662's
"good FCS" residue, and :func:`crc_reference`, a bitwise implementation written here from the
parameters (it produces the file's other CRC vectors and must agree with the CRC of every valid
frame). The COBS examples (Wikipedia's) are literals.
"""

from __future__ import annotations

import binascii
import json
import random
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from imrac.hw.protocol import (
    MAX_FRAME_LEN,
    Command,
    ErrorKind,
    Fault,
    FrameReader,
    Heartbeat,
    Message,
    MsgType,
    Packet,
    ProtocolError,
    Status,
    cobs_decode,
    cobs_encode,
    crc16,
    decode,
    encode,
    frame_len,
)

from .conftest import require

ROOT = Path(__file__).resolve().parents[1]
VECTORS = ROOT / "tests" / "vectors" / "protocol_vectors.json"
FIRMWARE = ROOT / "firmware"

# CRC-16/X-25 (= CRC-16/IBM-SDLC, the PPP FCS-16 of RFC 1662): the CRC catalogue's "check" for
# ASCII "123456789", and the empty input (init 0xFFFF xor xorout 0xFFFF).
CRC_LITERALS = [("", 0x0000), ("313233343536373839", 0x906E)]
CRC_GOOD_RESIDUE = 0xF0B8
"""RFC 1662 "good final FCS": the register, before the final xor, after data and its FCS."""


def crc_register(data: bytes, crc: int = 0xFFFF) -> int:
    """The CRC-16/X-25 shift register after ``data``, one bit at a time (no table, no xorout):
    reflected, so each byte enters LSB first, the order a UART sends its bits."""
    for byte in data:
        for k in range(8):
            feedback = (crc ^ (byte >> k)) & 1
            crc >>= 1
            if feedback:
                crc ^= 0x8408  # 0x1021 with its 16 bits reversed
    return crc


def crc_reference(data: bytes) -> int:
    """CRC-16/X-25 of ``data``: :func:`crc_register` from 0xFFFF, then xorout 0xFFFF."""
    return crc_register(data) ^ 0xFFFF


# Further CRC vectors, computed by crc_reference (the worked example of docs/protocol.md, and
# a 36-byte body, the length of a STATUS's checked part).
CRC_REFERENCE_DATA = [
    "00",
    "ff",
    "0000",
    "ffffffff",
    "01013412ff0080010100000101",
    bytes(range(36)).hex(),
]

# Wikipedia "Consistent Overhead Byte Stuffing", encoding examples 1-11 (delimiter dropped).
_R = bytes(range(256))
COBS_LITERALS: list[tuple[bytes, bytes]] = [
    (b"", b"\x01"),
    (b"\x00", b"\x01\x01"),
    (b"\x00\x00", b"\x01\x01\x01"),
    (b"\x00\x11\x00", b"\x01\x02\x11\x01"),
    (b"\x11\x22\x00\x33", b"\x03\x11\x22\x02\x33"),
    (b"\x11\x22\x33\x44", b"\x05\x11\x22\x33\x44"),
    (b"\x11\x00\x00\x00", b"\x02\x11\x01\x01\x01"),
    (_R[1:255], b"\xff" + _R[1:255]),
    (_R[0:255], b"\x01\xff" + _R[1:255]),
    (_R[1:256], b"\xff" + _R[1:255] + b"\x02\xff"),
    (_R[2:256] + b"\x00", b"\xff" + _R[2:256] + b"\x01\x01"),
    (_R[3:256] + b"\x00\x01", b"\xfe" + _R[3:256] + b"\x02\x01"),
]


def _raw_frame(version: int, mtype: int, seq: int, payload: bytes, crc: int | None = None) -> bytes:
    """Stuffed frame from parts, with a correct CRC unless ``crc`` is given."""
    body = bytes([version, mtype, seq & 0xFF, seq >> 8]) + payload
    c = crc16(body) if crc is None else crc
    return cobs_encode(body + bytes([c & 0xFF, c >> 8])) + b"\x00"


def _valid_messages() -> list[tuple[str, int, Message]]:
    return [
        ("heartbeat seq 0", 0, Heartbeat()),
        ("heartbeat seq 65535", 0xFFFF, Heartbeat()),
        ("command disabled, all zero", 1, Command((0, 0, 0, 0), (0, 0, 0, 0), enable=False)),
        ("command mixed", 0x1234, Command((255, 128, 1, 0), (0, 1, 0, 1), enable=True)),
        ("command full negative", 0xFFFF, Command((255,) * 4, (1,) * 4, enable=True)),
        ("status all zero", 0, Status(0, 0, 0, (0, 0, 0, 0), (0, 0, 0, 0), (0, 0, 0, 0))),
        (
            "status extremes",
            0xBEEF,
            Status(
                0xFFFFFFFF,
                0xABCD,
                Fault.WATCHDOG | Fault.ESTOP | Fault.BAD_CRC,
                (-1, 2**31 - 1, -(2**31), 123456),
                (10, 0, 200, 255),
                (1, 0, 0, 1),
            ),
        ),
        (
            "status reserved fault bit kept",
            7,
            Status(
                1_000_000, 6, 0x8000 | Fault.BAD_FRAME, (5, -5, 50, -50), (1, 2, 3, 4), (0,) * 4
            ),
        ),
    ]


def _fields(msg: Message) -> tuple[str, dict[str, Any]]:
    if isinstance(msg, Command):
        return "COMMAND", {
            "duty": list(msg.duty),
            "direction": list(msg.direction),
            "enable": msg.enable,
        }
    if isinstance(msg, Heartbeat):
        return "HEARTBEAT", {}
    return "STATUS", {
        "t_us": msg.t_us,
        "ack_seq": msg.ack_seq,
        "faults": int(msg.faults),
        "counts": list(msg.counts),
        "duty": list(msg.duty),
        "direction": list(msg.direction),
    }


def _message_of(vector: dict[str, Any]) -> Message:
    f = vector["fields"]
    if vector["type"] == "COMMAND":
        return Command(tuple(f["duty"]), tuple(f["direction"]), f["enable"])
    if vector["type"] == "HEARTBEAT":
        return Heartbeat()
    return Status(
        f["t_us"], f["ack_seq"], f["faults"], tuple(f["counts"]), tuple(f["duty"]),
        tuple(f["direction"]),
    )  # fmt: skip


def _invalid_frames() -> list[tuple[str, bytes, ErrorKind]]:
    cmd = encode(Command((255, 128, 1, 0), (0, 1, 0, 1), enable=True), 0x1234)
    full = encode(Command((255,) * 4, (1,) * 4, enable=True), 0xFFFF)
    status = encode(Status(0xFFFFFFFF, 1, 0, (-1, -2, -3, -4), (9, 9, 9, 9), (1, 1, 1, 1)), 9)
    cmd_raw = cobs_decode(cmd[:-1])
    status_raw = cobs_decode(status[:-1])
    ok_payload = bytes([10, 0, 20, 1, 30, 0, 40, 1, 1])
    flip_crc = cmd_raw[:-1] + bytes([cmd_raw[-1] ^ 0x01])
    flip_payload = cmd_raw[:5] + bytes([cmd_raw[5] ^ 0x80]) + cmd_raw[6:]
    hb = encode(Heartbeat(), 7)
    bad_status_dir = bytearray(status_raw[4:-2])
    bad_status_dir[25] = 2
    return [
        ("bad crc (last byte flipped)", cobs_encode(flip_crc) + b"\x00", ErrorKind.CRC),
        ("bad crc (payload bit flipped)", cobs_encode(flip_payload) + b"\x00", ErrorKind.CRC),
        ("truncated before stuffing", cobs_encode(status_raw[:-3]) + b"\x00", ErrorKind.CRC),
        ("truncated stuffed frame", full[: len(full) // 2] + b"\x00", ErrorKind.COBS),
        ("truncated without delimiter", full[:-4], ErrorKind.COBS),
        ("zero inside frame", hb[:3] + b"\x00" + hb[4:], ErrorKind.COBS),
        ("empty frame", b"\x00", ErrorKind.LENGTH),
        ("five raw bytes", cobs_encode(b"\x01\x02\x03\x00\x05") + b"\x00", ErrorKind.LENGTH),
        ("longer than MAX_FRAME_LEN", b"\x01" * (MAX_FRAME_LEN + 1) + b"\x00", ErrorKind.LENGTH),
        ("version 2", _raw_frame(2, MsgType.COMMAND, 3, ok_payload), ErrorKind.VERSION),
        ("version 0", _raw_frame(0, MsgType.HEARTBEAT, 3, b""), ErrorKind.VERSION),
        ("unknown type 0x7f", _raw_frame(1, 0x7F, 3, b""), ErrorKind.TYPE),
        (
            "command payload 8 bytes",
            _raw_frame(1, MsgType.COMMAND, 3, ok_payload[:8]),
            ErrorKind.LENGTH,
        ),
        ("heartbeat with payload", _raw_frame(1, MsgType.HEARTBEAT, 3, b"\x00"), ErrorKind.LENGTH),
        (
            "status payload 33 bytes",
            _raw_frame(1, MsgType.STATUS, 3, status_raw[4:-2] + b"\x01"),
            ErrorKind.LENGTH,
        ),
        (
            "command direction 2",
            _raw_frame(1, MsgType.COMMAND, 3, ok_payload[:3] + b"\x02" + ok_payload[4:]),
            ErrorKind.VALUE,
        ),
        (
            "command reserved flag",
            _raw_frame(1, MsgType.COMMAND, 3, ok_payload[:8] + b"\x03"),
            ErrorKind.VALUE,
        ),
        (
            "status direction 2",
            _raw_frame(1, MsgType.STATUS, 3, bytes(bad_status_dir)),
            ErrorKind.VALUE,
        ),
    ]


def _stream() -> bytes:
    hb3 = encode(Heartbeat(), 3)
    st4 = encode(Status(42, 3, 0, (1, 2, 3, 4), (5, 6, 7, 8), (0, 1, 0, 1)), 4)
    cmd5 = encode(Command((1, 2, 3, 4), (1, 1, 0, 0), enable=True), 5)
    bad = bytearray(encode(Heartbeat(), 6))
    bad[-2] ^= 0x10  # a CRC byte, still non-zero
    return b"".join(
        [
            bytes.fromhex("deadbeef") + hb3,  # garbage glued to a frame: that frame is lost
            st4,
            b"\x00\x00",  # empty frames are skipped
            hb3,
            bytes(bad),
            b"\xaa" * 70 + b"\x00",  # overflow
            b"\x00" + cmd5,  # a leading delimiter is harmless
            cmd5[:-1] + st4,  # missing delimiter: two frames merge into one error
            cmd5,
        ]
    )


def _results(items: list[Packet | ProtocolError]) -> list[str]:
    return [f"err:{x.kind.value}" if isinstance(x, ProtocolError) else f"ok:{x.seq}" for x in items]


def build_vectors() -> dict[str, Any]:
    """The content of ``protocol_vectors.json``, computed with the Python codec."""
    valid = []
    for name, seq, msg in _valid_messages():
        mtype, fields = _fields(msg)
        valid.append(
            {
                "name": name,
                "seq": seq,
                "type": mtype,
                "fields": fields,
                "frame": encode(msg, seq).hex(),
            }
        )
    invalid = [{"name": n, "frame": f.hex(), "error": k.value} for n, f, k in _invalid_frames()]
    stream = _stream()
    return {
        "comment": "Generated by tests/test_protocol.py --write; see docs/protocol.md.",
        "version": 1,
        "crc": [{"data": d, "crc": c, "source": "catalogue"} for d, c in CRC_LITERALS]
        + [
            {"data": d, "crc": crc_reference(bytes.fromhex(d)), "source": "bitwise reference"}
            for d in CRC_REFERENCE_DATA
        ],
        "cobs": [{"raw": r.hex(), "stuffed": s.hex()} for r, s in COBS_LITERALS],
        "valid": valid,
        "invalid": invalid,
        "stream": {"bytes": stream.hex(), "results": _results(FrameReader().feed(stream))},
    }


def _dump(vectors: dict[str, Any]) -> str:
    return json.dumps(vectors, indent=1) + "\n"


@pytest.fixture(scope="module")
def vectors() -> dict[str, Any]:
    result: dict[str, Any] = json.loads(VECTORS.read_text())
    return result


def test_vector_file_is_current() -> None:
    assert VECTORS.read_text() == _dump(build_vectors()), (
        "run: python tests/test_protocol.py --write"
    )


@pytest.mark.parametrize(("data", "crc"), CRC_LITERALS)
def test_crc_check_value(data: str, crc: int) -> None:
    assert crc16(bytes.fromhex(data)) == crc
    assert crc_reference(bytes.fromhex(data)) == crc
    assert crc16(b"123456789") == crc_reference(b"123456789") == 0x906E
    # Not the non-reflected CCITT CRCs: binascii.crc_hqx is XMODEM (0x31C3 from init 0) and,
    # from init 0xFFFF, CRC-16/CCITT-FALSE (0x29B1), the protocol's CRC before X-25.
    assert crc16(b"123456789") not in {binascii.crc_hqx(b"123456789", i) for i in (0, 0xFFFF)}


def test_crc_matches_the_bitwise_reference() -> None:
    rng = random.Random(3)
    cases = [bytes([b]) for b in range(256)]  # from init 0xFFFF: every table entry
    cases += [rng.randbytes(rng.randrange(64)) for _ in range(500)]
    for data in cases:
        assert crc16(data) == crc_reference(data), data.hex()


def test_crc_good_fcs_residue() -> None:
    """RFC 1662: the register run over data and its FCS (low byte first) ends at 0xF0B8."""
    rng = random.Random(4)
    for data in [b"", b"123456789"] + [rng.randbytes(rng.randrange(40)) for _ in range(200)]:
        fcs = crc16(data).to_bytes(2, "little")
        assert crc_register(data + fcs) == CRC_GOOD_RESIDUE
        assert crc16(data + fcs) == CRC_GOOD_RESIDUE ^ 0xFFFF
        assert crc_register(data + fcs[::-1]) != CRC_GOOD_RESIDUE or fcs[0] == fcs[1]


def test_vector_crcs_come_from_the_reference(vectors: dict[str, Any]) -> None:
    assert [c["data"] for c in vectors["crc"]] == [d for d, _ in CRC_LITERALS] + CRC_REFERENCE_DATA
    for c in vectors["crc"]:
        assert c["crc"] == crc_reference(bytes.fromhex(c["data"])), c
    for v in vectors["valid"]:
        raw = cobs_decode(bytes.fromhex(v["frame"])[:-1])
        assert int.from_bytes(raw[-2:], "little") == crc_reference(raw[:-2]), v["name"]
        assert crc_register(raw) == CRC_GOOD_RESIDUE, v["name"]


@pytest.mark.parametrize(("raw", "stuffed"), COBS_LITERALS)
def test_cobs_literals(raw: bytes, stuffed: bytes) -> None:
    assert cobs_encode(raw) == stuffed
    assert cobs_decode(stuffed) == raw


def test_cobs_roundtrip_random() -> None:
    rng = random.Random(5)
    for _ in range(300):
        n = rng.choice([0, 1, 5, 253, 254, 255, 508, 600])
        data = bytes(rng.choice([0, 0, 1, 255, rng.randrange(256)]) for _ in range(n))
        stuffed = cobs_encode(data)
        assert 0 not in stuffed
        assert len(stuffed) <= n + n // 254 + 1
        assert cobs_decode(stuffed) == data


def test_valid_vectors(vectors: dict[str, Any]) -> None:
    assert len(vectors["valid"]) >= 8
    for v in vectors["valid"]:
        msg = _message_of(v)
        frame = bytes.fromhex(v["frame"])
        assert encode(msg, v["seq"]) == frame, v["name"]
        assert decode(frame) == Packet(v["seq"], msg), v["name"]
        assert decode(frame[:-1]) == Packet(v["seq"], msg), "delimiter is optional for decode"
        assert len(frame) == frame_len(MsgType[v["type"]])


def test_invalid_vectors(vectors: dict[str, Any]) -> None:
    kinds = set()
    for v in vectors["invalid"]:
        with pytest.raises(ProtocolError) as info:
            decode(bytes.fromhex(v["frame"]))
        assert info.value.kind.value == v["error"], v["name"]
        kinds.add(info.value.kind)
    assert kinds == set(ErrorKind)


def test_stream_vector_any_chunking(vectors: dict[str, Any]) -> None:
    data = bytes.fromhex(vectors["stream"]["bytes"])
    want = vectors["stream"]["results"]
    assert want.count("ok:4") == 1 and "err:crc" in want and want[-1] == "ok:5"
    rng = random.Random(1)
    for trial in range(50):
        reader = FrameReader()
        out: list[Packet | ProtocolError] = []
        i = 0
        while i < len(data):
            step = 1 if trial == 0 else rng.randint(0, 40)
            out += reader.feed(data[i : i + step])
            i += step
        assert _results(out) == want


def test_frame_sizes() -> None:
    assert [frame_len(t) for t in (MsgType.COMMAND, MsgType.HEARTBEAT, MsgType.STATUS)] == [
        17,
        8,
        40,
    ]


def test_every_single_byte_corruption_is_rejected() -> None:
    """Every single-bit flip of a status frame's stuffed bytes is rejected."""
    msg = Status(123, 4, 0, (1, -1, 2, -2), (3, 4, 5, 6), (1, 0, 1, 0))
    frame = encode(msg, 99)
    for i in range(len(frame) - 1):
        for bit in range(8):
            bad = bytearray(frame)
            bad[i] ^= 1 << bit
            with pytest.raises(ProtocolError):
                decode(bytes(bad))


def test_encode_rejects_bad_arguments() -> None:
    with pytest.raises(ValueError, match="seq"):
        encode(Heartbeat(), 65536)
    with pytest.raises(ValueError, match="duty"):
        Command((256, 0, 0, 0), (0, 0, 0, 0), enable=True)
    with pytest.raises(ValueError, match="direction"):
        Command((0, 0, 0, 0), (0, 2, 0, 0), enable=True)
    with pytest.raises(ValueError, match="counts"):
        Status(0, 0, 0, (2**31, 0, 0, 0), (0,) * 4, (0,) * 4)
    with pytest.raises(TypeError):
        encode("hello", 0)  # type: ignore[arg-type]


@pytest.mark.firmware
def test_cpp_codec_against_vectors(tmp_path: Path) -> None:
    """Build firmware/test_protocol.cpp with g++ and run it on the same vector file."""
    gxx = shutil.which("g++")
    require(
        gxx is not None,
        "g++",
        "the firmware codec test needs a host C++17 compiler (scripts/test installs g++)",
    )
    assert gxx is not None
    exe = tmp_path / "test_protocol"
    build = subprocess.run(
        [
            gxx, "-std=c++17", "-Wall", "-Wextra", "-Werror", "-O1",
            str(FIRMWARE / "test_protocol.cpp"), str(FIRMWARE / "imrac_exo" / "protocol.cpp"),
            "-o", str(exe),
        ],
        capture_output=True, text=True, check=False,
    )  # fmt: skip
    assert build.returncode == 0, build.stderr
    run = subprocess.run(
        [str(exe), str(VECTORS)], capture_output=True, text=True, timeout=60, check=False
    )
    assert run.returncode == 0, run.stdout + run.stderr
    assert run.stdout.strip().endswith(", 0 failures"), run.stdout


if __name__ == "__main__":
    if sys.argv[1:] != ["--write"]:
        sys.exit("usage: python tests/test_protocol.py --write")
    VECTORS.write_text(_dump(build_vectors()))
    print(f"wrote {VECTORS}")
