"""Priority of the allocation when τ is out of reach: yaw, then heave, then surge.

Lexicographic optimality is checked against a dense scan of the admissible surge segment
(surge between 0 and its command): no point gives more heave, and no point closer to the
surge command gives the achieved heave.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from firmware_py.stm32.allocation import AllocParams, allocate, pair_heave_capacity

P = AllocParams()
FM = P.thrust_max_n
L = P.lever_arm_m
T = math.tan(math.pi / 6)
HC = FM * math.cos(math.pi / 6)
TOL = 1e-9  # [N] float rounding of the closed forms (the scan uses the same P(a))


def _scan(m: float, s1: float, n: int = 4001) -> tuple[np.ndarray, np.ndarray]:
    """Surge magnitudes s ∈ [0, s1] and the heave capacity H(s, |m|) there."""
    s = np.linspace(0.0, s1, n)
    mu = abs(m)
    h = np.array([pair_heave_capacity(P, (mu - x) / 2) + pair_heave_capacity(P, (mu + x) / 2)
                  for x in s])  # fmt: skip
    return s, h


def _check_priority(tu: float, tw: float, tr: float) -> None:
    a = allocate(tu, tw, tr)
    m_cmd = tr / L
    m = min(max(m_cmd, -4 * FM), 4 * FM)
    u1 = min(max(tu, -(4 * FM - abs(m))), 4 * FM - abs(m))
    # 1. yaw: as close to the command as the horizontal budget allows
    assert a.achieved.tau_r == pytest.approx(m * L, abs=TOL)
    assert a.sat_yaw == (abs(m_cmd) > 4 * FM)
    # surge lies between 0 and the (budget-clamped) command: reduced, never amplified
    ua = a.achieved.tau_u
    assert abs(ua) <= abs(u1) + TOL and ua * u1 >= -TOL
    # heave never exceeds the command and keeps its sign
    wa = a.achieved.tau_w
    assert abs(wa) <= abs(tw) + TOL and wa * tw >= -TOL
    s, h = _scan(m, abs(u1))
    if abs(wa) < abs(tw) - TOL:  # 2. heave saturated: no admissible surge gives more
        assert a.sat_heave
        assert h.max() <= abs(wa) + 1e-6  # scan grid may miss the exact peak: ≤ grid slope
    # 3. surge: no admissible point closer to the command reaches the achieved heave
    closer = s > abs(ua) + TOL
    assert not np.any(h[closer] > abs(wa) + TOL)


@settings(max_examples=250, deadline=None)
@given(
    st.floats(-4.0, 4.0, allow_nan=False),
    st.floats(-4.0, 4.0, allow_nan=False),
    st.floats(-0.5, 0.5, allow_nan=False),
)
def test_lexicographic_priority_over_the_tau_box(tu: float, tw: float, tr: float) -> None:
    _check_priority(tu, tw, tr)


@settings(max_examples=250, deadline=None)
@given(
    st.floats(-4.0, 4.0, allow_nan=False),
    st.floats(1.0, 2.2, allow_nan=False),
    st.sampled_from([-1.0, 1.0]),
    st.floats(-0.03, 0.03, allow_nan=False),
)
def test_priority_where_it_matters_strong_heave_small_yaw(
    tu: float, w: float, sign: float, tr: float
) -> None:
    # The spiral's and raster's regime: |τw| near the 1.9 N capacity, |τr| ≪ 0.475 N·m.
    _check_priority(tu, sign * w, tr)


def test_heave_beats_surge_on_the_lower_branch() -> None:
    # τu = 1 N, τw = -1.5 N: H(1) = 1.9 - t < 1.5, so surge drops to (1.9 - 1.5)/t.
    a = allocate(1.0, -1.5, 0.0)
    assert a.sat_surge and not a.sat_heave and not a.sat_yaw
    assert a.achieved.tau_w == pytest.approx(-1.5, abs=1e-12)
    assert a.achieved.tau_u == pytest.approx((2 * FM - 1.5) / T, abs=1e-12)


def test_surge_is_never_amplified_to_reach_heave() -> None:
    # τu = 2 N, τw = -1.9 N: 1.9 N of heave also exists at |τu| = 4hc = 3.29 N, but surge
    # is only given up, so the allocator goes to τu = 0 instead.
    a = allocate(2.0, -1.9, 0.0)
    assert a.achieved.tau_u == pytest.approx(0.0, abs=1e-12)
    assert a.achieved.tau_w == pytest.approx(-1.9, abs=1e-12)


def test_upper_branch_is_kept_when_it_is_on_the_segment() -> None:
    # τu = 3.5 N, τw = +1.85 N: H(3.5) < 1.85 but H(3.29) = 1.9, and 3.29 is closer.
    a = allocate(3.5, 1.85, 0.0)
    assert a.sat_surge and not a.sat_heave
    assert 4 * HC - 0.1 < a.achieved.tau_u < 3.5
    assert a.achieved.tau_w == pytest.approx(1.85, abs=1e-12)


def test_heave_saturates_at_the_best_capacity() -> None:
    a = allocate(0.5, 3.0, 0.0)
    assert a.sat_heave and a.sat_surge
    assert a.achieved.tau_w == pytest.approx(2 * FM, abs=1e-12)
    assert a.achieved.tau_u == pytest.approx(0.0, abs=1e-12)


def test_yaw_beats_heave_and_surge() -> None:
    # |τr| = 0.475 N·m uses the whole horizontal budget: no surge and no heave remain.
    a = allocate(1.0, -1.0, 0.49)
    assert a.sat_yaw and a.sat_surge and a.sat_heave
    assert a.achieved.tau_r == pytest.approx(4 * FM * L, abs=1e-12)
    assert a.achieved.tau_u == pytest.approx(0.0, abs=1e-12)
    assert a.achieved.tau_w == pytest.approx(0.0, abs=1e-9)


def test_flat_capacity_piece_keeps_the_larger_surge() -> None:
    # With m = 0.83 N, H is flat for s ∈ [m, 2·2hc - m]: both ends reach the same heave,
    # the one closer to the surge command must win (not the float-rounded other end).
    tr = 0.83 * L
    a = allocate(-2.6, -2.0, tr)
    s, h = _scan(0.83, 4 * FM - 0.83)
    hmax = h[s <= 2.6 + 1e-12].max()
    assert a.sat_heave
    assert abs(a.achieved.tau_w) == pytest.approx(hmax, abs=1e-6)
    assert a.achieved.tau_u == pytest.approx(-(4 * HC - 0.83), abs=1e-9)
