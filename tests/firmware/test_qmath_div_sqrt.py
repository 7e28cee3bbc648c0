"""Division and square roots (qmath): exact references, flags, CMSIS-DSP bit-exactness."""

from __future__ import annotations

import math
from fractions import Fraction

import cmsisdsp
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from firmware_py.errors import QFormatError
from firmware_py.stm32 import qmath as qm
from firmware_py.stm32.qtables import SQRT_INIT_LUT_Q28

int32s = st.integers(qm.INT32_MIN, qm.INT32_MAX)
uint64s = st.integers(0, qm.UINT64_MAX)


def round_half_away(x: Fraction) -> int:
    n = math.floor(abs(x) + Fraction(1, 2))
    return n if x >= 0 else -n


@given(int32s, int32s.filter(lambda d: d != 0), st.integers(0, 31))
def test_q_div_exact_rounding_saturation_and_flag(num: int, den: int, f: int) -> None:
    counters = qm.new_sat_counters(2)
    got = qm.q_div(num, den, f, counters, 1)
    exact = Fraction(num * 2**f, den)
    ref = round_half_away(exact)
    if qm.INT32_MIN <= ref <= qm.INT32_MAX:
        assert got == ref
        assert abs(got - exact) <= Fraction(1, 2)
        assert counters == [0, 0]
    else:
        assert got == (qm.INT32_MAX if ref > 0 else qm.INT32_MIN)
        assert counters == [0, 1]


def test_q_div_by_zero_returns_signed_max_and_counts() -> None:
    counters = [0]
    assert qm.q_div(5, 0, 16, counters, 0) == qm.INT32_MAX
    assert qm.q_div(-5, 0, 16, counters, 0) == -qm.INT32_MAX
    assert qm.q_div(qm.INT32_MIN, 0, 0, counters, 0) == -qm.INT32_MAX
    assert qm.q_div(0, 0, 16, counters, 0) == 0
    assert counters == [4]
    assert qm.q_div(5, 0, 16) == qm.INT32_MAX  # without counters: still no exception


def test_q_div_edges() -> None:
    assert qm.q_div(qm.INT32_MIN, -1, 0) == qm.INT32_MAX  # C's INT32_MIN / -1 overflow
    assert qm.q_div(qm.INT32_MIN, 1, 0) == qm.INT32_MIN
    assert qm.q_div(1, 2, 0) == 1 and qm.q_div(-1, 2, 0) == -1  # ties away from zero
    assert qm.q_div(1, 3, 0) == 0 and qm.q_div(2, 3, 0) == 1
    assert qm.q_div(1, 3, 31) == round(2**31 / 3)
    with pytest.raises(QFormatError, match="frac_bits"):
        qm.q_div(1, 1, 32)


@given(uint64s)
def test_isqrt_u64_is_floor_sqrt_and_matches_digitwise(x: int) -> None:
    r = qm.isqrt_u64(x)
    assert r * r <= x < (r + 1) * (r + 1)
    assert qm.isqrt_u64_digitwise(x) == r


@pytest.mark.parametrize(
    "x", [0, 1, 2, 3, 4, 2**32 - 1, 2**32, 2**62, 2**63, qm.UINT64_MAX, qm.UINT64_MAX - 1]
)
def test_isqrt_u64_edges(x: int) -> None:
    r = math.isqrt(x)
    assert qm.isqrt_u64(x) == r == qm.isqrt_u64_digitwise(x)
    assert r <= qm.UINT32_MAX


def test_isqrt_u64_rejects_out_of_type() -> None:
    for bad in (-1, 2**64):
        with pytest.raises(QFormatError, match="uint64"):
            qm.isqrt_u64(bad)
        with pytest.raises(QFormatError, match="uint64"):
            qm.isqrt_u64_digitwise(bad)


