"""The reversal hold of the allocation (allocate_step, allocate_step_q) and its capacity.

While heave is short and the last allocation was on the lower branch (|τu| + |m| ≤ 2hc),
stage 3 keeps surge on the lower branch for up to ``reversal_hold_ticks`` ticks instead of
jumping to the upper branch (a two-jet reversal); the way down is never held; without the
hold's condition the step is the memoryless allocation.
"""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from firmware_py.errors import ParameterError
from firmware_py.stm32.allocation import (
    REVERSAL_HOLD_TICKS,
    TELEMETRY_BISECT_STEPS,
    AllocParams,
    BranchState,
    allocate,
    allocate_q,
    allocate_step,
    allocate_step_q,
    capacity,
    heave_capacity,
    pair_heave_capacity,
    quantize_params,
)
from firmware_py.stm32.qmath import from_q, to_q

P = AllocParams()
Q = quantize_params(P)
FF, MF = Q.force_frac_bits, Q.moment_frac_bits
HC = P.h_corner
T = P.tan_limit
LOWER = BranchState()
UPPER = BranchState(upper=True)
# The spiral's disturbance peak at β = 5: the surge loop asks 3.47 N of braking, heave 2.57 N.
PEAK = (-3.47, -2.57, 0.0)

taus = (
    st.floats(-4.0, 4.0, allow_nan=False),
    st.floats(-4.0, 4.0, allow_nan=False),
    st.floats(-0.5, 0.5, allow_nan=False),
)
states = st.builds(BranchState, st.booleans(), st.integers(0, REVERSAL_HOLD_TICKS))


def test_memoryless_allocation_jumps_to_the_upper_branch_at_the_spiral_peak() -> None:
    a = allocate(*PEAK)
    assert abs(a.achieved.tau_u) == pytest.approx(4 * HC)  # two jets reversed: 3.29 N braking
    assert a.achieved.tau_w == pytest.approx(-2 * P.thrust_max_n, abs=1e-6)


def test_hold_keeps_the_lower_branch_and_its_best_heave() -> None:
    state, a = allocate_step(LOWER, *PEAK)
    assert abs(a.achieved.tau_u) <= 2 * HC  # no reversal
    assert a.achieved.tau_w == pytest.approx(-2 * P.thrust_max_n, abs=1e-9)  # H(0) = 1.9 N
    assert a.sat_surge and a.sat_heave
    assert state == BranchState(upper=False, held_ticks=1)


def test_hold_releases_after_its_ticks_and_the_count_saturates() -> None:
    p = AllocParams(reversal_hold_ticks=3)
    state = LOWER
    for k in range(3):
        state, a = allocate_step(state, *PEAK, p)
        assert abs(a.achieved.tau_u) <= 2 * HC, k
    assert state.held_ticks == 3
    state, a = allocate_step(state, *PEAK, p)  # 4th tick: the upper branch is allowed
    assert a == allocate(*PEAK, p) and state == UPPER


def test_count_restarts_when_the_contest_ends() -> None:
    state, _ = allocate_step(BranchState(False, 7), 0.5, -1.0, 0.0)  # feasible command
    assert state == LOWER
    state, _ = allocate_step(BranchState(False, 7), -1.0, -2.5, 0.0)  # short, on the lower
    assert state == LOWER  # branch: nothing beyond it was asked


def test_way_down_is_never_held() -> None:
    # On the upper branch with heave short: heave first, surge drops to the lower branch.
    state, a = allocate_step(UPPER, -2.5, -2.5, 0.0)
    assert a == allocate(-2.5, -2.5, 0.0)
    assert abs(a.achieved.tau_u) < 2 * HC and not state.upper


def test_lower_branch_end_gives_the_heave_when_it_can() -> None:
    # |τu| = 2.5 N (upper branch) is 1.44 N of heave; 0.9 N is below H(2hc) = 0.95 N, but
    # 1.5 N is not: held on the lower branch, surge is clamped to its end 2hc only.
    _, a = allocate_step(LOWER, 2.5, -0.9, 0.0)
    assert not a.sat_surge and a.achieved.tau_u == pytest.approx(2.5)  # feasible at 2.5 N
    _, b = allocate_step(LOWER, 2.5, 1.5, 0.0)
    assert b.achieved.tau_w == pytest.approx(1.5, abs=1e-9)
    assert b.achieved.tau_u == pytest.approx((4 * HC - 1.5 / T), abs=1e-9)  # H = t(4hc - s)


def _lower_end(tr: float) -> tuple[float, float]:
    """Where the lower branch ends on the surge axis, and the heave it gives there."""
    mu = min(abs(tr) / P.lever_arm_m, 4 * P.thrust_max_n)
    s_lower = max(0.0, 2 * HC - mu)
    return s_lower, pair_heave_capacity(P, (mu - s_lower) / 2) + pair_heave_capacity(
        P, (mu + s_lower) / 2
    )


