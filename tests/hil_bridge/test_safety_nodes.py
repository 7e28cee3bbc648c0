"""Node faults in the loop: a dead actuator node, a lost STM32, a restarted Jetson, a late
tick and the watchdog, and telemetry values past their wire limits."""

from __future__ import annotations

from typing import Any

from pymavlink.dialects.v20 import common as mavlink2

from firmware_py.jetson.node import JetsonNode
from firmware_py.signals import CONTROL_PERIOD_US
from firmware_py.stm32.app import FirmwareApp, State, failsafe_pulses
from firmware_py.stm32.hal import Clock, Hal
from hil_bridge import assembly, config
from hil_bridge.modes import lockstep
from hil_bridge.plant_node import COMMAND_TIMEOUT_US, NEUTRAL_PULSES
from protocols.mavlink_codec import stm32_encoder
from protocols.mavlink_messages import LocalPositionNed

T0_US = 2_000_000  # [µs] the fault's start
PHASE_US = 1_000  # [µs] the STM32's tick after the sensor instant
MAX_TICKS = 25  # 0.5 s


def _build(*overrides: str) -> lockstep.LockstepRig:
    cfg = config.load("spiral").with_overrides(("output.figures=false", *overrides))
    return lockstep.build(cfg)


def _schedule(rig: lockstep.LockstepRig, stm32_runs: Any = None, jetson_runs: Any = None) -> None:
    """The lockstep tick order; ``stm32_runs(now)`` / ``jetson_runs(now)`` say when each
    node is alive (None: always)."""

    def jetson(now: int) -> None:
        if jetson_runs is None or jetson_runs(now):
            rig.jetson.tick()

    def stm32(now: int) -> None:
        if stm32_runs is None or stm32_runs(now):
            rig.reports.append(rig.app.tick())

    rig.sched.every(CONTROL_PERIOD_US, rig.plant_node.sample, priority=0)
    rig.sched.every(CONTROL_PERIOD_US, jetson, priority=1)
    rig.sched.every(CONTROL_PERIOD_US, stm32, phase_us=PHASE_US, priority=2)


def test_a_dead_actuator_node_is_seen_by_its_heartbeat_and_sends_the_firmware_to_failsafe() -> None:
    rig = _build()
    port = rig.plant_node.act_port
    alive = {"on": True}

    class Dead:
        def send(self, arbitration_id: int, data: bytes) -> bool:
            return alive["on"] and bool(port.send(arbitration_id, data))

        def recv(self) -> Any:
            frame = port.recv()
            return frame if alive["on"] else None

    rig.plant_node.act_port = Dead()  # type: ignore[assignment]
    rig.sched.at(T0_US, lambda now: alive.update(on=False), priority=0)
    _schedule(rig)
    rig.sched.run_until(T0_US + 600_000)
    app = rig.app
    d = app.detections[0]
    assert (d.check, d.subject, d.state) == ("heartbeat", "act", State.FAILSAFE)
    # its last heartbeat left just before T0: silent after 300 ms, seen at the next tick
    assert (d.t_us - T0_US) // CONTROL_PERIOD_US + 1 <= MAX_TICKS
    assert app.state is State.FAILSAFE
    assert rig.reports[-1].pulses_us == failsafe_pulses()


def test_the_actuator_node_goes_neutral_within_two_ticks_when_the_stm32_is_lost() -> None:
    rig = _build("actuators=full")
    node = rig.plant_node
    _schedule(rig, stm32_runs=lambda now: now < T0_US)
    rig.sched.run_until(T0_US + 200_000)
    assert node.neutral and node.pulses == NEUTRAL_PULSES
    assert node.stats.command_timeouts == 1
    last = node.last_command_us  # the STM32's last command set
    assert last is not None and last < T0_US
    neutral = node.stats.neutral_since_us[0]
    # at the first 2 ms actuator update after the timeout: within two ticks of the last
    assert COMMAND_TIMEOUT_US <= neutral - last <= 2 * CONTROL_PERIOD_US


def test_with_ideal_actuators_the_node_drops_tau_to_zero() -> None:
    rig = _build()  # actuators = ideal: the node applies TAU_ACHIEVED
    _schedule(rig, stm32_runs=lambda now: now < T0_US)
    rig.sched.run_until(T0_US + 100_000)
    assert rig.plant_node.neutral
    assert rig.plant_node.tau == (0.0, 0.0, 0.0)


def test_one_lost_command_set_makes_one_short_neutral_update_and_no_failsafe() -> None:
    rig = _build()
    skipped = {T0_US + PHASE_US}  # the STM32 misses one tick
    _schedule(rig, stm32_runs=lambda now: now not in skipped)
    rig.sched.run_until(T0_US + 200_000)
    node = rig.plant_node
    assert node.stats.command_timeouts == 1
    assert not node.neutral  # the next command set took it back
    since = node.stats.neutral_since_us[0]
    assert node.last_command_us is not None and node.last_command_us > since
    assert rig.app.state is State.TRACKING
    assert [d.check for d in rig.app.detections] == []  # no heartbeat reported it


