"""Sine/cosine (qmath): table, CMSIS-DSP bit-exactness, the -90° defect and its avoidance,
and the radian front end."""

from __future__ import annotations

import math

import cmsisdsp
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from firmware_py.errors import QFormatError
from firmware_py.stm32 import qmath as qm
from firmware_py.stm32.qtables import INV_PI_Q32, SIN_TABLE_Q31

int32s = st.integers(qm.INT32_MIN, qm.INT32_MAX)
SC_ERR_LSB = 4.4  # documented |error| of the kernel away from its -90° defect
DEFECT_LO, DEFECT_HI = -(2**30) - 2**23, -(2**30) + 2**23  # table intervals 383 and 384


def cmsis_sin_cos(x: int) -> tuple[int, int]:
    s, c = cmsisdsp.arm_sin_cos_q31(np.int32(x))
    return int(s), int(c)


def true_sin_cos(t_q31: int) -> tuple[float, float]:
    a = t_q31 * math.pi / 2**31
    return math.sin(a) * 2**31, math.cos(a) * 2**31


def test_sin_table_equals_cmsis_table() -> None:
    # At a node (fraction 0) the kernel returns the table entries themselves.
    assert len(SIN_TABLE_Q31) == 513
    for i in range(512):
        theta = qm.wrap32(i << 23)
        assert cmsis_sin_cos(theta) == (SIN_TABLE_Q31[i], SIN_TABLE_Q31[(i + 128) & 511])
    assert SIN_TABLE_Q31[128] == qm.INT32_MAX and SIN_TABLE_Q31[384] == qm.INT32_MIN
    assert SIN_TABLE_Q31[0] == SIN_TABLE_Q31[256] == SIN_TABLE_Q31[512] == 0


def test_sin_table_is_libm_independent_rounding() -> None:
    # Integer generation agrees with float64 sin wherever float64 cannot mis-round.
    for i, v in enumerate(SIN_TABLE_Q31):
        x = math.sin(2 * math.pi * i / 512) * 2**31
        assert abs(v - max(-(2**31), min(2**31 - 1, x))) <= 0.5 + 1e-6


def _sin_cos_inputs() -> list[int]:
    rng = np.random.default_rng(31)
    xs = rng.integers(qm.INT32_MIN, qm.INT32_MAX, size=8000, endpoint=True).tolist()
    nodes = [qm.wrap32((i << 23) + d) for i in range(512) for d in (0, 1, -1, 2**22, 2**23 - 1)]
    defect = rng.integers(DEFECT_LO, DEFECT_HI, size=500).tolist()
    return [qm.INT32_MIN, qm.INT32_MAX, 0, -1, 1, -(2**30), 2**30, *nodes, *defect, *xs]


def test_arm_sin_cos_q31_bit_exact_with_cmsisdsp() -> None:
    for x in _sin_cos_inputs():
        assert qm.arm_sin_cos_q31(x) == cmsis_sin_cos(x), x


@given(int32s)
def test_arm_sin_cos_q31_bit_exact_property(x: int) -> None:
    assert qm.arm_sin_cos_q31(x) == cmsis_sin_cos(x)


@given(int32s)
def test_kernel_error_bound_away_from_defect(x: int) -> None:
    s, c = qm.arm_sin_cos_q31(x)
    ts, tc = true_sin_cos(x)
    assert abs(s - ts) <= SC_ERR_LSB
    if not DEFECT_LO <= x < DEFECT_HI:
        assert abs(c - tc) <= SC_ERR_LSB


def test_cmsis_cos_defect_at_minus_90_degrees_is_real_and_avoided() -> None:
    worst_kernel = 0.0
    worst_ours = 0.0
    for x in range(DEFECT_LO, DEFECT_HI, 4093):
        _, tc = true_sin_cos(x)
        worst_kernel = max(worst_kernel, abs(qm.arm_sin_cos_q31(x)[1] - tc))
        s, c = qm.sin_cos_q31(x)
        ts, _ = true_sin_cos(x)
        worst_ours = max(worst_ours, abs(c - tc), abs(s - ts))
    assert worst_kernel > 7e6  # documented: up to 7.8e6 LSB (3.6e-3)
    assert worst_kernel < 7.9e6
    assert worst_ours <= SC_ERR_LSB


