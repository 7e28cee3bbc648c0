"""Sticky per-signal saturation counters (qmath.sat_clamp, count_event)."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from firmware_py.errors import QFormatError
from firmware_py.stm32 import qmath as qm

TAU_U_MAX = qm.to_q(4.0, 28)  # [N] in Q3.28, the τu bound of the controller
TAU_R_MAX = qm.to_q(0.5, 28)  # [N·m] in Q3.28


def test_new_sat_counters() -> None:
    assert qm.new_sat_counters(3) == [0, 0, 0]
    for bad in (0, -1, 2.0):
        with pytest.raises(QFormatError, match="n_signals"):
            qm.new_sat_counters(bad)  # type: ignore[arg-type]


@given(st.integers(-(2**40), 2**40), st.integers(-(2**31), 2**31), st.integers(0, 2**31))
def test_sat_clamp_clamps_and_counts_only_when_clamping(x: int, lo: int, width: int) -> None:
    hi = lo + width
    counters = qm.new_sat_counters(4)
    got = qm.sat_clamp(x, lo, hi, counters, 2)
    assert got == max(lo, min(hi, x))
    assert counters == [0, 0, int(got != x), 0]


def test_sat_clamp_controller_bounds() -> None:
    counters = qm.new_sat_counters(2)
    assert qm.sat_clamp(qm.to_q(5.0, 28), -TAU_U_MAX, TAU_U_MAX, counters, 0) == TAU_U_MAX
    assert qm.sat_clamp(qm.to_q(-0.7, 28), -TAU_R_MAX, TAU_R_MAX, counters, 1) == -TAU_R_MAX
    assert qm.sat_clamp(qm.to_q(0.2, 28), -TAU_R_MAX, TAU_R_MAX, counters, 1) == qm.to_q(0.2, 28)
    assert qm.sat_clamp(TAU_U_MAX, -TAU_U_MAX, TAU_U_MAX, counters, 0) == TAU_U_MAX  # at bound
    assert counters == [1, 1]


def test_counters_are_sticky_at_uint32_max() -> None:
    counters = [qm.UINT32_MAX - 2, 7]
    for _ in range(5):
        qm.sat_clamp(10, 0, 1, counters, 0)
    assert counters == [qm.UINT32_MAX, 7]
    qm.count_event(counters, 1)
    assert counters == [qm.UINT32_MAX, 8]


def test_bad_index_or_bounds_raise() -> None:
    counters = [0, 0]
    for bad in (-1, 2):
        with pytest.raises(QFormatError, match="index"):
            qm.sat_clamp(5, 0, 1, counters, bad)
        with pytest.raises(QFormatError, match="index"):
            qm.count_event(counters, bad)
    with pytest.raises(QFormatError, match="lo"):
        qm.sat_clamp(0, 1, -1, counters, 0)
    assert counters == [0, 0]


def test_in_range_value_is_not_checked_or_counted() -> None:
    # Fast path: no counting and no index use when nothing clamps (C: two compares).
    counters: list[int] = []
    assert qm.sat_clamp(3, 0, 5, counters, 0) == 3
