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


def _capacity(m: float, s: float) -> float:
    mu = abs(m)
    return pair_heave_capacity(P, (mu - s) / 2) + pair_heave_capacity(P, (mu + s) / 2)


def _scan(m: float, s1: float, n: int = 4001) -> tuple[np.ndarray, np.ndarray]:
    """Surge magnitudes s ∈ [0, s1] and the heave capacity H(s, |m|) there: a dense grid
    plus every kink of H (where a pair difference crosses 0, hc, 2hc), so that the grid's
    maximum is H's maximum (H is affine or monotone between kinks)."""
    mu = abs(m)
    kinks = [mu, mu + 2 * HC, mu - 2 * HC, mu + 4 * HC, mu - 4 * HC, 2 * HC - mu, 4 * HC - mu]
    s = np.union1d(np.linspace(0.0, s1, n), [k for k in kinks if 0.0 <= k <= s1])
    return s, np.array([_capacity(m, x) for x in s])


def _check_priority(tu: float, tw: float, tr: float, p: AllocParams = P) -> None:
    a = allocate(tu, tw, tr, p)
    eps = p.heave_slack_n
    m_cmd = tr / L
    m = min(max(m_cmd, -4 * FM), 4 * FM)
    u1 = min(max(tu, -(4 * FM - abs(m))), 4 * FM - abs(m))
    # 1. yaw: as close to the command as the horizontal budget allows
    assert a.achieved.tau_r == pytest.approx(m * L, abs=TOL)
    assert a.sat_yaw == (abs(m_cmd) > 4 * FM)
    # surge lies between 0 and the (budget-clamped) command: reduced, never amplified
    ua, wa = a.achieved.tau_u, a.achieved.tau_w
    assert abs(ua) <= abs(u1) + TOL and ua * u1 >= -TOL
    assert abs(wa) <= abs(tw) + TOL and wa * tw >= -TOL  # heave: never more, same sign
    s, h = _scan(m, abs(u1))
    h1 = _capacity(m, abs(u1))
    best = min(abs(tw), float(h.max()))  # the most heave the segment can give
    kept = abs(ua) >= abs(u1) - TOL
    if abs(tw) <= h1:  # feasible: exact
        assert kept and abs(wa) == pytest.approx(abs(tw), abs=TOL)
    elif h1 > best - eps + TOL:  # 2. within the slack at the commanded surge: keep surge
        assert kept and abs(wa) == pytest.approx(h1, abs=TOL)
    elif h1 < best - eps - TOL:  # 2. otherwise heave gets best - ε, and surge gives way
        # surge gives way; for a heave of h it gives up about h²/(2 Fm), which is below
        # TOL (so counted as "kept") when h < sqrt(2 Fm TOL) ≈ 6e-5 N
        below_tol = (best - eps) ** 2 / (2 * FM) <= TOL
        assert (below_tol or not kept) and abs(wa) == pytest.approx(best - eps, abs=TOL)
    # 3. surge: no admissible point closer to the command reaches the achieved heave
    closer = s > abs(ua) + TOL
    assert not np.any(h[closer] > abs(wa) + TOL)
    # flags: set exactly when the signal was reduced (up to rounding of the achieved τ)
    assert a.sat_heave or abs(wa - tw) <= TOL
    assert not a.sat_heave or abs(wa) < abs(tw)
    assert a.sat_surge or abs(ua - tu) <= TOL
    assert not a.sat_surge or abs(ua) < abs(tu)


STRICT = AllocParams(heave_slack_n=0.0)  # the default order: strictly lexicographic
SLACK = AllocParams(heave_slack_n=0.05)  # heave may fall 0.05 N short before surge gives way
taus = (
    st.floats(-4.0, 4.0, allow_nan=False),
    st.floats(-4.0, 4.0, allow_nan=False),
    st.floats(-0.5, 0.5, allow_nan=False),
)


@settings(max_examples=200, deadline=None)
@given(*taus, st.sampled_from([SLACK, STRICT]))
def test_lexicographic_priority_over_the_tau_box(
    tu: float, tw: float, tr: float, p: AllocParams
) -> None:
    _check_priority(tu, tw, tr, p)


@settings(max_examples=200, deadline=None)
@given(
    st.floats(-4.0, 4.0, allow_nan=False),
    st.floats(1.0, 2.2, allow_nan=False),
    st.sampled_from([-1.0, 1.0]),
    st.floats(-0.03, 0.03, allow_nan=False),
    st.sampled_from([SLACK, STRICT]),
)
def test_priority_where_it_matters_strong_heave_small_yaw(
    tu: float, w: float, sign: float, tr: float, p: AllocParams
) -> None:
    # The spiral's and raster's regime: |τw| near the 1.9 N capacity, |τr| ≪ 0.475 N·m.
    _check_priority(tu, sign * w, tr, p)


def test_heave_beats_surge_on_the_lower_branch() -> None:
    # τu = 1 N, τw = -1.5 N: H(1) = 1.9 - t < 1.5, so surge drops to (1.9 - V*)/t with
    # V* = 1.5 N strictly (the default), 1.45 N with a 0.05 N slack.
    assert P == STRICT
    for p, v in ((STRICT, 1.5), (SLACK, 1.45)):
        a = allocate(1.0, -1.5, 0.0, p)
        assert a.sat_surge and not a.sat_yaw and a.sat_heave == (v < 1.5)
        assert a.achieved.tau_w == pytest.approx(-v, abs=1e-12)
        assert a.achieved.tau_u == pytest.approx((2 * FM - v) / T, abs=1e-12)


