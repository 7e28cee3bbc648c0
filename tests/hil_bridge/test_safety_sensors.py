"""Sensor faults in the loop: each is detected, within 0.5 s where it compromises tracking,
and the firmware reacts as docs/firmware_app.md says; no scenario value crashes a run."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

from firmware_py.signals import CONTROL_PERIOD_US
from firmware_py.stm32.app import Detection, State
from hil_bridge import config
from hil_bridge.modes import lockstep
from protocols.mavlink_world import PositionFix, vision_position_from_fix
from sim_plant.sensors import wrap_angle

T0_US = 3_000_000  # [µs] the fault's first faulty sample
FIRST_TICK_US = T0_US + 1_000  # the first STM32 tick that can see it (phase 1 ms)
MAX_TICKS = 25  # 0.5 s: the bound for a fault that compromises tracking
MODERATE_NOISE = (
    "sensors.position_noise_m=0.01",
    "sensors.yaw_noise_rad=0.005",
    "sensors.depth_noise_m=0.005",
)


class Faulty:
    """A sensor whose readings from T0 on go through ``change`` (which may keep state)."""

    def __init__(self, inner: Any, change: Callable[[Faulty, Any], Any]) -> None:
        self.inner, self.change = inner, change
        self.held: Any = None

    def sample(self, t_us: int, truth: Any) -> Any:
        r = self.inner.sample(t_us, truth)
        return r if r is None or t_us < T0_US else self.change(self, r)


def _stuck(f: Faulty, r: Any) -> Any:
    if f.held is None:
        f.held = r
    return dataclasses.replace(f.held, t_us=r.t_us)


def _once(f: Faulty, r: Any) -> Any:
    if f.held is not None:
        return r
    f.held = r
    return dataclasses.replace(r, x=r.x + 3.0)  # one 3 m glitch of the fix


def _drift(f: Faulty, r: Any) -> Any:
    depth = r.depth + 0.2 * (r.t_us - T0_US) * 1e-6  # [m] 0.2 m/s: too slow for the gates
    return dataclasses.replace(r, depth=depth, z=-depth)


FAULTS: dict[str, tuple[str, Callable[[Faulty, Any], Any]]] = {
    "stuck_yaw": ("imu", _stuck),
    "stuck_depth": ("depth_sensor", _stuck),
    "stuck_fix": ("fix_sensor", _stuck),
    "yaw_jump": ("imu", lambda f, r: dataclasses.replace(r, yaw=wrap_angle(r.yaw + math.pi / 2))),
    "nan_yaw": ("imu", lambda f, r: dataclasses.replace(r, yaw=math.nan)),
    "inf_yaw": ("imu", lambda f, r: dataclasses.replace(r, yaw=math.inf)),
    "nan_depth": ("depth_sensor", lambda f, r: dataclasses.replace(r, depth=math.nan)),
    "minus_inf_depth": ("depth_sensor", lambda f, r: dataclasses.replace(r, depth=-math.inf)),
    "nan_fix": ("fix_sensor", lambda f, r: dataclasses.replace(r, x=math.nan, y=math.nan)),
    "fix_glitch_3m": ("fix_sensor", _once),
    # 0.2 rad: slower than the rate check's 0.23 rad a tick, past the yaw gate's 0.15 rad
    "yaw_step": ("imu", lambda f, r: dataclasses.replace(r, yaw=wrap_angle(r.yaw + 0.2))),
    # 400 m: the node saturates at its field's 300 m, which no healthy reading reaches
    "depth_deep": ("depth_sensor", lambda f, r: dataclasses.replace(r, depth=400.0)),
    "depth_drift": ("depth_sensor", _drift),
}


def _build(*overrides: str) -> lockstep.LockstepRig:
    cfg = config.load("spiral").with_overrides(("output.figures=false", *overrides))
    return lockstep.build(cfg)


def _run(rig: lockstep.LockstepRig, until_us: int) -> None:
    """The lockstep tick order: plant nodes, Jetson, then the STM32 1 ms later."""
    rig.sched.every(CONTROL_PERIOD_US, rig.plant_node.sample, priority=0)
    rig.sched.every(CONTROL_PERIOD_US, lambda now: rig.jetson.tick(), priority=1)
    rig.sched.every(
        CONTROL_PERIOD_US, lambda now: rig.reports.append(rig.app.tick()), phase_us=1000,
        priority=2,
    )  # fmt: skip
    rig.sched.run_until(until_us)


def _faulted(kind: str, until_us: int, *overrides: str) -> lockstep.LockstepRig:
    rig = _build(*overrides)
    attr, change = FAULTS[kind]
    setattr(rig.plant_node, attr, Faulty(getattr(rig.plant_node, attr), change))
    _run(rig, until_us)
    return rig


def _tick_of(d: Detection) -> int:
    """The detection's tick counted from the first that could see the fault (1 = it)."""
    return (d.t_us - FIRST_TICK_US) // CONTROL_PERIOD_US + 1


