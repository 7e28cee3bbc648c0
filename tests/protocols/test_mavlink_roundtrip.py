"""Every MAVLink record encodes and decodes to itself; world helpers survive the wire.

Floats are drawn float32-representable (``width=32``): those round-trip exactly. Others
come back as float32(value), which the world-helper tests check.
"""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as mavlink2

from protocols.errors import EncodeError
from protocols.mavlink_codec import (
    LINK_MESSAGES,
    Direction,
    MavlinkEncoder,
    MavlinkReceiver,
    SigningConfig,
    jetson_encoder,
    jetson_receiver,
    stm32_encoder,
    stm32_receiver,
)
from protocols.mavlink_messages import (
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
from protocols.mavlink_world import (
    HealthReport,
    LesoDisturbance,
    PositionFix,
    ReferenceSetpoint,
    StateEstimate,
    YawEstimate,
    attitude_from_yaw,
    debug_vect_from_disturbance,
    disturbance_from_debug_vect,
    estimate_from_local_position,
    fix_from_vision_position,
    health_from_sys_status,
    local_position_from_estimate,
    position_target_from_reference,
    pulses_from_servo_outputs,
    reference_from_position_target,
    servo_outputs_from_pulses,
    sys_status_from_health,
    vision_position_from_fix,
    wrap_pi,
    yaw_from_attitude,
)
from tests.protocols.conftest import f32, floats32

u8 = st.integers(0, 0xFF)
u16 = st.integers(0, 0xFFFF)
u32 = st.integers(0, 0xFFFF_FFFF)
pos, vel, acc = floats32(1000.0), floats32(10.0), floats32(50.0)
PI32 = f32(math.pi)


def _roundtrip(
    rec: MavMessage, enc: MavlinkEncoder, rx: MavlinkReceiver, t_us: int = 0
) -> MavMessage:
    frame = enc.encode(rec, t_us)
    got = rx.feed(frame)
    assert len(got) == 1, rx.last_drop
    assert got[0].frame == frame
    assert got[0].signed == enc.is_signed(rec)
    return got[0].message


uplink = st.builds(
    PositionTargetLocalNed,
    u32,
    pos,
    pos,
    pos,
    vel,
    vel,
    vel,
    acc,
    acc,
    acc,
    floats32(1000.0),
    floats32(20.0),
    st.just(1),
    st.sampled_from([1, 0]),
)
fixes = st.builds(
    VisionPositionEstimate,
    st.integers(0, 2**64 - 1),
    pos,
    pos,
    pos,
    floats32(4.0),
    floats32(4.0),
    floats32(4.0),
    u8,
)
heartbeats = st.builds(Heartbeat, u8, u8, u8, u32, st.integers(0, mavlink2.MAV_STATE_ENUM_END - 1))
commands = st.one_of(
    st.builds(CommandLong.arm_disarm, st.booleans(), st.just(1), st.just(1), st.booleans()),
    st.builds(CommandLong.set_mode, st.integers(0, 2**24 - 1), st.just(1), st.just(1)),
    st.builds(
        CommandLong,
        st.just(1),
        st.just(1),
        st.integers(0, 0xFFFF).filter(lambda c: c not in (400, 176)),
        u8,
        *([floats32(1e30)] * 7),
    ),
)


@settings(max_examples=60, deadline=None)
@given(st.one_of(uplink, fixes, heartbeats, commands))
def test_uplink_records_round_trip(rec: MavMessage) -> None:
    assert _roundtrip(rec, jetson_encoder(), stm32_receiver()) == rec


results = st.sampled_from(
    [k for k in mavlink2.enums["MAV_RESULT"] if k < mavlink2.MAV_RESULT_ENUM_END]
)
downlink = st.one_of(
    heartbeats,
    st.builds(
        Attitude,
        u32,
        floats32(PI32),
        floats32(PI32),
        floats32(PI32),
        floats32(20.0),
        floats32(20.0),
        floats32(20.0),
    ),
    st.builds(LocalPositionNed, u32, pos, pos, pos, vel, vel, vel),
    st.builds(ServoOutputRaw, u32, st.just(0), st.tuples(*[st.integers(0, 2500)] * 16)),
    st.builds(
        lambda t, a, b: ServoOutputRaw(t, 1, (a, b) + (0,) * 14),
        u32,
        st.integers(0, 2500),
        st.integers(0, 2500),
    ),
    st.builds(
        SysStatus,
        u32,
        u32,
        u32,
        st.integers(0, 1000),
        st.integers(0, 10000),
        u16,
        u16,
        u16,
        u16,
        u16,
        u16,
        st.integers(-0x8000, 0x7FFF),
        st.integers(-128, 127),
    ),
    st.builds(
        DebugVect,
        st.text("ABCZ_019", min_size=1, max_size=10),
        st.integers(0, 2**64 - 1),
        floats32(1e6),
        floats32(1e6),
        floats32(1e6),
    ),
    st.builds(
        CommandAck,
        u16,
        results,
        st.just(1),
        st.sampled_from([191, 0]),
        u8,
        st.integers(-(2**31), 2**31 - 1),
    ),
)


@settings(max_examples=80, deadline=None)
@given(downlink)
def test_downlink_records_round_trip(rec: MavMessage) -> None:
    assert _roundtrip(rec, stm32_encoder(), jetson_receiver()) == rec


@settings(max_examples=60, deadline=None)
@given(
    st.integers(0, 10**9).map(lambda k: k * 1000),
    st.tuples(
        *[st.floats(-900, 900)] * 3,
        *[st.floats(-9, 9)] * 3,
        *[st.floats(-49, 49)] * 3,
        st.floats(-999, 999),
        st.floats(-19, 19),
    ),
)
def test_reference_survives_the_wire_as_float32(t_us: int, v: tuple[float, ...]) -> None:
    ref = ReferenceSetpoint(t_us, *v)
    msg = _roundtrip(position_target_from_reference(ref, 1, 1), jetson_encoder(), stm32_receiver())
    assert isinstance(msg, PositionTargetLocalNed)
    back = reference_from_position_target(msg)
    expect = ReferenceSetpoint(t_us % (2**32 * 1000), *(f32(x) for x in v))
    assert back == expect
    for a, b in zip(
        v,
        (
            back.x,
            back.y,
            back.z,
            back.vx,
            back.vy,
            back.vz,
            back.ax,
            back.ay,
            back.az,
            back.theta,
            back.r,
        ),
        strict=True,
    ):
        # float32 rounding, nothing else (absolute below the float32 normal range)
        assert abs(a - b) <= max(abs(a) * 2.0**-24, 2.0**-150)


def test_reference_time_floors_to_the_millisecond() -> None:
    ref = ReferenceSetpoint(1_234_567, *([0.5] * 11))
    back = reference_from_position_target(position_target_from_reference(ref, 1, 1))
    assert back.t_us == 1_234_000


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**63), pos, pos, pos)
def test_position_fix_round_trip(t_us: int, x: float, y: float, z: float) -> None:
    fix = PositionFix(t_us, x, y, z)
    msg = _roundtrip(vision_position_from_fix(fix), jetson_encoder(), stm32_receiver())
    assert isinstance(msg, VisionPositionEstimate)
    assert fix_from_vision_position(msg) == fix


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**40), st.floats(-1e4, 1e4), floats32(20.0))
def test_yaw_telemetry_is_wrapped(t_us: int, theta: float, r: float) -> None:
    msg = _roundtrip(
        attitude_from_yaw(YawEstimate(t_us, theta, r)), stm32_encoder(), jetson_receiver()
    )
    assert isinstance(msg, Attitude)
    back = yaw_from_attitude(msg)
    assert -PI32 <= back.theta <= PI32
    assert back.r == r
    err = wrap_pi(back.theta - theta)
    assert abs(err) <= 4e-7  # float32 of an angle ≤ π
    assert back.t_us == (t_us // 1000 % 2**32) * 1000


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**40), st.tuples(pos, pos, pos, vel, vel, vel))
def test_estimate_round_trip(t_us: int, v: tuple[float, ...]) -> None:
    est = StateEstimate(t_us - t_us % 1000, *v)
    msg = _roundtrip(local_position_from_estimate(est), stm32_encoder(), jetson_receiver())
    assert isinstance(msg, LocalPositionNed)
    assert estimate_from_local_position(msg) == StateEstimate(est.t_us % (2**32 * 1000), *v)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1), st.lists(st.integers(0, 2500), min_size=18, max_size=18))