def test_slack_keeps_newtons_of_surge_for_millinewtons_of_heave() -> None:
    # τu = 3.27 N on the upper branch, τw 3 mN above H(3.27) = 1.888 N (the raster's
    # t ≈ 110 s): strictly, surge would fall to 0.02 N; with the slack it is kept.
    h1 = 3.27 * T
    strict = allocate(3.27, h1 + 0.003, 0.0, STRICT)
    assert strict.achieved.tau_u < 0.02
    a = allocate(3.27, h1 + 0.003, 0.0, SLACK)
    assert a.achieved.tau_u == 3.27 and a.sat_heave and not a.sat_surge
    assert a.achieved.tau_w == pytest.approx(h1, abs=1e-12)


def test_slack_switch_is_continuous_at_its_threshold() -> None:
    # Surge is given up from V = H(s1) + ε on, continuously (lower branch, s1 < 2hc).
    h1 = _capacity(0.0, 1.0)
    before = allocate(1.0, -(h1 + 0.05 - 1e-9), 0.0, SLACK)
    after = allocate(1.0, -(h1 + 0.05 + 1e-9), 0.0, SLACK)
    assert before.achieved.tau_u == pytest.approx(1.0, abs=1e-12) and not before.sat_surge
    assert after.achieved.tau_u == pytest.approx(1.0, abs=1e-8) and after.sat_surge


def test_surge_is_never_amplified_to_reach_heave() -> None:
    # τu = 2 N, τw = -1.9 N: 1.9 N of heave also exists at |τu| = 4hc = 3.29 N, but surge
    # is only given up, so the allocator goes toward τu = 0 instead.
    a = allocate(2.0, -1.9, 0.0, STRICT)
    assert a.achieved.tau_u == pytest.approx(0.0, abs=1e-12)
    assert a.achieved.tau_w == pytest.approx(-1.9, abs=1e-12)
    b = allocate(2.0, -1.9, 0.0, SLACK)
    assert b.achieved.tau_u == pytest.approx(0.05 / T, abs=1e-12)  # H = 1.85 N there


def test_upper_branch_is_kept_when_it_is_on_the_segment() -> None:
    # τu = 3.5 N, τw = +1.85 N: H(3.5) = 1.48 N, but the circle-limited piece above 4hc
    # reaches V* = 1.80 N at s = 2 sqrt(Fm² - 0.9²) ... closer than the lower branch.
    a = allocate(3.5, 1.85, 0.0, SLACK)
    assert a.sat_surge and a.sat_heave
    assert a.achieved.tau_w == pytest.approx(1.80, abs=1e-12)
    assert a.achieved.tau_u == pytest.approx(2 * math.sqrt(4 * FM**2 - 1.8**2 / 4), abs=1e-9)
    assert 4 * HC < a.achieved.tau_u < 3.5


def test_heave_saturates_at_the_best_capacity() -> None:
    a = allocate(0.5, 3.0, 0.0, STRICT)
    assert a.sat_heave and a.sat_surge
    assert a.achieved.tau_w == pytest.approx(2 * FM, abs=1e-12)
    assert a.achieved.tau_u == pytest.approx(0.0, abs=1e-12)
    b = allocate(0.5, 3.0, 0.0, SLACK)  # the slack is measured from the best capacity too
    assert b.achieved.tau_w == pytest.approx(2 * FM - 0.05, abs=1e-12)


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
    a = allocate(-2.6, -2.0, tr, STRICT)
    _, h = _scan(0.83, 2.6)
    assert a.sat_heave
    assert abs(a.achieved.tau_w) == pytest.approx(h.max(), abs=1e-9)
    assert a.achieved.tau_u == pytest.approx(-(4 * HC - 0.83), abs=1e-9)


@settings(max_examples=150, deadline=None)
@given(
    st.floats(-4.0, 4.0, allow_nan=False),
    st.floats(-4.0, 4.0, allow_nan=False),
    st.floats(-0.5, 0.5, allow_nan=False),
)
def test_surge_first_alternative_keeps_surge_and_clamps_heave(
    tu: float, tw: float, tr: float
) -> None:
    p = AllocParams(heave_over_surge=False)
    a = allocate(tu, tw, tr, p)
    m = min(max(tr / L, -4 * FM), 4 * FM)
    u1 = min(max(tu, -(4 * FM - abs(m))), 4 * FM - abs(m))
    assert a.achieved.tau_u == pytest.approx(u1, abs=TOL)
    assert a.achieved.tau_r == pytest.approx(m * L, abs=TOL)
    cap = _capacity(m, abs(u1))
    assert abs(a.achieved.tau_w) == pytest.approx(min(abs(tw), cap), abs=TOL)
    assert a.sat_heave == (abs(tw) > cap + 1e-12)
    # and it agrees with the default order whenever nothing has to be traded
    b = allocate(tu, tw, tr)
    if not b.sat_surge and not b.sat_heave:
        assert a.achieved == b.achieved