@pytest.mark.parametrize(
    ("kind", "check", "subject", "within", "final"),
    [
        ("stuck_yaw", "stuck", "yaw", 12, State.DEGRADED),
        ("stuck_depth", "stuck", "depth", 12, State.DEGRADED),
        ("stuck_fix", "stuck", "fix", 13, State.DEGRADED),  # one tick over the UART
        ("yaw_jump", "rate", "yaw", 1, State.DEGRADED),
        ("nan_yaw", "nan", "yaw", 1, State.DEGRADED),
        ("inf_yaw", "nan", "yaw", 1, State.DEGRADED),
        ("nan_depth", "nan", "depth", 1, State.DEGRADED),
        ("minus_inf_depth", "nan", "depth", 1, State.DEGRADED),
        ("nan_fix", "nan", "fix", 2, State.DEGRADED),  # the fix crosses the UART: one tick
        ("fix_glitch_3m", "rate", "fix", 2, State.TRACKING),
        ("yaw_step", "innovation", "yaw", 1, State.DEGRADED),
        ("depth_deep", "range", "depth", 1, State.DEGRADED),
    ],
)
def test_a_sensor_fault_is_detected_at_once_and_answered(
    kind: str, check: str, subject: str, within: int, final: State
) -> None:
    rig = _faulted(kind, T0_US + 1_000_000)
    app = rig.app
    assert [d for d in app.detections if d.t_us < T0_US] == []  # nothing before the fault
    first = app.detections[0]
    assert (first.check, first.subject) == (check, subject)
    assert 1 <= _tick_of(first) <= within <= MAX_TICKS
    assert app.state is final
    if final is State.DEGRADED:
        lost = next(d for d in app.detections if d.check in ("lost", "stuck", "cross_check"))
        assert lost.subject == subject and lost.state is State.DEGRADED
        assert _tick_of(lost) <= MAX_TICKS
        assert app.lost[subject]
    else:  # one glitch: one refused sample, replaced by the observer's prediction
        assert len(app.detections) == 1
        assert app.counters.refused["fix"] == 1


def test_a_yaw_jump_is_refused_then_the_yaw_is_lost_after_five_refusals() -> None:
    rig = _faulted("yaw_jump", T0_US + 400_000)
    d = rig.app.detections
    assert [(x.check, x.subject, x.state) for x in d if x.check != "stale"][:2] == [
        ("rate", "yaw", State.TRACKING),
        ("lost", "yaw", State.DEGRADED),
    ]
    lost = next(x for x in d if x.check == "lost")
    assert _tick_of(lost) == rig.app.limits.refused_run_lost


def test_a_slow_depth_drift_is_caught_by_the_fix_z_cross_check() -> None:
    rig = _faulted("depth_drift", T0_US + 2_500_000)
    d = next(x for x in rig.app.detections if x.check != "stale")
    assert (d.check, d.subject, d.state) == ("cross_check", "depth", State.DEGRADED)
    # 0.3 m of tolerance at 0.2 m/s, then 5 samples in a row: about 1.6 s
    assert 1.4 < (d.t_us - T0_US) / 1e6 < 1.9


