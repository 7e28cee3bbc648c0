"""Typed records of the MAVLink 2 messages on the Jetson ↔ STM32 UART (``common`` dialect).

One frozen dataclass per message, holding the MAVLink fields in MAVLink units and in the
LOCAL_NED frame (use :mod:`protocols.mavlink_world` to go to and from the z-up world
frame). Each record converts to and from pymavlink's message object and checks its own
values against :class:`FieldLimits` (the checks the firmware relies on: finite floats,
physical bounds, known enum values).

Float fields are float32 on the wire: a decoded value is ``float(numpy.float32(v))`` of the
value sent (relative rounding ≤ 2⁻²⁴ ≈ 6e-8; at 1000 m that is ≤ 3.1e-5 m).
"""

from __future__ import annotations

import math
import operator
import struct
from dataclasses import dataclass, fields
from typing import Any, ClassVar, Literal, Self

from pymavlink.dialects.v20 import common as mavlink2

from protocols.errors import EncodeError

MAVLINK_VERSION = 3  # HEARTBEAT.mavlink_version of MAVLink 2 senders
FLOAT32_MAX = 3.4028234663852886e38  # largest finite float32
PWM_CHANNELS = 18  # PWM outputs of the STM32 (4 jets + 14 servos)
SERVO_FIELDS = 16  # servoN_raw fields of one SERVO_OUTPUT_RAW (8 base + 8 extension)
DO_SET_MODE_MAX = 1 << 24  # largest custom mode carried exactly by a float32 param
ARM_FORCE_MAGIC = 21196.0  # MAV_CMD_COMPONENT_ARM_DISARM param2 that forces arming/disarming

ProblemKind = Literal["non_finite", "out_of_range"]
_NUMBER = float | int  # what a float32 field takes

_INT_RANGES: dict[str, tuple[int, int]] = {
    "uint8_t": (0, 0xFF),
    "int8_t": (-0x80, 0x7F),
    "uint16_t": (0, 0xFFFF),
    "int16_t": (-0x8000, 0x7FFF),
    "uint32_t": (0, 0xFFFF_FFFF),
    "int32_t": (-0x8000_0000, 0x7FFF_FFFF),
    "uint64_t": (0, 0xFFFF_FFFF_FFFF_FFFF),
}


@dataclass(frozen=True, slots=True)
class FieldLimits:
    """Bounds the receiver enforces on the fields the firmware and the planner use."""

    position_m: float = 1000.0  # [m] |x|, |y|, |z| of references, fixes and estimates
    velocity_m_s: float = 10.0  # [m/s] |vx|, |vy|, |vz|
    accel_m_s2: float = 50.0  # [m/s²] |afx|, |afy|, |afz|
    yaw_rad: float = 1000.0  # [rad] |yaw| of the reference (continuous, unwrapped)
    yaw_rate_rad_s: float = 20.0  # [rad/s] |yaw_rate|, |yawspeed|
    pulse_max_us: int = 2500  # [µs] largest PWM pulse width (0 = output off)
    debug_abs_max: float = 1.0e6  # [-] |x|, |y|, |z| of DEBUG_VECT (LESO z3 estimates)

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if not (math.isfinite(value) and value > 0):
                raise EncodeError(
                    f"FieldLimits.{f.name} = {value!r} is not allowed: must be finite and > 0"
                )


DEFAULT_LIMITS = FieldLimits()


@dataclass(frozen=True, slots=True)
class FieldProblem:
    """Why a record's values were refused: the field, its value and what is allowed."""

    kind: ProblemKind
    message: str  # MAVLink message name
    field: str
    value: object
    allowed: str
    limit: float | None = None  # the bound |value| ≤ limit of a float field (saturation)

    def __str__(self) -> str:
        return f"{self.message}.{self.field} = {self.value!r} is not allowed: {self.allowed}"


def _check_float(msg: str, name: str, value: float, bound: float, unit: str) -> FieldProblem | None:
    if -bound <= value <= bound:
        return None  # the usual case first (bounds are finite: NaN and ±inf fail it)
    if not math.isfinite(value):
        return FieldProblem("non_finite", msg, name, value, "a finite float", bound)
    if abs(value) > bound:
        return FieldProblem("out_of_range", msg, name, value, f"|{name}| ≤ {bound:g} {unit}", bound)
    return None


