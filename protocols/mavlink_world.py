"""World-frame views of the MAVLink records: references, fixes, estimates, PWM, health.

The firmware and the planner work in the z-up world frame of ``firmware_py.signals``; the
wire is LOCAL_NED. Every frame change goes through :mod:`protocols.ned` (x_ned = x,
y_ned = −y, z_ned = −z, yaw_ned = −θ). Floats are float32 on the wire: a world value comes
back as ``f32(value)`` (the sign flips of the frame change are exact). Times are integer µs;
``time_boot_ms`` fields carry ⌊t_us / 1000⌋ mod 2³², so a time that is not a whole
millisecond comes back floored (control ticks are whole milliseconds).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink2

from protocols.errors import EncodeError
from protocols.mavlink_messages import (
    PWM_CHANNELS,
    SERVO_FIELDS,
    Attitude,
    DebugVect,
    LocalPositionNed,
    PositionTargetLocalNed,
    ServoOutputRaw,
    SysStatus,
    VisionPositionEstimate,
)
from protocols.ned import ned_to_world, world_to_ned, yaw_ned_to_world, yaw_world_to_ned

UINT32_MOD = 1 << 32  # wrap of uint32 time fields
UINT16_MAX = 0xFFFF  # saturation of the uint16 fault counters
LESO_DEBUG_NAME = "LESO_Z3"  # DEBUG_VECT.name of the disturbance estimates

_S = mavlink2  # short alias for the sensor bit names below
SENSOR_IMU = _S.MAV_SYS_STATUS_SENSOR_3D_GYRO  # IMU yaw on CAN
SENSOR_DEPTH = _S.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE  # pressure (depth) sensor on CAN
SENSOR_FIX = _S.MAV_SYS_STATUS_SENSOR_VISION_POSITION  # global position fix on the UART
SENSOR_ACTUATORS = _S.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS  # jets and servos (CAN node)
CONTROL_BITS = (
    _S.MAV_SYS_STATUS_SENSOR_YAW_POSITION
    | _S.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
    | _S.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
)  # the trajectory-tracking controller
SENSORS_PRESENT = SENSOR_IMU | SENSOR_DEPTH | SENSOR_FIX | SENSOR_ACTUATORS | CONTROL_BITS


def _time_boot_ms(t_us: int) -> int:
    if t_us < 0:
        raise EncodeError(f"t_us = {t_us} is not allowed: time must be ≥ 0 µs")
    return (t_us // 1000) % UINT32_MOD


def _check_time(t_us: int) -> int:
    if t_us < 0:
        raise EncodeError(f"t_us = {t_us} is not allowed: time must be ≥ 0 µs")
    return t_us


def wrap_pi(angle: float) -> float:
    """Wrap an angle [rad] to (−π, π]."""
    w = math.remainder(angle, math.tau)
    return math.pi if w == -math.pi else w


# --- Reference stream (Jetson → STM32) ---------------------------------------------------


@dataclass(frozen=True, slots=True)
class ReferenceSetpoint:
    """The reference fields the firmware takes from the wire, world frame (SPEC §2).

    u_ref = sqrt(ẋ² + ẏ²), w_ref = ż and their derivatives are the firmware's business.
    """

    t_us: int  # [µs] time the sample is valid for (a whole ms survives the wire exactly)
    x: float  # [m] x_r
    y: float  # [m] y_r
    z: float  # [m] z_r (z up)
    vx: float  # [m/s] ẋ_r
    vy: float  # [m/s] ẏ_r
    vz: float  # [m/s] ż_r
    ax: float  # [m/s²] ẍ_r
    ay: float  # [m/s²] ÿ_r
    az: float  # [m/s²] z̈_r
    theta: float  # [rad] θ_ref, continuous (unwrapped)
    r: float  # [rad/s] r_ref


def position_target_from_reference(
    ref: ReferenceSetpoint, target_system: int, target_component: int
) -> PositionTargetLocalNed:
    """SET_POSITION_TARGET_LOCAL_NED carrying one reference sample (type_mask 0)."""
    x, y, z = world_to_ned(ref.x, ref.y, ref.z)
    vx, vy, vz = world_to_ned(ref.vx, ref.vy, ref.vz)
    ax, ay, az = world_to_ned(ref.ax, ref.ay, ref.az)
    return PositionTargetLocalNed(
        time_boot_ms=_time_boot_ms(ref.t_us),
        x=x,
        y=y,
        z=z,
        vx=vx,
        vy=vy,
        vz=vz,
        afx=ax,
        afy=ay,
        afz=az,
        yaw=yaw_world_to_ned(ref.theta),
        yaw_rate=yaw_world_to_ned(ref.r),
        target_system=target_system,
        target_component=target_component,
    )


def reference_from_position_target(msg: PositionTargetLocalNed) -> ReferenceSetpoint:
    """The world-frame reference a SET_POSITION_TARGET_LOCAL_NED carries."""
    x, y, z = ned_to_world(msg.x, msg.y, msg.z)
    vx, vy, vz = ned_to_world(msg.vx, msg.vy, msg.vz)
    ax, ay, az = ned_to_world(msg.afx, msg.afy, msg.afz)
    return ReferenceSetpoint(
        t_us=msg.time_boot_ms * 1000,
        x=x,
        y=y,
        z=z,
        vx=vx,
        vy=vy,
        vz=vz,
        ax=ax,
        ay=ay,
        az=az,
        theta=yaw_ned_to_world(msg.yaw),
        r=yaw_ned_to_world(msg.yaw_rate),
    )


# --- Global position fix (Jetson → STM32) ------------------------------------------------


@dataclass(frozen=True, slots=True)
class PositionFix:
    """One fix of the global locating system, world frame, with its own timestamp."""

    t_us: int  # [µs] time the fix was taken (exact on the wire: uint64 µs)
    x: float  # [m]
    y: float  # [m]
    z: float  # [m] z up (the firmware takes z from the pressure sensor)


def vision_position_from_fix(fix: PositionFix) -> VisionPositionEstimate:
    """VISION_POSITION_ESTIMATE carrying one position fix.

    Angles are 0 and the extension fields (covariance, reset_counter) are not sent: a
    non-zero reset_counter sits after the 84-byte covariance and would cost 85 B a frame.
    """
    x, y, z = world_to_ned(fix.x, fix.y, fix.z)
    return VisionPositionEstimate(usec=_check_time(fix.t_us), x=x, y=y, z=z)


def fix_from_vision_position(msg: VisionPositionEstimate) -> PositionFix:
    """The world-frame fix a VISION_POSITION_ESTIMATE carries."""
    x, y, z = ned_to_world(msg.x, msg.y, msg.z)
    return PositionFix(t_us=msg.usec, x=x, y=y, z=z)


# --- Telemetry (STM32 → Jetson) ----------------------------------------------------------


@dataclass(frozen=True, slots=True)
class YawEstimate:
    """The firmware's heading: yaw (from the IMU, wrapped) and yaw-rate estimate (LESO z2r)."""

    t_us: int  # [µs]
    theta: float  # [rad] θ in (−π, π] after the wire (continuous θ is wrapped on send)
    r: float  # [rad/s]