def test_degraded_holds_depth_heading_and_zero_speed() -> None:
    """A lost depth sensor: the fix's z holds the depth, the IMU the heading, and with the
    fix and the heading healthy the surge loop holds the speed at zero."""
    rig = _faulted("nan_depth", T0_US + 4_000_000)
    app = rig.app
    assert app.state is State.DEGRADED and app.hold is not None
    z_hold, theta_hold = app.hold
    late = [r for r in rig.reports if r.t_us >= T0_US + 1_000_000]
    assert all(r.reference is not None and r.reference.u == 0.0 for r in late)
    assert all(r.result is not None for r in late)
    z = np.array([r.measurement.z for r in late if r.measurement is not None])
    theta = np.array([r.result.control.theta for r in late if r.result is not None])
    assert np.max(np.abs(z - z_hold)) < 0.03  # [m]
    assert np.max(np.abs(theta - theta_hold)) < 0.02  # [rad]
    speed = [r.result.control.z2u for r in late if r.result is not None]
    # [m/s] the surge LESO's estimate: held near zero against Eq. 48's surge disturbance
    assert max(abs(u) for u in speed) < 0.1
    assert abs(rig.plant_node.plant.state.u) < 0.1  # [m/s] and the truth


def test_a_lost_yaw_asks_no_yaw_moment_nor_surge() -> None:
    rig = _faulted("nan_yaw", T0_US + 2_000_000)
    late = [r for r in rig.reports if r.t_us >= T0_US + 1_000_000 and r.result is not None]
    assert late and all(r.state is State.DEGRADED for r in late)
    assert max(abs(r.result.applied.tau_r) for r in late) < 1e-3  # [N·m]
    assert max(abs(r.result.applied.tau_u) for r in late) < 0.05  # [N]
    assert max(abs(r.result.applied.tau_w) for r in late) > 0.0  # depth still held


def test_a_fix_stamped_in_the_future_is_refused_and_blocks_nothing() -> None:
    """A fix 1 s ahead of the STM32's clock (the Jetson's clock stepped), signed by the
    Jetson: refused, and the genuine fixes after it are still taken."""
    rig = _build()

    def inject(now: int) -> None:
        fix = vision_position_from_fix(PositionFix(now + 1_000_000, 50.0, 50.0, 0.0))
        rig.uart.a.write(rig.jetson.tx.encode(fix, now))

    rig.sched.at(T0_US, inject, priority=1)
    _run(rig, T0_US + 500_000)
    app = rig.app
    assert [(d.check, d.subject) for d in app.detections] == [("future", "fix")]
    assert app.state is State.TRACKING
    assert app.fix_us is not None and app.fix_us > T0_US  # later genuine fixes accepted


@pytest.mark.parametrize(
    ("override", "subject", "state"),
    [
        ("sensors.position_noise_m=1", "fix", State.BOOT),  # lost at 105 ms, before the arm
        ("sensors.yaw_noise_rad=1", "yaw", State.BOOT),  # never healthy: arm refused
        ("sensors.depth_noise_m=10", "depth", State.BOOT),
    ],
)
def test_the_noisiest_sensors_allowed_end_no_run(override: str, subject: str, state: State) -> None:
    cfg = config.load("spiral").with_overrides(("output.figures=false", "duration_s=3", override))
    res = lockstep.run(cfg)  # the whole mode, summary and outputs included
    app = res.rig.app
    assert app.state is state
    assert app.lost[subject]
    assert {d.subject for d in app.detections} == {subject}
    if state is State.BOOT:
        assert app.counters.arm_refused > 0
    assert res.run.summary.ticks == 150


@pytest.mark.parametrize("beta", [1, 5])
def test_a_nominal_spiral_with_moderate_noise_raises_no_detection(beta: int) -> None:
    cfg = config.load("spiral").with_overrides(
        ("output.figures=false", "duration_s=20", f"beta={beta}", *MODERATE_NOISE)
    )
    res = lockstep.run(cfg)
    app = res.rig.app
    assert app.detections == []
    assert sum(app.counters.refused.values()) == 0
    states = [r.state for r in res.rig.reports]
    assert states[0] is State.BOOT
    assert all(s is State.TRACKING for s in states[1:])
