"""Hand-built MAVLink 2 frames for the receiver tests (independent of the encoder)."""

from __future__ import annotations

import struct

from pymavlink.dialects.v20 import common as mavlink2

from protocols.mavlink_codec import frame_signature


def raw_frame(
    msg_id: int,
    payload: bytes,
    crc_extra: int,
    *,
    seq: int = 0,
    sysid: int = 1,
    compid: int = 191,
    iflags: int = 0,
) -> bytes:
    """A MAVLink 2 frame with a correct CRC for ``crc_extra`` (unsigned layout)."""
    header = struct.pack(
        "<BBBBBBBHB",
        0xFD,
        len(payload),
        iflags,
        0,
        seq,
        sysid,
        compid,
        msg_id & 0xFFFF,
        msg_id >> 16,
    )
    crc = mavlink2.x25crc(header[1:] + payload + bytes((crc_extra,))).crc
    return header + payload + struct.pack("<H", crc)


def sign(frame_unsigned_flag_set: bytes, key: bytes, link_id: int, timestamp: int) -> bytes:
    """Append a signature block to a frame whose header already has the SIGNED flag."""
    span = frame_unsigned_flag_set + bytes((link_id,)) + timestamp.to_bytes(6, "little")
    return span + frame_signature(key, span)


def resign(frame: bytes, key: bytes, timestamp: int | None = None) -> bytes:
    """Re-sign a signed frame (same link id; new timestamp if given)."""
    body, link_id = frame[:-13], frame[-13]
    ts = int.from_bytes(frame[-12:-6], "little") if timestamp is None else timestamp
    return sign(body, key, link_id, ts)
