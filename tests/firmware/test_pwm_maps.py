"""ESC and servo maps: round trip through the plant's models within the derived 1 µs
quantization bound, exact integer rounding, clamping at the ends, calibration parity."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from firmware_py.errors import ParameterError
from firmware_py.stm32.allocation import FORCE_FRAC_BITS, GAMMA_FRAC_BITS
from firmware_py.stm32.pwm import (
    N_PWM_COUNTERS,
    PWM_SAT_ANKLE,
    PWM_SAT_ESC,
    PWM_SAT_SERVO,
    PwmParams,
    ankle_pulse,
    esc_pulse,
    servo_pulse,
)
from firmware_py.stm32.qmath import from_q, new_sat_counters, to_q
from sim_plant.actuators import ActuatorParams, esc_thrust_command, servo_angle_command

PP = PwmParams()
AP = ActuatorParams()
FM = PP.thrust_max_n
SPAN = 375  # [µs] 1900 - 1500 - 25
LSB_F = 2.0**-FORCE_FRAC_BITS  # [N]
LSB_G = 2.0**-GAMMA_FRAC_BITS  # [rad]


def esc_bound(F: float) -> float:
    """|F_plant(pulse(F)) - F| [N] for 1 µs pulses: with x = sqrt(|F|/Fm) and n = round(375 x),
    |n - 375x| ≤ 1/2 gives |Fm (n² - (375x)²)/375²| ≤ Fm (x/375 + 1/(4·375²)). Largest at
    full thrust (2.535 mN); at the dead band edge n = 0 → neutral, error ≤ Fm/(4·375²)."""
    x = math.sqrt(min(abs(F), FM) / FM)
    return FM * (x / SPAN + 0.25 / SPAN**2)


def test_calibration_matches_the_plant() -> None:
    assert (PP.esc_min_us, PP.esc_neutral_us, PP.esc_max_us) == (
        AP.esc_min_us,
        AP.esc_neutral_us,
        AP.esc_max_us,
    )
    assert PP.esc_deadband_us == AP.esc_deadband_us and PP.thrust_max_n == AP.thrust_max_n
    assert (PP.servo_min_us, PP.servo_center_us, PP.servo_max_us) == (
        AP.servo_min_us,
        AP.servo_center_us,
        AP.servo_max_us,
    )
    assert PP.servo_us_per_half_turn / math.pi == pytest.approx(AP.servo_us_per_rad, rel=1e-15)
    assert PP.ankle_limit_rad == AP.ankle_limit_rad


@given(st.integers(-PP.fm_q, PP.fm_q))
def test_esc_round_trip_within_quantization_bound(F_q: int) -> None:
    F = from_q(F_q, FORCE_FRAC_BITS)
    pulse = esc_pulse(PP, F_q)
    assert AP.esc_min_us <= pulse <= AP.esc_max_us
    assert abs(esc_thrust_command(AP, pulse) - F) <= esc_bound(F) + 1e-12


def test_esc_round_trip_bound_is_reached_where_derived() -> None:
    # Dense sweep: the worst error sits at full thrust and is within 1 % of the bound there.
    worst, worst_F = 0.0, 0.0
    for F_q in range(0, PP.fm_q + 1, 331):
        F = from_q(F_q, FORCE_FRAC_BITS)
        e = abs(esc_thrust_command(AP, esc_pulse(PP, F_q)) - F)
        assert e <= esc_bound(F) + 1e-12
        if e > worst:
            worst, worst_F = e, F
    assert worst > 0.99 * esc_bound(FM)
    assert worst_F > 0.9 * FM


def test_esc_pulse_is_the_exactly_rounded_inverse() -> None:
    rng = np.random.default_rng(3)
    for F_q in rng.integers(1, PP.fm_q, size=3000).tolist():
        n = round(SPAN * math.sqrt(F_q / PP.fm_q))  # float is exact enough off the ties
        frac = SPAN * math.sqrt(F_q / PP.fm_q) % 1.0
        if abs(frac - 0.5) < 1e-9:
            continue
        want = 1500 if n == 0 else 1500 + 25 + n
        assert esc_pulse(PP, F_q) == want
        assert esc_pulse(PP, -F_q) == (1500 if n == 0 else 1500 - 25 - n)


def test_esc_ends_neutral_and_dead_band() -> None:
    assert esc_pulse(PP, 0) == 1500
    assert esc_pulse(PP, PP.fm_q) == 1900 and esc_pulse(PP, -PP.fm_q) == 1100
    # below (0.5/375)² Fm = 1.69 µN the pulse stays neutral; the first step is 1526 µs
    tiny = to_q(FM * (0.49 / SPAN) ** 2, FORCE_FRAC_BITS)
    assert esc_pulse(PP, tiny) == 1500
    step = to_q(FM * (1.0 / SPAN) ** 2, FORCE_FRAC_BITS)
    assert esc_pulse(PP, step) == 1526 and esc_pulse(PP, -step) == 1474


def test_esc_clamps_and_counts() -> None:
    c = new_sat_counters(N_PWM_COUNTERS)
    assert esc_pulse(PP, 2**31 - 1, counters=c) == 1900
    assert esc_pulse(PP, -(2**31), counters=c) == 1100
    assert esc_pulse(PP, PP.fm_q, counters=c) == 1900  # exactly Fm: not a clamp
    assert c[PWM_SAT_ESC] == 2 and c[PWM_SAT_SERVO] == 0


@given(st.integers(-round(math.pi / 2 * 2**22), round(math.pi / 2 * 2**22)))
def test_servo_round_trip_half_a_microsecond(angle_q: int) -> None:
    # pulse = 1500 + round(θ·2000/π): the plant reads θ back to within 1/2 µs = π/4000 rad
    # (+ the Q10.21 µs/rad constant's error, < 4e-7 µs over ±π/2).
    theta = from_q(angle_q, GAMMA_FRAC_BITS)
    pulse = servo_pulse(PP, angle_q)
    back = servo_angle_command(AP, pulse, held_rad=math.nan)
    assert abs(back - theta) <= math.pi / 2000 * (0.5 + 1e-6)  # 1 µs = π/2000 rad


def test_servo_ends_clamp_and_count() -> None:
    c = new_sat_counters(N_PWM_COUNTERS)
    assert servo_pulse(PP, 0) == 1500
    assert servo_pulse(PP, to_q(math.pi / 2, GAMMA_FRAC_BITS), counters=c) == 2500
    assert servo_pulse(PP, to_q(-math.pi / 2, GAMMA_FRAC_BITS), counters=c) == 500
    assert c == [0, 0, 0]
    assert servo_pulse(PP, to_q(2.0, GAMMA_FRAC_BITS), counters=c) == 2500
    assert servo_pulse(PP, -(2**31), counters=c) == 500
    assert c[PWM_SAT_SERVO] == 2


def test_ankle_clamps_at_the_mechanical_stop() -> None:
    c = new_sat_counters(N_PWM_COUNTERS)
    top = ankle_pulse(PP, PP.ankle_max_q, counters=c)
    assert top == 1500 + round(2000 / 6)  # π/6 → 1833 µs
    assert ankle_pulse(PP, PP.ankle_max_q + 1, counters=c) == top
    assert ankle_pulse(PP, -(2**31), counters=c) == 1500 - round(2000 / 6)
    assert c[PWM_SAT_ANKLE] == 2 and c[PWM_SAT_SERVO] == 0


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"esc_neutral_us": 1000}, "esc_neutral_us"),
        ({"esc_deadband_us": 400}, "esc_deadband_us"),
        ({"servo_max_us": 25_000}, "servo_max_us"),
        ({"servo_us_per_half_turn": 4000}, "servo_us_per_half_turn"),
        ({"hip_pose_rad": (0.0, 0.0, 0.0)}, "hip_pose_rad"),
        ({"knee_pose_rad": (0.0, 0.0, 0.0, 2.0)}, "knee_pose_rad"),
        ({"shell_open_rad": math.nan}, "shell_open_rad"),
        ({"thrust_max_n": -1.0}, "thrust_max_n"),
    ],
)
def test_bad_calibration_is_refused(kwargs: dict[str, object], name: str) -> None:
    with pytest.raises(ParameterError, match=name):
        PwmParams(**kwargs)  # type: ignore[arg-type]
