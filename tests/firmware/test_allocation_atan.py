"""Fixed-point atan of the allocation: error bound, symmetry, monotonicity, edges."""

from __future__ import annotations

import itertools
import math

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from firmware_py.stm32.allocation import ATAN_MAX_ERROR_LSB, atan_q31
from firmware_py.stm32.qmath import INT32_MAX, INT32_MIN


def _err_lsb(x: int) -> float:
    return abs(atan_q31(x) - math.atan(x / 2**31) * 2**31)


def test_error_bound_on_a_dense_grid() -> None:
    # 2^17 + 1 evenly spaced inputs over [0, 1], both ends included; odd symmetry covers
    # x < 0. The measured worst case (18.6 LSB on 2^20 points) sits inside the analytic
    # budget of 30.2 LSB; the polynomial's own error (12.5) shows the bound is not vacuous.
    xs = np.linspace(0, INT32_MAX, 2**17 + 1).astype(np.int64).tolist()
    worst = max(_err_lsb(x) for x in xs)
    assert 12 < worst <= ATAN_MAX_ERROR_LSB


@given(st.integers(INT32_MIN, INT32_MAX))
def test_error_bound_anywhere(x: int) -> None:
    assert _err_lsb(x) <= ATAN_MAX_ERROR_LSB


@given(st.integers(-INT32_MAX, INT32_MAX))
def test_odd_symmetry_is_exact(x: int) -> None:
    assert atan_q31(-x) == -atan_q31(x)


def test_edges() -> None:
    assert atan_q31(0) == 0
    assert abs(atan_q31(INT32_MAX) - math.pi / 4 * 2**31) <= ATAN_MAX_ERROR_LSB
    assert abs(atan_q31(INT32_MIN) + math.pi / 4 * 2**31) <= ATAN_MAX_ERROR_LSB  # x = -1


def test_monotone_on_the_ankle_range() -> None:
    # Non-decreasing over tan γ ∈ [0, tan(π/6)] sampled every 2^12 LSB.
    top = round(math.tan(math.pi / 6) * 2**31)
    ys = [atan_q31(x) for x in range(0, top, 4096)]
    assert all(b >= a for a, b in itertools.pairwise(ys))


def test_agrees_with_cmsis_dsp_arm_atan2_q31() -> None:
    # CMSIS-DSP's arm_atan2_q31(y, x) (Q2.29 radians, 3.1 LSB = 5.8e-9 rad from atan here)
    # is the kernel a C build could call instead: on tan γ ∈ [0, 1) both agree to the sum
    # of their error bounds.
    import cmsisdsp  # a development dependency (pyproject's dev extra): imported, not skipped

    one = np.int32(INT32_MAX)
    for x in np.linspace(0, INT32_MAX, 4001).astype(np.int64).tolist():
        ref = int(cmsisdsp.arm_atan2_q31(np.int32(x), one)[1]) * 4  # Q2.29 → Q0.31
        # the reference computes atan(x / (1 - 2^-31)): ≤ 1 q31 LSB from atan(x)
        assert abs(atan_q31(x) - ref) <= ATAN_MAX_ERROR_LSB + 4 * 3.2 + 1
