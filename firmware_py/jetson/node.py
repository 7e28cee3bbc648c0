"""The Jetson's link node: the planner's reference stream and the position fix to the STM32.

Every 20 ms tick the Jetson sends, over its UART (MAVLink 2, signed where the policy says):

- SET_POSITION_TARGET_LOCAL_NED with the reference for the NEXT tick (t + 20 ms), so that
  it has arrived when the STM32's tick for that time runs, whatever the link latency;
- VISION_POSITION_ESTIMATE with the newest fix of the global locating system, stamped with
  the time the fix was taken;
- HEARTBEAT at 1 Hz, and COMMAND_LONG arm (then mode TRACKING) at start-up, retried every
  second until the STM32 acknowledges it.

It reads the STM32's telemetry and keeps the newest of each, and relays bytes to and from an
optional ground-station endpoint (``gcs_out``, ``gcs_in``). Floats are fine on the Jetson.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import common as mavlink2

from firmware_py.jetson.planner import Planner
from firmware_py.signals import CONTROL_PERIOD_US, Reference
from firmware_py.stm32.hal import Clock, SerialPort
from protocols.mavlink_codec import (
    STM32_COMPONENT_ID,
    STM32_SYSTEM_ID,
    MavlinkEncoder,
    MavlinkReceiver,
    SigningConfig,
    jetson_encoder,
    jetson_receiver,
)
from protocols.mavlink_messages import CommandAck, CommandLong, Heartbeat, MavMessage
from protocols.mavlink_world import (
    PositionFix,
    ReferenceSetpoint,
    position_target_from_reference,
    vision_position_from_fix,
)

MODE_TRACKING = 1  # the STM32's custom mode that follows the reference stream
HEARTBEAT_PERIOD_TICKS = 50  # 1 Hz
COMMAND_RETRY_TICKS = 2  # [ticks] 40 ms between retries of an unacknowledged command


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
    ) -> None:
        self.planner = planner
        self.clock = clock
        self.uart = uart
        # signing off: sign nothing (the default signed set needs a key)
        self.tx: MavlinkEncoder = jetson_encoder(
            signing=signing, signed_messages=None if signing is not None else ()
        )
        key = signing.key if signing is not None else None
        self.rx: MavlinkReceiver = jetson_receiver(key=key)
        self.arm_pending = arm_at_start
        self.mode_pending = arm_at_start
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

    def tick(self) -> None:
        """One 20 ms tick of the Jetson's link task."""
        now = self.clock.micros()
        self._receive()
        frames: list[bytes] = []
        ref = self.planner.reference(now + CONTROL_PERIOD_US)
        self.reference_sent = ref
        setpoint = ReferenceSetpoint(
            ref.t_us, ref.x, ref.y, ref.z, ref.vx, ref.vy, ref.vz, ref.ax, ref.ay, ref.az,
            ref.theta, ref.r,
        )  # fmt: skip
        frames.append(
            self.tx.encode(
                position_target_from_reference(setpoint, STM32_SYSTEM_ID, STM32_COMPONENT_ID),
                now,
            )
        )
        self.stats.references_sent += 1
        if self.fix is not None and self.fix.t_us != self._fix_sent_us:
            frames.append(self.tx.encode(vision_position_from_fix(self.fix), now))
            self._fix_sent_us = self.fix.t_us
            self.stats.fixes_sent += 1
        if self._tick % HEARTBEAT_PERIOD_TICKS == 0:
            frames.append(self.tx.encode(Heartbeat(
                type=mavlink2.MAV_TYPE_ONBOARD_CONTROLLER,
                autopilot=mavlink2.MAV_AUTOPILOT_INVALID,
                base_mode=0,
                custom_mode=0,
                system_status=mavlink2.MAV_STATE_ACTIVE,
            ), now))  # fmt: skip
        if (self.arm_pending or self.mode_pending) and (
            self._tick - self._last_command_tick >= COMMAND_RETRY_TICKS
        ):
            cmd = (
                CommandLong.arm_disarm(True, STM32_SYSTEM_ID, STM32_COMPONENT_ID)
                if self.arm_pending
                else CommandLong.set_mode(MODE_TRACKING, STM32_SYSTEM_ID, STM32_COMPONENT_ID)
            )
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

    def _receive(self) -> None:
        data = self.uart.read()
        if not data:
            return
        if self.gcs_out is not None:
            self.gcs_out(data)
        for rec in self.rx.feed(data):
            msg = rec.message
            name = msg.msg_name()
            self.latest[name] = msg
            self.stats.telemetry[name] = self.stats.telemetry.get(name, 0) + 1
            if isinstance(msg, CommandAck):
                accepted = msg.result == mavlink2.MAV_RESULT_ACCEPTED
                key = f"{msg.command}:{msg.result}"
                self.stats.acks[key] = self.stats.acks.get(key, 0) + 1
                if msg.command == mavlink2.MAV_CMD_COMPONENT_ARM_DISARM and accepted:
                    self.arm_pending = False
                    self._last_command_tick = -COMMAND_RETRY_TICKS  # send the mode at once
                elif msg.command == mavlink2.MAV_CMD_DO_SET_MODE and accepted:
                    self.mode_pending = False
