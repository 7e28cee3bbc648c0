"""The receiver decodes payloads as pymavlink's own ``decode`` does, for every link message.

The receiver checks framing, CRC and signature itself and then unpacks the payload with the
message's pymavlink layout (field order, arrays, strings, MAVLink 2 zero trimming). Here
seeded pseudo-random payloads of every accepted message type, of every length, go through
both paths and must give the same record, or be refused by both.
"""

from __future__ import annotations

import random

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from protocols.errors import EncodeError
from protocols.mavlink_codec import LINK_MESSAGES, MavlinkReceiver
from protocols.mavlink_messages import (
    DEFAULT_LIMITS,
    Attitude,
    CommandAck,
    CommandLong,
    DebugVect,
    Heartbeat,
    LocalPositionNed,
    MavMessage,
    PositionTargetLocalNed,
    ServoOutputRaw,
    SysStatus,
    VisionPositionEstimate,
)
from tests.protocols.mav_helpers import raw_frame

FRAMES_PER_TYPE = 400
# one valid record of each message on the link (targets 0/0: the receiver below)
VALID: dict[type[MavMessage], MavMessage] = {
    Heartbeat: Heartbeat(mavlink2.MAV_TYPE_SUBMARINE, 0, 0, 0, mavlink2.MAV_STATE_ACTIVE),
    PositionTargetLocalNed: PositionTargetLocalNed(
        20, 1.0, -2.0, 0.5, 0.1, 0.0, 0.0, 0.0, 0.01, 0.0, 0.3, 0.05, 0, 0
    ),
    VisionPositionEstimate: VisionPositionEstimate(123_456, 1.0, 2.0, -0.5),
    CommandLong: CommandLong.arm_disarm(True, 0, 0),
    CommandAck: CommandAck(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 0),
    Attitude: Attitude(40, 0.0, 0.0, 1.5, 0.0, 0.0, 0.2),
    LocalPositionNed: LocalPositionNed(60, 1.0, 2.0, -0.5, 0.2, 0.1, 0.0),
    ServoOutputRaw: ServoOutputRaw(80, 0, (1500,) * 16),
    SysStatus: SysStatus(1, 1, 1, 10, 0, 0, 0, 0, 0, 0),
    DebugVect: DebugVect("LESO_Z3", 100, 0.5, -0.1, 0.2),
}
RECORDS = sorted({r for recs in LINK_MESSAGES.values() for r in recs}, key=lambda r: r.msg_id())


def _pymavlink_record(rec: type[MavMessage], frame: bytes) -> MavMessage | None:
    """The record pymavlink's decoder gives, None where the receiver must refuse it."""
    msg = mavlink2.MAVLink(None).decode(bytearray(frame))
    try:
        record = rec.from_mavlink(msg)
    except (EncodeError, ValueError, TypeError):
        return None
    if record.check(DEFAULT_LIMITS) is not None:
        return None
    targets = record.targets()
    if targets is not None and targets != (0, 0):
        return None  # the receiver below is system 0, component 0
    return record


def _full_payload(record: MavMessage) -> bytes:
    """The record's payload at full length (pymavlink's packing, zeros put back)."""
    size: int = record.MAV_CLASS.unpacker.size
    frame = bytes(record.to_mavlink().pack(mavlink2.MAVLink(None)))
    payload = frame[10:-2]
    return payload + bytes(size - len(payload))


def _payload(rng: random.Random, base: bytes) -> bytes:
    """A valid payload with a few bytes replaced at random, often cut to a random length
    (the receiver zero-extends a short payload, as MAVLink 2 trims trailing zeros)."""
    buf = bytearray(base)
    for _ in range(rng.randint(0, 3)):
        buf[rng.randrange(len(buf))] = rng.getrandbits(8)
    n = len(buf) if rng.random() < 0.5 else rng.randint(1, len(buf))
    return bytes(buf[:n])


@pytest.mark.parametrize("rec", RECORDS, ids=lambda r: r.msg_name())
def test_payload_decoding_matches_pymavlink(rec: type[MavMessage]) -> None:
    cls = rec.MAV_CLASS
    rng = random.Random(cls.id)
    rx = MavlinkReceiver([rec], system_id=0, component_id=0, key=None)
    base = _full_payload(VALID[rec])
    accepted = 0
    for _ in range(FRAMES_PER_TYPE):
        frame = raw_frame(cls.id, _payload(rng, base), cls.crc_extra)
        expected = _pymavlink_record(rec, frame)
        got = rx.feed(frame)
        if expected is None:
            assert got == [], (frame.hex(), got)
        else:
            assert len(got) == 1, (frame.hex(), rx.last_drop)
            # repr: NaN in an unchecked field compares equal as text
            assert repr(got[0].message) == repr(expected), frame.hex()
            accepted += 1
    assert FRAMES_PER_TYPE // 10 < accepted < FRAMES_PER_TYPE  # both outcomes exercised
