"""The STM32 firmware application: one 20 ms tick, talking to the world only through the HAL.

Per tick (called every 20,000 µs by the timer interrupt, here by the scheduler):

1. drain the UART (MAVLink 2 from the Jetson: reference stream, position fix, heartbeat,
   COMMAND_LONG) and the CAN receive FIFO (IMU yaw, depth, node heartbeats); every bad frame
   is dropped and counted by the codecs' receivers;
2. freshness of the four inputs (reference, position fix, yaw, depth): an input older than
   its stale limit is counted; past its failsafe limit the firmware enters FAILSAFE;
3. the state machine (below);
4. in TRACKING, the control law (LESO ×3, outer loop, TD ×2, inner loop, allocation, PWM);
   otherwise the failsafe outputs (ESCs neutral, servos holding the "H" pose);
5. outputs: the 18 PWM channels to the timers (``PwmOutput``) and mirrored on CAN to the
   actuator node, the achieved τ frame (ideal-actuator rehearsal), the STM32 heartbeat,
   and MAVLink telemetry at the rates of the telemetry profile.

State machine::

    BOOT ──arm (inputs fresh)──▶ ARMED ──reference fresh──▶ TRACKING
      ▲                            │                          │
      └────────── disarm ──────────┴──── input past its failsafe limit ──▶ FAILSAFE
                                                                              │
      BOOT ◀───────────────────────────── disarm ─────────────────────────────┘

FAILSAFE is latched until a disarm: a link that comes back does not restart the thrusters
by itself. An arm request is refused (COMMAND_ACK TEMPORARILY_REJECTED) while any input is
stale, and while in FAILSAFE.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import common as mavlink2

from firmware_py.signals import Measurement, Reference
from firmware_py.stm32.hal import Hal
from firmware_py.stm32.pwm import PwmParams, failsafe_frame
from firmware_py.tick import TickFirmware, TickResult
from protocols import budget
from protocols.can_codec import CanReceiver, CanTransmitter
from protocols.mavlink_codec import (
    JETSON_COMPONENT_ID,
    MavlinkEncoder,
    MavlinkReceiver,
    SigningConfig,
    stm32_encoder,
    stm32_receiver,
)
from protocols.mavlink_messages import (
    CommandAck,
    CommandLong,
    Heartbeat,
    PositionTargetLocalNed,
    VisionPositionEstimate,
)
from protocols.mavlink_world import (
    HealthReport,
    LesoDisturbance,
    StateEstimate,
    YawEstimate,
    attitude_from_yaw,
    debug_vect_from_disturbance,
    fix_from_vision_position,
    local_position_from_estimate,
    reference_from_position_target,
    servo_outputs_from_pulses,
    sys_status_from_health,
)

PWM_CHANNELS = 18
YAW_LSB_RAD = 1e-4  # [rad] IMU_YAW.Yaw raw unit (DBC)
DEPTH_LSB_M = 1e-3  # [m] DEPTH.Depth raw unit (DBC)
TAU_FORCE_LSB_N = 2.0**-12  # [N] TAU_ACHIEVED.TauU raw unit (DBC)
TAU_HEAVE_LSB_N = 2.0**-16  # [N] TAU_ACHIEVED.TauW raw unit (DBC)
TAU_MOMENT_LSB_NM = 2.0**-15  # [N·m] TAU_ACHIEVED.TauR raw unit (DBC)
HEARTBEAT_PERIOD_TICKS = 5  # 100 ms STM32 CAN heartbeat
MODE_TRACKING = 1  # custom_mode: follow the reference stream (the only flight mode)


class State(enum.IntEnum):
    """Firmware states (the DBC's STM32_HB.State and HEARTBEAT.custom_mode use them)."""

    BOOT = 0
    ARMED = 1
    TRACKING = 2
    FAILSAFE = 3


INPUTS = ("reference", "fix", "yaw", "depth")
# STM32_HB.State of the DBC: 0 boot, 1 operational, 2 safe (outputs neutral), 3 fault
NODE_STATE = {State.BOOT: 0, State.ARMED: 1, State.TRACKING: 1, State.FAILSAFE: 2}


@dataclass(frozen=True, slots=True)
class AppConfig:
    """Firmware configuration (flash constants in the C firmware)."""

    # [µs] an input older than this is counted stale
    stale_us: tuple[int, int, int, int] = (40_000, 60_000, 40_000, 40_000)
    # [µs] an input older than this while armed sends the firmware to FAILSAFE
    failsafe_us: tuple[int, int, int, int] = (200_000, 500_000, 200_000, 200_000)
    boot_grace_us: int = 500_000  # [µs] inputs missing at boot are not counted stale before
    telemetry_profile: str = budget.DEFAULT_PROFILE
    signing: SigningConfig | None = field(default_factory=SigningConfig)
    send_tau_frame: bool = False  # ideal-actuator rehearsal: the plant applies τ directly


@dataclass
class AppCounters:
    """Sticky counters reported in SYS_STATUS and recorded."""

    ticks: int = 0
    stale: dict[str, int] = field(default_factory=lambda: dict.fromkeys(INPUTS, 0))
    failsafe_entries: int = 0
    arm_refused: int = 0
    commands: int = 0
    saturated_ticks: int = 0
    uart_tx_dropped: int = 0
    can_tx_dropped: int = 0


@dataclass(frozen=True, slots=True)
class TickReport:
    """What one tick saw and did (recorded by the bridge; not used by the firmware)."""

    t_us: int
    state: State
    ages_us: tuple[int | None, int | None, int | None, int | None]  # per INPUTS
    measurement: Measurement | None
    reference: Reference | None
    result: TickResult | None
    pulses_us: tuple[int, ...]
    uart_rx_bytes: int
    can_rx_frames: int


# The failsafe frame of the default PWM map: a const table in flash (an immutable tuple).
FAILSAFE_PULSES: tuple[int, ...] = failsafe_frame(PwmParams())


def failsafe_pulses() -> tuple[int, ...]:
    """ESCs neutral (zero thrust), ankles at 0 rad, hips, knees and shells in their pose."""
    return FAILSAFE_PULSES


def reference_from_wire(msg: PositionTargetLocalNed) -> Reference:
    """The firmware's Reference from a SET_POSITION_TARGET_LOCAL_NED (SPEC §2).

    u_ref = sqrt(ẋ² + ẏ²), u̇_ref = (ẋẍ + ẏÿ)/u_ref, w_ref = ż, ẇ_ref = z̈, r_ref = yaw_rate;
    ṙ_ref is not on the wire (no jerk field) and is taken as 0, exact for the paper's spiral
    and raster, whose r_ref is piecewise constant.
    """
    rs = reference_from_position_target(msg)
    u = math.hypot(rs.vx, rs.vy)
    u_dot = (rs.vx * rs.ax + rs.vy * rs.ay) / u if u > 0.0 else 0.0
    return Reference(
        rs.t_us, rs.x, rs.y, rs.z, rs.vx, rs.vy, rs.vz, rs.ax, rs.ay, rs.az,
        rs.theta, u, rs.r, rs.vz, u_dot, 0.0, rs.az,
    )  # fmt: skip


class FirmwareApp:
    """The STM32 application (static state in the C firmware; one instance here)."""

    def __init__(
        self,
        hal: Hal,
        control_factory: Callable[[], TickFirmware],
        config: AppConfig | None = None,
    ) -> None:
        self.clock, self.uart, self.can, self.pwm = hal.clock, hal.uart, hal.can, hal.pwm
        self.control_factory = control_factory
        self.config = config if config is not None else AppConfig()
        key = self.config.signing.key if self.config.signing is not None else None
        self.rx: MavlinkReceiver = stm32_receiver(key=key)
        signed = None if self.config.signing is not None else ()  # signing off: sign nothing
        self.tx: MavlinkEncoder = stm32_encoder(signing=self.config.signing, signed_messages=signed)
        self.can_rx = CanReceiver(accept=("IMU_YAW", "DEPTH", "ACT_HB", "IMU_HB", "DEPTH_HB"))
        self.can_tx = CanTransmitter()
        # the telemetry schedule, fixed at start-up (a const table in the C firmware)
        self.schedule = tuple(
            e
            for e in budget.schedule(self.config.telemetry_profile)
            if e.direction.value == "stm32_to_jetson"
        )
        # its rows as the tick loop reads them: (key, event, period [ticks], phase [tick])
        self._telemetry_table = tuple(
            (e.key, e.event, e.period_ticks, e.phase_tick) for e in self.schedule
        )
        self.state = State.BOOT
        self.counters = AppCounters()
        self.control: TickFirmware | None = None
        self.last_result: TickResult | None = None
        self.pulses: tuple[int, ...] = failsafe_pulses()
        self.pending_acks: list[CommandAck] = []
        self.pending_commands: list[tuple[CommandLong, int, int]] = []
        # newest inputs and their times [µs] (measurement time where the wire carries it)
        self.refs: list[Reference] = []  # up to two: the Jetson sends one tick ahead
        self.ref_rx_us: int | None = None
        self.fix: tuple[float, float] | None = None
        self.fix_us: int | None = None
        self.yaw: float | None = None
        self.yaw_us: int | None = None
        self.z: float | None = None
        self.z_us: int | None = None
        self.jetson_hb_us: int | None = None
        self.tick_index = 0

    # --- inputs --------------------------------------------------------------------------

    def _drain_uart(self, now: int) -> int:
        data = self.uart.read()
        for rec in self.rx.feed(data):
            msg = rec.message
            if isinstance(msg, PositionTargetLocalNed):
                self.refs = [*self.refs[-1:], reference_from_wire(msg)]
                self.ref_rx_us = now
            elif isinstance(msg, VisionPositionEstimate):
                fix = fix_from_vision_position(msg)
                if self.fix_us is None or fix.t_us >= self.fix_us:
                    self.fix, self.fix_us = (fix.x, fix.y), fix.t_us
            elif isinstance(msg, Heartbeat):
                self.jetson_hb_us = now
            elif isinstance(msg, CommandLong):
                # handled after every input of this tick is in (an arm checks freshness)
                self.pending_commands.append((msg, rec.system_id, rec.component_id))
        return len(data)

    def _drain_can(self) -> int:
        n = 0
        while (frame := self.can.recv()) is not None:
            n += 1
            d = self.can_rx.feed(frame)
            if d is None:
                continue
            if d.name == "IMU_YAW":
                # HAL edge: raw counts → rad (the fixed-point law converts to its Q format)
                self.yaw, self.yaw_us = d.raw["Yaw"] * YAW_LSB_RAD, d.timestamp_us
            elif d.name == "DEPTH":
                self.z, self.z_us = -d.raw["Depth"] * DEPTH_LSB_M, d.timestamp_us
        return n

    def _ages(self, now: int) -> tuple[int | None, int | None, int | None, int | None]:
        # the reference in use: how far behind now its validity time is (the Jetson sends each
        # sample one tick ahead, so a healthy stream gives the STM32's tick phase)
        ref = self._current_reference(now)
        ref_age = None if ref is None else max(0, now - ref.t_us)
        return (
            ref_age,
            None if self.fix_us is None else now - self.fix_us,
            None if self.yaw_us is None else now - self.yaw_us,
            None if self.z_us is None else now - self.z_us,
        )

    def _current_reference(self, now: int) -> Reference | None:
        due = [r for r in self.refs if r.t_us <= now]
        return due[-1] if due else (self.refs[0] if self.refs else None)

    # --- commands ------------------------------------------------------------------------

    def _inputs_fresh(self, ages: tuple[int | None, ...]) -> bool:
        # the reference stream may start after arming: fix, yaw and depth must be fresh
        return all(
            a is not None and a <= lim
            for a, lim in zip(ages[1:], self.config.stale_us[1:], strict=True)
        )

    def _command(self, cmd: CommandLong, sysid: int, compid: int) -> None:
        self.counters.commands += 1
        result = mavlink2.MAV_RESULT_UNSUPPORTED
        arm = cmd.arm_request
        mode = cmd.mode_request
        if arm is True:
            if self.state is State.BOOT and self._inputs_fresh(self._ages(self.clock.micros())):
                self.state = State.ARMED
                result = mavlink2.MAV_RESULT_ACCEPTED
            elif self.state in (State.ARMED, State.TRACKING):
                result = mavlink2.MAV_RESULT_ACCEPTED  # already armed
            else:
                self.counters.arm_refused += 1
                result = mavlink2.MAV_RESULT_TEMPORARILY_REJECTED
        elif arm is False:
            self.state = State.BOOT
            self.control = None
            result = mavlink2.MAV_RESULT_ACCEPTED
        elif mode is not None:
            result = (
                mavlink2.MAV_RESULT_ACCEPTED
                if mode == MODE_TRACKING
                else mavlink2.MAV_RESULT_DENIED
            )
        self.pending_acks.append(CommandAck(cmd.command, result, sysid, compid))

    # --- the tick ------------------------------------------------------------------------

    def tick(self) -> TickReport:
        """One 20 ms control tick."""
        now = self.clock.micros()
        n_uart = self._drain_uart(now)
        n_can = self._drain_can()
        for cmd, sysid, compid in self.pending_commands:
            self._command(cmd, sysid, compid)
        self.pending_commands.clear()
        ages = self._ages(now)
        c = self.counters
        c.ticks += 1
        counting = self.state is not State.BOOT or now >= self.config.boot_grace_us
        for name, age, lim in zip(INPUTS, ages, self.config.stale_us, strict=True):
            if name == "reference" and self.state is State.BOOT:
                continue  # the reference stream only matters once armed
            if counting and (age is None or age > lim):
                c.stale[name] += 1
        if self.state in (State.ARMED, State.TRACKING):
            limits = self.config.failsafe_us
            ref_needed = self.state is State.TRACKING
            for i, (age, lim) in enumerate(zip(ages, limits, strict=True)):
                if i == 0 and not ref_needed:
                    continue
                if age is None or age > lim:
                    self.state = State.FAILSAFE
                    self.control = None
                    c.failsafe_entries += 1
                    break
        ref = self._current_reference(now)
        if self.state is State.ARMED and ages[0] is not None and ages[0] <= self.config.stale_us[0]:
            self.state = State.TRACKING
            self.control = self.control_factory()

        meas: Measurement | None = None
        result: TickResult | None = None
        if self.state is State.TRACKING and ref is not None and self.control is not None:
            assert self.fix is not None and self.yaw is not None and self.z is not None
            meas = Measurement(now, self.fix[0], self.fix[1], self.z, self.yaw)
            result = self.control.tick(meas, ref)
            self.pulses = result.pulses_us if result.pulses_us is not None else failsafe_pulses()
            o = result.control
            if o.tau_u != o.tau_u_cmd or o.tau_w != o.tau_w_cmd or o.tau_r != o.tau_r_cmd:
                c.saturated_ticks += 1
        else:
            self.pulses = failsafe_pulses()
        self.last_result = result
        self._outputs(now, result)
        self.tick_index += 1
        return TickReport(now, self.state, ages, meas, ref, result, self.pulses, n_uart, n_can)

    # --- outputs -------------------------------------------------------------------------

    def _can_send(self, name: str, raw: dict[str, int] | list[int]) -> None:
        fid, data = self.can_tx.frame(name, raw)
        if not self.can.send(fid, data):
            self.counters.can_tx_dropped += 1

    def _outputs(self, now: int, result: TickResult | None) -> None:
        for ch, p in enumerate(self.pulses):
            self.pwm.write(ch, p)
        self.pwm.push()
        for fid, data in self.can_tx.pwm_frames(self.pulses):
            if not self.can.send(fid, data):
                self.counters.can_tx_dropped += 1
        if self.config.send_tau_frame:
            if result is not None:
                a = result.applied
                raw = [
                    round(a.tau_u / TAU_FORCE_LSB_N),
                    round(a.tau_w / TAU_HEAVE_LSB_N),
                    round(a.tau_r / TAU_MOMENT_LSB_NM),
                ]
            else:
                raw = [0, 0, 0]
            self._can_send("TAU_ACHIEVED", raw)
        if self.tick_index % HEARTBEAT_PERIOD_TICKS == 0:
            self._can_send(
                "STM32_HB",
                {
                    "State": NODE_STATE[self.state],
                    "FaultFlags": self._fault_flags(),
                    "RxErrors": min(0xFFFF, self.can_rx.totals().dropped),
                },
            )
        self._telemetry(now, result)

    def _fault_flags(self) -> int:
        ages = self._ages(self.clock.micros())
        stale = any(a is None or a > lim for a, lim in zip(ages, self.config.stale_us, strict=True))
        return (1 if stale else 0) | (4 if self.counters.saturated_ticks else 0)

    def _telemetry(self, now: int, result: TickResult | None) -> None:
        k = self.tick_index
        frames: list[bytes] = []
        for key, event, period, phase in self._telemetry_table:
            if key == budget.COMMAND_ACK:
                while self.pending_acks:
                    frames.append(self.tx.encode(self.pending_acks.pop(0), now))
                continue
            if event or k % period != phase:
                continue
            frames.extend(self._encode(key, now, result))
        data = b"".join(frames)
        if data:
            sent = self.uart.write(data)
            self.counters.uart_tx_dropped += len(data) - sent

    def _encode(self, key: str, now: int, result: TickResult | None) -> list[bytes]:
        o = result.control if result is not None else None
        if key == budget.HEARTBEAT:
            armed = self.state in (State.ARMED, State.TRACKING)
            status = {
                State.BOOT: mavlink2.MAV_STATE_STANDBY,
                State.ARMED: mavlink2.MAV_STATE_ACTIVE,
                State.TRACKING: mavlink2.MAV_STATE_ACTIVE,
                State.FAILSAFE: mavlink2.MAV_STATE_CRITICAL,
            }[self.state]
            hb = Heartbeat(
                type=mavlink2.MAV_TYPE_SUBMARINE,
                autopilot=mavlink2.MAV_AUTOPILOT_GENERIC,
                base_mode=mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
                | (mavlink2.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0),
                custom_mode=int(self.state),
                system_status=status,
            )
            return [self.tx.encode(hb, now)]
        if key == budget.ATTITUDE:
            theta = o.theta if o is not None else (self.yaw or 0.0)
            r = o.z2r if o is not None else 0.0
            return [self.tx.encode(attitude_from_yaw(YawEstimate(now, theta, r)), now)]
        if key == budget.LOCAL_POSITION:
            if o is None or self.fix is None:
                return []
            est = StateEstimate(
                now,
                self.fix[0],
                self.fix[1],
                o.z1w,
                o.z2u * math.cos(o.theta),
                o.z2u * math.sin(o.theta),
                o.z2w,
            )
            return [self.tx.encode(local_position_from_estimate(est), now)]
        if key.startswith("SERVO_OUTPUT_RAW"):
            port0, port1 = servo_outputs_from_pulses(now, self.pulses)
            return [self.tx.encode(port0 if key.endswith("0") else port1, now)]
        if key == budget.LESO_DEBUG:
            if o is None:
                return []
            return [
                self.tx.encode(
                    debug_vect_from_disturbance(LesoDisturbance(now, o.z3u, o.z3r, o.z3w)), now
                )
            ]
        if key == budget.SYS_STATUS:
            return [self.tx.encode(sys_status_from_health(self.health()), now)]
        return []

    def health(self) -> HealthReport:
        """Health and fault counters as SYS_STATUS reports them."""
        ages = self._ages(self.clock.micros())
        fresh = [
            a is not None and a <= lim for a, lim in zip(ages, self.config.stale_us, strict=True)
        ]
        rxc = self.rx.counters
        return HealthReport(
            load_permille=0,
            uart_drop_rate_cpct=min(
                10_000, 10_000 * rxc.dropped // max(1, rxc.frames_ok + rxc.dropped)
            ),
            uart_rx_dropped=rxc.dropped,
            can_rx_dropped=self.can_rx.totals().dropped + self.can_rx.unknown_id,
            stale_inputs=sum(self.counters.stale.values()),
            saturations=self.counters.saturated_ticks,
            failsafe_entries=self.counters.failsafe_entries,
            imu_ok=fresh[2],
            depth_ok=fresh[3],
            fix_ok=fresh[1],
            actuators_ok=True,
            control_enabled=self.state is State.TRACKING,
        )


__all__ = [
    "JETSON_COMPONENT_ID",
    "AppConfig",
    "AppCounters",
    "FirmwareApp",
    "State",
    "TickReport",
    "failsafe_pulses",
    "reference_from_wire",
]
