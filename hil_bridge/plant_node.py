"""The plant's side of the links: sensor nodes and the actuator node on the CAN bus.

- IMU node: samples the plant's yaw every period, sends IMU_YAW (raw 1e-4 rad) and IMU_HB;
- depth node: samples the depth, sends DEPTH (raw mm) and DEPTH_HB;
- actuator node: receives PWM_CMD_0..4 (and TAU_ACHIEVED for the ideal-actuator rehearsal)
  and latches them at its 2 ms update instants (the RK4 substep grid): a frame arriving at
  t_a acts from the first substep boundary ≥ t_a;
- the global locating system: position fixes handed to the Jetson (they reach the STM32 over
  the UART, not the CAN bus).

The plant is integrated lazily: only when its truth is needed (every sensor instant) or an
input changes, over the frames' arrival instants, so the result does not depend on how
often the node is polled.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

from firmware_py.signals import CONTROL_PERIOD_US
from firmware_py.stm32.hal import CanPort
from hil_bridge.ports.can_emulated import EmulatedCanNode
from protocols.can_codec import CanReceiver, CanTransmitter, merge_pwm
from protocols.frames import CanFrame
from sim_plant.dynamics import PlantState
from sim_plant.plant import Plant
from sim_plant.sensors import DepthSensor, Imu, PositionFix

YAW_LSB_RAD = 1e-4  # [rad] IMU_YAW.Yaw raw unit
DEPTH_LSB_M = 1e-3  # [m] DEPTH.Depth raw unit
TAU_FORCE_LSB_N = 2.0**-12  # [N] TAU_ACHIEVED.TauU raw unit
TAU_HEAVE_LSB_N = 2.0**-16  # [N] TAU_ACHIEVED.TauW raw unit
TAU_MOMENT_LSB_NM = 2.0**-15  # [N·m] TAU_ACHIEVED.TauR raw unit
HEARTBEAT_PERIOD_US = 100_000  # [µs] node heartbeats
PWM_FIRST_FRAME = "PWM_CMD_0"


@dataclass
class PlantNodeStats:
    """What the plant's nodes saw."""

    pwm_ticks: int = 0  # PWM command sets received (PWM_CMD_0 frames)
    tau_frames: int = 0
    deadline_misses: int = 0  # ticks whose PWM frames had not arrived by the next tick
    last_pwm_arrival_us: list[int] = field(default_factory=list)  # per tick, latest frame
    arrival_by_tick: dict[int, int] = field(default_factory=dict)  # STM32 tick → arrival [µs]


class PlantNode:
    """Sensors and actuators of the simulated robot on the emulated CAN bus."""

    def __init__(
        self,
        plant: Plant,
        *,
        imu: Imu,
        depth: DepthSensor,
        fix: PositionFix,
        act_port: CanPort,
        imu_port: CanPort,
        depth_port: CanPort,
        ideal_actuators: bool,
        on_fix: Callable[[int, float, float, float], None],
    ) -> None:
        self.plant = plant
        self.imu, self.depth_sensor, self.fix_sensor = imu, depth, fix
        self.act_port, self.imu_port, self.depth_port = act_port, imu_port, depth_port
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

    def _advance_to(self, t_us: int) -> None:
        h = self.plant.substep_us
        target = t_us - t_us % h
        dt = target - self.plant.t_us
        if dt <= 0:
            return
        if self.ideal:
            self.plant.step(self.tau[0], self.tau[1], self.tau[2], dt)
        else:
            self.plant.step_pwm(self.pulses, dt)

    def _arrived_frames(self) -> Iterable[CanFrame]:
        """The actuator node's rx FIFO, oldest first, emptied."""
        port = self.act_port
        if isinstance(port, EmulatedCanNode):
            return port.drain()  # one bus update for the whole FIFO
        return iter(port.recv, None)

    def _apply_frames(self) -> None:
        h = self.plant.substep_us
        for frame in self._arrived_frames():
            d = self.rx.feed(frame)
            if d is None:
                continue
            if d.name.startswith("PWM_CMD") or d.name == "TAU_ACHIEVED":
                # latch at the first substep boundary at or after the arrival
                latch = -(-frame.timestamp_us // h) * h
                self._advance_to(latch)
                self._frames_this_tick += 1
                self._latest_arrival = max(self._latest_arrival, frame.timestamp_us)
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
            raw = round(imu.yaw / YAW_LSB_RAD)
            raw = max(-31416, min(31416, raw))
            self.imu_port.send(*self.tx.frame("IMU_YAW", [raw, 0]))
        dep = self.depth_sensor.sample(now_us, s)
        if dep is not None:
            self.depth_port.send(*self.tx.frame("DEPTH", [round(dep.depth / DEPTH_LSB_M)]))
        fix = self.fix_sensor.sample(now_us, s)
        if fix is not None:
            self.on_fix(fix.t_us, fix.x, fix.y, s.z)
        if now_us % HEARTBEAT_PERIOD_US == 0:
            for name, port in (
                ("ACT_HB", self.act_port),
                ("IMU_HB", self.imu_port),
                ("DEPTH_HB", self.depth_port),
            ):
                port.send(*self.tx.frame(name, {"State": 1, "FaultFlags": 0, "RxErrors": 0}))
        self._tick += 1
        return s

    def mark_started(self) -> None:
        """From now on, every tick must bring a PWM frame set (the deadline check)."""
        self._started = True

    def tau_acting(self) -> tuple[float, float, float]:
        """τ acting on the plant now: the latched τ (ideal) or B(γ)F of the actuators."""
        return self.tau if self.ideal else self.plant.actuator_wrench()


def yaw_wrapped(theta: float) -> float:
    """θ wrapped to (−π, π]."""
    w = math.remainder(theta, 2.0 * math.pi)
    return math.pi if w == -math.pi else w


__all__ = ["CONTROL_PERIOD_US", "PlantNode", "PlantNodeStats", "yaw_wrapped"]
