"""The MAVLink receiver drops and counts every bad frame by kind; neighbours still decode."""

from __future__ import annotations

import math
import struct
from collections.abc import Callable
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as mavlink2

from protocols.errors import ProtocolError
from protocols.mavlink_codec import (
    MavlinkEncoder,
    MavlinkReceiver,
    MavlinkRxCounters,
    jetson_encoder,
    jetson_receiver,
    stm32_encoder,
    stm32_receiver,
)
from protocols.mavlink_messages import (
    CommandAck,
    CommandLong,
    Heartbeat,
    PositionTargetLocalNed,
    ServoOutputRaw,
)
from protocols.mavlink_world import (
    PositionFix,
    ReferenceSetpoint,
    position_target_from_reference,
    vision_position_from_fix,
)
from tests.protocols.mav_helpers import raw_frame

HB = Heartbeat(18, 8, 0, 0, 4)


def _ref(t_us: int = 20_000) -> PositionTargetLocalNed:
    return position_target_from_reference(ReferenceSetpoint(t_us, *([0.75] * 11)), 1, 1)


def _only(c: MavlinkRxCounters, **expected: int) -> None:
    """Every drop counter is 0 except the ones named."""
    kinds = (
        "crc_error",
        "unknown_id",
        "bad_length",
        "bad_flags",
        "unsigned",
        "bad_signature",
        "replayed",
        "non_finite",
        "out_of_range",
        "wrong_target",
    )
    got = {k: getattr(c, k) for k in kinds if getattr(c, k)}
    assert got == {k: v for k, v in expected.items() if k in kinds}
    for k, v in expected.items():
        if k not in kinds:
            assert getattr(c, k) == v, k


def _sandwich(
    bad: bytes | Callable[[MavlinkEncoder], bytes],
) -> tuple[list[bytes], MavlinkReceiver, list[bytes]]:
    """valid, bad, valid, valid fed to the STM32 receiver; returns (delivered, rx, valid).

    A callable ``bad`` is given the encoder of the valid frames (sequence numbers in order).
    """
    enc = jetson_encoder()
    a = enc.encode(HB, 0)
    if callable(bad):
        bad = bad(enc)
    b = enc.encode(_ref(40_000), 40_000)
    c = enc.encode(vision_position_from_fix(PositionFix(39_000, 1.0, 2.0, -3.0)), 40_000)
    rx = stm32_receiver()
    got = rx.feed(a + bad + b + c)
    return [g.frame for g in got], rx, [a, b, c]


def test_crc_error_is_counted_and_neighbours_decode() -> None:
    f = bytearray(jetson_encoder().encode(HB, 0))
    f[12] ^= 0x40
    got, rx, valid = _sandwich(bytes(f))
    assert got == valid
    _only(rx.counters, crc_error=1, frames_ok=3)


def test_unknown_and_off_link_ids() -> None:
    mav = mavlink2.MAVLink(None, 1, 191)
    off_link = mavlink2.MAVLink_param_request_list_message(1, 1).pack(mav)  # common, not ours
    unknown = raw_frame(0xABCDE, b"\x01\x02\x03", 0)
    got, rx, valid = _sandwich(off_link + unknown)
    assert got == valid
    _only(rx.counters, unknown_id=2)


def test_bad_length_zero_and_too_long() -> None:
    zero = raw_frame(0, b"", 50)
    long = raw_frame(0, bytes(range(1, 30)), 50)  # HEARTBEAT is at most 9 bytes
    got, rx, valid = _sandwich(zero + long)
    assert got == valid
    _only(rx.counters, bad_length=2)


def test_unsupported_incompat_flags() -> None:
    f = raw_frame(0, bytes(HB.to_mavlink().pack(mavlink2.MAVLink(None))[10:-2]), 50, iflags=0x02)
    got, rx, valid = _sandwich(f)
    assert got == valid
    _only(rx.counters, bad_flags=1)


def test_truncated_frames_and_garbage_between_frames() -> None:
    enc = jetson_encoder()
    whole = enc.encode(_ref(), 20_000)
    hb = enc.encode(HB, 0)
    for cut in (3, 11, 30, len(whole) - 14, len(whole) - 13, len(whole) - 1):
        got, rx, valid = _sandwich(whole[:cut] + b"\x00\x13\x11 garbage \x7f" + hb[:5])
        assert got == valid, (cut, rx.last_drop)
        assert rx.counters.dropped >= 1


