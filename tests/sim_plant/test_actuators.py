"""Actuators: τ = B(γ)F geometry, ESC and servo inverse models, lag, slew, bad pulses."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from sim_plant.actuators import (
    ANKLE_LIMIT_RAD,
    CH_ANKLE,
    CH_ESC,
    CH_HIP,
    CH_KNEE,
    CH_SHELL,
    LEVER_ARM_M,
    N_PWM_CHANNELS,
    THRUST_LIMIT_N,
    ActuatorParams,
    ActuatorState,
    actuator_run,
    actuator_step,
    actuator_wrench,
    esc_thrust_command,
    servo_angle_command,
    thrust_geometry,
)
from sim_plant.errors import PlantInputError, PlantParameterError

AP = ActuatorParams()
NEUTRAL = [1500] * N_PWM_CHANNELS


def pulses(**channels: int) -> list[int]:
    """18 neutral pulses with some channels set: pulses(ch0=1900, ch5=1600)."""
    out = list(NEUTRAL)
    for key, value in channels.items():
        out[int(key[2:])] = value
    return out


def test_channel_map_covers_18_channels_once() -> None:
    chans = [*CH_ESC, *CH_ANKLE, *CH_HIP, *CH_KNEE, *CH_SHELL]
    assert sorted(chans) == list(range(N_PWM_CHANNELS))
    assert len(CH_ANKLE) + len(CH_HIP) + len(CH_KNEE) + len(CH_SHELL) == 14


def test_geometry_all_jets_straight() -> None:
    f = 0.5
    assert thrust_geometry([f, f, f, f], [0.0] * 4) == pytest.approx((0.0, 0.0, 0.0))
    # pairs (2, 3) push forward, (1, 4) backward
    assert thrust_geometry([0, f, f, 0], [0.0] * 4) == pytest.approx((2 * f, 0.0, 0.0))
    assert thrust_geometry([f, 0, 0, f], [0.0] * 4) == pytest.approx((-2 * f, 0.0, 0.0))
    # jets 1 and 3 turn one way, 2 and 4 the other, with the lever arm
    tu, tw, tr = thrust_geometry([f, 0, f, 0], [0.0] * 4)
    assert (tu, tw) == pytest.approx((0.0, 0.0)) and tr == pytest.approx(2 * LEVER_ARM_M * f)
    tu, tw, tr = thrust_geometry([0, f, 0, f], [0.0] * 4, lever_arm_m=0.2)
    assert (tu, tw) == pytest.approx((0.0, 0.0)) and tr == pytest.approx(-0.4 * f)


def test_geometry_tilted_jets_give_heave() -> None:
    g = ANKLE_LIMIT_RAD
    f = THRUST_LIMIT_N
    tu, tw, tr = thrust_geometry([f] * 4, [g] * 4)
    assert tu == pytest.approx(0.0, abs=1e-15) and tr == pytest.approx(0.0, abs=1e-15)
    assert tw == pytest.approx(-4 * f * math.sin(g))  # = -1.9 N, below the ±4 N bound
    assert thrust_geometry([f] * 4, [-g] * 4)[1] == pytest.approx(4 * f * 0.5)


def test_geometry_null_space_pairs_cancel_surge_and_yaw() -> None:
    rng = np.random.default_rng(0)
    for _ in range(50):
        gam = rng.uniform(-ANKLE_LIMIT_RAD, ANKLE_LIMIT_RAD, 4)
        base = rng.uniform(-0.4, 0.4, 4)
        tu0, _, tr0 = thrust_geometry(base.tolist(), gam.tolist())
        for pair in ((0, 1), (2, 3)):
            k = rng.uniform(-0.5, 0.5)
            h = np.zeros(4)  # add equal horizontal thrust k to a pair
            h[list(pair)] = k
            f = base + h / np.cos(gam)
            tu, _, tr = thrust_geometry(f.tolist(), gam.tolist())
            assert tu == pytest.approx(tu0, abs=1e-12) and tr == pytest.approx(tr0, abs=1e-12)


def test_geometry_needs_four_jets() -> None:
    with pytest.raises(PlantInputError, match="four"):
        thrust_geometry([0.1, 0.2, 0.3], [0.0] * 4)


@pytest.mark.parametrize("pw", [1475, 1490, 1500, 1510, 1525])
def test_esc_deadband(pw: int) -> None:
    assert esc_thrust_command(AP, pw) == 0.0


def test_esc_quadratic_law_and_saturation() -> None:
    assert esc_thrust_command(AP, 1526) == pytest.approx(0.95 * (1 / 375) ** 2)
    assert esc_thrust_command(AP, 1712) == pytest.approx(0.95 * (187 / 375) ** 2)
    assert esc_thrust_command(AP, 1288) == pytest.approx(-0.95 * (187 / 375) ** 2)
    assert esc_thrust_command(AP, 1900) == pytest.approx(0.95)
    assert esc_thrust_command(AP, 1100) == pytest.approx(-0.95)
    assert esc_thrust_command(AP, 2100) == pytest.approx(0.95)  # clamped to full
    assert esc_thrust_command(AP, 900) == pytest.approx(-0.95)
    curve = [esc_thrust_command(AP, pw) for pw in range(1100, 1901)]
    assert all(a <= b for a, b in itertools.pairwise(curve))  # monotone


@pytest.mark.parametrize("pw", [0, 500, 799, 2201, 3000, 50_000])
def test_esc_without_valid_signal_is_neutral(pw: int) -> None:
    assert esc_thrust_command(AP, pw) == 0.0


def test_servo_mapping() -> None:
    assert servo_angle_command(AP, 1500, 9.0) == 0.0
    assert servo_angle_command(AP, 500, 9.0) == pytest.approx(-math.pi / 2)
    assert servo_angle_command(AP, 2500, 9.0) == pytest.approx(math.pi / 2)
    assert servo_angle_command(AP, 2000, 9.0) == pytest.approx(math.pi / 4)
    assert servo_angle_command(AP, 2550, 9.0) == pytest.approx(math.pi / 2)  # end stop
    assert servo_angle_command(AP, 0, 0.3) == 0.3  # no pulse: hold
    assert servo_angle_command(AP, 3000, -0.2) == -0.2


def test_thrust_lag_step_response_time_constant() -> None:
    s = ActuatorState()
    full = pulses(ch0=1900, ch1=1100, ch2=1500, ch3=1700)
    trace = []
    for _ in range(100):  # 0.2 s in 2 ms steps
        s = actuator_step(AP, s, full, 2000)
        trace.append(s.thrust_n[0])
    # F(t) = F_cmd (1 - e^{-t/τ}): 63.2 % at t = τ = 0.05 s (step 25)
    assert trace[24] == pytest.approx(0.95 * (1 - math.exp(-1.0)), rel=1e-12)
    t63 = next(i for i, f in enumerate(trace) if f >= 0.95 * (1 - math.exp(-1.0)) - 1e-12)
    assert (t63 + 1) * 2000 == 50_000
    assert s.thrust_n[1] == pytest.approx(-0.95 * (1 - math.exp(-4.0)), rel=1e-12)
    assert s.thrust_n[2] == 0.0
    # exact discretization: one 0.2 s step equals 100 steps of 2 ms
    one = actuator_step(AP, ActuatorState(), full, 200_000)
    np.testing.assert_allclose(one.thrust_n, s.thrust_n, rtol=1e-12)


def test_no_esc_pulse_spins_the_jet_down() -> None:
    s = actuator_step(AP, ActuatorState(), pulses(ch0=1900), 1_000_000)
    assert s.thrust_n[0] == pytest.approx(0.95)
    s = actuator_step(AP, s, pulses(ch0=0), 50_000)
    assert s.thrust_n[0] == pytest.approx(0.95 * math.exp(-1.0))


def test_servo_slew_limit() -> None:
    s = ActuatorState()
    cmd = pulses(ch8=2500, ch16=500)  # hip 1 to +90°, shell 1 to -90°
    angles = [0.0]
    for _ in range(100):
        s = actuator_step(AP, s, cmd, 2000)
        angles.append(s.servo_rad[4])
    rates = np.diff(angles) / 0.002
    assert rates.max() == pytest.approx(10.47, rel=1e-9)
    assert angles[50] == pytest.approx(10.47 * 0.1)  # still slewing after 0.1 s
    assert angles[-1] == pytest.approx(math.pi / 2)  # reached after π/2 / 10.47 = 0.15 s
    assert s.servo_rad[12] == pytest.approx(-math.pi / 2)


def test_ankles_stop_at_pi_over_6() -> None:
    s = actuator_step(AP, ActuatorState(), pulses(ch4=2500, ch5=500, ch6=1700, ch7=1000), 500_000)
    # 1700 µs is 18°, inside the stop; 1000 µs is -45°, stopped at -30°
    assert s.ankle_rad == pytest.approx((math.pi / 6, -math.pi / 6, 0.1 * math.pi, -math.pi / 6))
    assert s.servo_target_rad[:4] == s.ankle_rad


def test_servo_without_pulse_holds_its_last_target() -> None:
    s = actuator_step(AP, ActuatorState(), pulses(ch9=2000), 20_000)  # moving to π/4
    assert 0.0 < s.servo_rad[5] < math.pi / 4
    s = actuator_step(AP, s, pulses(ch9=0), 200_000)  # pulse lost: finish the move, hold
    assert s.servo_rad[5] == pytest.approx(math.pi / 4)
    s = actuator_step(AP, s, pulses(ch9=1500), 1_000_000)
    assert s.servo_rad[5] == 0.0


def test_actuator_run_equals_repeated_steps() -> None:
    rng = np.random.default_rng(7)
    s_run = s_step = ActuatorState.holding(rng.uniform(-0.5, 0.5, 14).tolist())
    for _ in range(20):
        cmd = [int(v) for v in rng.integers(1000, 2000, N_PWM_CHANNELS)]
        cmd[int(rng.integers(0, N_PWM_CHANNELS))] = 0  # a lost pulse now and then
        s_run, taus = actuator_run(AP, s_run, cmd, 2000, 10)
        for tau in taus:
            s_step = actuator_step(AP, s_step, cmd, 2000)
            assert tau == pytest.approx(actuator_wrench(AP, s_step), abs=1e-15)
        np.testing.assert_allclose(s_run.thrust_n, s_step.thrust_n, rtol=0, atol=1e-15)
        np.testing.assert_allclose(s_run.servo_rad, s_step.servo_rad, rtol=0, atol=1e-12)
        assert s_run.servo_target_rad == s_step.servo_target_rad


def test_wrench_from_pwm_matches_geometry() -> None:
    cmd = pulses(ch0=1900, ch1=1900, ch2=1900, ch3=1900, ch4=2000, ch5=2000, ch6=2000, ch7=2000)
    s = actuator_step(AP, ActuatorState(), cmd, 2_000_000)
    assert actuator_wrench(AP, s) == pytest.approx(
        thrust_geometry([0.95] * 4, [math.pi / 6] * 4), abs=1e-12
    )


@pytest.mark.parametrize(
    "bad",
    [
        [1500] * 17,
        [1500] * 19,
        [-1, *[1500] * 17],
        [1500.0, *[1500] * 17],
        [True, *[1500] * 17],
        ["1500", *[1500] * 17],
    ],
)
def test_bad_pulse_lists_are_refused(bad: list[object]) -> None:
    with pytest.raises(PlantInputError, match="pulses_us"):
        actuator_step(AP, ActuatorState(), bad, 2000)  # type: ignore[arg-type]
    with pytest.raises(PlantInputError, match="pulses_us"):
        actuator_run(AP, ActuatorState(), bad, 2000, 2)  # type: ignore[arg-type]


def test_numpy_integer_pulses_are_accepted() -> None:
    cmd = np.full(N_PWM_CHANNELS, 1500, dtype=np.int32)
    cmd[0] = 1900
    s = actuator_step(AP, ActuatorState(), list(cmd), 50_000)
    assert s.thrust_n[0] > 0.5


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"thrust_tau_s": 0.0}, "thrust_tau_s"),
        ({"servo_slew_rad_s": -1.0}, "servo_slew_rad_s"),
        ({"esc_min_us": 1600}, "esc_min_us"),
        ({"esc_deadband_us": 400}, "esc_deadband_us"),
        ({"servo_center_us": 2500}, "servo_min_us"),
        ({"esc_signal_max_us": 30_000}, "esc_signal_max_us"),
        ({"ankle_limit_rad": 2.0}, "ankle_limit_rad"),
        ({"esc_max_us": 1900.5}, "esc_max_us"),
    ],
)
def test_bad_actuator_params_are_refused(kwargs: dict[str, object], field: str) -> None:
    with pytest.raises(PlantParameterError, match=field):
        ActuatorParams(**kwargs)  # type: ignore[arg-type]


def test_bad_actuator_state_and_duration() -> None:
    with pytest.raises(PlantParameterError, match="thrust_n"):
        ActuatorState(thrust_n=(0.0, 0.0))
    with pytest.raises(PlantInputError, match="dt_us"):
        actuator_step(AP, ActuatorState(), NEUTRAL, -5)
