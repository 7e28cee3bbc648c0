"""The Jetson's link node: the planner's reference stream and the position fix to the STM32.

Every 20 ms tick the Jetson sends, over its UART (MAVLink 2, signed where the policy says):

- SET_POSITION_TARGET_LOCAL_NED with the reference for the NEXT tick (t + 20 ms), so that
  it has arrived when the STM32's tick for that time runs, whatever the link latency;
- VISION_POSITION_ESTIMATE with the newest fix of the global locating system, stamped with
  the time the fix was taken;
- HEARTBEAT at 1 Hz, and COMMAND_LONG arm (then mode TRACKING) at start-up, retried every
  second until the STM32 acknowledges it. An arm the STM32 refuses because it is latched in
  FAILSAFE (a restarted Jetson finds it there) is followed by a signed disarm, then by the
  arm again once the STM32's SYS_STATUS reports every input healthy.

A fix that is not a number is relayed as the locating system gave it (the STM32 judges it);
a message whose values the link cannot carry is not sent, and counted.

It reads the STM32's telemetry and keeps the newest of each, and relays bytes to and from an
optional ground-station endpoint (``gcs_out``, ``gcs_in``). Floats are fine on the Jetson.

Signing time (:mod:`protocols.signing_time`): the Jetson's real-time clock is the session's
time; it keeps its newest signing timestamp in its persistent storage (``nv``; every 10 s
and at :meth:`JetsonNode.shutdown`) and boots from max(clock, stored). A Jetson whose clock
lost the time (``clock_reset``) runs on from the stored value, behind by at most the
storage's age, and catches up with the STM32's signed heartbeat (a verified newer
timestamp is adopted), so it is not locked out.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import common as mavlink2

from firmware_py.jetson.planner import Planner
from firmware_py.signals import CONTROL_PERIOD_US, Reference
from firmware_py.stm32.hal import Clock, NvStorage, SerialPort
from protocols.errors import EncodeError
from protocols.mavlink_codec import (
    STM32_COMPONENT_ID,
    STM32_SYSTEM_ID,
    MavlinkEncoder,
    MavlinkReceiver,
    SigningConfig,
    jetson_encoder,
    jetson_receiver,
)
from protocols.mavlink_messages import CommandAck, CommandLong, Heartbeat, MavMessage, SysStatus
from protocols.mavlink_world import (
    PositionFix,
    ReferenceSetpoint,
    health_from_sys_status,
    position_target_from_reference,
    vision_position_from_fix,
)
from protocols.signing_time import STORAGE_KEY, SigningClock, decode_stored, encode_stored

MODE_TRACKING = 1  # the STM32's custom mode that follows the reference stream
HEARTBEAT_PERIOD_TICKS = 50  # 1 Hz
COMMAND_RETRY_TICKS = 2  # [ticks] 40 ms between retries of an unacknowledged command
NV_WRITE_PERIOD_US = 10_000_000  # [µs] the signing time is stored this often (≤ 1 min)
STM32_FAILSAFE = 3  # the STM32's State FAILSAFE (COMMAND_ACK.result_param2 of a refused arm)


@dataclass
class JetsonStats:
    """What the Jetson sent and saw."""

    references_sent: int = 0
    fixes_sent: int = 0
    commands_sent: int = 0
    acks: dict[str, int] = field(default_factory=dict)
    telemetry: dict[str, int] = field(default_factory=dict)
    uart_tx_dropped: int = 0
    gcs_bytes_in: int = 0
    fixes_invalid: int = 0  # fixes relayed that were not numbers
    not_sent: dict[str, int] = field(default_factory=dict)  # values the link cannot carry


class JetsonNode:
    """The companion computer's side of the UART."""

    def __init__(
        self,
        planner: Planner,
        clock: Clock,
        uart: SerialPort,
        signing: SigningConfig | None = None,
        *,
        arm_at_start: bool = True,
        gcs_out: Callable[[bytes], None] | None = None,
        gcs_in: Callable[[], bytes] | None = None,
        nv: NvStorage | None = None,
        clock_reset: bool = False,
    ) -> None:
        self.planner = planner
        self.clock = clock
        self.uart = uart
        self.nv = nv
        boot_us = clock.micros()
        self.signing_clock: SigningClock | None = None
        if signing is not None:
            stored = decode_stored(nv.read(STORAGE_KEY)) if nv is not None else None
            self.signing_clock = SigningClock(
                signing.initial_timestamp,
                stored=stored,
                boot_us=boot_us,
                rtc_at_boot=0 if clock_reset else None,
            )
        self._stored_us = boot_us  # [µs] when the signing time was last stored
        if self.signing_clock is not None and nv is not None:
            # stored at boot too: a restart with its clock reset then always finds a time
            # no older than the write period
            nv.write(STORAGE_KEY, encode_stored(self.signing_clock.stored_value(boot_us)))
        # signing off: sign nothing (the default signed set needs a key)
        self.tx: MavlinkEncoder = jetson_encoder(
            signing=signing,
            signed_messages=None if signing is not None else (),
            clock=self.signing_clock,
        )
        key = signing.key if signing is not None else None
        self.rx: MavlinkReceiver = jetson_receiver(key=key, clock=self.signing_clock)
        self.arm_pending = arm_at_start
        self.mode_pending = arm_at_start
        self.disarm_pending = False  # the STM32 refused the arm from FAILSAFE: disarm first
        self.await_health = False  # disarmed: arm once SYS_STATUS says the inputs are healthy
        self.gcs_out = gcs_out
        self.gcs_in = gcs_in
        self.stats = JetsonStats()
        self.latest: dict[str, MavMessage] = {}
        self.fix: PositionFix | None = None
        # the planner's sample the last tick sent (valid at that tick + 20 ms), or None
        self.reference_sent: Reference | None = None
        self._fix_sent_us: int | None = None
        self._tick = 0
        self._last_command_tick = -COMMAND_RETRY_TICKS

    def set_fix(self, t_us: int, x: float, y: float, z: float) -> None:
        """A new fix of the global locating system (taken at ``t_us``)."""
        self.fix = PositionFix(t_us, x, y, z)

    def _send(self, frames: list[bytes]) -> None:
        data = b"".join(frames)
        if data:
            sent = self.uart.write(data)
            self.stats.uart_tx_dropped += len(data) - sent

    def store_signing_time(self) -> None:
        """Write the signing time to the persistent storage (no storage: nothing)."""
        if self.nv is not None and self.signing_clock is not None:
            now = self.clock.micros()
            self.nv.write(STORAGE_KEY, encode_stored(self.signing_clock.stored_value(now)))
            self._stored_us = now

    def shutdown(self) -> None:
        """An orderly stop: the signing time is stored."""
        self.store_signing_time()

    def tick(self) -> None:
        """One 20 ms tick of the Jetson's link task."""
        now = self.clock.micros()
        if now - self._stored_us >= NV_WRITE_PERIOD_US:
            self.store_signing_time()
        self._receive(now)
        frames: list[bytes] = []
        # The fix first: it is what the STM32 uses at this tick (its phase waits for it);
        # the reference is for the next tick and has a whole period to arrive.
        if self.fix is not None and self.fix.t_us != self._fix_sent_us:
            fix = self.fix
            finite = all(math.isfinite(v) for v in (fix.x, fix.y, fix.z))
            if not finite:
                self.stats.fixes_invalid += 1
            if self._encode(frames, vision_position_from_fix(fix), now, validate=finite):
                self.stats.fixes_sent += 1
            self._fix_sent_us = fix.t_us
        ref = self.planner.reference(now + CONTROL_PERIOD_US)
        self.reference_sent = ref
        setpoint = ReferenceSetpoint(
            ref.t_us, ref.x, ref.y, ref.z, ref.vx, ref.vy, ref.vz, ref.ax, ref.ay, ref.az,
            ref.theta, ref.r,
        )  # fmt: skip
        target = position_target_from_reference(setpoint, STM32_SYSTEM_ID, STM32_COMPONENT_ID)
        if self._encode(frames, target, now):
            self.stats.references_sent += 1
        if self._tick % HEARTBEAT_PERIOD_TICKS == 0:
            frames.append(self.tx.encode(Heartbeat(
                type=mavlink2.MAV_TYPE_ONBOARD_CONTROLLER,
                autopilot=mavlink2.MAV_AUTOPILOT_INVALID,
                base_mode=0,
                custom_mode=0,
                system_status=mavlink2.MAV_STATE_ACTIVE,
            ), now))  # fmt: skip
        cmd = self._next_command()
        if cmd is not None and self._tick - self._last_command_tick >= COMMAND_RETRY_TICKS:
            frames.append(self.tx.encode(cmd, now))
            self.stats.commands_sent += 1
            self._last_command_tick = self._tick
        if self.gcs_in is not None:
            from_gcs = self.gcs_in()
            if from_gcs:
                self.stats.gcs_bytes_in += len(from_gcs)
                frames.append(from_gcs)  # relayed verbatim: the STM32 applies its signing policy
        self._send(frames)
        self._tick += 1

    def _encode(
        self, frames: list[bytes], record: MavMessage, now: int, *, validate: bool = True
    ) -> bool:
        """Append ``record``'s frame; a value the link cannot carry: not sent, counted."""
        try:
            frames.append(self.tx.encode(record, now, validate=validate))
        except EncodeError:
            name = record.msg_name()
            self.stats.not_sent[name] = self.stats.not_sent.get(name, 0) + 1
            return False
        return True

    def _next_command(self) -> CommandLong | None:
        """The command to send (or retry): disarm out of FAILSAFE, arm, then the mode."""
        if self.disarm_pending:
            return CommandLong.arm_disarm(False, STM32_SYSTEM_ID, STM32_COMPONENT_ID)
        if self.arm_pending:
            if self.await_health:
                return None
            return CommandLong.arm_disarm(True, STM32_SYSTEM_ID, STM32_COMPONENT_ID)
        if self.mode_pending:
            return CommandLong.set_mode(MODE_TRACKING, STM32_SYSTEM_ID, STM32_COMPONENT_ID)
        return None

    def _receive(self, now: int) -> None:
        data = self.uart.read()
        if not data:
            return
        if self.gcs_out is not None:
            self.gcs_out(data)
        for rec in self.rx.feed(data, now):
            msg = rec.message
            name = msg.msg_name()
            self.latest[name] = msg
            self.stats.telemetry[name] = self.stats.telemetry.get(name, 0) + 1
            if isinstance(msg, CommandAck):
                accepted = msg.result == mavlink2.MAV_RESULT_ACCEPTED
                key = f"{msg.command}:{msg.result}"
                self.stats.acks[key] = self.stats.acks.get(key, 0) + 1
                if msg.command == mavlink2.MAV_CMD_COMPONENT_ARM_DISARM:
                    self._arm_ack(msg, accepted)
                elif msg.command == mavlink2.MAV_CMD_DO_SET_MODE and accepted:
                    self.mode_pending = False
            elif isinstance(msg, SysStatus) and self.await_health:
                h = health_from_sys_status(msg)
                if h.imu_ok and h.depth_ok and h.fix_ok and h.actuators_ok:
                    self.await_health = False  # the inputs are healthy: arm now
                    self._last_command_tick = -COMMAND_RETRY_TICKS

    def _arm_ack(self, msg: CommandAck, accepted: bool) -> None:
        """The STM32's answer to our arm or disarm (one command is in flight at a time)."""
        if self.disarm_pending:
            if accepted:
                self.disarm_pending = False
                self.await_health = True
        elif accepted:
            self.arm_pending = False
            self._last_command_tick = -COMMAND_RETRY_TICKS  # send the mode at once
        elif self.arm_pending and msg.result_param2 == STM32_FAILSAFE:
            self.disarm_pending = True  # latched in FAILSAFE: a signed disarm first
            self._last_command_tick = -COMMAND_RETRY_TICKS
