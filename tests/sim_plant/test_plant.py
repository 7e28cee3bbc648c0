"""Plant: time and substeps, ideal and PWM modes, truth for LESO comparisons, validation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim_plant.actuators import N_PWM_CHANNELS, ActuatorParams, ActuatorState, actuator_step
from sim_plant.disturbances import ConstantCurrent, Eq48Disturbance, GaussMarkov, Sum
from sim_plant.dynamics import PlantState, accelerations
from sim_plant.errors import PlantError, PlantInputError, PlantParameterError
from sim_plant.params import PlantParams
from sim_plant.plant import Plant

TICK_US = 20_000  # [µs]


def test_initial_pose_at_rest_and_time() -> None:
    p = Plant(initial=(0.0, -1.5, -25.0, math.pi / 4), t0_us=40_000)
    assert p.state == PlantState(0.0, -1.5, -25.0, math.pi / 4, 0.0, 0.0, 0.0)
    assert p.t_us == 40_000
    p.step(0.0, 0.0, 0.0, TICK_US)
    assert p.t_us == 60_000
    full = PlantState(1.0, 2.0, 3.0, 0.5, 0.2, 0.1, -0.1)
    assert Plant(initial=full).state == full


def test_resting_robot_stays_exactly_at_rest_in_both_modes() -> None:
    pose = (2.0, -1.5, -25.0, math.pi / 4)
    ideal = Plant(initial=pose)
    pwm = Plant(initial=pose)
    for _ in range(500):
        ideal.step(0.0, 0.0, 0.0, TICK_US)
        pwm.step_pwm([1500] * N_PWM_CHANNELS, TICK_US)
    assert ideal.state == PlantState.at_rest(*pose)
    assert pwm.state == PlantState.at_rest(*pose)
    assert ideal.accelerations == (0.0, 0.0, 0.0)


def test_step_is_the_same_whatever_the_tick_split() -> None:
    a = Plant(disturbance=Eq48Disturbance(2.0))
    b = Plant(disturbance=Eq48Disturbance(2.0))
    for _ in range(50):
        a.step(1.0, -0.5, 0.01, TICK_US)
    b.step(1.0, -0.5, 0.01, 50 * TICK_US)
    assert a.state == b.state and a.t_us == b.t_us == 1_000_000


def test_substep_changes_only_the_rk4_error() -> None:
    finals = []
    for h in (1000, 2000, 4000):
        p = Plant(disturbance=Eq48Disturbance(3.0), substep_us=h)
        for _ in range(250):
            p.step(2.0, 1.0, 0.02, TICK_US)
        finals.append(p.state.as_array())
    assert np.abs(finals[0] - finals[1]).max() < 1e-8
    assert np.abs(finals[1] - finals[2]).max() < 1e-7


def test_truth_at_the_tick_matches_finite_differences() -> None:
    dist = Sum(Eq48Disturbance(5.0), ConstantCurrent(0.1, -0.1, 0.05))
    p = Plant(disturbance=dist, initial=(0.0, 0.0, -3.0, 0.3), substep_us=200)
    for _ in range(100):
        p.step(1.5, -2.0, 0.03, TICK_US)
    t_mid = p.t_us
    truth = p.truth()
    before = p.state
    p.step(1.5, -2.0, 0.03, 200)
    after = p.state
    # forward difference over one 0.2 ms substep ≈ acceleration at the tick
    fd = ((after.u - before.u) / 2e-4, (after.r - before.r) / 2e-4, (after.w - before.w) / 2e-4)
    assert truth.accel == pytest.approx(fd, abs=2e-3)
    assert truth.t_us == t_mid and truth.tau == (1.5, -2.0, 0.03)
    assert truth.omega == pytest.approx(Eq48Disturbance(5.0).omega(t_mid), abs=1e-15)
    pp = PlantParams()
    lumped = (
        truth.accel[0] - pp.a3 * 1.5,
        truth.accel[1] - pp.b3 * 0.03,
        truth.accel[2] - pp.c3 * -2.0,
    )
    assert truth.lumped == pytest.approx(lumped, abs=1e-12)
    water = (0.1, -0.1, 0.05)
    assert truth.accel == accelerations(pp, truth.state, truth.tau, truth.omega, water)


def test_omega_reported_is_the_left_limit_of_a_held_disturbance() -> None:
    gm = GaussMarkov(1.0, 0.5, seed=8)
    p = Plant(disturbance=gm)
    p.step(0.0, 0.0, 0.0, TICK_US)
    assert p.omega == gm.value(0)  # Ω over the tick just integrated, not the next one


def test_pwm_mode_equals_ideal_mode_when_actuators_are_settled() -> None:
    ap = ActuatorParams()
    pulses = [1800, 1200, 1750, 1300, 1600, 1600, 1400, 1400] + [1500] * 10
    settled = ActuatorState()
    for _ in range(5):  # long enough for the lag to reach its command to the last bit
        settled = actuator_step(ap, settled, pulses, 1_000_000)
    ideal = Plant(initial=(0.0, 0.0, -5.0, 0.0))
    pwm = Plant(initial=(0.0, 0.0, -5.0, 0.0), actuators=settled)
    tau = pwm.actuator_wrench()
    for _ in range(100):
        ideal.step(*tau, TICK_US)
        pwm.step_pwm(pulses, TICK_US)
    assert pwm.state == ideal.state
    assert pwm.tau == tau


def test_pwm_chain_lags_the_ideal_one() -> None:
    pulses = [1500, 1900, 1900, 1500] + [1500] * 14  # jets 2 and 3 full: pure surge
    pwm = Plant()
    ideal = Plant()
    pwm.step_pwm(pulses, TICK_US)
    ideal.step(2 * 0.95, 0.0, 0.0, TICK_US)
    assert 0.0 < pwm.state.u < ideal.state.u  # the jets are still spinning up
    assert pwm.tau[0] == pytest.approx(2 * 0.95 * (1 - math.exp(-0.4)), rel=1e-12)
    for _ in range(250):
        pwm.step_pwm(pulses, TICK_US)
    assert pwm.state.u == pytest.approx(
        (1.92 - math.sqrt(1.92**2 + 4 * 7.68 * 2.4 * 1.9)) / (-2 * 7.68), abs=1e-6
    )
    assert pwm.actuators.thrust_n[1] == pytest.approx(0.95)


def test_same_seed_same_run() -> None:
    def run(seed: int) -> PlantState:
        p = Plant(disturbance=Sum(Eq48Disturbance(5.0), GaussMarkov(0.3, 1.0, seed=seed)))
        for k in range(200):
            p.step_pwm([1500 + (k % 7) * 50] * 4 + [1500 + (k % 5) * 40] * 14, TICK_US)
        return p.state

    assert run(1) == run(1)
    assert run(1) != run(2)


@pytest.mark.parametrize("substep", [0, 1, 3, -2, 2000.0, True])
def test_bad_substep_is_refused(substep: object) -> None:
    with pytest.raises(PlantParameterError, match="substep_us"):
        Plant(substep_us=substep)  # type: ignore[arg-type]


@pytest.mark.parametrize("duration", [0, -20_000, 1000, 21_000, 20_000.0])
def test_bad_duration_is_refused(duration: object) -> None:
    p = Plant()
    with pytest.raises(PlantInputError, match="duration_us") as info:
        p.step(0.0, 0.0, 0.0, duration)  # type: ignore[arg-type]
    assert "2000" in str(info.value)
    with pytest.raises(PlantInputError, match="duration_us"):
        p.step_pwm([1500] * N_PWM_CHANNELS, duration)  # type: ignore[arg-type]
    assert p.t_us == 0


def test_a_substep_that_divides_the_tick_is_required_only_per_step() -> None:
    p = Plant(substep_us=6000)
    p.step(0.0, 0.0, 0.0, 18_000)
    with pytest.raises(PlantInputError, match="6000"):
        p.step(0.0, 0.0, 0.0, TICK_US)


@pytest.mark.parametrize("tau", [(math.nan, 0.0, 0.0), (0.0, math.inf, 0.0), (0.0, 0.0, "x")])
def test_bad_tau_is_refused(tau: tuple[object, object, object]) -> None:
    with pytest.raises(PlantInputError, match="tau_"):
        Plant().step(*tau, TICK_US)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"initial": (0.0, 0.0, 0.0)}, "initial"),
        ({"initial": (0.0, math.nan, 0.0, 0.0)}, "initial.y"),
        ({"disturbance": 5.0}, "disturbance"),
        ({"params": {"a1": -1.0}}, "params"),
        ({"t0_us": -1}, "t0_us"),
    ],
)
def test_bad_plant_construction_is_refused(kwargs: dict[str, object], field: str) -> None:
    with pytest.raises(PlantError, match=field):
        Plant(**kwargs)  # type: ignore[arg-type]


def test_perturbed_plant_differs_from_nominal() -> None:
    nominal = Plant()
    perturbed = Plant(params=PlantParams().perturbed(np.random.default_rng(0), 0.3))
    for p in (nominal, perturbed):
        p.step(2.0, 1.0, 0.01, 100 * TICK_US)
    assert abs(nominal.state.u - perturbed.state.u) > 1e-3