def attitude_from_yaw(est: YawEstimate) -> Attitude:
    """ATTITUDE carrying the yaw (wrapped to (−π, π] first) and yaw rate; roll = pitch = 0."""
    return Attitude(
        time_boot_ms=_time_boot_ms(est.t_us),
        roll=0.0,
        pitch=0.0,
        yaw=yaw_world_to_ned(wrap_pi(est.theta)),
        rollspeed=0.0,
        pitchspeed=0.0,
        yawspeed=yaw_world_to_ned(est.r),
    )


def yaw_from_attitude(msg: Attitude) -> YawEstimate:
    """The world-frame yaw and yaw rate an ATTITUDE carries."""
    return YawEstimate(
        t_us=msg.time_boot_ms * 1000,
        theta=yaw_ned_to_world(msg.yaw),
        r=yaw_ned_to_world(msg.yawspeed),
    )


@dataclass(frozen=True, slots=True)
class StateEstimate:
    """The firmware's position and velocity estimates, world frame (LESO z1, z2 rotated)."""

    t_us: int  # [µs]
    x: float  # [m]
    y: float  # [m]
    z: float  # [m] z up
    vx: float  # [m/s] world-frame velocity (u cos θ)
    vy: float  # [m/s] (u sin θ)
    vz: float  # [m/s] (w)


