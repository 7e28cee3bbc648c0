"""Listeners on the CAN receiver see exactly the frames that passed, in order."""

from __future__ import annotations

import pytest

from protocols.can_codec import CanReceiver, CanTransmitter, DecodedCanFrame, load_database
from protocols.frames import CanFrame
from protocols.fuzz import pack_unchecked

DB = load_database()


def _frames() -> tuple[list[CanFrame], list[int]]:
    """Frames for the STM32's receiver, good and refused: (frames, indices of the good)."""
    tx = CanTransmitter()
    depth = DB.message("DEPTH")
    too_deep = depth.signal("Depth").raw_max + 1
    d0, d1, _, _, d4 = (tx.frame("DEPTH", [k * 100]) for k in range(5))
    yaw = tx.frame("IMU_YAW", {"Yaw": -31416, "YawRate": 1234})
    bad_crc = bytearray(d1[1])
    bad_crc[3] ^= 0x08
    raw = [
        d0,  # good
        (d1[0], d1[1][:-1]),  # wrong DLC
        (d1[0], bytes(bad_crc)),  # CRC
        d1,  # good
        d1,  # stale counter
        (0x555, b"\x00"),  # not in the DBC
        (0x200, bytes(8)),  # PWM_CMD_0: filtered, not for this node
        yaw,  # good
        (depth.frame_id, pack_unchecked(depth, 2, [too_deep])),  # out of range
        d4,  # good: counter 1 -> 4 is a jump (the refused frame took none), accepted
    ]
    # 20 ms apart, as the DEPTH node sends them: the jump 1 -> 4 fits the time since
    frames = [CanFrame(20_000 * k, fid, data) for k, (fid, data) in enumerate(raw)]
    return frames, [0, 3, 7, 9]


def _stm32_rx() -> CanReceiver:
    return CanReceiver(["IMU_YAW", "DEPTH", "ACT_HB", "IMU_HB", "DEPTH_HB"])


def test_a_listener_sees_the_accepted_frames_only_in_order() -> None:
    frames, good = _frames()
    rx = _stm32_rx()
    seen: list[DecodedCanFrame] = []
    rx.add_listener(seen.append)
    returned = [d for d in (rx.feed(f) for f in frames) if d is not None]
    assert seen == returned
    assert [d.timestamp_us for d in seen] == [frames[k].timestamp_us for k in good]
    assert [d.name for d in seen] == ["DEPTH", "DEPTH", "IMU_YAW", "DEPTH"]
    assert seen[-1].lost_before == 2
    assert rx.totals().frames_ok == len(good) and rx.totals().dropped == 4
    assert rx.unknown_id == 1 and rx.filtered == 1


def test_feed_raw_notifies_as_feed_does() -> None:
    frames, _ = _frames()
    by_frame, by_raw = _stm32_rx(), _stm32_rx()
    seen_frame: list[DecodedCanFrame] = []
    seen_raw: list[DecodedCanFrame] = []
    by_frame.add_listener(seen_frame.append)
    by_raw.add_listener(seen_raw.append)
    for f in frames:
        by_frame.feed(f)
        by_raw.feed_raw(f.arbitration_id, f.data, f.timestamp_us)
    assert seen_raw == seen_frame and len(seen_raw) == 4


def test_a_listener_is_called_after_the_counters_and_before_feed_returns() -> None:
    frames, _ = _frames()
    rx = _stm32_rx()
    ok_at_call: list[int] = []
    rx.add_listener(lambda d: ok_at_call.append(rx.counters(d.name).frames_ok))
    got = rx.feed(frames[0])
    assert got is not None and ok_at_call == [1]


def test_listeners_run_in_the_order_added_and_can_be_removed() -> None:
    frames, _ = _frames()
    rx = _stm32_rx()
    calls: list[tuple[str, int]] = []

    def first(d: DecodedCanFrame) -> None:
        calls.append(("first", d.timestamp_us))

    def second(d: DecodedCanFrame) -> None:
        calls.append(("second", d.timestamp_us))

    rx.add_listener(first)
    rx.add_listener(second)
    for f in frames[:4]:
        rx.feed(f)
    assert calls == [("first", 0), ("second", 0), ("first", 60_000), ("second", 60_000)]
    rx.remove_listener(second)
    calls.clear()
    for f in frames[4:]:
        rx.feed(f)
    assert calls == [("first", 140_000), ("first", 180_000)]
    with pytest.raises(ValueError):
        rx.remove_listener(second)
