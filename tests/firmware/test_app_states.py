"""The firmware app's state machine and its detections: every transition of
docs/firmware_app.md, driven through the public API on the lockstep rig."""

from __future__ import annotations

from collections.abc import Callable

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from firmware_py.errors import ParameterError
from firmware_py.signals import CONTROL_PERIOD_US
from firmware_py.stm32.app import NODE_STATE, State
from hil_bridge import config
from hil_bridge.modes import lockstep
from protocols.mavlink_codec import STM32_COMPONENT_ID, STM32_SYSTEM_ID
from protocols.mavlink_messages import CommandAck, CommandLong, Heartbeat

T0_US = 1_000_000  # [µs] when the test acts (the firmware tracks from 21 ms)
TICK_US = CONTROL_PERIOD_US


def _rig(*overrides: str) -> lockstep.LockstepRig:
    cfg = config.load("spiral").with_overrides(("output.figures=false", *overrides))
    rig = lockstep.build(cfg)
    rig.sched.every(TICK_US, rig.plant_node.sample, priority=0)
    rig.sched.every(TICK_US, lambda now: rig.jetson.tick(), priority=1)
    rig.sched.every(
        TICK_US, lambda now: rig.reports.append(rig.app.tick()), phase_us=1000, priority=2
    )
    return rig


def _at(rig: lockstep.LockstepRig, t_us: int, action: Callable[[], object]) -> None:
    """``action`` just before the STM32's tick at t_us + 1 ms (after the plant and Jetson)."""
    rig.sched.at(t_us, lambda now: action(), priority=1)


def _command(rig: lockstep.LockstepRig, arm: bool) -> None:
    cmd = CommandLong.arm_disarm(arm, STM32_SYSTEM_ID, STM32_COMPONENT_ID)
    rig.uart.a.write(rig.jetson.tx.encode(cmd, rig.sched.clock.micros()))


def _last_ack(rig: lockstep.LockstepRig) -> CommandAck:
    ack = rig.jetson.latest["COMMAND_ACK"]
    assert isinstance(ack, CommandAck)
    return ack


def test_detect_records_once_per_onset_and_in_the_tick_report() -> None:
    rig = _rig()
    for k in range(3):  # three ticks in a row: one onset
        _at(rig, T0_US + k * TICK_US, lambda: rig.app.detect("auth", "jetson"))
    _at(rig, T0_US + 5 * TICK_US, lambda: rig.app.detect("auth", "jetson"))  # a new onset
    rig.sched.run_until(T0_US + 10 * TICK_US)
    d = rig.app.detections
    assert [(x.check, x.subject) for x in d] == [("auth", "jetson")] * 2
    assert [x.t_us for x in d] == [T0_US, T0_US + 5 * TICK_US]
    assert all(x.state is State.TRACKING for x in d)  # "auth" records and counts only
    reported = [x for r in rig.reports for x in r.detections]
    assert reported == d
    assert rig.app.counters.detections == 2


def test_detect_refuses_a_name_outside_the_contract() -> None:
    rig = _rig()
    with pytest.raises(ParameterError, match="check"):
        rig.app.detect("bogus", "fix")
    with pytest.raises(ParameterError, match="subject"):
        rig.app.detect("stale", "bogus")


def test_a_lost_sensor_degrades_tracking_and_a_second_one_fails_safe() -> None:
    rig = _rig()
    _at(rig, T0_US, lambda: rig.app.detect("lost", "fix"))
    rig.sched.run_until(T0_US + 2 * TICK_US)
    app = rig.app
    assert app.state is State.DEGRADED
    ref = rig.planner.reference(T0_US)  # the reference in use when it degraded
    assert app.hold is not None
    assert app.hold[0] == pytest.approx(ref.z, abs=0.01)
    assert app.hold[1] == pytest.approx(ref.theta, abs=0.01)
    report = rig.reports[-1]
    assert report.reference is not None and report.reference.u == 0.0  # the hold reference
    assert NODE_STATE[State.DEGRADED] == 3
    _at(rig, T0_US + 3 * TICK_US, lambda: rig.app.detect("lost", "depth"))  # no depth left
    rig.sched.run_until(T0_US + 5 * TICK_US)
    assert app.state is State.FAILSAFE
    assert rig.reports[-1].result is None
    assert (app.counters.degraded_entries, app.counters.failsafe_entries) == (1, 1)