def _first(*problems: FieldProblem | None) -> FieldProblem | None:
    for p in problems:
        if p is not None:
            return p
    return None


class MavMessage:
    """Base of the typed records: pymavlink conversion, representability and value checks."""

    MAV_CLASS: ClassVar[type[mavlink2.MAVLink_message]]
    __slots__ = ()

    @classmethod
    def msg_name(cls) -> str:
        """MAVLink message name (e.g. ``"HEARTBEAT"``)."""
        return str(cls.MAV_CLASS.msgname)

    @classmethod
    def msg_id(cls) -> int:
        """MAVLink message id."""
        return int(cls.MAV_CLASS.id)

    def to_mavlink(self) -> mavlink2.MAVLink_message:
        """The pymavlink message object carrying these values."""
        raise NotImplementedError

    @classmethod
    def from_mavlink(cls, msg: mavlink2.MAVLink_message) -> Self:
        """Build the record from a decoded pymavlink message of the same type."""
        raise NotImplementedError

    def check(self, limits: FieldLimits = DEFAULT_LIMITS) -> FieldProblem | None:
        """First value the firmware must not use, or None when every checked field is fine."""
        return None

    def targets(self) -> tuple[int, int] | None:
        """(target_system, target_component) for addressed messages, else None."""
        return None

    def check_representable(self, mav: mavlink2.MAVLink_message | None = None) -> None:
        """Raise EncodeError if a field does not fit its wire type (int range, float32).

        ``mav`` is this record's :meth:`to_mavlink` object when the caller has built it
        already (the encoder checks the very object it sends); None builds it here.
        """
        if mav is None:
            mav = self.to_mavlink()
        cls = self.MAV_CLASS
        if _representable_at_once(cls, mav):
            return
        for name, ftype, int_range in _wire_checks(cls):
            value = getattr(mav, name)
            # the usual value passes at once (an exact int or float in range); anything else
            # (bool, list, NaN, a subclass, out of range) is looked at closely below
            if int_range is not None:
                if type(value) is int and int_range[0] <= value <= int_range[1]:
                    continue
            elif type(value) is float and -FLOAT32_MAX <= value <= FLOAT32_MAX:
                continue
            values = value if isinstance(value, list) else (value,)
            if int_range is not None:
                lo, hi = int_range
                for v in values:
                    if not isinstance(v, int) or isinstance(v, bool) or not lo <= v <= hi:
                        raise EncodeError(
                            f"{cls.msgname}.{name} = {v!r} is not allowed: "
                            f"an integer in [{lo}, {hi}] ({ftype})"
                        )
            else:
                for v in values:
                    # out of the float32 range: finite values beyond ±FLOAT32_MAX
                    if not isinstance(v, _NUMBER) or (
                        not -FLOAT32_MAX <= v <= FLOAT32_MAX and math.isfinite(v)
                    ):
                        raise EncodeError(
                            f"{cls.msgname}.{name} = {v!r} is not allowed: a float32 value"
                        )


WireChecks = tuple[tuple[str, str, tuple[int, int] | None], ...]
_WIRE_CHECKS: dict[type[mavlink2.MAVLink_message], WireChecks] = {}


def _wire_checks(mav_class: type[mavlink2.MAVLink_message]) -> WireChecks:
    """(field, wire type, integer range or None for float32) of each checked field.

    A constant of the pymavlink class (its field names and types never change), worked out
    on its first encode instead of on every one. Other wire types (char arrays) are not
    checked.
    """
    checks = _WIRE_CHECKS.get(mav_class)
    if checks is None:
        checks = tuple(
            (name, ftype, _INT_RANGES.get(ftype))
            for name, ftype in zip(mav_class.fieldnames, mav_class.fieldtypes, strict=True)
            if ftype in _INT_RANGES or ftype == "float"
        )
        _WIRE_CHECKS[mav_class] = checks
    return checks


# per pymavlink class: (getter of its float fields, getter of its int fields, their lows,
# their highs); a getter returns a tuple
_AT_ONCE: dict[type[mavlink2.MAVLink_message], tuple[Any, Any, tuple[int, ...], tuple[int, ...]]]
_AT_ONCE = {}
_FLOAT_ONLY = frozenset({float})
_INT_ONLY = frozenset({int})


def _tuple_getter(names: list[str]) -> Any:
    if not names:
        return lambda _m: ()
    get = operator.attrgetter(*names)
    return get if len(names) > 1 else (lambda m: (get(m),))