def test_garbage_alone_is_skipped_bytes() -> None:
    rng = np.random.default_rng(3)
    junk = bytes(int(b) for b in rng.integers(0, 0xFD, size=500))  # no 0xFD in it
    got, rx, valid = _sandwich(junk)
    assert got == valid
    _only(rx.counters, bytes_skipped=500, frames_ok=3)


def test_mavlink1_frames_are_not_part_of_the_link() -> None:
    mav = mavlink2.MAVLink(None, 1, 191)
    v1 = HB.to_mavlink().pack(mav, force_mavlink1=True)
    got, rx, valid = _sandwich(v1)
    assert got == valid
    assert rx.counters.bytes_skipped == len(v1) and rx.counters.dropped == 0


@pytest.mark.parametrize(
    ("field", "value", "kind"),
    [
        ("x", math.nan, "non_finite"),
        ("vz", math.inf, "non_finite"),
        ("yaw_rate", -math.inf, "non_finite"),
        ("x", 1500.0, "out_of_range"),
        ("vy", -10.5, "out_of_range"),
        ("afz", 60.0, "out_of_range"),
        ("yaw", 1001.0, "out_of_range"),
        ("type_mask", 0x0C00, "out_of_range"),
        ("coordinate_frame", mavlink2.MAV_FRAME_BODY_NED, "out_of_range"),
        ("target_system", 2, "wrong_target"),
        ("target_component", 5, "wrong_target"),
    ],
)
def test_bad_reference_values(field: str, value: float, kind: str) -> None:
    rec = replace(_ref(), **{field: value})  # type: ignore[arg-type]
    got, rx, valid = _sandwich(lambda enc: enc.encode(rec, 20_000, validate=False))
    assert got == valid
    _only(rx.counters, **{kind: 1}, seq_lost=0)  # authentic: its sequence number counts
    assert field in rx.last_drop or kind == "wrong_target"


@pytest.mark.parametrize(
    ("cmd", "kind"),
    [
        (CommandLong(1, 1, mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 0, math.nan), "non_finite"),
        (CommandLong(1, 1, mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 0, 2.0), "out_of_range"),
        (CommandLong(1, 1, mavlink2.MAV_CMD_DO_SET_MODE, 0, 1.0, 2.5), "out_of_range"),
        (CommandLong(3, 1, mavlink2.MAV_CMD_DO_SET_MODE, 0, 1.0, 2.0), "wrong_target"),
    ],
)
def test_bad_commands(cmd: CommandLong, kind: str) -> None:
    got, rx, valid = _sandwich(lambda enc: enc.encode(cmd, 0, validate=False))
    assert got == valid
    _only(rx.counters, **{kind: 1})


def test_commands_are_delivered_and_unsupported_ones_pass_through() -> None:
    enc, rx = jetson_encoder(), stm32_receiver()
    arm = CommandLong.arm_disarm(True, 1, 1)
    mode = CommandLong.set_mode(3, 1, 0)  # component 0: all components
    other = CommandLong(1, 1, mavlink2.MAV_CMD_NAV_LAND, 0, 4.0)
    got = [g.message for g in rx.feed(b"".join(enc.encode(c, 0) for c in (arm, mode, other)))]
    assert got == [arm, mode, other]
    assert isinstance(got[0], CommandLong) and got[0].arm_request is True
    assert isinstance(got[1], CommandLong) and got[1].mode_request == 3
    assert isinstance(got[2], CommandLong) and got[2].arm_request is None
    # An unsupported command is not value-checked: the firmware answers UNSUPPORTED.
    [nan_cmd] = rx.feed(enc.encode(replace(other, param1=math.nan), 0, validate=False))
    assert isinstance(nan_cmd.message, CommandLong) and math.isnan(nan_cmd.message.param1)