@settings(max_examples=400, deadline=None)
@given(*taus, states)
def test_step_is_the_memoryless_allocation_unless_the_hold_acts(
    tu: float, tw: float, tr: float, state: BranchState
) -> None:
    nxt, a = allocate_step(state, tu, tw, tr)
    base = allocate(tu, tw, tr)
    held = not state.upper and state.held_ticks < P.reversal_hold_ticks
    s_lower, h_lower = _lower_end(tr)
    m = abs(base.achieved.tau_r) / P.lever_arm_m
    contested = 0 < s_lower < abs(base.achieved.tau_u) - 1e-9 and abs(tw) > h_lower + 1e-9
    if not held or not contested:
        assert a == base
    elif a != base:  # held: surge on the lower branch, at no cost in heave
        assert abs(a.achieved.tau_u) + m <= 2 * HC + 1e-9
        assert abs(a.achieved.tau_w) >= abs(base.achieved.tau_w) - 2e-6
        assert abs(a.achieved.tau_w) <= abs(tw) + 1e-9 and a.sat_surge
    h = heave_capacity(tu, tr)
    if h is not None and abs(tw) < h - 1e-9 and a == base:  # feasible and not held: exact
        assert not (a.sat_surge or a.sat_heave or a.sat_yaw)
    reach = abs(a.achieved.tau_u) + m
    if abs(reach - 2 * HC) > 1e-9:  # the branch of the achieved τ (away from their border)
        assert nxt.upper == (reach > 2 * HC)


@settings(max_examples=300, deadline=None)
@given(*taus, states)
def test_fixed_point_step_takes_the_float_step_s_decisions(
    tu: float, tw: float, tr: float, state: BranchState
) -> None:
    want_state, want = allocate_step(state, tu, tw, tr)
    got_state, got = allocate_step_q(Q, state, to_q(tu, FF), to_q(tw, FF), to_q(tr, MF))
    plain = allocate_q(Q, to_q(tu, FF), to_q(tw, FF), to_q(tr, MF))
    # a decision near a branch threshold may go either way by a few LSB: skip those
    s_lower, h_lower = _lower_end(tr)
    near = (
        abs(abs(want.achieved.tau_u) - s_lower),
        abs(abs(allocate(tu, tw, tr).achieved.tau_u) - s_lower),
        abs(abs(tw) - h_lower),
        abs(abs(tw) - (heave_capacity(tu, tr) or 0.0)),
    )
    if min(near) < 1e-4:
        return
    assert got_state == want_state
    assert from_q(got.tau_u_q, FF) == pytest.approx(want.achieved.tau_u, abs=2e-4)
    assert from_q(got.tau_w_q, FF) == pytest.approx(want.achieved.tau_w, abs=2e-4)
    if state.upper or state.held_ticks >= REVERSAL_HOLD_TICKS:
        assert got == plain  # no hold: the memoryless fixed-point allocation, bit for bit


@settings(max_examples=300, deadline=None)
@given(*taus, states)
def test_capacity_bounds_what_the_allocation_gives(
    tu: float, tw: float, tr: float, state: BranchState
) -> None:
    cap = capacity(tu, tw, tr, P, state)
    _, a = allocate_step(state, tu, tw, tr)
    res = 3.8 * 2.0**-TELEMETRY_BISECT_STEPS  # [N] the telemetry's bisection resolution
    assert cap.tau_r == pytest.approx(4 * P.thrust_max_n * P.lever_arm_m)
    assert abs(a.achieved.tau_w) <= cap.tau_w + res
    if abs(tw) > cap.tau_w + res:  # beyond reach: heave first gives all of it
        assert abs(a.achieved.tau_w) == pytest.approx(cap.tau_w, abs=res)
    assert abs(a.achieved.tau_u) <= cap.tau_u + res


def test_capacity_at_the_spiral_peak() -> None:
    # Held on the lower branch the surge capacity is what 1.9 N of heave leaves: none.
    held = capacity(*PEAK, P, LOWER)
    assert held.tau_w == pytest.approx(1.9, abs=1e-9) and held.tau_u == pytest.approx(0.0)
    free = capacity(*PEAK, P, None)  # memoryless: the upper branch's 3.3 N of braking
    assert free.tau_u == pytest.approx(4 * HC, abs=1e-6)
    surge_first = capacity(*PEAK, AllocParams(heave_over_surge=False))
    assert surge_first.tau_u == pytest.approx(3.8) and surge_first.tau_w < held.tau_w


@pytest.mark.parametrize("bad", [-1, 3001, 1.5, True, None])
def test_reversal_hold_ticks_is_checked(bad: object) -> None:
    with pytest.raises(ParameterError, match="reversal_hold_ticks"):
        AllocParams(reversal_hold_ticks=bad)  # type: ignore[arg-type]


def test_hold_off_is_the_memoryless_allocation() -> None:
    p = AllocParams(reversal_hold_ticks=0)
    state, a = allocate_step(LOWER, *PEAK, p)
    assert a == allocate(*PEAK, p) and state.upper
    assert math.isclose(abs(a.achieved.tau_u), abs(allocate(*PEAK).achieved.tau_u))