def _representable_at_once(cls: type[mavlink2.MAVLink_message], mav: Any) -> bool:
    """True when every checked field is an exact float within ±FLOAT32_MAX (NaN and ±inf
    pass the full check too) or an exact int within its range, tested with C-level calls;
    False means: look at each field (the full check decides, and names the field)."""
    spec = _AT_ONCE.get(cls)
    if spec is None:
        checks = _wire_checks(cls)
        floats = [name for name, _, r in checks if r is None]
        ints = [(name, r) for name, _, r in checks if r is not None]
        spec = (
            _tuple_getter(floats),
            _tuple_getter([name for name, _ in ints]),
            tuple(r[0] for _, r in ints),
            tuple(r[1] for _, r in ints),
        )
        _AT_ONCE[cls] = spec
    get_floats, get_ints, lows, highs = spec
    fv = get_floats(mav)
    if fv and not (
        set(map(type, fv)) <= _FLOAT_ONLY and min(fv) >= -FLOAT32_MAX and max(fv) <= FLOAT32_MAX
    ):
        return False
    iv = get_ints(mav)
    return not iv or (
        set(map(type, iv)) <= _INT_ONLY
        and all(map(operator.le, lows, iv))
        and all(map(operator.le, iv, highs))
    )


def f32(value: float) -> float:
    """Round a float to the float32 value the wire will carry (round to nearest even)."""
    result: float = struct.unpack("<f", struct.pack("<f", value))[0]
    return result


# --- Both directions -----------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Heartbeat(MavMessage):
    """HEARTBEAT (id 0): presence, vehicle type, armed flag (base_mode) and custom mode."""

    MAV_CLASS: ClassVar[type[mavlink2.MAVLink_message]] = mavlink2.MAVLink_heartbeat_message
    type: int  # MAV_TYPE (SUBMARINE for the STM32, ONBOARD_CONTROLLER for the Jetson)
    autopilot: int  # MAV_AUTOPILOT (GENERIC for the STM32, INVALID for the Jetson)
    base_mode: int  # MAV_MODE_FLAG bits (SAFETY_ARMED = 128, CUSTOM_MODE_ENABLED = 1)
    custom_mode: int  # the firmware's mode number, passed through unchanged
    system_status: int  # MAV_STATE

    def to_mavlink(self) -> mavlink2.MAVLink_message:
        return mavlink2.MAVLink_heartbeat_message(
            self.type,
            self.autopilot,
            self.base_mode,
            self.custom_mode,
            self.system_status,
            MAVLINK_VERSION,
        )

    @classmethod
    def from_mavlink(cls, msg: mavlink2.MAVLink_message) -> Self:
        return cls(msg.type, msg.autopilot, msg.base_mode, msg.custom_mode, msg.system_status)

    @property
    def armed(self) -> bool:
        """MAV_MODE_FLAG_SAFETY_ARMED is set."""
        return bool(self.base_mode & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED)

    def check(self, limits: FieldLimits = DEFAULT_LIMITS) -> FieldProblem | None:
        if self.system_status not in mavlink2.enums["MAV_STATE"] or self.system_status >= (
            mavlink2.MAV_STATE_ENUM_END
        ):
            return FieldProblem(
                "out_of_range", "HEARTBEAT", "system_status", self.system_status, "a MAV_STATE"
            )
        return None


