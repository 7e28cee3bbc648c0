"""Saturation, conversions and C integer semantics of firmware_py.stm32.qmath.

Every primitive is checked against exact rational arithmetic (fractions.Fraction).
"""

from __future__ import annotations

import math
from fractions import Fraction

import pytest
from hypothesis import given
from hypothesis import strategies as st

from firmware_py.errors import ParameterError, QFormatError
from firmware_py.stm32 import qmath as qm

int32s = st.integers(qm.INT32_MIN, qm.INT32_MAX)
int64s = st.integers(qm.INT64_MIN, qm.INT64_MAX)
fracs = st.integers(0, 31)


def round_half_away(x: Fraction) -> int:
    """Reference lround on an exact rational."""
    n = math.floor(abs(x) + Fraction(1, 2))
    return n if x >= 0 else -n


def clamp(x: int, lo: int, hi: int) -> int:
    return max(lo, min(hi, x))


def test_constants_are_the_c_limits() -> None:
    assert qm.INT32_MIN == -0x80000000 and qm.INT32_MAX == 0x7FFFFFFF
    assert qm.INT64_MIN == -0x8000000000000000 and qm.INT64_MAX == 0x7FFFFFFFFFFFFFFF
    assert qm.UINT32_MAX == 0xFFFFFFFF and qm.UINT64_MAX == 0xFFFFFFFFFFFFFFFF


@given(st.integers(-(2**70), 2**70), st.integers(1, 32))
def test_ssat_matches_clamp(x: int, bits: int) -> None:
    hi = 2 ** (bits - 1) - 1
    assert qm.ssat(x, bits) == clamp(x, -hi - 1, hi)


@pytest.mark.parametrize("bits", [0, 33, -1, 1.5])
def test_ssat_rejects_bad_width(bits: object) -> None:
    with pytest.raises(QFormatError, match="bits"):
        qm.ssat(5, bits)  # type: ignore[arg-type]


@given(st.integers(-(2**80), 2**80))
def test_sat32_sat64_clamp_never_wrap(x: int) -> None:
    assert qm.sat32(x) == clamp(x, qm.INT32_MIN, qm.INT32_MAX)
    assert qm.sat64(x) == clamp(x, qm.INT64_MIN, qm.INT64_MAX)


def test_sat_edges() -> None:
    assert qm.sat32(qm.INT32_MAX + 1) == qm.INT32_MAX
    assert qm.sat32(qm.INT32_MIN - 1) == qm.INT32_MIN
    assert qm.sat64(qm.INT64_MAX + 1) == qm.INT64_MAX
    assert qm.sat64(qm.INT64_MIN - 1) == qm.INT64_MIN


@given(st.integers(-(2**40), 2**40))
def test_wrap32_is_twos_complement(x: int) -> None:
    w = qm.wrap32(x)
    assert qm.INT32_MIN <= w <= qm.INT32_MAX
    assert (w - x) % 2**32 == 0


def test_require_int32() -> None:
    assert qm.require_int32(qm.INT32_MIN, "a") == qm.INT32_MIN
    for bad in (qm.INT32_MAX + 1, qm.INT32_MIN - 1, 1.0, True):
        with pytest.raises(QFormatError, match="'a'"):
            qm.require_int32(bad, "a")  # type: ignore[arg-type]


@given(st.floats(allow_nan=False, allow_infinity=True, width=64), fracs)
def test_to_q_rounds_half_away_and_saturates(value: float, f: int) -> None:
    got = qm.to_q(value, f)
    if math.isinf(value):
        assert got == (qm.INT32_MAX if value > 0 else qm.INT32_MIN)
        return
    expected = clamp(round_half_away(Fraction(value) * 2**f), qm.INT32_MIN, qm.INT32_MAX)
    assert got == expected


@given(int32s, fracs)
def test_to_q_from_q_round_trip(q: int, f: int) -> None:
    assert qm.to_q(qm.from_q(q, f), f) == q


def test_to_q_ties_and_edges() -> None:
    assert qm.to_q(0.5, 0) == 1 and qm.to_q(-0.5, 0) == -1  # away from zero, not to even
    assert qm.to_q(2.5, 0) == 3 and qm.to_q(-2.5, 0) == -3
    assert qm.to_q(0.49999999999999994, 0) == 0  # floor(x + 0.5) in float would give 1
    assert qm.to_q(1.0, 31) == qm.INT32_MAX
    assert qm.to_q(-1.0, 31) == qm.INT32_MIN
    assert qm.to_q(-1.0 - 2**-31, 31) == qm.INT32_MIN
    assert qm.to_q(2147483646.5, 0) == qm.INT32_MAX
    assert qm.to_q(-2147483648.4, 0) == qm.INT32_MIN
    assert qm.to_q(1e300, 10) == qm.INT32_MAX


def test_to_q_rejects_nan_and_bad_format() -> None:
    with pytest.raises(QFormatError, match="NaN"):
        qm.to_q(math.nan, 10)
    with pytest.raises(QFormatError, match=r"0\.\.31"):
        qm.to_q(1.0, 32)
    with pytest.raises(ParameterError):
        qm.to_q(1.0, -1)


def test_from_q_accepts_int64_formats_only() -> None:
    assert qm.from_q(-(2**62), 62) == -1.0
    with pytest.raises(QFormatError):
        qm.from_q(1, 64)


@given(int64s, int64s.filter(lambda b: b != 0))
def test_c_div_truncates_toward_zero(a: int, b: int) -> None:
    q = qm.c_div(a, b)
    exact = Fraction(a, b)
    assert q == math.trunc(exact)
    r = qm.c_rem(a, b)
    assert a == q * b + r
    assert r == 0 or (r < 0) == (a < 0)
    assert abs(r) < abs(b)


def test_c_div_cases() -> None:
    assert qm.c_div(-7, 2) == -3 and -7 // 2 == -4
    assert qm.c_div(7, -2) == -3 and qm.c_div(-7, -2) == 3
    assert qm.c_rem(-7, 2) == -1
    assert qm.c_div(qm.INT32_MIN, -1) == 2**31  # C overflow case: returned exact
    with pytest.raises(ZeroDivisionError, match="q_div"):
        qm.c_div(1, 0)


@given(int64s, st.integers(0, 63))
def test_rshift_round_is_floor_plus_half(x: int, n: int) -> None:
    got = qm.rshift_round(x, n)
    assert got == math.floor(Fraction(x, 2**n) + Fraction(1, 2))
    assert abs(Fraction(got) - Fraction(x, 2**n)) <= Fraction(1, 2)
    # The overflow-free C form documented for int64: (x >> n) + ((x >> (n - 1)) & 1).
    if n:
        assert got == (x >> n) + ((x >> (n - 1)) & 1)


def test_rshift_round_ties_go_up() -> None:
    assert qm.rshift_round(5, 1) == 3
    assert qm.rshift_round(-5, 1) == -2
    assert qm.rshift_round(-3, 1) == -1
    assert qm.rshift_round(qm.INT64_MAX, 1) == 2**62
    assert qm.rshift_round(7, 0) == 7
    for n in (-1, 64):
        with pytest.raises(QFormatError, match="'n'"):
            qm.rshift_round(1, n)
