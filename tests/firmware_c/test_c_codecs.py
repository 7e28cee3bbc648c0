"""The generated C codecs against the Python ones, byte for byte.

The MAVLink C library comes from pymavlink's mavgen (C, MAVLink 2, common dialect) and the
CAN pack/unpack code from ``cantools generate_c_source protocols/tasr.dbc``, both generated
at build time into the build directory. For every message on the UART (the link's whole
set, ``LINK_MESSAGES``) and every frame of the DBC: random values are encoded in C and in
Python, the bytes compared, and each side decodes the other's bytes to the same values.
"""

from __future__ import annotations

import ctypes
import struct
from operator import attrgetter
from typing import Any

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink2

from protocols.can_codec import load_cantools_database
from protocols.mavlink_codec import DEFAULT_SIGNING_KEY, LINK_MESSAGES

RNG_SEED = 8812  # [-]
N_FRAMES = 40  # random frames per message
MAX_FRAME = 280  # [B] MAVLink 2: 10 header + 255 payload + 2 CRC + 13 signature
SYSID, COMPID = 1, 191

_P8 = ctypes.POINTER(ctypes.c_uint8)
_INTS = {
    "uint8_t": (0, 2**8 - 1), "int8_t": (-(2**7), 2**7 - 1),
    "uint16_t": (0, 2**16 - 1), "int16_t": (-(2**15), 2**15 - 1),
    "uint32_t": (0, 2**32 - 1), "int32_t": (-(2**31), 2**31 - 1),
    "uint64_t": (0, 2**64 - 1), "int64_t": (-(2**63), 2**63 - 1),
}  # fmt: skip


@pytest.fixture(scope="module")
def glue(clib: ctypes.CDLL) -> ctypes.CDLL:
    clib.tasr_glue_mavlink_encode.restype = ctypes.c_int
    clib.tasr_glue_mavlink_encode.argtypes = [
        ctypes.c_uint32, _P8, ctypes.c_size_t, ctypes.c_uint8, ctypes.c_uint8, ctypes.c_uint8,
        _P8, ctypes.c_uint8, ctypes.c_uint64, _P8,
    ]  # fmt: skip
    clib.tasr_glue_mavlink_decode.restype = ctypes.c_int
    clib.tasr_glue_mavlink_decode.argtypes = [
        _P8,
        ctypes.c_size_t,
        ctypes.POINTER(ctypes.c_uint32),
        _P8,
    ]
    clib.tasr_glue_can_pack.restype = ctypes.c_int
    clib.tasr_glue_can_pack.argtypes = [
        ctypes.c_uint32,
        ctypes.POINTER(ctypes.c_int64),
        _P8,
        ctypes.c_size_t,
    ]
    clib.tasr_glue_can_unpack.restype = ctypes.c_int
    clib.tasr_glue_can_unpack.argtypes = [
        ctypes.c_uint32,
        _P8,
        ctypes.c_size_t,
        ctypes.POINTER(ctypes.c_int64),
    ]
    return clib


def _buf(data: bytes, size: int | None = None) -> Any:
    n = len(data) if size is None else size
    return (ctypes.c_uint8 * max(n, 1)).from_buffer_copy(data.ljust(max(n, 1), b"\0"))


# --- MAVLink ----------------------------------------------------------------------------------

MAV_CLASSES = sorted(
    {rec.MAV_CLASS for recs in LINK_MESSAGES.values() for rec in recs}, key=lambda c: c.msgname
)


def _value(rng: np.random.Generator, ftype: str, length: int) -> Any:
    if ftype == "char":
        n = int(rng.integers(0, length + 1))
        return bytes(rng.integers(0x21, 0x7F, size=n).tolist())

    def one() -> Any:
        if ftype in ("float", "double"):  # float32-representable, many magnitudes
            return float(np.float32(rng.normal(0, 10.0 ** rng.uniform(-3, 4))))
        lo, hi = _INTS[ftype]
        return int(rng.integers(lo, hi, endpoint=True, dtype=np.uint64 if lo == 0 else np.int64))

    return [one() for _ in range(length)] if length else one()


# fields whose value the protocol fixes (the C packer writes the constant, not the field)
FIXED = {("HEARTBEAT", "mavlink_version"): 3}


def _random_message(rng: np.random.Generator, cls: type[Any]) -> Any:
    lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths, strict=True))
    args = [
        FIXED.get((cls.msgname, n), _value(rng, t, lengths[n]))
        for n, t in zip(cls.fieldnames, cls.fieldtypes, strict=True)
    ]
    return cls(*args)