def local_position_from_estimate(est: StateEstimate) -> LocalPositionNed:
    """LOCAL_POSITION_NED carrying the firmware's estimates."""
    x, y, z = world_to_ned(est.x, est.y, est.z)
    vx, vy, vz = world_to_ned(est.vx, est.vy, est.vz)
    return LocalPositionNed(_time_boot_ms(est.t_us), x, y, z, vx, vy, vz)


def estimate_from_local_position(msg: LocalPositionNed) -> StateEstimate:
    """The world-frame estimates a LOCAL_POSITION_NED carries."""
    x, y, z = ned_to_world(msg.x, msg.y, msg.z)
    vx, vy, vz = ned_to_world(msg.vx, msg.vy, msg.vz)
    return StateEstimate(msg.time_boot_ms * 1000, x, y, z, vx, vy, vz)


def servo_outputs_from_pulses(
    t_us: int, pulses_us: Sequence[int]
) -> tuple[ServoOutputRaw, ServoOutputRaw]:
    """The two SERVO_OUTPUT_RAW of the 18 PWM channels: port 0 = ch 0-15, port 1 = ch 16-17.

    Channel i (0-based, the firmware's/plant's channel map) is servo(i+1)_raw of port 0 for
    i < 16 and servo(i−15)_raw of port 1 otherwise.
    """
    if len(pulses_us) != PWM_CHANNELS:
        raise EncodeError(
            f"{len(pulses_us)} pulse widths given: exactly {PWM_CHANNELS} channels are allowed"
        )
    t = _check_time(t_us) % UINT32_MOD
    rest = PWM_CHANNELS - SERVO_FIELDS
    port0 = ServoOutputRaw(t, 0, tuple(int(p) for p in pulses_us[:SERVO_FIELDS]))
    tail = tuple(int(p) for p in pulses_us[SERVO_FIELDS:]) + (0,) * (SERVO_FIELDS - rest)
    return port0, ServoOutputRaw(t, 1, tail)


def pulses_from_servo_outputs(port0: ServoOutputRaw, port1: ServoOutputRaw) -> tuple[int, ...]:
    """The 18 pulse widths [µs] of a port 0 / port 1 SERVO_OUTPUT_RAW pair."""
    if port0.port != 0 or port1.port != 1:
        raise EncodeError(
            f"ports {port0.port}, {port1.port} given: the pair must be port 0 then port 1"
        )
    return port0.servo + port1.servo[: PWM_CHANNELS - SERVO_FIELDS]


@dataclass(frozen=True, slots=True)
class LesoDisturbance:
    """The LESO lumped-disturbance estimates z3 of the three channels (SPEC §7)."""

    t_us: int  # [µs]
    z3_u: float  # [m/s²] surge
    z3_r: float  # [rad/s²] yaw (world sense: counter-clockwise positive)
    z3_w: float  # [m/s²] heave (z up)


def debug_vect_from_disturbance(d: LesoDisturbance) -> DebugVect:
    """DEBUG_VECT ``LESO_Z3``: x = z3_u, y = z3_r, z = z3_w, in the firmware's own channel
    senses (not NED: these are per-channel quantities, not a vector)."""
    return DebugVect(LESO_DEBUG_NAME, _check_time(d.t_us), d.z3_u, d.z3_r, d.z3_w)


def disturbance_from_debug_vect(msg: DebugVect) -> LesoDisturbance | None:
    """The disturbance estimates of a ``LESO_Z3`` DEBUG_VECT, None for any other name."""
    if msg.name != LESO_DEBUG_NAME:
        return None
    return LesoDisturbance(msg.time_usec, msg.x, msg.y, msg.z)