def test_sequence_gaps_count_lost_frames() -> None:
    enc = jetson_encoder()
    frames = [enc.encode(HB, 0) for _ in range(300)]
    keep = [f for i, f in enumerate(frames) if i % 7 != 3]  # drop every 7th frame
    rx = stm32_receiver()
    assert len(rx.feed(b"".join(keep))) == len(keep)
    assert rx.counters.seq_lost == len(frames) - len(keep)


def test_sequence_is_per_sender() -> None:
    a = jetson_encoder()
    b = stm32_encoder()  # another component (and system/component pair)
    rx = MavlinkReceiver([Heartbeat], 1, 1, key=None)
    data = b"".join(a.encode(HB, 0) + b.encode(HB, 0) for _ in range(20))
    assert len(rx.feed(data)) == 40
    assert rx.counters.seq_lost == 0


@settings(max_examples=40, deadline=None)
@given(st.lists(st.integers(0, 10_000), max_size=12))
def test_chunking_does_not_change_the_result(cuts: list[int]) -> None:
    enc = jetson_encoder()
    bad = bytearray(enc.encode(_ref(), 20_000))
    bad[20] ^= 1
    data = (
        enc.encode(HB, 0)
        + b"\x01\xfd\x02"
        + bytes(bad)
        + enc.encode(_ref(40_000), 40_000)
        + enc.encode(HB, 0)[:7]
        + enc.encode(HB, 0)
        + b"\xfd" * 3
        + enc.encode(_ref(60_000), 60_000)
    )
    whole = stm32_receiver()
    expect = [g.frame for g in whole.feed(data)]
    pieces = sorted({c % (len(data) + 1) for c in cuts})
    rx = stm32_receiver()
    got: list[bytes] = []
    start = 0
    for c in [*pieces, len(data)]:
        got += [g.frame for g in rx.feed(data[start:c])]
        start = c
    assert got == expect
    assert rx.counters == whole.counters


def test_byte_at_a_time_equals_whole_buffer() -> None:
    enc = stm32_encoder()
    data = b"".join(
        [
            enc.encode(HB, 0),
            enc.encode(ServoOutputRaw(5, 0, (1500,) * 16), 0),
            b"junk\xfd\x09",
            enc.encode(CommandAck(400, 0, 1, 191), 100),
        ]
    )
    a, b = jetson_receiver(), jetson_receiver()
    whole = [g.frame for g in a.feed(data)]
    single = [g.frame for i in range(len(data)) for g in b.feed(data[i : i + 1])]
    assert whole == single and len(whole) == 3
    assert a.counters == b.counters


def test_buffer_does_not_grow_without_bound() -> None:
    rx = stm32_receiver()
    rx.feed(b"\xfd" + bytes([250]) + bytes(8) + bytes(100))  # waits for a long frame
    assert rx.pending_bytes <= 280
    rx.feed(bytes(2000))
    assert rx.pending_bytes < 10


def test_receiver_configuration_errors() -> None:
    with pytest.raises(ProtocolError, match="needs a signing key"):
        MavlinkReceiver(
            [PositionTargetLocalNed],
            1,
            1,
            key=None,
            require_signed=["SET_POSITION_TARGET_LOCAL_NED"],
        )
    with pytest.raises(ProtocolError, match="not accepted on this link"):
        MavlinkReceiver([Heartbeat], 1, 1, require_signed=["COMMAND_LONG"])
    with pytest.raises(ProtocolError, match="exactly 32 bytes"):
        MavlinkReceiver([Heartbeat], 1, 1, key=b"short")


def test_counters_are_a_snapshot() -> None:
    rx = stm32_receiver()
    snap = rx.counters
    rx.feed(jetson_encoder().encode(HB, 0))
    assert snap.frames_ok == 0 and rx.counters.frames_ok == 1
    assert rx.counters.as_dict()["frames_ok"] == 1


def test_hand_built_frame_matches_encoder() -> None:
    # The helper builds the same bytes as pymavlink: the tests above rely on it.
    mav = mavlink2.MAVLink(None, 1, 191)
    f = HB.to_mavlink().pack(mav)
    assert raw_frame(0, bytes(f[10:-2]), 50) == f
    assert struct.unpack("<H", f[-2:])[0] == mavlink2.x25crc(f[1:-2] + bytes((50,))).crc
