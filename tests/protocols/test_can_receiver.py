"""The CAN receiver: per-id checks in order, every bad frame counted by kind."""

from __future__ import annotations

import pytest

from protocols.can_codec import (
    CanReceiver,
    CanTransmitter,
    DecodedCanFrame,
    load_database,
    merge_pwm,
)
from protocols.errors import EncodeError
from protocols.frames import CanFrame
from protocols.fuzz import pack_unchecked

DB = load_database()


def _stm32_rx() -> CanReceiver:
    return CanReceiver(["IMU_YAW", "DEPTH", "ACT_HB", "IMU_HB", "DEPTH_HB"])


def test_valid_frames_decode_to_raw_values() -> None:
    tx, rx = CanTransmitter(), _stm32_rx()
    fid, data = tx.frame("IMU_YAW", {"Yaw": -31416, "YawRate": 1234})
    got = rx.feed(CanFrame(1_000, fid, data))
    assert got is not None and got.name == "IMU_YAW" and got.timestamp_us == 1_000
    assert got.raw == {"Yaw": -31416, "YawRate": 1234} and got.counter == 0
    assert rx.counters("IMU_YAW").frames_ok == 1


def test_each_bad_kind_is_counted() -> None:
    tx, rx = CanTransmitter(), _stm32_rx()
    depth = DB.message("DEPTH")
    good = [tx.frame("DEPTH", [k * 100]) for k in range(6)]
    t = 0  # [µs] the DEPTH node sends every 20 ms

    def feed(frame: tuple[int, bytes], dt: int = 0) -> object:
        return rx.feed_raw(frame[0], frame[1], t + dt)

    assert feed(good[0]) is not None
    t = 20_000
    assert feed((good[1][0], good[1][1][:-1])) is None  # wrong DLC
    assert feed((good[1][0], good[1][1] + b"\x00")) is None
    bad_crc = bytearray(good[1][1])
    bad_crc[3] ^= 0x08
    assert feed((good[1][0], bytes(bad_crc))) is None  # CRC
    assert feed(good[1]) is not None
    assert feed(good[1], 100) is None  # stale: the same frame again
    t = 80_000
    got = feed(good[4])  # counters 2, 3 never arrived
    assert isinstance(got, DecodedCanFrame) and got.lost_before == 2
    oor = pack_unchecked(depth, 5, [depth.signal("Depth").raw_max + 1])  # CRC fine, beyond range
    t = 100_000
    assert rx.feed_raw(depth.frame_id, oor, t) is None
    assert feed(good[5], 50) is not None  # the refused frame did not take counter 5
    assert feed(good[4], 100) is None  # counter 4 again after 5: a replay
    spoof = depth.pack(5, [7])  # counter 5 again, other bytes: a second sender
    assert rx.feed_raw(depth.frame_id, spoof, t + 200) is None
    assert rx.feed_raw(0x555, b"\x00", t) is None  # unknown id
    assert rx.feed_raw(0x200, bytes(8), t) is None  # a PWM frame: not for this node
    c = rx.counters("DEPTH")
    assert c.as_dict() == {
        "frames_ok": 4,
        "wrong_dlc": 2,
        "crc_error": 1,
        "stale_counter": 1,
        "counter_conflict": 1,
        "replayed": 1,
        "counter_jumps": 1,
        "lost_frames": 2,
        "out_of_range": 1,
    }
    assert c.dropped == 7
    assert rx.unknown_id == 1 and rx.filtered == 1


def test_frame_on_the_wrong_id_fails_its_crc() -> None:
    # Data ids differ per message: a payload moved to another id of the same DLC is refused.
    tx, rx = CanTransmitter(), CanReceiver()
    _, data = tx.frame("PWM_CMD_0", [1500] * 4)
    assert rx.feed_raw(0x201, data) is None
    assert rx.counters("PWM_CMD_1").crc_error == 1


def test_first_frame_accepts_any_counter_and_wrap_is_not_a_jump() -> None:
    tx, rx = CanTransmitter(), CanReceiver(["DEPTH"])
    for _ in range(9):
        tx.frame("DEPTH", [0])  # the receiver starts listening late
    for _ in range(30):
        assert rx.feed_raw(*tx.frame("DEPTH", [1])) is not None
    c = rx.counters("DEPTH")
    assert c.counter_jumps == 0 and c.frames_ok == 30


def test_out_of_range_signed_minimum_is_refused() -> None:
    layout = DB.message("IMU_YAW")
    rx = CanReceiver(["IMU_YAW"])
    assert rx.feed_raw(layout.frame_id, pack_unchecked(layout, 0, [0, -32768])) is None
    assert rx.counters("IMU_YAW").out_of_range == 1


def test_actuator_node_rebuilds_the_pwm_vector() -> None:
    tx = CanTransmitter()
    rx = CanReceiver([f"PWM_CMD_{k}" for k in range(5)] + ["STM32_HB"])
    pulses = tuple(1100 + 40 * i for i in range(18))
    state: tuple[int, ...] = (0,) * 18
    for fid, data in tx.pwm_frames(pulses):
        got = rx.feed_raw(fid, data)
        assert got is not None
        state = merge_pwm(state, got)
    assert state == pulses
    hb = rx.feed_raw(*tx.frame("STM32_HB", {"State": 1, "FaultFlags": 0, "RxErrors": 7}))
    assert hb is not None
    with pytest.raises(EncodeError, match="not a PWM frame"):
        merge_pwm(state, hb)


def test_receiver_configuration_errors() -> None:
    with pytest.raises(EncodeError, match=r"not in tasr\.dbc"):
        CanReceiver(["IMU"])
    with pytest.raises(EncodeError, match="not accepted"):
        _stm32_rx().counters("PWM_CMD_0")
