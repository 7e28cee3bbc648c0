"""The plant's side of the links: sensor nodes and the actuator node on the CAN bus.

- IMU node: samples the plant's yaw and yaw rate every period, sends IMU_YAW (raw 1e-4 rad,
  1e-4 rad/s) and IMU_HB;
- depth node: samples the depth, sends DEPTH (raw 0.1 mm) and DEPTH_HB;
- DVL node: samples the surge and heave velocities over ground, sends DVL_VEL (raw
  1e-4 m/s) and DVL_HB;
- actuator node: receives PWM_CMD_0..4 (and TAU_ACHIEVED for the ideal-actuator rehearsal),
  holds them until the tick's PWM_AUTH verifies them (:mod:`protocols.secoc`: a spoofed or
  replayed command never moves an actuator; a failure sets ACT_HB FaultFlags bit 4 and
  counts in RxErrors) and latches them at its 2 ms update instants (the RK4 substep grid):
  a set completed at t_a acts from the first substep boundary ≥ t_a. When commands stop for
  more than ``COMMAND_TIMEOUT_US`` it goes neutral on its own (ESCs 1500 µs, servos in their
  failsafe pose; τ = 0 with ideal actuators); neutral for more than a period, its ACT_HB
  says so (State 2, FaultFlags bit 0);
- the sensor nodes scale a reading by its signal's DBC scale (the LSB) and saturate it to
  the field's range (the DBC's [min, max]); a value that is not a number (NaN, ±Inf) goes
  out as the field's invalid marker — the
  extreme of its raw type, outside the DBC range (NaN and +Inf the largest, −Inf the
  smallest), so the receiver refuses it and the firmware sees "no reading" — and the next
  heartbeat reports the fault (State 3, FaultFlags bit 3);
- the global locating system: position fixes handed to the Jetson (they reach the STM32 over
  the UART, not the CAN bus).

The plant is integrated lazily: only when its truth is needed (every sensor instant) or an
input changes, over the frames' arrival instants, so the result does not depend on how
often the node is polled.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field

from firmware_py.signals import CONTROL_PERIOD_US
from firmware_py.stm32.hal import CanPort
from firmware_py.stm32.pwm import PwmParams, failsafe_frame
from hil_bridge.ports.can_emulated import EmulatedCanNode
from hil_bridge.ports.nvstorage import StoredSigningTime
from protocols.can_codec import (
    CanReceiver,
    CanTransmitter,
    DecodedCanFrame,
    SignalLayout,
    e2e_crc,
    merge_pwm,
)
from protocols.frames import CanFrame
from protocols.secoc import AUTH_FRAME, PwmVerifier
from sim_plant.dynamics import PlantState
from sim_plant.plant import Plant
from sim_plant.sensors import DepthReading, DvlReading, ImuReading, PositionReading, Sensor

TAU_FORCE_LSB_N = 2.0**-12  # [N] TAU_ACHIEVED.TauU raw unit
TAU_HEAVE_LSB_N = 2.0**-16  # [N] TAU_ACHIEVED.TauW raw unit
TAU_MOMENT_LSB_NM = 2.0**-15  # [N·m] TAU_ACHIEVED.TauR raw unit
HEARTBEAT_PERIOD_US = 100_000  # [µs] node heartbeats
PWM_FIRST_FRAME = "PWM_CMD_0"
# [µs] commands older than this and the actuator node goes neutral: two command periods less
# one 2 ms actuator update, so the neutral outputs act at the latest two ticks after the last
# command; one lost command set (the next arrives two periods after the last) makes a single
# 2 ms neutral update, shorter than the ESCs' and servos' response, and no heartbeat sees it
COMMAND_TIMEOUT_US = 2 * CONTROL_PERIOD_US - 2_000
NEUTRAL_PULSES: tuple[int, ...] = failsafe_frame(PwmParams())  # ESCs 1500 µs, servos' pose
NODE_OPERATIONAL, NODE_SAFE, NODE_FAULT = 1, 2, 3  # the heartbeats' State
FLAG_INPUT_STALE, FLAG_SENSOR_FAULT = 0x01, 0x08  # the heartbeats' FaultFlags bits
FLAG_AUTH_FAILED = 0x10  # ACT_HB FaultFlags bit 4: a command set failed authentication


@dataclass
class PlantNodeStats:
    """What the plant's nodes saw."""

    pwm_ticks: int = 0  # PWM command sets received (PWM_CMD_0 frames)
    tau_frames: int = 0
    deadline_misses: int = 0  # ticks whose PWM frames had not arrived by the next tick
    last_pwm_arrival_us: list[int] = field(default_factory=list)  # per tick, latest frame
    arrival_by_tick: dict[int, int] = field(default_factory=dict)  # STM32 tick → arrival [µs]
    command_timeouts: int = 0  # times the actuator node went neutral for lack of commands
    neutral_since_us: list[int] = field(default_factory=list)  # [µs] when each began
    invalid_readings: dict[str, int] = field(
        default_factory=lambda: {"yaw": 0, "depth": 0, "velocity": 0}
    )


