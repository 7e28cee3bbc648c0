"""Multiplication, multiply-accumulate and saturating addition (qmath).

Exact rational references over the full int32 range, saturation at the edges, and
bit-exactness of arm_mult_q31 / arm_add_q31 / arm_sub_q31 against the cmsisdsp package.
"""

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

int32s = st.integers(qm.INT32_MIN, qm.INT32_MAX)
shifts = st.integers(0, 63)
EDGES = [qm.INT32_MIN, qm.INT32_MIN + 1, -(2**30), -1, 0, 1, 2**30, qm.INT32_MAX - 1, qm.INT32_MAX]


def ref_round_sat32(x: Fraction) -> int:
    """sat32(floor(x + 1/2)): the documented rounding of every right shift."""
    return max(qm.INT32_MIN, min(qm.INT32_MAX, math.floor(x + Fraction(1, 2))))


@given(int32s, int32s, shifts)
def test_q_mul_exact_rounding_and_bound(a: int, b: int, shift: int) -> None:
    exact = Fraction(a * b, 2**shift)
    got = qm.q_mul(a, b, shift)
    assert got == ref_round_sat32(exact)
    if qm.INT32_MIN < got < qm.INT32_MAX:
        assert abs(got - exact) <= Fraction(1, 2)  # documented bound: 1/2 LSB


def test_q_mul_saturates_never_wraps() -> None:
    assert qm.q_mul(qm.INT32_MIN, qm.INT32_MIN, 31) == qm.INT32_MAX  # +1.0 in Q31
    assert qm.q_mul(qm.INT32_MIN, qm.INT32_MAX, 0) == qm.INT32_MIN
    assert qm.q_mul(qm.INT32_MAX, qm.INT32_MAX, 0) == qm.INT32_MAX
    assert qm.q_mul(qm.INT32_MIN, qm.INT32_MIN, 62) == 1
    assert qm.q_mul(qm.INT32_MIN, qm.INT32_MIN, 63) == 1  # 2^62 / 2^63 = 0.5 rounds up
    assert qm.q_mul(-3, 1, 1) == -1  # -1.5 rounds half up to -1
    for a in EDGES:
        for b in EDGES:
            for s in (0, 15, 31, 32, 62):
                assert qm.INT32_MIN <= qm.q_mul(a, b, s) <= qm.INT32_MAX


def test_q_mul_rejects_bad_shift() -> None:
    for s in (-1, 64):
        with pytest.raises(QFormatError, match="shift"):
            qm.q_mul(1, 1, s)
        with pytest.raises(QFormatError, match="shift"):
            qm.q_dot2(1, 1, 1, 1, s)


@given(int32s, int32s, int32s, int32s, shifts)
def test_q_dot2_exact(a: int, b: int, c: int, d: int, shift: int) -> None:
    assert qm.q_dot2(a, b, c, d, shift) == ref_round_sat32(Fraction(a * b + c * d, 2**shift))


@pytest.mark.parametrize("shift", [0, 1, 31, 32, 62, 63])
def test_q_dot2_single_int64_overflow_case_equals_saturated_c(shift: int) -> None:
    m = qm.INT32_MIN
    exact_sum = m * m + m * m  # 2^63: the only sum that leaves int64
    assert exact_sum == qm.INT64_MAX + 1
    c_version = qm.sat32(qm.rshift_round(qm.INT64_MAX, shift))  # C saturates the int64 sum
    assert qm.q_dot2(m, m, m, m, shift) == c_version


@given(st.integers(qm.INT64_MIN, qm.INT64_MAX), int32s, int32s)
def test_q_mac_saturates_the_int64_accumulator(acc: int, a: int, b: int) -> None:
    assert qm.q_mac(acc, a, b) == max(qm.INT64_MIN, min(qm.INT64_MAX, acc + a * b))