# --- Jetson → STM32 -----------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class PositionTargetLocalNed(MavMessage):
    """SET_POSITION_TARGET_LOCAL_NED (id 84): one sample of the reference stream, NED.

    ``type_mask``: a set bit means IGNORE (x/y/z 1/2/4, vx/vy/vz 8/16/32, ax/ay/az
    64/128/256, force 512, yaw 1024, yaw_rate 2048). The firmware needs every field, so the
    reference stream sends 0 and the receiver refuses any other mask.
    """

    MAV_CLASS: ClassVar[type[mavlink2.MAVLink_message]] = (
        mavlink2.MAVLink_set_position_target_local_ned_message
    )
    time_boot_ms: int  # [ms] time the sample is valid for
    x: float  # [m] north
    y: float  # [m] east
    z: float  # [m] down
    vx: float  # [m/s]
    vy: float  # [m/s]
    vz: float  # [m/s]
    afx: float  # [m/s²]
    afy: float  # [m/s²]
    afz: float  # [m/s²]
    yaw: float  # [rad] continuous (unwrapped), clockwise from north
    yaw_rate: float  # [rad/s]
    target_system: int
    target_component: int
    type_mask: int = 0  # nothing ignored
    coordinate_frame: int = mavlink2.MAV_FRAME_LOCAL_NED

    def to_mavlink(self) -> mavlink2.MAVLink_message:
        return mavlink2.MAVLink_set_position_target_local_ned_message(
            self.time_boot_ms,
            self.target_system,
            self.target_component,
            self.coordinate_frame,
            self.type_mask,
            self.x,
            self.y,
            self.z,
            self.vx,
            self.vy,
            self.vz,
            self.afx,
            self.afy,
            self.afz,
            self.yaw,
            self.yaw_rate,
        )

    @classmethod
    def from_mavlink(cls, msg: mavlink2.MAVLink_message) -> Self:
        return cls(
            msg.time_boot_ms,
            msg.x,
            msg.y,
            msg.z,
            msg.vx,
            msg.vy,
            msg.vz,
            msg.afx,
            msg.afy,
            msg.afz,
            msg.yaw,
            msg.yaw_rate,
            msg.target_system,
            msg.target_component,
            msg.type_mask,
            msg.coordinate_frame,
        )

    def targets(self) -> tuple[int, int] | None:
        return (self.target_system, self.target_component)

    def check(self, limits: FieldLimits = DEFAULT_LIMITS) -> FieldProblem | None:
        n = "SET_POSITION_TARGET_LOCAL_NED"
        p, v, a = limits.position_m, limits.velocity_m_s, limits.accel_m_s2
        problem = _first(
            _check_float(n, "x", self.x, p, "m"),
            _check_float(n, "y", self.y, p, "m"),
            _check_float(n, "z", self.z, p, "m"),
            _check_float(n, "vx", self.vx, v, "m/s"),
            _check_float(n, "vy", self.vy, v, "m/s"),
            _check_float(n, "vz", self.vz, v, "m/s"),
            _check_float(n, "afx", self.afx, a, "m/s²"),
            _check_float(n, "afy", self.afy, a, "m/s²"),
            _check_float(n, "afz", self.afz, a, "m/s²"),
            _check_float(n, "yaw", self.yaw, limits.yaw_rad, "rad"),
            _check_float(n, "yaw_rate", self.yaw_rate, limits.yaw_rate_rad_s, "rad/s"),
        )
        if problem is not None:
            return problem
        if self.type_mask != 0:
            return FieldProblem(
                "out_of_range", n, "type_mask", self.type_mask, "0 (the firmware uses every field)"
            )
        if self.coordinate_frame != mavlink2.MAV_FRAME_LOCAL_NED:
            return FieldProblem(
                "out_of_range",
                n,
                "coordinate_frame",
                self.coordinate_frame,
                f"MAV_FRAME_LOCAL_NED ({mavlink2.MAV_FRAME_LOCAL_NED})",
            )
        return None


@dataclass(frozen=True, slots=True)
class VisionPositionEstimate(MavMessage):
    """VISION_POSITION_ESTIMATE (id 102): the global position fix with its timestamp, NED.

    The locating system fixes position only: roll, pitch and yaw are sent as 0 and not used
    (yaw comes from the IMU on CAN); the extension fields (covariance, reset_counter) are
    not sent by the project: reset_counter follows the 84-byte covariance, so a non-zero
    value would lengthen every frame by 85 B.
    """

    MAV_CLASS: ClassVar[type[mavlink2.MAVLink_message]] = (
        mavlink2.MAVLink_vision_position_estimate_message
    )
    usec: int  # [µs] time the fix was taken
    x: float  # [m] north
    y: float  # [m] east
    z: float  # [m] down
    roll: float = 0.0  # [rad] unused
    pitch: float = 0.0  # [rad] unused
    yaw: float = 0.0  # [rad] unused
    reset_counter: int = 0  # incremented when the locating system's origin jumps

    def to_mavlink(self) -> mavlink2.MAVLink_message:
        return mavlink2.MAVLink_vision_position_estimate_message(
            self.usec,
            self.x,
            self.y,
            self.z,
            self.roll,
            self.pitch,
            self.yaw,
            [0.0] * 21,
            self.reset_counter,
        )

    @classmethod
    def from_mavlink(cls, msg: mavlink2.MAVLink_message) -> Self:
        return cls(msg.usec, msg.x, msg.y, msg.z, msg.roll, msg.pitch, msg.yaw, msg.reset_counter)

    def check(self, limits: FieldLimits = DEFAULT_LIMITS) -> FieldProblem | None:
        n, p = "VISION_POSITION_ESTIMATE", limits.position_m
        return _first(
            _check_float(n, "x", self.x, p, "m"),
            _check_float(n, "y", self.y, p, "m"),
            _check_float(n, "z", self.z, p, "m"),
        )