@given(int32s)
def test_sin_cos_q31_is_symmetric_and_accurate(x: int) -> None:
    s, c = qm.sin_cos_q31(x)
    ts, tc = true_sin_cos(x)
    assert abs(s - ts) <= SC_ERR_LSB and abs(c - tc) <= SC_ERR_LSB
    if x > qm.INT32_MIN:
        s2, c2 = qm.sin_cos_q31(-x)
        assert (s2, c2) == (-s, c)
    if x >= 0:
        assert (s, c) == qm.arm_sin_cos_q31(x)  # non-negative angles: the kernel itself


def test_inv_pi_constant() -> None:
    assert INV_PI_Q32 == round(2**32 / math.pi) == 1367130551
    assert INV_PI_Q32 <= qm.INT32_MAX  # fits SMULL's signed operand


@given(st.integers(qm.INT32_MIN, qm.INT32_MAX), st.integers(0, 31))
def test_sin_cos_rad_q_error_bound(theta_q: int, f: int) -> None:
    theta = theta_q / 2**f  # exact: the input value, any number of turns
    s, c = qm.sin_cos_rad_q(theta_q, f)
    bound = SC_ERR_LSB + math.pi * (0.5 + 0.077 * abs(theta))
    assert abs(s - math.sin(theta) * 2**31) <= bound
    assert abs(c - math.cos(theta) * 2**31) <= bound


@given(st.integers(-(2**31), 2**31 - 1))
def test_sin_cos_rad_q_q22_yaw_range(theta_q: int) -> None:
    # Q9.22 continuous yaw up to ±512 rad: error ≤ 4.4 + π(0.5 + 0.077 · 512) LSB ≈ 6.0e-8.
    s, c = qm.sin_cos_rad_q(theta_q, 22)
    theta = theta_q / 2**22
    assert abs(s / 2**31 - math.sin(theta)) < 6.2e-8
    assert abs(c / 2**31 - math.cos(theta)) < 6.2e-8


def test_sin_cos_rad_q_half_angle_trick() -> None:
    f = 29  # θe in Q2.29, read in Q1.30 as θe/2
    for theta_e in (-math.pi + 1e-6, -2.0, -0.3, 0.0, 1e-4, 1.5, math.pi):
        q = qm.to_q(theta_e, f)
        s, c = qm.sin_cos_rad_q(q, f + 1)
        half = (q / 2**f) / 2
        assert abs(s / 2**31 - math.sin(half)) < 5e-9
        assert abs(c / 2**31 - math.cos(half)) < 5e-9


def test_sin_cos_rad_q_special_angles() -> None:
    f = 22
    assert qm.sin_cos_rad_q(0, f) == (0, qm.INT32_MAX)
    # The rounded π of the format is not π: compare with the angle actually represented.
    for q in (qm.pi_q(f) // 2, -qm.pi_q(f), qm.pi_q(f), qm.to_q(-math.pi / 2 - 0.004, f)):
        theta = q / 2**f
        s, c = qm.sin_cos_rad_q(q, f)
        assert abs(s - math.sin(theta) * 2**31) <= 7
        assert abs(c - math.cos(theta) * 2**31) <= 7
    s, c = qm.sin_cos_rad_q(qm.pi_q(f), f)
    assert c == qm.INT32_MIN  # cos(≈π) saturates at -1, never wraps to +


@pytest.mark.parametrize("f", [-1, 32, 2.5, None])
def test_sin_cos_rad_q_rejects_bad_format(f: object) -> None:
    with pytest.raises(QFormatError, match="frac_bits"):
        qm.sin_cos_rad_q(0, f)  # type: ignore[arg-type]


def test_integral_float_format_is_a_type_error() -> None:
    # Shift counts must be ints, as in C; 2.0 passes the table lookup but not the shift.
    with pytest.raises(TypeError):
        qm.sin_cos_rad_q(0, 2.0)  # type: ignore[arg-type]
