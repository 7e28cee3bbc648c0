"""The replay's bit-for-bit comparison of one tick's outputs, and MAVLink frame splitting."""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from hil_bridge.commands.replay import TickOutputs, mavlink_frames, tick_differences
from hil_bridge.ports.taps import ReplayHal, TickIo
from protocols.mavlink_codec import DEFAULT_SIGNING_KEY, SigningConfig, stm32_encoder
from protocols.mavlink_messages import CommandAck, Heartbeat
from protocols.mavlink_world import YawEstimate, attitude_from_yaw

PWM = [1500 + 10 * c for c in range(18)]


def telemetry(signed: bool) -> bytes:
    """HEARTBEAT + ATTITUDE (never signed), then a signed COMMAND_ACK if ``signed``."""
    enc = stm32_encoder(signing=SigningConfig(key=DEFAULT_SIGNING_KEY))
    hb = Heartbeat(
        type=mavlink2.MAV_TYPE_SUBMARINE,
        autopilot=mavlink2.MAV_AUTOPILOT_GENERIC,
        base_mode=0,
        custom_mode=2,
        system_status=mavlink2.MAV_STATE_ACTIVE,
    )
    att = attitude_from_yaw(YawEstimate(41_000, 0.25, 0.01))
    data = enc.encode(hb, 41_000) + enc.encode(att, 41_000)
    if signed:
        ack = CommandAck(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, mavlink2.MAV_RESULT_ACCEPTED, 1, 2)
        frame = enc.encode(ack, 41_000)
        assert frame[2] & 0x01  # the signed flag: 13 more bytes after the CRC
        data += frame
    return data


def recorded_tick(uart: bytes) -> TickIo:
    return TickIo(
        t_us=41_000,
        uart_out=bytearray(uart),
        can_out=[(0x200, bytes(range(8)), True), (0x205, bytes(8), False)],
        pwm=list(PWM),
    )


def outputs_of(io: TickIo) -> TickOutputs:
    return TickOutputs(bytes(io.uart_out), tuple((i, d) for i, d, _ in io.can_out), tuple(io.pwm))


@pytest.mark.parametrize("signed", [False, True])
def test_mavlink_frames_names_and_lengths(signed: bool) -> None:
    data = telemetry(signed)
    frames = mavlink_frames(data)
    names = ["HEARTBEAT", "ATTITUDE"] + (["COMMAND_ACK"] if signed else [])
    assert [name for name, _ in frames] == names
    assert b"".join(f for _, f in frames) == data
    assert mavlink_frames(data + b"\x00\x01")[-1] == ("(unframed bytes)", b"\x00\x01")
    assert mavlink_frames(b"") == []


def test_identical_tick_has_no_differences() -> None:
    io = recorded_tick(telemetry(True))
    assert tick_differences(outputs_of(io), io) == []


def test_uart_difference_names_the_frame() -> None:
    data = telemetry(False)
    io = recorded_tick(data)
    changed = bytearray(data)
    changed[-3] ^= 0x40  # inside ATTITUDE
    diffs = tick_differences(TickOutputs(bytes(changed), outputs_of(io).can, tuple(PWM)), io)
    assert len(diffs) == 1
    assert diffs[0].startswith("UART:")
    assert f"first differing byte {len(data) - 3}" in diffs[0]
    assert "ATTITUDE" in diffs[0] and "HEARTBEAT" not in diffs[0]


def test_missing_uart_frame_is_named() -> None:
    data = telemetry(False)
    io = recorded_tick(data)
    only_hb = mavlink_frames(data)[0][1]
    diffs = tick_differences(TickOutputs(only_hb, outputs_of(io).can, tuple(PWM)), io)
    assert "nothing (recorded ATTITUDE)" in diffs[0]


def test_can_difference_names_the_dbc_message() -> None:
    io = recorded_tick(b"")
    can = ((0x200, bytes(range(8))), (0x205, bytes([1]) + bytes(7)))
    diffs = tick_differences(TickOutputs(b"", can, tuple(PWM)), io)
    assert len(diffs) == 1 and diffs[0].startswith("CAN:")
    assert "frame 1: 0x205 TAU_ACHIEVED 0100000000000000" in diffs[0]
    assert "PWM_CMD_0" not in diffs[0]
    fewer = tick_differences(TickOutputs(b"", can[:1], tuple(PWM)), io)
    assert "1 frames replayed vs 2 recorded" in fewer[0]
    assert "vs recorded 0x205 TAU_ACHIEVED" in fewer[0] and "nothing" in fewer[0]


def test_pwm_difference_lists_channels() -> None:
    io = recorded_tick(b"")
    pwm = list(PWM)
    pwm[3] += 1
    pwm[17] -= 2
    diffs = tick_differences(TickOutputs(b"", outputs_of(io).can, tuple(pwm)), io)
    assert diffs == ["PWM: 2 channels differ (ch 3 1531 vs 1530 µs, ch 17 1668 vs 1670 µs)"]
    none = tick_differences(TickOutputs(b"", outputs_of(io).can, ()), io)
    assert none == ["PWM: 0 channels committed vs 18 recorded"]


def test_all_differences_reported_together() -> None:
    io = recorded_tick(telemetry(False))
    diffs = tick_differences(TickOutputs(b"", (), tuple(PWM[::-1])), io)
    assert [d.split(":")[0] for d in diffs] == ["UART", "CAN", "PWM"]


@pytest.mark.parametrize("change", ["none", "uart", "can", "pwm"])
def test_agrees_with_replay_hal_mismatch(change: str) -> None:
    """Same verdict as ``ReplayHal.mismatch`` on outputs written through the replay HAL."""
    io = recorded_tick(telemetry(True))
    hal = ReplayHal()
    hal.load(io)
    uart = bytearray(io.uart_out)
    if change == "uart":
        uart[5] ^= 1
    hal.uart.write(bytes(uart))
    for n, (fid, data, _) in enumerate(io.can_out):
        hal.can.send(fid, data if change != "can" or n else bytes(8))
    for ch, p in enumerate(PWM):
        hal.pwm.write(ch, p + (1 if change == "pwm" and ch == 0 else 0))
    hal.pwm.push()
    out = TickOutputs(bytes(hal.uart.out), tuple(hal.can.out), hal.pwm.committed)
    diffs = tick_differences(out, io)
    assert (hal.mismatch(io) is None) == (diffs == []) == (change == "none")
    if change != "none":
        assert diffs[0].lower().startswith(change)
