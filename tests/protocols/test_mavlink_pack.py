"""pack_frame and the fast checksum give pymavlink's bytes, for every message of the dialect."""

from __future__ import annotations

import random
import struct

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from protocols.mavlink_codec import crc16_mcrf4xx, pack_frame

_INT_BITS = {
    "uint8_t": (False, 8),
    "int8_t": (True, 8),
    "uint16_t": (False, 16),
    "int16_t": (True, 16),
    "uint32_t": (False, 32),
    "int32_t": (True, 32),
    "uint64_t": (False, 64),
    "int64_t": (True, 64),
}
MESSAGE_CLASSES = sorted(set(mavlink2.mavlink_map.values()), key=lambda c: c.id)  # the dialect


def _value(rng: random.Random, ftype: str, zero: bool) -> object:
    if ftype == "float":
        return 0.0 if zero else struct.unpack("<f", struct.pack("<f", rng.uniform(-1e6, 1e6)))[0]
    if ftype == "double":
        return 0.0 if zero else rng.uniform(-1e12, 1e12)
    signed, bits = _INT_BITS[ftype]
    if zero:
        return 0
    return (
        rng.randrange(-(1 << (bits - 1)), 1 << (bits - 1)) if signed else rng.randrange(1 << bits)
    )


def _message(cls: type, rng: random.Random, zero: bool) -> mavlink2.MAVLink_message:
    lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths, strict=True))
    args = []
    for name, ftype in zip(cls.fieldnames, cls.fieldtypes, strict=True):
        n = lengths[name]
        if ftype == "char":
            k = 0 if zero else rng.randrange(0, max(1, n) + 1)
            args.append(bytes(rng.randrange(32, 127) for _ in range(k)))
        elif n:
            args.append([_value(rng, ftype, zero or rng.random() < 0.3) for _ in range(n)])
        else:
            args.append(_value(rng, ftype, zero or rng.random() < 0.2))
    return cls(*args)


def _pymavlink_frame(msg: mavlink2.MAVLink_message, seq: int, sysid: int, compid: int,
                     signature: tuple[bytes, int, int] | None) -> bytes:  # fmt: skip
    class Out:
        data = b""

        def write(self, b: bytes) -> None:
            self.data = bytes(b)

    out = Out()
    mav = mavlink2.MAVLink(out, srcSystem=sysid, srcComponent=compid)
    mav.seq = seq
    if signature is not None:
        mav.signing.secret_key, mav.signing.link_id, mav.signing.timestamp = signature
        mav.signing.sign_outgoing = True
    mav.send(msg)
    return out.data


@pytest.mark.parametrize("cls", MESSAGE_CLASSES, ids=lambda c: c.msgname)
def test_pack_frame_is_pymavlinks_frame(cls: type) -> None:
    rng = random.Random(cls.id)
    for trial in range(6):
        msg = _message(cls, rng, zero=trial == 0)
        seq, sysid, compid = rng.randrange(256), rng.randrange(256), rng.randrange(256)
        signature = None
        if trial % 2:
            signature = (rng.randbytes(32), rng.randrange(256), rng.randrange(1 << 48))
        want = _pymavlink_frame(msg, seq, sysid, compid, signature)
        assert pack_frame(msg, seq, sysid, compid, signature) == want


def test_crc16_is_pymavlinks_x25() -> None:
    rng = random.Random(7)
    for n in [0, 1, 2, 3, 50, 255, 300]:
        data = rng.randbytes(n)
        assert crc16_mcrf4xx(data) == mavlink2._x25crc_slow(data).crc
        init = rng.randrange(1 << 16)
        slow = mavlink2._x25crc_slow()
        slow.crc = init
        slow.accumulate(data)
        assert crc16_mcrf4xx(data, init) == slow.crc