def test_q_mac_chain_and_round() -> None:
    m = qm.INT32_MIN
    acc = 0
    for _ in range(3):
        acc = qm.q_mac(acc, m, m)  # 3 · 2^62 would wrap an SMLAL accumulator
    assert acc == qm.INT64_MAX
    assert qm.q_mac(qm.INT64_MIN, m, qm.INT32_MAX) == qm.INT64_MIN
    assert qm.q_acc_round(acc, 31) == qm.INT32_MAX
    assert qm.q_acc_round(-(2**40) - 2**9, 10) == -(2**30)


@given(st.integers(qm.INT64_MIN, qm.INT64_MAX), shifts)
def test_q_acc_round_exact(acc: int, shift: int) -> None:
    assert qm.q_acc_round(acc, shift) == ref_round_sat32(Fraction(acc, 2**shift))


@given(int32s, int32s)
def test_add_sub_neg_abs_saturate(a: int, b: int) -> None:
    def sat(x: int) -> int:
        return max(qm.INT32_MIN, min(qm.INT32_MAX, x))

    assert qm.q_add(a, b) == sat(a + b)
    assert qm.q_sub(a, b) == sat(a - b)
    assert qm.q_neg(a) == sat(-a)
    assert qm.q_abs(a) == sat(abs(a))


def test_neg_abs_of_int32_min() -> None:
    assert qm.q_neg(qm.INT32_MIN) == qm.INT32_MAX
    assert qm.q_abs(qm.INT32_MIN) == qm.INT32_MAX
    assert qm.q_abs(qm.INT32_MIN + 1) == qm.INT32_MAX


@given(int32s, st.integers(0, 31), st.integers(0, 31))
def test_q_rescale(x: int, f_from: int, f_to: int) -> None:
    got = qm.q_rescale(x, f_from, f_to)
    assert got == ref_round_sat32(Fraction(x * 2**f_to, 2**f_from))


def test_q_rescale_rejects_bad_formats() -> None:
    with pytest.raises(QFormatError, match="to_bits"):
        qm.q_rescale(1, 22, 32)
    with pytest.raises(QFormatError, match="from_bits"):
        qm.q_rescale(1, -1, 3)


# ----------------------------------------------------------------- CMSIS-DSP bit-exactness


def _random_int32(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.integers(qm.INT32_MIN, qm.INT32_MAX, size=n, endpoint=True, dtype=np.int64)


def _operand_pairs(seed: int) -> tuple[np.ndarray, np.ndarray]:
    edges = np.array(EDGES, dtype=np.int64)
    ea, eb = np.meshgrid(edges, edges)
    a = np.concatenate([ea.ravel(), _random_int32(5000, seed)])
    b = np.concatenate([eb.ravel(), _random_int32(5000, seed + 1)])
    small = _random_int32(1000, seed + 2) >> 20  # small magnitudes exercise the rounding
    return np.concatenate([a, small]), np.concatenate([b, small[::-1]])


def test_arm_mult_q31_bit_exact() -> None:
    a, b = _operand_pairs(11)
    ref = cmsisdsp.arm_mult_q31(a.astype(np.int32), b.astype(np.int32))
    got = [qm.arm_mult_q31(int(x), int(y)) for x, y in zip(a, b, strict=True)]
    assert got == [int(v) for v in ref]
    assert qm.arm_mult_q31(qm.INT32_MIN, qm.INT32_MIN) == 0x7FFFFFFE


def test_arm_add_sub_q31_bit_exact() -> None:
    a, b = _operand_pairs(12)
    a32, b32 = a.astype(np.int32), b.astype(np.int32)
    add = cmsisdsp.arm_add_q31(a32, b32)
    sub = cmsisdsp.arm_sub_q31(a32, b32)
    pairs = list(zip(a.tolist(), b.tolist(), strict=True))
    assert [qm.arm_add_q31(x, y) for x, y in pairs] == add.tolist()
    assert [qm.arm_sub_q31(x, y) for x, y in pairs] == sub.tolist()


@given(int32s, int32s)
def test_arm_mult_q31_formula(a: int, b: int) -> None:
    assert qm.arm_mult_q31(a, b) == qm.ssat((a * b) >> 32, 31) << 1