@dataclass(frozen=True, slots=True)
class HealthReport:
    """The firmware's health and fault counters as SYS_STATUS carries them.

    Counters are cumulative since boot; on the wire they are uint16 and saturate at 65535
    (the firmware saturates rather than wraps).
    """

    load_permille: int  # [‰] firmware compute time per tick / 20 ms → SYS_STATUS.load [d%]
    uart_drop_rate_cpct: int  # [c%] dropped / received UART frames → drop_rate_comm
    uart_rx_dropped: int  # UART frames dropped by the MAVLink receiver → errors_comm
    can_rx_dropped: int  # CAN frames dropped (DLC, CRC, stale counter, range) → errors_count1
    stale_inputs: int  # freshness violations of reference/fix/yaw/depth → errors_count2
    saturations: int  # ticks with actuator/allocation saturation → errors_count3
    failsafe_entries: int  # times the firmware entered failsafe → errors_count4
    imu_ok: bool  # IMU yaw frames fresh and valid → health bit 3D_GYRO
    depth_ok: bool  # depth frames fresh and valid → health bit ABSOLUTE_PRESSURE
    fix_ok: bool  # position fixes fresh and valid → health bit VISION_POSITION
    actuators_ok: bool  # actuator node heartbeat fresh, no fault → health bit MOTOR_OUTPUTS
    control_enabled: bool  # armed and tracking → enabled bits YAW/Z/XY control


def drop_rate_cpct(dropped: int, received_ok: int) -> int:
    """Drop rate [c%] = 10000 · dropped / (dropped + ok), rounded down; 0 with no traffic."""
    total = dropped + received_ok
    return 0 if total <= 0 else (10_000 * dropped) // total


def _sat16(name: str, value: int) -> int:
    if value < 0:
        raise EncodeError(f"HealthReport.{name} = {value} is not allowed: a count ≥ 0")
    return min(value, UINT16_MAX)


def sys_status_from_health(h: HealthReport) -> SysStatus:
    """SYS_STATUS carrying a health report (battery fields: not measured)."""
    if not 0 <= h.load_permille <= 1000:
        raise EncodeError(
            f"HealthReport.load_permille = {h.load_permille} is not allowed: 0..1000 ‰"
        )
    if not 0 <= h.uart_drop_rate_cpct <= 10_000:
        raise EncodeError(
            f"HealthReport.uart_drop_rate_cpct = {h.uart_drop_rate_cpct} is not allowed: "
            "0..10000 c%"
        )
    health = (
        (SENSOR_IMU if h.imu_ok else 0)
        | (SENSOR_DEPTH if h.depth_ok else 0)
        | (SENSOR_FIX if h.fix_ok else 0)
        | (SENSOR_ACTUATORS if h.actuators_ok else 0)
        | (CONTROL_BITS if (h.imu_ok and h.depth_ok and h.fix_ok) else 0)
    )
    enabled = SENSOR_IMU | SENSOR_DEPTH | SENSOR_FIX | SENSOR_ACTUATORS
    if h.control_enabled:
        enabled |= CONTROL_BITS
    return SysStatus(
        sensors_present=SENSORS_PRESENT,
        sensors_enabled=enabled,
        sensors_health=health,
        load=h.load_permille,
        drop_rate_comm=h.uart_drop_rate_cpct,
        errors_comm=_sat16("uart_rx_dropped", h.uart_rx_dropped),
        errors_count1=_sat16("can_rx_dropped", h.can_rx_dropped),
        errors_count2=_sat16("stale_inputs", h.stale_inputs),
        errors_count3=_sat16("saturations", h.saturations),
        errors_count4=_sat16("failsafe_entries", h.failsafe_entries),
    )


def health_from_sys_status(msg: SysStatus) -> HealthReport:
    """The health report a SYS_STATUS carries (counters as saturated on the wire)."""
    return HealthReport(
        load_permille=msg.load,
        uart_drop_rate_cpct=msg.drop_rate_comm,
        uart_rx_dropped=msg.errors_comm,
        can_rx_dropped=msg.errors_count1,
        stale_inputs=msg.errors_count2,
        saturations=msg.errors_count3,
        failsafe_entries=msg.errors_count4,
        imu_ok=bool(msg.sensors_health & SENSOR_IMU),
        depth_ok=bool(msg.sensors_health & SENSOR_DEPTH),
        fix_ok=bool(msg.sensors_health & SENSOR_FIX),
        actuators_ok=bool(msg.sensors_health & SENSOR_ACTUATORS),
        control_enabled=(msg.sensors_enabled & CONTROL_BITS) == CONTROL_BITS,
    )