@given(int32s, st.integers(0, 31))
def test_q_sqrt_rounds_to_nearest(x: int, f: int) -> None:
    counters = [0]
    got = qm.q_sqrt(x, f, counters, 0)
    if x < 0:
        assert got == 0 and counters == [1]
        return
    n = x * 2**f
    # Exact nearest integer to sqrt(n): |got - sqrt(n)| ≤ 1/2 ⇔ (got ∓ 1/2)² bracket n.
    assert 4 * n <= (2 * got + 1) ** 2
    assert got == 0 or (2 * got - 1) ** 2 <= 4 * n
    assert 0 <= got <= qm.INT32_MAX
    assert counters == [0]


def test_q_sqrt_edges_and_negative_flag() -> None:
    assert qm.q_sqrt(qm.INT32_MAX, 31) == qm.INT32_MAX  # sqrt(1 - 2^-31) rounds below 1
    assert qm.q_sqrt(4 << 20, 20) == 2 << 20
    assert qm.q_sqrt(0, 31) == 0
    counters = [qm.UINT32_MAX - 1]
    assert qm.q_sqrt(qm.INT32_MIN, 10, counters, 0) == 0
    assert qm.q_sqrt(-1, 10, counters, 0) == 0
    assert counters == [qm.UINT32_MAX]  # sticky, never wraps
    assert qm.q_sqrt(-1, 10) == 0


# ------------------------------------------------------------------ arm_sqrt_q31


def test_sqrt_lut_matches_cmsis_rounding() -> None:
    # round(2^28 / sqrt((i + 8)/32)); floor would differ at i = 1, 2, 6, ...
    assert len(SQRT_INIT_LUT_Q28) == 32
    for i, v in enumerate(SQRT_INIT_LUT_Q28):
        exact = 2**28 / math.sqrt((i + 8) / 32)
        assert abs(v - exact) <= 0.5
    assert SQRT_INIT_LUT_Q28[0] == 2**29 and SQRT_INIT_LUT_Q28[24] == 2**28


def _sqrt_inputs() -> list[int]:
    rng = np.random.default_rng(21)
    xs = rng.integers(qm.INT32_MIN, qm.INT32_MAX, size=6000, endpoint=True).tolist()
    # Every magnitude (each normalisation shift), both parities, LUT bucket edges.
    mags = [int(v) for e in range(31) for v in (2**e, 2**e + 1, 2 ** (e + 1) - 1)]
    buckets = [(k << 26) + d for k in range(8, 32) for d in (-1, 0, 1)]
    lows = [int(v) for v in rng.integers(1, 2**16, size=2000)]
    return [0, -1, qm.INT32_MIN, qm.INT32_MAX, *mags, *buckets, *lows, *xs]


def test_arm_sqrt_q31_bit_exact_with_cmsisdsp() -> None:
    for x_any in _sqrt_inputs():
        x = max(qm.INT32_MIN, min(qm.INT32_MAX, x_any))
        status, value = cmsisdsp.arm_sqrt_q31(np.int32(x))
        assert qm.arm_sqrt_q31(x) == (status, value), x


def test_arm_sqrt_q31_status() -> None:
    assert qm.arm_sqrt_q31(-5) == (qm.ARM_MATH_ARGUMENT_ERROR, 0)
    assert qm.arm_sqrt_q31(0) == (qm.ARM_MATH_SUCCESS, 0)
    assert qm.arm_sqrt_q31(qm.INT32_MAX) == (qm.ARM_MATH_SUCCESS, qm.INT32_MAX)


@given(st.integers(1, qm.INT32_MAX))
def test_arm_sqrt_q31_error_bound(x: int) -> None:
    # Documented: result − sqrt(x · 2^31) in [-10, +8] LSB (measured: [-9.0, +7.8]
    # on the normalised mantissa, plus ≤ 1 LSB from the final truncating shift).
    _, r = qm.arm_sqrt_q31(x)
    exact = math.sqrt(x * 2**31)
    assert -10 <= r - exact <= 8