StepHook = Callable[
    [int, tuple[int, ...], tuple[float, float, float]],
    tuple[tuple[int, ...], tuple[float, float, float]],
]


class PlantNode:
    """Sensors and actuators of the simulated robot on the emulated CAN bus."""

    def __init__(
        self,
        plant: Plant,
        *,
        imu: Sensor[ImuReading],
        depth: Sensor[DepthReading],
        fix: Sensor[PositionReading],
        dvl: Sensor[DvlReading],
        act_port: CanPort,
        imu_port: CanPort,
        depth_port: CanPort,
        dvl_port: CanPort,
        ideal_actuators: bool,
        on_fix: Callable[[int, float, float, float], None],
        pwm_verifier: PwmVerifier | None = None,
        signing_store: StoredSigningTime | None = None,
    ) -> None:
        self.plant = plant
        # None: commands act unauthenticated (the emulator's own tests of the node)
        self.pwm_verifier = pwm_verifier
        self.signing_store = signing_store  # the verifier's clock, persisted
        self._auth_failures = 0  # command sets refused at the last heartbeat
        self.imu, self.depth_sensor, self.fix_sensor, self.dvl = imu, depth, fix, dvl
        self.act_port, self.imu_port, self.depth_port = act_port, imu_port, depth_port
        self.dvl_port = dvl_port
        self.ideal = ideal_actuators
        self.on_fix = on_fix
        self.rx = CanReceiver(
            accept=(
                "PWM_CMD_0",
                "PWM_CMD_1",
                "PWM_CMD_2",
                "PWM_CMD_3",
                "PWM_CMD_4",
                "TAU_ACHIEVED",
                AUTH_FRAME,
                "STM32_HB",
            )
        )
        self.tx = CanTransmitter()
        self.pulses: tuple[int, ...] = (1500,) * 18
        self.tau: tuple[float, float, float] = (0.0, 0.0, 0.0)
        self.stats = PlantNodeStats()
        self._frames_this_tick = 0
        self._latest_arrival = -1
        self._started = False
        self._tick = 0
        # faults on the actuators' inputs (hil_bridge.faults): (t, pulses, τ) → what they hold
        self.step_hook: StepHook | None = None
        self._last_command_us: int | None = None  # [µs] arrival of the newest command frame
        self.neutral = False  # the actuator node's own failsafe (commands timed out)
        # a bad reading since the heartbeat, per sensor node
        self._invalid = {"yaw": False, "depth": False, "velocity": False}
        db = self.tx.database
        self._auth_id = db.message(AUTH_FRAME).frame_id
        self._authenticated_ids = frozenset(
            {self._auth_id, *(m.frame_id for m in db.authenticated_by(AUTH_FRAME))}
        )

    def _advance_to(self, t_us: int) -> None:
        """Integrate to ``t_us`` (down to the substep grid), going neutral on the way at the
        first update instant after the commands time out."""
        last = self._last_command_us
        if last is not None and not self.neutral:
            h = self.plant.substep_us
            deadline = -(-(last + COMMAND_TIMEOUT_US) // h) * h
            if deadline <= t_us:
                self._integrate_to(deadline)
                self.neutral = True
                self.pulses, self.tau = NEUTRAL_PULSES, (0.0, 0.0, 0.0)
                self.stats.command_timeouts += 1
                self.stats.neutral_since_us.append(deadline)
        self._integrate_to(t_us)

    def _integrate_to(self, t_us: int) -> None:
        h = self.plant.substep_us
        target = t_us - t_us % h
        dt = target - self.plant.t_us
        if dt <= 0:
            return
        pulses, tau = self.pulses, self.tau
        if self.step_hook is not None:
            pulses, tau = self.step_hook(self.plant.t_us, pulses, tau)
        if self.ideal:
            self.plant.step(tau[0], tau[1], tau[2], dt)
        else:
            self.plant.step_pwm(pulses, dt)

    def _arrived_frames(self) -> Iterable[CanFrame]:
        """The actuator node's rx FIFO, oldest first, emptied."""
        port = self.act_port
        if isinstance(port, EmulatedCanNode):
            return port.drain()  # one bus update for the whole FIFO
        return iter(port.recv, None)

    def _apply_frames(self) -> None:
        verifier = self.pwm_verifier
        feed = self.rx.feed_raw
        for frame in self._arrived_frames():
            fid, data, t_us = frame.arbitration_id, frame.data, frame.timestamp_us
            d = feed(fid, data, t_us)  # E2E checks, counted (the verifier decides commands)
            if verifier is not None and fid in self._authenticated_ids:
                # a frame the receiver decoded passed the DLC, CRC and ranges the verifier
                # checks (its counter does not decide there): it is used as decoded
                if fid == self._auth_id:
                    if d is None:
                        cmds = verifier.verify_raw(fid, data, t_us)
                    else:
                        cmds = verifier.verify(d, t_us)
                    for c in cmds or ():
                        self._apply_command(c, t_us)
                elif d is None:
                    verifier.offer_raw(fid, data, t_us)  # held until the PWM_AUTH
                else:
                    verifier.offer(d, data)
            elif d is not None and d.name != AUTH_FRAME:
                self._apply_command(d, t_us)

    def _apply_command(self, d: DecodedCanFrame, arrival_us: int) -> None:
        """Act on one accepted frame completed at ``arrival_us``."""
        if d.name.startswith("PWM_CMD") or d.name == "TAU_ACHIEVED":
            # latch at the first substep boundary at or after the arrival
            h = self.plant.substep_us
            latch = -(-arrival_us // h) * h
            self._advance_to(latch)
            self._last_command_us, self.neutral = arrival_us, False
            self._frames_this_tick += 1
            self._latest_arrival = max(self._latest_arrival, arrival_us)
        if d.name.startswith("PWM_CMD"):
            self.pulses = merge_pwm(self.pulses, d)
            if d.name == PWM_FIRST_FRAME:
                self.stats.pwm_ticks += 1
        elif d.name == "TAU_ACHIEVED":
            self.tau = (
                d.raw["TauU"] * TAU_FORCE_LSB_N,
                d.raw["TauW"] * TAU_HEAVE_LSB_N,
                d.raw["TauR"] * TAU_MOMENT_LSB_NM,
            )
            self.stats.tau_frames += 1

    def sample(self, now_us: int) -> PlantState:
        """The sensor instant of a tick: apply arrived inputs, integrate, sample, publish."""
        self._apply_frames()
        if self._started:
            if self._frames_this_tick == 0:
                self.stats.deadline_misses += 1
            self.stats.last_pwm_arrival_us.append(self._latest_arrival)
            if self._latest_arrival >= 0:
                # frames checked at t_k were sent by the STM32 tick of t_{k-1}
                self.stats.arrival_by_tick[now_us // CONTROL_PERIOD_US - 1] = self._latest_arrival
        self._frames_this_tick = 0
        self._latest_arrival = -1
        self._advance_to(now_us)
        s = self.plant.state
        imu = self.imu.sample(now_us, s)
        if imu is not None:
            # an IMU set not to report its rate sends 0 (only the BSC baseline reads it)
            rate = 0.0 if imu.yaw_rate is None else imu.yaw_rate
            self.imu_port.send(*self._reading("IMU_YAW", "yaw", (imu.yaw, rate)))
        dep = self.depth_sensor.sample(now_us, s)
        if dep is not None:
            self.depth_port.send(*self._reading("DEPTH", "depth", (dep.depth,)))
        vel = self.dvl.sample(now_us, s)
        if vel is not None:
            self.dvl_port.send(*self._reading("DVL_VEL", "velocity", (vel.u, vel.w)))
        fix = self.fix_sensor.sample(now_us, s)
        if fix is not None:
            self.on_fix(fix.t_us, fix.x, fix.y, s.z)
        if self.signing_store is not None:
            self.signing_store.tick(now_us)
        if now_us % HEARTBEAT_PERIOD_US == 0:
            act = (NODE_SAFE, FLAG_INPUT_STALE) if self._safe(now_us) else (NODE_OPERATIONAL, 0)
            rx_errors = 0
            if self.pwm_verifier is not None:
                c = self.pwm_verifier.counters
                refused = c.bad_mac + c.stale + c.intruders  # failures and intruders
                if refused > self._auth_failures:
                    act = (act[0], act[1] | FLAG_AUTH_FAILED)
                self._auth_failures = refused
                rx_errors = min(0xFFFF, self.rx.totals().dropped + refused)
            for name, port, (state, flags), errors in (
                ("ACT_HB", self.act_port, act, rx_errors),
                ("IMU_HB", self.imu_port, self._sensor_health("yaw"), 0),
                ("DEPTH_HB", self.depth_port, self._sensor_health("depth"), 0),
                ("DVL_HB", self.dvl_port, self._sensor_health("velocity"), 0),
            ):
                raw = {"State": state, "FaultFlags": flags, "RxErrors": errors}
                port.send(*self.tx.frame(name, raw))
        self._tick += 1
        return s

    def _reading(self, message: str, sensor: str, values: Sequence[float]) -> tuple[int, bytes]:
        """The frame of one reading: ``values`` are its signals' physical values in the
        frame's signal order, each scaled by its LSB (half to even) and saturated to its
        field, or the field's invalid marker when it is not a number (the node then flags
        ``sensor`` faulty in its next heartbeat)."""
        layout = self.tx.database.message(message)
        raw: list[int] = []
        markers: list[tuple[SignalLayout, int]] = []
        for sig, v in zip(layout.signals, values, strict=True):
            scaled = v / sig.scale
            if math.isfinite(scaled):
                raw.append(min(max(round(scaled), sig.raw_min), sig.raw_max))
                continue
            top = 1 << (sig.length - 1)
            markers.append((sig, -top if scaled < 0 else top - 1))  # −Inf: the smallest
            raw.append(0)
        fid, data = self.tx.frame(message, raw)  # the counter advances as for any frame
        if not markers:
            return fid, data
        self._invalid[sensor] = True
        self.stats.invalid_readings[sensor] += 1
        word = int.from_bytes(data, "little")
        for sig, marker in markers:
            word = (word & ~(sig.mask << sig.start)) | ((marker & sig.mask) << sig.start)
        body = word.to_bytes(len(data), "little")[1:]
        return fid, bytes((e2e_crc(layout.data_id, body),)) + body

    def _safe(self, now_us: int) -> bool:
        """Neutral for longer than a command period: what its heartbeat reports as State 2
        (a one-update neutral after one lost command set is not news for the STM32)."""
        since = self.stats.neutral_since_us[-1] if self.neutral else now_us
        return now_us - since > CONTROL_PERIOD_US

    @property
    def last_command_us(self) -> int | None:
        """[µs] when the newest command set took effect (None: none yet)."""
        return self._last_command_us

    def _sensor_health(self, sensor: str) -> tuple[int, int]:
        """(State, FaultFlags) of a sensor node's heartbeat: a fault when a reading since
        the last heartbeat was not a number."""
        bad, self._invalid[sensor] = self._invalid[sensor], False
        return (NODE_FAULT, FLAG_SENSOR_FAULT) if bad else (NODE_OPERATIONAL, 0)

    def shutdown(self, now_us: int) -> None:
        """An orderly stop: the actuator node stores its signing time."""
        if self.signing_store is not None:
            self.signing_store.store(now_us)

    def mark_started(self) -> None:
        """From now on, every tick must bring a PWM frame set (the deadline check)."""
        self._started = True

    def tau_acting(self) -> tuple[float, float, float]:
        """τ acting on the plant now: the latched τ (ideal) or B(γ)F of the actuators."""
        if not self.ideal:
            return self.plant.actuator_wrench()
        if self.step_hook is not None:
            return self.step_hook(self.plant.t_us, self.pulses, self.tau)[1]
        return self.tau


def yaw_wrapped(theta: float) -> float:
    """θ wrapped to (−π, π]."""
    w = math.remainder(theta, 2.0 * math.pi)
    return math.pi if w == -math.pi else w


__all__ = ["CONTROL_PERIOD_US", "PlantNode", "PlantNodeStats", "yaw_wrapped"]