def test_a_restarted_jetson_disarms_the_latched_firmware_and_arms_it_again() -> None:
    """The Jetson crashes at 2 s (the firmware fails safe on the lost reference) and boots
    at 3 s: its arm is refused once (FAILSAFE is latched), it sends a signed disarm, waits
    for SYS_STATUS to report healthy inputs, and arms: the firmware tracks again."""
    rig = _build("duration_s=6")
    boot_us = T0_US + 1_000_000
    cfg = rig.scn

    def restart(now: int) -> None:
        fresh = JetsonNode(rig.planner, rig.sched.clock, rig.uart.a, assembly.signing_config(cfg))
        rig.plant_node.on_fix = fresh.set_fix
        rig.jetson = fresh

    rig.sched.at(boot_us, restart, priority=0)
    _schedule(rig, jetson_runs=lambda now: not T0_US <= now < boot_us)
    rig.sched.run_until(boot_us + 2_000_000)
    states = [r.state for r in rig.reports if r.state is not State.ARMED]  # ARMED: a tick
    changes = [s for s, p in zip(states[1:], states, strict=False) if s is not p]
    assert changes == [State.TRACKING, State.FAILSAFE, State.BOOT, State.TRACKING]
    assert rig.app.state is State.TRACKING
    assert rig.app.counters.arm_refused == 1  # one refusal, then the recovery path
    acks = rig.jetson.stats.acks
    arm = mavlink2.MAV_CMD_COMPONENT_ARM_DISARM
    assert acks[f"{arm}:{mavlink2.MAV_RESULT_TEMPORARILY_REJECTED}"] == 1
    assert acks[f"{arm}:{mavlink2.MAV_RESULT_ACCEPTED}"] == 2  # the disarm, then the arm
    assert not rig.jetson.disarm_pending and not rig.jetson.arm_pending


class SlowClock(Clock):
    """The STM32's clock: the scheduler's, plus ``extra`` µs read at the end of a tick."""

    def __init__(self, inner: Clock) -> None:
        self.inner = inner
        self.extra = 0

    def micros(self) -> int:
        return self.inner.micros() + self.extra


def test_a_tick_over_its_budget_and_a_missed_tick_are_overruns() -> None:
    rig = _build()
    skipped = {T0_US + PHASE_US + k * CONTROL_PERIOD_US for k in range(2)}  # 60 ms gap
    _schedule(rig, stm32_runs=lambda now: now not in skipped)
    rig.sched.run_until(T0_US + 200_000)
    app = rig.app
    assert [(d.check, d.subject) for d in app.detections] == [("overrun", "stm32")]
    assert app.state is State.TRACKING  # counted, no reset: the watchdog was kicked in time
    assert app.counters.overruns == 1

    clock = SlowClock(rig.sched.clock)
    slow = FirmwareApp(Hal(clock, app.uart, app.can, app.pwm), app.control_factory, app.config)
    orig_end = slow._end_tick

    def late_end(start: int) -> None:
        clock.extra = 15_000  # [µs] the tick took 15 ms
        orig_end(start)
        clock.extra = 0

    slow._end_tick = late_end  # type: ignore[method-assign]
    slow.tick()
    assert [(d.check, d.subject) for d in slow.detections][-1] == ("overrun", "stm32")


def test_the_watchdog_resets_a_firmware_that_stops_ticking() -> None:
    rig = _build()
    hang = range(T0_US, T0_US + 150_000)  # 150 ms without a tick: no kick for 160 ms
    _schedule(rig, stm32_runs=lambda now: now not in hang)
    rig.sched.run_until(T0_US + 400_000)
    app = rig.app
    checks = [(d.check, d.subject, d.state) for d in app.detections]
    assert ("watchdog", "stm32", State.BOOT) in checks
    assert app.counters.watchdog_resets == 1
    # the Jetson armed it at start and does not know: the firmware waits in BOOT, neutral
    assert app.state is State.BOOT
    assert rig.reports[-1].pulses_us == failsafe_pulses()


def test_a_firmware_booting_late_in_the_run_reports_the_reset() -> None:
    rig = _build()
    _schedule(rig)
    rig.sched.run_until(T0_US)
    old = rig.app
    rig.app = assembly.build_firmware(rig.scn, Hal(old.clock, old.uart, old.can, old.pwm))
    rig.sched.run_until(T0_US + 100_000)
    assert next((d.check, d.subject, d.state) for d in rig.app.detections) == (
        "reset", "stm32", State.BOOT,
    )  # fmt: skip


def test_telemetry_past_its_wire_limits_is_saturated_and_counted() -> None:
    enc = stm32_encoder(signing=None, signed_messages=(), saturate=True)
    frame = enc.encode(LocalPositionNed(0, 1.0, 2.0, float("nan"), 23.5, -40.0, 0.1), 0)
    assert frame
    assert enc.saturated == {"LOCAL_POSITION_NED": 1}
    strict = stm32_encoder(signing=None, signed_messages=())
    try:
        strict.encode(LocalPositionNed(0, 1.0, 2.0, 0.0, 23.5, 0.0, 0.0), 0)
    except Exception as err:  # the Jetson's encoder keeps refusing: it must not send junk
        assert "vx" in str(err)
    else:
        raise AssertionError("the strict encoder sent a value past its limit")