def test_eighteen_pwm_channels_in_two_messages(t_us: int, pulses: list[int]) -> None:
    enc, rx = stm32_encoder(), jetson_receiver()
    p0, p1 = servo_outputs_from_pulses(t_us, pulses)
    got = rx.feed(enc.encode(p0, t_us) + enc.encode(p1, t_us))
    assert [g.message for g in got] == [p0, p1]
    assert pulses_from_servo_outputs(p0, p1) == tuple(pulses)


def test_pwm_pair_validation() -> None:
    with pytest.raises(EncodeError, match="exactly 18"):
        servo_outputs_from_pulses(0, [1500] * 17)
    p0, p1 = servo_outputs_from_pulses(0, [1500] * 18)
    with pytest.raises(EncodeError, match="port 0 then port 1"):
        pulses_from_servo_outputs(p1, p0)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**63), floats32(1e6), floats32(1e6), floats32(1e6))
def test_leso_disturbance_round_trip(t_us: int, a: float, b: float, c: float) -> None:
    d = LesoDisturbance(t_us, a, b, c)
    msg = _roundtrip(debug_vect_from_disturbance(d), stm32_encoder(), jetson_receiver())
    assert isinstance(msg, DebugVect)
    assert disturbance_from_debug_vect(msg) == d
    assert disturbance_from_debug_vect(DebugVect("OTHER", 0, 0.0, 0.0, 0.0)) is None


