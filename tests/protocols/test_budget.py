"""Per-tick link budgets: schedule semantics, the two profiles, CAN bus load."""

from __future__ import annotations

import pytest

from protocols import budget as bd
from protocols.errors import BudgetError, ProtocolError
from protocols.mavlink_codec import Direction, jetson_encoder, stm32_encoder
from protocols.timing import can_budget_bits, can_frame_bits, uart_budget_bytes

J, S = Direction.JETSON_TO_STM32, Direction.STM32_TO_JETSON


def test_default_profile_fits_115200_with_margin() -> None:
    rep = bd.budget_report(bd.LinkConfig(baud=115_200))
    assert rep.fits, rep.violations()
    for u in rep.uart:
        assert u.budget_bytes == uart_budget_bytes(115_200) == 230
        # ≥ 5 % headroom in the worst tick: the Jetson's tick with the signed heartbeat and a
        # command retry (every Jetson → STM32 message is signed: 215 B of 230)
        assert u.worst_utilisation <= 0.95
        assert u.average_utilisation <= 0.6
    rep.raise_if_violated()


def test_full_profile_does_not_fit_57600_and_names_the_messages() -> None:
    rep = bd.budget_report(bd.LinkConfig(baud=57_600, profile="full"))
    assert not rep.fits
    assert all(not u.fits and u.not_fitting for u in rep.uart)
    v = rep.violations()
    assert len(v) == 2 and "SYS_STATUS" in v[1]
    with pytest.raises(BudgetError, match="57600 baud"):
        rep.raise_if_violated()


def test_not_fitting_are_the_messages_past_the_budget_in_send_order() -> None:
    u = bd.budget_report(bd.LinkConfig(baud=57_600)).uart[0]
    acc, expect = 0, []
    for r in u.rows:
        acc += r.worst_tick_bytes
        if r.worst_tick_bytes and acc > u.budget_bytes:
            expect.append(r.key)
    assert list(u.not_fitting) == expect and expect[0] == bd.POSITION_FIX


def _size(key: str, d: Direction, signed: bool) -> int:
    return bd.frame_size(key, d, signed)


def test_phases_spread_and_events_charge_every_tick() -> None:
    a = bd.ScheduleEntry(bd.ATTITUDE, S, 10, 0)
    b = bd.ScheduleEntry(bd.LOCAL_POSITION, S, 10, 1)
    b0 = bd.ScheduleEntry(bd.LOCAL_POSITION, S, 10, 0)
    ev = bd.ScheduleEntry(bd.COMMAND_ACK, S, 1, event=True)
    sa, sb = _size(bd.ATTITUDE, S, False), _size(bd.LOCAL_POSITION, S, False)
    se = _size(bd.COMMAND_ACK, S, True)
    spread = bd.uart_budget([a, b], S, 115_200)
    assert spread.worst_tick_bytes == max(sa, sb)
    same = bd.uart_budget([a, b0], S, 115_200)
    assert same.worst_tick_bytes == sa + sb and same.worst_tick == 0
    with_event = bd.uart_budget([a, b, ev], S, 115_200)
    assert with_event.worst_tick_bytes == max(sa, sb) + se
    assert with_event.average_tick_bytes == pytest.approx((sa * 10 + sb * 10 + se) / 50)


def test_rates_above_50_hz_send_several_frames_a_tick() -> None:
    e = bd.ScheduleEntry(bd.HEARTBEAT, J, 100)
    u = bd.uart_budget([e], J, 115_200)
    assert u.worst_tick_bytes == 2 * _size(bd.HEARTBEAT, J, True)  # signed, as every J → S
    assert u.average_tick_bytes == pytest.approx(2 * _size(bd.HEARTBEAT, J, True))