@dataclass(frozen=True, slots=True)
class CommandLong(MavMessage):
    """COMMAND_LONG (id 76): arm/disarm (MAV_CMD_COMPONENT_ARM_DISARM) and mode changes
    (MAV_CMD_DO_SET_MODE, param1 = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, param2 = custom mode).

    Other commands are delivered unchecked so the firmware can answer MAV_RESULT_UNSUPPORTED.
    """

    MAV_CLASS: ClassVar[type[mavlink2.MAVLink_message]] = mavlink2.MAVLink_command_long_message
    target_system: int
    target_component: int
    command: int  # MAV_CMD
    confirmation: int = 0  # 0 first transmission, incremented on each retry
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    param5: float = 0.0
    param6: float = 0.0
    param7: float = 0.0

    @classmethod
    def arm_disarm(
        cls, arm: bool, target_system: int, target_component: int, force: bool = False
    ) -> Self:
        """MAV_CMD_COMPONENT_ARM_DISARM: param1 1 = arm, 0 = disarm; param2 21196 = force."""
        return cls(
            target_system,
            target_component,
            mavlink2.MAV_CMD_COMPONENT_ARM_DISARM,
            param1=1.0 if arm else 0.0,
            param2=ARM_FORCE_MAGIC if force else 0.0,
        )

    @classmethod
    def set_mode(cls, custom_mode: int, target_system: int, target_component: int) -> Self:
        """MAV_CMD_DO_SET_MODE with the firmware's custom mode number."""
        if not 0 <= custom_mode < DO_SET_MODE_MAX:
            raise EncodeError(
                f"custom_mode = {custom_mode!r} is not allowed: an integer in "
                f"[0, {DO_SET_MODE_MAX - 1}] (exact in a float32 param)"
            )
        return cls(
            target_system,
            target_component,
            mavlink2.MAV_CMD_DO_SET_MODE,
            param1=float(mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED),
            param2=float(custom_mode),
        )

    @property
    def arm_request(self) -> bool | None:
        """True/False for an arm/disarm command, None for any other command."""
        if self.command != mavlink2.MAV_CMD_COMPONENT_ARM_DISARM:
            return None
        return self.param1 == 1.0

    @property
    def mode_request(self) -> int | None:
        """The custom mode of a DO_SET_MODE command, None for any other command."""
        if self.command != mavlink2.MAV_CMD_DO_SET_MODE:
            return None
        return int(self.param2)

    def to_mavlink(self) -> mavlink2.MAVLink_message:
        return mavlink2.MAVLink_command_long_message(
            self.target_system,
            self.target_component,
            self.command,
            self.confirmation,
            self.param1,
            self.param2,
            self.param3,
            self.param4,
            self.param5,
            self.param6,
            self.param7,
        )

    @classmethod
    def from_mavlink(cls, msg: mavlink2.MAVLink_message) -> Self:
        return cls(
            msg.target_system,
            msg.target_component,
            msg.command,
            msg.confirmation,
            msg.param1,
            msg.param2,
            msg.param3,
            msg.param4,
            msg.param5,
            msg.param6,
            msg.param7,
        )

    def targets(self) -> tuple[int, int] | None:
        return (self.target_system, self.target_component)

    def check(self, limits: FieldLimits = DEFAULT_LIMITS) -> FieldProblem | None:
        n = "COMMAND_LONG"
        if self.command not in (
            mavlink2.MAV_CMD_COMPONENT_ARM_DISARM,
            mavlink2.MAV_CMD_DO_SET_MODE,
        ):
            return None
        for name in ("param1", "param2"):
            value = getattr(self, name)
            if not math.isfinite(value):
                return FieldProblem("non_finite", n, name, value, "a finite float")
        if self.command == mavlink2.MAV_CMD_COMPONENT_ARM_DISARM:
            if self.param1 not in (0.0, 1.0):
                return FieldProblem(
                    "out_of_range", n, "param1", self.param1, "0 (disarm) or 1 (arm)"
                )
            if self.param2 not in (0.0, ARM_FORCE_MAGIC):
                return FieldProblem("out_of_range", n, "param2", self.param2, "0 or 21196 (force)")
            return None
        if not (self.param1.is_integer() and 0 <= self.param1 <= 0xFF):
            return FieldProblem(
                "out_of_range", n, "param1", self.param1, "an integral MAV_MODE in [0, 255]"
            )
        if not (self.param2.is_integer() and 0 <= self.param2 < DO_SET_MODE_MAX):
            return FieldProblem(
                "out_of_range",
                n,
                "param2",
                self.param2,
                f"an integral custom mode in [0, {DO_SET_MODE_MAX - 1}]",
            )
        return None