def _pack_py(msg: Any, seq: int, signed: bool, timestamp: int = 0) -> bytes:
    mav = mavlink2.MAVLink(None, srcSystem=SYSID, srcComponent=COMPID)
    mav.seq = seq
    if signed:
        mav.signing.secret_key = DEFAULT_SIGNING_KEY
        mav.signing.link_id = 7
        mav.signing.timestamp = timestamp
        mav.signing.sign_outgoing = True
    return bytes(msg.pack(mav))


def _fields(msg: Any) -> dict[str, Any]:
    """The message's field values (character arrays as text, as a decoded message has them)."""
    out = {}
    for name in msg.fieldnames:
        v = getattr(msg, name)
        out[name] = v.decode("ascii") if isinstance(v, bytes) else v
    return out


def _full_payload(msg: Any) -> bytes:
    """The C struct's bytes: the wire payload before MAVLink 2's trailing-zero truncation."""
    size = struct.calcsize(type(msg).unpacker.format)
    return bytes(msg.get_payload()).ljust(size, b"\0")


@pytest.mark.parametrize("signed", [False, True], ids=["unsigned", "signed"])
@pytest.mark.parametrize("cls", MAV_CLASSES, ids=lambda c: c.msgname)
def test_mavlink_c_and_python_frames_are_identical(
    glue: ctypes.CDLL, cls: type[Any], signed: bool
) -> None:
    rng = np.random.default_rng([RNG_SEED, cls.id, int(signed)])
    key = _buf(DEFAULT_SIGNING_KEY) if signed else None
    for k in range(N_FRAMES):
        msg = _random_message(rng, cls)
        seq, ts = k * 37 % 256, 10**12 + 5 * k
        py = _pack_py(msg, seq, signed, ts)
        payload = _full_payload(msg)
        out = _buf(b"", MAX_FRAME)
        n = glue.tasr_glue_mavlink_encode(
            cls.id, _buf(payload), len(payload), SYSID, COMPID, seq, key, 7, ts, out
        )
        assert bytes(out)[:n] == py, (cls.msgname, k)
        # Python decodes the C frame (signature checked when signed) ...
        rx = mavlink2.MAVLink(None)
        if signed:
            rx.signing.secret_key = DEFAULT_SIGNING_KEY
        (got,) = rx.parse_buffer(bytes(out)[:n])
        assert got.get_type() == cls.msgname and _fields(got) == _fields(msg)
        assert got.get_signed() == signed
        # ... and C decodes the Python frame to the same struct bytes
        msgid = ctypes.c_uint32()
        back = _buf(b"", 256)
        size = glue.tasr_glue_mavlink_decode(_buf(py), len(py), ctypes.byref(msgid), back)
        assert (msgid.value, bytes(back)[:size]) == (cls.id, payload)


def test_every_link_message_is_in_the_glue() -> None:
    names = {c.msgname for c in MAV_CLASSES}
    assert {"HEARTBEAT", "SET_POSITION_TARGET_LOCAL_NED", "COMMAND_ACK"} <= names


# --- CAN ------------------------------------------------------------------------------------

DB: Any = load_cantools_database()


def _raw_range(sig: Any) -> tuple[int, int]:
    """Raw values the signal's bit length holds that also lie in its physical range."""
    lo, hi = (
        (-(2 ** (sig.length - 1)), 2 ** (sig.length - 1) - 1)
        if sig.is_signed
        else (0, 2**sig.length - 1)
    )
    if sig.minimum is not None:
        lo = max(lo, int(np.ceil((sig.minimum - sig.offset) / sig.scale - 1e-9)))
    if sig.maximum is not None:
        hi = min(hi, int(np.floor((sig.maximum - sig.offset) / sig.scale + 1e-9)))
    return lo, hi


CAN_MESSAGES: list[Any] = sorted(DB.messages, key=attrgetter("frame_id"))


@pytest.mark.parametrize("msg", CAN_MESSAGES, ids=attrgetter("name"))
def test_can_c_and_python_frames_are_identical(glue: ctypes.CDLL, msg: Any) -> None:
    rng = np.random.default_rng([RNG_SEED, msg.frame_id])
    for _ in range(N_FRAMES):
        raw = {s.name: int(rng.integers(*_raw_range(s), endpoint=True)) for s in msg.signals}
        py = bytes(msg.encode(raw, scaling=False, strict=True))
        values = (ctypes.c_int64 * len(msg.signals))(*(raw[s.name] for s in msg.signals))
        out = _buf(b"", msg.length)
        assert glue.tasr_glue_can_pack(msg.frame_id, values, out, msg.length) == msg.length
        assert bytes(out) == py, msg.name
        back = (ctypes.c_int64 * len(msg.signals))()
        assert glue.tasr_glue_can_unpack(msg.frame_id, _buf(py), msg.length, back) == 0
        assert list(back) == [raw[s.name] for s in msg.signals]
        assert msg.decode(bytes(out), scaling=False, decode_choices=False) == raw