def test_frame_sizes_are_real_encoded_lengths() -> None:
    # The budget's sizes are len(frame) of frames the codec really produces.
    for d, enc in ((J, jetson_encoder()), (S, stm32_encoder())):
        for e in bd.schedule("default"):
            if e.direction is not d:
                continue
            rec = bd.worst_case_record(e.key, d)
            frame = enc.encode(rec, 0, validate=False)
            assert len(frame) == _size(e.key, d, enc.is_signed(rec)), e.key
    # Worst-case content leaves nothing to trim for messages the project fills completely.
    for key, d in (
        (bd.SET_POSITION_TARGET, J),
        (bd.ATTITUDE, S),
        (bd.SERVO_PORT0, S),
        (bd.COMMAND_LONG, J),
        (bd.COMMAND_ACK, S),
        (bd.HEARTBEAT, S),
    ):
        full = bd.worst_case_record(key, d).MAV_CLASS.unpacker.size
        assert _size(key, d, False) == 10 + full + 2
        assert _size(key, d, True) == 10 + full + 2 + 13


def test_signing_off_shrinks_the_signed_messages() -> None:
    on = bd.budget_report(bd.LinkConfig()).uart[0]
    off = bd.budget_report(bd.LinkConfig(signing=False)).uart[0]
    n_signed = sum(1 for r in on.rows if r.signed and r.worst_tick_bytes)
    assert on.worst_tick_bytes - off.worst_tick_bytes == 13 * n_signed


def test_can_budget_from_the_dbc() -> None:
    c = bd.can_budget(1_000_000)
    assert c.budget_bits == can_budget_bits(1_000_000) == 20_000
    assert c.fits and c.worst_load < 0.1
    ids = [r.arbitration_id for r in c.rows]
    assert ids == sorted(ids)
    assert c.worst_tick_bits == sum(can_frame_bits(r.dlc) for r in c.rows)
    pwm = next(r for r in c.rows if r.name == "PWM_CMD_0")
    assert pwm.frame_bits == 135 and pwm.rate_hz == 50
    hb = next(r for r in c.rows if r.name == "ACT_HB")
    assert hb.average_bits == pytest.approx(hb.frame_bits / 5)
    # the DVL: its 50 Hz velocity frame and 10 Hz heartbeat, in the STM32's receive queue
    dvl = next(r for r in c.rows if r.name == "DVL_VEL")
    assert (dvl.arbitration_id, dvl.dlc, dvl.rate_hz, dvl.frame_bits) == (0x130, 6, 50, 115)
    assert next(r for r in c.rows if r.name == "DVL_HB").rate_hz == 10
    stm32 = next(q for q in c.queues if q.node == "STM32")
    assert {"DVL_VEL", "DVL_HB"} <= set(stm32.messages) and stm32.frames == 7 and stm32.fits
    assert bd.can_budget(125_000).fits  # 71 % worst case at 125 kbit/s


def test_extra_can_traffic_that_overflows_names_the_lowest_priority_frames() -> None:
    extra = (bd.ExtraCanTraffic("camera", 0x650, 8, 1000.0),)  # 20 frames a tick
    c = bd.can_budget(125_000, extra)
    assert not c.fits
    assert c.not_fitting[0] == "camera" and "DEPTH_HB" in c.not_fitting
    assert "IMU_YAW" not in c.not_fitting
    rep = bd.budget_report(bd.LinkConfig(can_bitrate=125_000, extra_can=extra))
    assert any(v.startswith("CAN at 125000") for v in rep.violations())


def test_bad_configurations_are_refused() -> None:
    with pytest.raises(ProtocolError, match="divisor of 50 Hz"):
        bd.ScheduleEntry(bd.ATTITUDE, S, 3)
    with pytest.raises(ProtocolError, match="phase_tick 5"):
        bd.ScheduleEntry(bd.ATTITUDE, S, 10, 5)
    with pytest.raises(ProtocolError, match="schedule key"):
        bd.ScheduleEntry("NOPE", S, 10)
    with pytest.raises(ProtocolError, match="telemetry profile"):
        bd.schedule("fast")
    with pytest.raises(ProtocolError, match="rate"):
        bd.ExtraCanTraffic("x", 0x600, 8, 0.0)
    with pytest.raises(ProtocolError, match="DLC 9"):
        bd.ExtraCanTraffic("x", 0x600, 9, 10.0)
    with pytest.raises(ProtocolError, match="baud"):
        bd.budget_report(bd.LinkConfig(baud=0))