def test_degraded_keeps_arms_and_a_signed_disarm_ends_it() -> None:
    rig = _rig()
    _at(rig, T0_US, lambda: rig.app.detect("stuck", "yaw"))
    _at(rig, T0_US + 5 * TICK_US, lambda: _command(rig, True))
    rig.sched.run_until(T0_US + 10 * TICK_US)
    assert rig.app.state is State.DEGRADED
    assert _last_ack(rig).result == mavlink2.MAV_RESULT_ACCEPTED  # already armed
    hb = rig.jetson.latest["HEARTBEAT"]
    _at(rig, T0_US + 11 * TICK_US, lambda: _command(rig, False))
    rig.sched.run_until(T0_US + 14 * TICK_US)
    assert rig.app.state is State.BOOT
    assert rig.reports[-1].pulses_us == rig.app.pulses  # neutral
    assert isinstance(hb, Heartbeat)


def test_failsafe_is_latched_and_refuses_an_arm_saying_why() -> None:
    rig = _rig()
    _at(rig, T0_US, lambda: rig.app.detect("heartbeat", "act"))  # the actuator node lost
    _at(rig, T0_US + 5 * TICK_US, lambda: _command(rig, True))
    rig.sched.run_until(T0_US + 10 * TICK_US)
    app = rig.app
    assert app.state is State.FAILSAFE
    ack = _last_ack(rig)
    assert ack.result == mavlink2.MAV_RESULT_TEMPORARILY_REJECTED
    assert ack.result_param2 == int(State.FAILSAFE)  # the Jetson's cue to disarm first
    assert app.counters.arm_refused == 1
    _at(rig, T0_US + 11 * TICK_US, lambda: _command(rig, False))
    _at(rig, T0_US + 15 * TICK_US, lambda: _command(rig, True))
    rig.sched.run_until(T0_US + 20 * TICK_US)
    assert app.state is State.TRACKING  # disarmed, then armed on healthy inputs


def test_a_lost_input_in_boot_refuses_the_arm_until_it_is_cleared() -> None:
    rig = _rig()
    _at(rig, T0_US, lambda: _command(rig, False))
    _at(rig, T0_US + 2 * TICK_US, lambda: rig.app.detect("lost", "depth"))
    _at(rig, T0_US + 3 * TICK_US, lambda: _command(rig, True))
    rig.sched.run_until(T0_US + 5 * TICK_US)
    app = rig.app
    assert app.state is State.BOOT
    ack = _last_ack(rig)
    assert (ack.result, ack.result_param2) == (mavlink2.MAV_RESULT_TEMPORARILY_REJECTED, 0)
    rig.sched.run_until(T0_US + 20 * TICK_US)  # ten healthy samples later
    cleared = [d for d in app.detections if d.check == "cleared"]
    assert [(d.subject, d.state) for d in cleared] == [("depth", State.BOOT)]
    assert not app.lost["depth"]
    _at(rig, T0_US + 21 * TICK_US, lambda: _command(rig, True))
    rig.sched.run_until(T0_US + 25 * TICK_US)
    assert app.state is State.TRACKING


def test_armed_with_a_lost_input_fails_safe() -> None:
    rig = _rig()
    rig.sched.run_until(T0_US)
    app = rig.app
    app.state = State.ARMED  # between the arm and the first fresh reference
    d = app.detect("lost", "yaw")
    assert d is not None and d.state is State.FAILSAFE


def test_the_watchdog_resets_to_boot() -> None:
    rig = _rig()
    _at(rig, T0_US, lambda: rig.app.detect("watchdog", "stm32"))
    rig.sched.run_until(T0_US + 2 * TICK_US)
    assert rig.app.state is State.BOOT
    assert rig.app.detections[0].state is State.BOOT
    assert rig.app.control is None


def test_a_stale_reference_past_its_limit_fails_safe_from_degraded() -> None:
    rig = _rig()
    _at(rig, T0_US, lambda: rig.app.detect("lost", "fix"))
    rig.sched.run_until(T0_US + 5 * TICK_US)
    rig.jetson.tick = lambda: None  # type: ignore[method-assign]  # the Jetson falls silent
    rig.sched.run_until(T0_US + 20 * TICK_US)
    app = rig.app
    assert app.state is State.FAILSAFE
    seen = [(d.check, d.subject, d.state) for d in app.detections]
    assert ("stale", "reference", State.DEGRADED) in seen  # 40 ms: reported, no reaction
    assert ("lost", "reference", State.FAILSAFE) in seen