# --- STM32 → Jetson -----------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class CommandAck(MavMessage):
    """COMMAND_ACK (id 77): the STM32's answer to a COMMAND_LONG."""

    MAV_CLASS: ClassVar[type[mavlink2.MAVLink_message]] = mavlink2.MAVLink_command_ack_message
    command: int  # MAV_CMD being acknowledged
    result: int  # MAV_RESULT
    target_system: int  # the commanding system
    target_component: int  # the commanding component
    progress: int = 0  # [%] for MAV_RESULT_IN_PROGRESS
    result_param2: int = 0

    def to_mavlink(self) -> mavlink2.MAVLink_message:
        return mavlink2.MAVLink_command_ack_message(
            self.command,
            self.result,
            self.progress,
            self.result_param2,
            self.target_system,
            self.target_component,
        )

    @classmethod
    def from_mavlink(cls, msg: mavlink2.MAVLink_message) -> Self:
        return cls(
            msg.command,
            msg.result,
            msg.target_system,
            msg.target_component,
            msg.progress,
            msg.result_param2,
        )

    def targets(self) -> tuple[int, int] | None:
        return (self.target_system, self.target_component)

    def check(self, limits: FieldLimits = DEFAULT_LIMITS) -> FieldProblem | None:
        if self.result not in mavlink2.enums["MAV_RESULT"] or self.result >= (
            mavlink2.MAV_RESULT_ENUM_END
        ):
            return FieldProblem(
                "out_of_range", "COMMAND_ACK", "result", self.result, "a MAV_RESULT"
            )
        return None


@dataclass(frozen=True, slots=True)
class Attitude(MavMessage):
    """ATTITUDE (id 30): the firmware's yaw (IMU, wrapped) and yaw-rate estimate, NED.

    Roll and pitch are neglected by the model (SPEC §1) and sent as 0.
    """

    MAV_CLASS: ClassVar[type[mavlink2.MAVLink_message]] = mavlink2.MAVLink_attitude_message
    time_boot_ms: int  # [ms]
    roll: float  # [rad]
    pitch: float  # [rad]
    yaw: float  # [rad] in [−π, π], clockwise from north
    rollspeed: float  # [rad/s]
    pitchspeed: float  # [rad/s]
    yawspeed: float  # [rad/s]

    def to_mavlink(self) -> mavlink2.MAVLink_message:
        return mavlink2.MAVLink_attitude_message(
            self.time_boot_ms,
            self.roll,
            self.pitch,
            self.yaw,
            self.rollspeed,
            self.pitchspeed,
            self.yawspeed,
        )

    @classmethod
    def from_mavlink(cls, msg: mavlink2.MAVLink_message) -> Self:
        return cls(
            msg.time_boot_ms,
            msg.roll,
            msg.pitch,
            msg.yaw,
            msg.rollspeed,
            msg.pitchspeed,
            msg.yawspeed,
        )

    def check(self, limits: FieldLimits = DEFAULT_LIMITS) -> FieldProblem | None:
        n, w = "ATTITUDE", limits.yaw_rate_rad_s
        pi32 = f32(math.pi)  # float32(π) > π: a wrapped π must pass
        return _first(
            _check_float(n, "roll", self.roll, pi32, "rad"),
            _check_float(n, "pitch", self.pitch, pi32, "rad"),
            _check_float(n, "yaw", self.yaw, pi32, "rad"),
            _check_float(n, "rollspeed", self.rollspeed, w, "rad/s"),
            _check_float(n, "pitchspeed", self.pitchspeed, w, "rad/s"),
            _check_float(n, "yawspeed", self.yawspeed, w, "rad/s"),
        )


