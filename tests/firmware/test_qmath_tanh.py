"""tanh by table and linear interpolation (qmath.tanh_q)."""

from __future__ import annotations

import itertools
import math
from decimal import Decimal, localcontext
from fractions import Fraction

import pytest
from hypothesis import given
from hypothesis import strategies as st

from firmware_py.errors import QFormatError
from firmware_py.stm32 import qmath as qm
from firmware_py.stm32.qtables import TANH_N, TANH_STEP_BITS, TANH_TABLE_Q31, TANH_X_MAX


def test_tanh_table_is_correctly_rounded() -> None:
    # Independent reference: decimal arithmetic at 50 digits (exp is correctly rounded).
    assert len(TANH_TABLE_Q31) == TANH_N + 1 == TANH_X_MAX * 2**TANH_STEP_BITS + 1
    with localcontext() as ctx:
        ctx.prec = 50
        scale = Decimal(2) ** 31
        for i, v in enumerate(TANH_TABLE_Q31):
            e2x = (Decimal(2 * i) / Decimal(2**TANH_STEP_BITS)).exp()
            exact = (e2x - 1) / (e2x + 1) * scale
            rounded = (exact + Decimal("0.5")).to_integral_value(rounding="ROUND_FLOOR")
            ref = min(int(rounded), qm.INT32_MAX)
            assert v == ref, i


def test_tanh_table_is_monotone_and_reaches_one() -> None:
    assert TANH_TABLE_Q31[0] == 0
    assert all(b >= a for a, b in itertools.pairwise(TANH_TABLE_Q31))
    assert TANH_TABLE_Q31[-1] == qm.INT32_MAX  # so saturation beyond the table is seamless


@given(st.integers(qm.INT32_MIN, qm.INT32_MAX), st.integers(0, 31))
def test_tanh_q_error_bound(x_q: int, f: int) -> None:
    got = qm.tanh_q(x_q, f)
    assert abs(got - math.tanh(x_q / 2**f) * 2**31) <= qm.TANH_MAX_ERROR_LSB


def test_tanh_q_worst_segment_reaches_its_bound() -> None:
    # max |tanh''| is at x = 0.658; the interpolation error there is h²/8 · |tanh''|.
    f = 24
    worst = max(
        abs(qm.tanh_q(x, f) - math.tanh(x / 2**f) * 2**31)
        for x in range(int(0.6 * 2**f), int(0.72 * 2**f), 997)
    )
    assert 3100 < worst <= qm.TANH_MAX_ERROR_LSB


@given(st.integers(0, qm.INT32_MAX), st.integers(TANH_STEP_BITS, 31))
def test_tanh_q_exact_interpolation_rule(x_q: int, f: int) -> None:
    # The integer rule C reproduces: y0 + floor((y1 - y0) · frac / 2^s + 1/2), s = f - 8.
    s = f - TANH_STEP_BITS
    i = x_q >> s
    if i >= TANH_N:
        assert qm.tanh_q(x_q, f) == qm.INT32_MAX
        return
    y0, y1 = TANH_TABLE_Q31[i], TANH_TABLE_Q31[i + 1]
    frac = Fraction(x_q - (i << s), 2**s)
    assert qm.tanh_q(x_q, f) == y0 + math.floor((y1 - y0) * frac + Fraction(1, 2))


@given(st.integers(qm.INT32_MIN + 1, qm.INT32_MAX), st.integers(0, 31))
def test_tanh_q_is_exactly_odd(x_q: int, f: int) -> None:
    assert qm.tanh_q(-x_q, f) == -qm.tanh_q(x_q, f)


@given(st.integers(0, qm.INT32_MAX - 1), st.integers(0, 31))
def test_tanh_q_is_monotone(x_q: int, f: int) -> None:
    assert qm.tanh_q(x_q + 1, f) >= qm.tanh_q(x_q, f)


def test_tanh_q_saturates_beyond_table() -> None:
    for f in (0, 3, 8, 20, 27):
        big = min(qm.INT32_MAX, TANH_X_MAX << f)
        assert qm.tanh_q(big, f) == qm.INT32_MAX
        assert qm.tanh_q(-big, f) == -qm.INT32_MAX
    assert qm.tanh_q(qm.INT32_MIN, 0) == -qm.INT32_MAX
    assert abs(qm.tanh_q(qm.INT32_MAX, 31) - TANH_TABLE_Q31[256]) <= 1  # x = 1 - 2^-31
    assert qm.tanh_q(0, 22) == 0


def test_tanh_q_small_formats_hit_nodes() -> None:
    # f < 8: every representable x is a table node, returned as is.
    for f in range(TANH_STEP_BITS):
        for k in range(0, 12 << f):
            assert qm.tanh_q(k, f) == TANH_TABLE_Q31[k << (TANH_STEP_BITS - f)]


@pytest.mark.parametrize("f", [-1, 32])
def test_tanh_q_rejects_bad_format(f: int) -> None:
    with pytest.raises(QFormatError, match="frac_bits"):
        qm.tanh_q(1, f)
