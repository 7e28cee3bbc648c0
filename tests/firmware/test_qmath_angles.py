"""π constants, wrapping to (-π, π] and yaw unwrapping (qmath)."""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from firmware_py.errors import QFormatError
from firmware_py.stm32 import qmath as qm
from firmware_py.stm32.qtables import PI_Q

int32s = st.integers(qm.INT32_MIN, qm.INT32_MAX)
# π to 40 digits, independent of the table generator's Machin series.
PI_40 = Fraction("3.141592653589793238462643383279502884197")


def test_pi_q_is_rounded_pi() -> None:
    for f in range(30):
        assert abs(Fraction(qm.pi_q(f)) - PI_40 * 2**f) <= Fraction(1, 2)
        assert qm.pi_q(f) == PI_Q[f]
    assert qm.pi_q(29) <= qm.INT32_MAX
    assert qm.pi_q(22) == 13176795
    for bad in (-1, 30):
        with pytest.raises(QFormatError, match=r"0\.\.29"):
            qm.pi_q(bad)


@given(int32s, st.integers(0, 29))
def test_wrap_pi_q_range_and_congruence(theta_q: int, f: int) -> None:
    pi = qm.pi_q(f)
    r = qm.wrap_pi_q(theta_q, f)
    assert -pi < r <= pi
    assert (theta_q - r) % (2 * pi) == 0  # differs by whole periods 2·PI


def c_wrap(theta: int, pi: int) -> int:
    """The C form documented in docs/fixed_point.md: C '%' then one correction."""
    two_pi = 2 * pi
    r = abs(theta) % two_pi
    r = r if theta >= 0 else -r  # C: the remainder takes the sign of the dividend
    if r > pi:
        r -= two_pi
    elif r <= -pi:
        r += two_pi
    return r


@given(int32s, st.integers(0, 29))
def test_wrap_pi_q_equals_c_form(theta_q: int, f: int) -> None:
    assert qm.wrap_pi_q(theta_q, f) == c_wrap(theta_q, qm.pi_q(f))


def test_wrap_pi_q_boundaries() -> None:
    f = 22
    pi = qm.pi_q(f)
    assert qm.wrap_pi_q(pi, f) == pi  # +π stays
    assert qm.wrap_pi_q(-pi, f) == pi  # -π maps to +π
    assert qm.wrap_pi_q(pi + 1, f) == -pi + 1
    assert qm.wrap_pi_q(3 * pi, f) == pi
    assert qm.wrap_pi_q(0, f) == 0
    assert qm.wrap_pi_q(qm.INT32_MIN, 29) == qm.INT32_MIN + 2 * qm.pi_q(29)


def test_wrap_pi_q_drift_is_one_lsb_per_turn() -> None:
    # The documented consequence of a rounded π: k turns → ≤ k LSB from the true value.
    f = 22
    for turns in (1, 10, 80):
        theta = 0.5 + 2 * math.pi * turns
        q = qm.to_q(theta, f)
        true = Fraction(q) - 2 * turns * PI_40 * 2**f
        err = abs(Fraction(qm.wrap_pi_q(q, f)) - true)
        assert err <= turns * abs(2 * qm.pi_q(f) - 2 * PI_40 * 2**f)
        assert err <= turns


@pytest.mark.parametrize("f", [-1, 30, None])
def test_wrap_pi_q_rejects_bad_format(f: object) -> None:
    with pytest.raises(QFormatError, match="frac_bits"):
        qm.wrap_pi_q(0, f)  # type: ignore[arg-type]


def test_unwrap_tracks_a_spinning_yaw() -> None:
    # Spiral-like yaw: 21 rad in 100 s plus noise, sampled at 50 Hz, IMU gives (-π, π].
    f = qm.ANGLE_FRAC_BITS
    rng = np.random.default_rng(7)
    t = np.arange(0, 100, 0.02)
    yaw = math.pi / 4 + math.pi * t / 15 + 1e-3 * rng.standard_normal(t.size)
    raw = [qm.wrap_pi_q(qm.to_q(float(y), f), f) for y in yaw]
    cont = raw[0]
    counters = [0]
    for k in range(1, len(raw)):
        cont = qm.unwrap_step(raw[k - 1], cont, raw[k], f, counters=counters, index=0)
        # Off from the truth by the rounding of each raw sample (≤ 1/2 LSB) plus one
        # rounded-π LSB per turn relative to the start.
        assert abs(cont / 2**f - yaw[k]) < 1e-6
    assert counters == [0]


def test_unwrap_crosses_pi_both_ways() -> None:
    f = 20
    pi = qm.pi_q(f)
    a, b = pi - 5, -pi + 5  # a small positive step across +π
    assert qm.unwrap_step(a, a, b, f) == a + 10
    assert qm.unwrap_step(b, b, a, f) == b - 10


def test_unwrap_saturates_and_counts() -> None:
    f = 22
    counters = [0, 0]
    top = qm.INT32_MAX - 3
    assert qm.unwrap_step(0, top, 100, f, counters=counters, index=1) == qm.INT32_MAX
    assert qm.unwrap_step(0, qm.INT32_MIN + 3, -100, f, counters=counters, index=1) == qm.INT32_MIN
    assert counters == [0, 2]
    assert qm.unwrap_step(0, top, 100, f) == qm.INT32_MAX  # no counters: still saturates


@given(int32s, int32s, int32s, st.integers(0, 28))
def test_unwrap_step_definition(prev_raw: int, prev_cont: int, new_raw: int, f: int) -> None:
    got = qm.unwrap_step(prev_raw, prev_cont, new_raw, f)
    assert got == qm.sat32(prev_cont + qm.wrap_pi_q(new_raw - prev_raw, f))


def test_unwrap_rejects_format_29() -> None:
    with pytest.raises(QFormatError, match=r"0\.\.28"):
        qm.unwrap_step(0, 0, 0, 29)