@settings(max_examples=40, deadline=None)
@given(
    st.integers(0, 1000),
    st.integers(0, 10000),
    st.tuples(*[st.integers(0, 0xFFFF)] * 5),
    st.tuples(*[st.booleans()] * 5),
)
def test_health_round_trip(
    load: int, rate: int, counts: tuple[int, ...], flags: tuple[bool, ...]
) -> None:
    h = HealthReport(load, rate, *counts, *flags)  # type: ignore[arg-type]
    msg = _roundtrip(sys_status_from_health(h), stm32_encoder(), jetson_receiver())
    assert isinstance(msg, SysStatus)
    assert health_from_sys_status(msg) == h


def test_health_counters_saturate_at_uint16() -> None:
    h = HealthReport(10, 0, 70_000, 1, 2, 3, 4, True, True, True, True, False)
    assert health_from_sys_status(sys_status_from_health(h)).uart_rx_dropped == 0xFFFF
    with pytest.raises(EncodeError, match="load_permille"):
        sys_status_from_health(HealthReport(1001, 0, 0, 0, 0, 0, 0, True, True, True, True, True))


def test_unchecked_values_raise_on_encode() -> None:
    enc = jetson_encoder()
    bad = PositionTargetLocalNed(0, math.nan, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 1, 1)
    with pytest.raises(EncodeError, match=r"SET_POSITION_TARGET_LOCAL_NED\.x = nan"):
        enc.encode(bad, 0)
    with pytest.raises(EncodeError, match=r"target_system = 300 .*\[0, 255\]"):
        enc.encode(PositionTargetLocalNed(0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 300, 1), 0)
    with pytest.raises(EncodeError, match="float32"):
        enc.encode(
            PositionTargetLocalNed(0, 1e39, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 1, 1), 0, validate=False
        )
    with pytest.raises(EncodeError, match="time must be"):
        enc.encode(Heartbeat(18, 8, 0, 0, 4), -1)


def test_pymavlink_decodes_our_frames_and_verifies_our_signature() -> None:
    # An independent decoder with the same key accepts every frame we send.
    key = bytes(range(32))
    enc = jetson_encoder(SigningConfig(key=key))
    mav = mavlink2.MAVLink(None)
    mav.signing.secret_key = key
    mav.signing.allow_unsigned_callback = lambda _mav, msg_id: msg_id == 0  # HEARTBEAT
    recs: list[MavMessage] = [
        Heartbeat(18, 8, 0, 0, 4),
        position_target_from_reference(ReferenceSetpoint(20_000, *([0.25] * 11)), 1, 1),
        vision_position_from_fix(PositionFix(19_000, 1.0, 2.0, -3.0)),
        CommandLong.arm_disarm(True, 1, 1),
    ]
    data = b"".join(enc.encode(r, 20_000 * (i + 1)) for i, r in enumerate(recs))
    msgs = mav.parse_buffer(data)
    assert [m.get_type() for m in msgs] == [r.msg_name() for r in recs]
    assert [type(r).from_mavlink(m) for r, m in zip(recs, msgs, strict=True)] == recs
    assert [m.get_signed() for m in msgs] == [True, True, True, True]  # every J → S signed
    assert mav.signing.goodsig_count == 4


def test_frames_signed_by_pymavlink_are_accepted() -> None:
    key = bytes(range(32, 64))
    mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=191)
    mav.signing.secret_key = key
    mav.signing.sign_outgoing = True
    mav.signing.timestamp = 28_399_680_000_000 + 5
    msg = position_target_from_reference(ReferenceSetpoint(40_000, *([1.5] * 11)), 1, 1)
    frame = msg.to_mavlink().pack(mav)
    got = stm32_receiver(key=key).feed(frame)
    assert [g.message for g in got] == [msg] and got[0].signed


def test_link_message_sets_are_disjoint_except_heartbeat() -> None:
    up = {r.msg_name() for r in LINK_MESSAGES[Direction.JETSON_TO_STM32]}
    down = {r.msg_name() for r in LINK_MESSAGES[Direction.STM32_TO_JETSON]}
    assert up & down == {"HEARTBEAT"}