@dataclass(frozen=True, slots=True)
class LocalPositionNed(MavMessage):
    """LOCAL_POSITION_NED (id 32): the firmware's position and velocity estimates, NED."""

    MAV_CLASS: ClassVar[type[mavlink2.MAVLink_message]] = (
        mavlink2.MAVLink_local_position_ned_message
    )
    time_boot_ms: int  # [ms]
    x: float  # [m]
    y: float  # [m]
    z: float  # [m]
    vx: float  # [m/s]
    vy: float  # [m/s]
    vz: float  # [m/s]

    def to_mavlink(self) -> mavlink2.MAVLink_message:
        return mavlink2.MAVLink_local_position_ned_message(
            self.time_boot_ms, self.x, self.y, self.z, self.vx, self.vy, self.vz
        )

    @classmethod
    def from_mavlink(cls, msg: mavlink2.MAVLink_message) -> Self:
        return cls(msg.time_boot_ms, msg.x, msg.y, msg.z, msg.vx, msg.vy, msg.vz)

    def check(self, limits: FieldLimits = DEFAULT_LIMITS) -> FieldProblem | None:
        n, p, v = "LOCAL_POSITION_NED", limits.position_m, limits.velocity_m_s
        return _first(
            _check_float(n, "x", self.x, p, "m"),
            _check_float(n, "y", self.y, p, "m"),
            _check_float(n, "z", self.z, p, "m"),
            _check_float(n, "vx", self.vx, v, "m/s"),
            _check_float(n, "vy", self.vy, v, "m/s"),
            _check_float(n, "vz", self.vz, v, "m/s"),
        )


@dataclass(frozen=True, slots=True)
class ServoOutputRaw(MavMessage):
    """SERVO_OUTPUT_RAW (id 36): PWM pulse widths; port 0 = channels 1-16, port 1 = 17-18.

    ``servo`` holds servo1_raw..servo16_raw (servo9..16 are MAVLink 2 extension fields).
    On port 1 only servo1_raw, servo2_raw are used (channels 17, 18), the rest are 0.
    """

    MAV_CLASS: ClassVar[type[mavlink2.MAVLink_message]] = mavlink2.MAVLink_servo_output_raw_message
    time_usec: int  # [µs] uint32 on the wire: wraps every 71.6 min
    port: int  # 0 or 1
    servo: tuple[int, ...]  # [µs] 16 pulse widths, 0 = output off

    def __post_init__(self) -> None:
        if len(self.servo) != SERVO_FIELDS:
            raise EncodeError(
                f"SERVO_OUTPUT_RAW.servo has {len(self.servo)} values: exactly "
                f"{SERVO_FIELDS} are allowed"
            )

    def to_mavlink(self) -> mavlink2.MAVLink_message:
        s = self.servo
        return mavlink2.MAVLink_servo_output_raw_message(self.time_usec, self.port, *s[:8], *s[8:])

    @classmethod
    def from_mavlink(cls, msg: mavlink2.MAVLink_message) -> Self:
        servo = tuple(getattr(msg, f"servo{i}_raw") for i in range(1, SERVO_FIELDS + 1))
        return cls(msg.time_usec, msg.port, servo)

    def check(self, limits: FieldLimits = DEFAULT_LIMITS) -> FieldProblem | None:
        n = "SERVO_OUTPUT_RAW"
        if self.port not in (0, 1):
            return FieldProblem("out_of_range", n, "port", self.port, "0 or 1")
        used = SERVO_FIELDS if self.port == 0 else PWM_CHANNELS - SERVO_FIELDS
        for i, pulse in enumerate(self.servo):
            if i >= used and pulse != 0:
                return FieldProblem(
                    "out_of_range", n, f"servo{i + 1}_raw", pulse, f"0 (unused on port {self.port})"
                )
            if pulse > limits.pulse_max_us:
                return FieldProblem(
                    "out_of_range",
                    n,
                    f"servo{i + 1}_raw",
                    pulse,
                    f"0..{limits.pulse_max_us} µs",
                )
        return None


