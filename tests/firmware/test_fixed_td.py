"""The fixed-point TD and fhan against the float golden model, within derived bounds."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from firmware_py.reference.params import ControllerParams
from firmware_py.reference.td import TdState, fhan, td_step
from firmware_py.stm32.binding import Err, ErrorModel, params_q
from firmware_py.stm32.qformats import DOT_FRAC, N_SAT, VEL_FRAC, Sat
from firmware_py.stm32.qmath import INT32_MAX, INT32_MIN
from firmware_py.stm32.td_q import TdStateQ, fhan_q, td_init_q, td_step_q

PARAMS = ControllerParams()
PQ = params_q(PARAMS)
MODEL = ErrorModel(PARAMS)
V, D = 1 << VEL_FRAC, 1 << DOT_FRAC
TDS = {"u_d": (PQ.td_u, PARAMS.td_u), "r_d": (PQ.td_r, PARAMS.td_r)}

x1_q = st.integers(-8 * V, 8 * V)  # |v1 − v| ≤ 8 m/s (rad/s), Q5.26
x2_q = st.integers(-64 * D, 64 * D)  # |v2| ≤ 64 /s², Q10.21
near_q = st.integers(-V // 8, V // 8)  # the linear zone around the origin
names = st.sampled_from(sorted(TDS))


def _check_fhan(name: str, x1: int, x2: int) -> None:
    pq, tp = TDS[name]
    cnt = [0] * N_SAT
    got = fhan_q(pq, x1, x2, cnt, pq.sat_index + 2) / D
    x1f, x2f = x1 / V, x2 / D
    want = fhan(x1f, x2f, tp.R, tp.h0)
    bound = MODEL.fhan_arith(name, abs(x1f), abs(x2f))
    assert abs(got - want) <= bound, (x1f, x2f, got, want, bound)
    assert cnt == [0] * N_SAT


@settings(max_examples=400, deadline=None)
@given(names, x1_q, x2_q)
def test_fhan_matches_float_over_its_range(name: str, x1: int, x2: int) -> None:
    _check_fhan(name, x1, x2)


@settings(max_examples=300, deadline=None)
@given(names, near_q, st.integers(-D, D))
def test_fhan_matches_float_near_the_branch_switches(name: str, x1: int, x2: int) -> None:
    _check_fhan(name, x1, x2)


def test_fhan_error_bound_is_a_few_lsb_not_vacuous() -> None:
    # The derived bound is tens of LSB of Q10.21, far below the signal (R = 10).
    for name in TDS:
        b = MODEL.fhan_arith(name, 8.0, 64.0)
        assert 1.0 / D < b < 200.0 / D


@pytest.mark.parametrize("name", sorted(TDS))
def test_fhan_saturates_exactly_at_plus_minus_r(name: str) -> None:
    pq, _ = TDS[name]
    cnt = [0] * N_SAT
    assert fhan_q(pq, -8 * V, 0, cnt, 0) == pq.r_q  # far below: full positive push
    assert fhan_q(pq, 8 * V, 0, cnt, 0) == -pq.r_q
    assert fhan_q(pq, 0, 0, cnt, 0) == 0


@settings(max_examples=200, deadline=None)
@given(names, st.integers(-4 * V, 4 * V), st.integers(-20 * D, 20 * D), st.integers(-4 * V, 4 * V))
def test_td_step_matches_float_within_the_derived_bound(
    name: str, v1: int, v2: int, v: int
) -> None:
    pq, tp = TDS[name]
    cnt = [0] * N_SAT
    got = td_step_q(pq, TdStateQ(v1, v2), v, cnt)
    want = td_step(tp, TdState(v1 / V, v2 / D), v / V)
    e1, e2 = MODEL.td_bound(name, TdState(v1 / V, v2 / D), Err(v / V, 0.0), first=False)
    assert abs(got.v1 / V - want.v1) <= e1.e
    assert abs(got.v2 / D - want.v2) <= e2.e
    assert cnt == [0] * N_SAT


def test_td_start_up_tracks_with_zero_derivative() -> None:
    pq, _ = TDS["u_d"]
    cnt = [0] * N_SAT
    s = td_step_q(pq, td_init_q(V // 2), V // 2, cnt)
    assert s == TdStateQ(V // 2, 0)  # on its input, at rest: nothing moves


def test_td_argument_overflow_is_clamped_and_counted_never_wrapped() -> None:
    pq, _ = TDS["r_d"]
    cnt = [0] * N_SAT
    s = td_step_q(pq, TdStateQ(INT32_MAX, 0), INT32_MIN, cnt)
    assert cnt[Sat.TD_R_FH] >= 1
    assert s.v2 < 0  # pushed down toward v, not wrapped into a positive push
    assert INT32_MIN <= s.v1 <= INT32_MAX


def test_td_state_saturates_at_the_format_edge() -> None:
    pq, _ = TDS["u_d"]
    cnt = [0] * N_SAT
    s = td_step_q(pq, TdStateQ(INT32_MAX - 10, INT32_MAX), INT32_MAX, cnt)
    assert s.v1 == INT32_MAX
    assert cnt[Sat.TD_U_V1] == 2  # clamped in each of the two TD steps of the tick