@dataclass(frozen=True, slots=True)
class SysStatus(MavMessage):
    """SYS_STATUS (id 1): health bitmaps, load and the firmware's fault counters.

    See :func:`protocols.mavlink_world.sys_status_from_health` for which field carries what.
    """

    MAV_CLASS: ClassVar[type[mavlink2.MAVLink_message]] = mavlink2.MAVLink_sys_status_message
    sensors_present: int  # MAV_SYS_STATUS_SENSOR bits
    sensors_enabled: int
    sensors_health: int
    load: int  # [d%] 0..1000
    drop_rate_comm: int  # [c%]
    errors_comm: int
    errors_count1: int
    errors_count2: int
    errors_count3: int
    errors_count4: int
    voltage_battery: int = 0xFFFF  # [mV] UINT16_MAX: not measured
    current_battery: int = -1  # [cA] −1: not measured
    battery_remaining: int = -1  # [%] −1: not measured

    def to_mavlink(self) -> mavlink2.MAVLink_message:
        return mavlink2.MAVLink_sys_status_message(
            self.sensors_present,
            self.sensors_enabled,
            self.sensors_health,
            self.load,
            self.voltage_battery,
            self.current_battery,
            self.battery_remaining,
            self.drop_rate_comm,
            self.errors_comm,
            self.errors_count1,
            self.errors_count2,
            self.errors_count3,
            self.errors_count4,
            0,
            0,
            0,
        )

    @classmethod
    def from_mavlink(cls, msg: mavlink2.MAVLink_message) -> Self:
        return cls(
            msg.onboard_control_sensors_present,
            msg.onboard_control_sensors_enabled,
            msg.onboard_control_sensors_health,
            msg.load,
            msg.drop_rate_comm,
            msg.errors_comm,
            msg.errors_count1,
            msg.errors_count2,
            msg.errors_count3,
            msg.errors_count4,
            msg.voltage_battery,
            msg.current_battery,
            msg.battery_remaining,
        )

    def check(self, limits: FieldLimits = DEFAULT_LIMITS) -> FieldProblem | None:
        if self.load > 1000:
            return FieldProblem("out_of_range", "SYS_STATUS", "load", self.load, "0..1000 d%")
        if self.drop_rate_comm > 10000:
            return FieldProblem(
                "out_of_range", "SYS_STATUS", "drop_rate_comm", self.drop_rate_comm, "0..10000 c%"
            )
        return None


@dataclass(frozen=True, slots=True)
class DebugVect(MavMessage):
    """DEBUG_VECT (id 250): a named 3-vector; ``LESO_Z3`` carries the LESO disturbance
    estimates z3 of the surge, yaw and heave channels (x, y, z)."""

    MAV_CLASS: ClassVar[type[mavlink2.MAVLink_message]] = mavlink2.MAVLink_debug_vect_message
    name: str  # ASCII, at most 10 characters
    time_usec: int  # [µs]
    x: float
    y: float
    z: float

    def __post_init__(self) -> None:
        if len(self.name) > 10 or not self.name.isascii():
            raise EncodeError(
                f"DEBUG_VECT.name = {self.name!r} is not allowed: at most 10 ASCII characters"
            )

    def to_mavlink(self) -> mavlink2.MAVLink_message:
        return mavlink2.MAVLink_debug_vect_message(
            self.name.encode("ascii"), self.time_usec, self.x, self.y, self.z
        )

    @classmethod
    def from_mavlink(cls, msg: mavlink2.MAVLink_message) -> Self:
        raw = msg.name if isinstance(msg.name, bytes) else str(msg.name).encode()
        name = "".join(chr(b) if b < 0x80 else "?" for b in raw[:10])  # never raise on bytes
        return cls(name, msg.time_usec, msg.x, msg.y, msg.z)

    def check(self, limits: FieldLimits = DEFAULT_LIMITS) -> FieldProblem | None:
        n, b = "DEBUG_VECT", limits.debug_abs_max
        return _first(
            _check_float(n, "x", self.x, b, ""),
            _check_float(n, "y", self.y, b, ""),
            _check_float(n, "z", self.z, b, ""),
        )


RECORD_TYPES: tuple[type[MavMessage], ...] = (
    Heartbeat,
    PositionTargetLocalNed,
    VisionPositionEstimate,
    CommandLong,
    CommandAck,
    Attitude,
    LocalPositionNed,
    ServoOutputRaw,
    SysStatus,
    DebugVect,
)
