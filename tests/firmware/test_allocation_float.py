"""Float golden allocation: τ = B(γ)F of its own outputs, limits, exactness inside the
feasible set, the pair-capacity lemma against a brute-force search."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from firmware_py.errors import ParameterError
from firmware_py.stm32.allocation import (
    AllocParams,
    allocate,
    heave_capacity,
    pair_heave_capacity,
)
from sim_plant.actuators import thrust_geometry

P = AllocParams()
FM = P.thrust_max_n
T = math.tan(math.pi / 6)
HC = FM * math.cos(math.pi / 6)
EXACT = 1e-12  # [N] float64 rounding of a few sums and products of O(1) numbers

tau_u_s = st.floats(-4.0, 4.0, allow_nan=False)
tau_w_s = st.floats(-4.0, 4.0, allow_nan=False)
tau_r_s = st.floats(-0.5, 0.5, allow_nan=False)


def _check_limits_and_geometry(tu: float, tw: float, tr: float) -> None:
    a = allocate(tu, tw, tr)
    assert all(abs(f) <= FM + EXACT for f in a.F)
    assert all(abs(g) <= math.pi / 6 + EXACT for g in a.gamma)
    got = thrust_geometry(a.F, a.gamma, P.lever_arm_m)
    want = (a.achieved.tau_u, a.achieved.tau_w, a.achieved.tau_r)
    assert got == pytest.approx(want, abs=EXACT)


@settings(max_examples=400, deadline=None)
@given(tau_u_s, tau_w_s, tau_r_s)
def test_outputs_within_limits_and_achieved_is_geometry(tu: float, tw: float, tr: float) -> None:
    _check_limits_and_geometry(tu, tw, tr)


@settings(max_examples=300, deadline=None)
@given(
    st.floats(-3.8, 3.8, allow_nan=False),
    st.floats(0.0, 1.0, allow_nan=False),
    st.floats(-0.47, 0.47, allow_nan=False),
)
def test_feasible_commands_are_achieved_exactly(tu: float, frac: float, tr: float) -> None:
    cap = heave_capacity(tu, tr)
    if cap is None:  # horizontal budget |τu| + |τr|/l ≤ 3.8 N exceeded
        return
    tw = -frac * cap  # anywhere inside the capacity, boundary included
    a = allocate(tu, tw, tr)
    assert not a.saturated
    assert (a.achieved.tau_u, a.achieved.tau_w, a.achieved.tau_r) == pytest.approx(
        (tu, tw, tr), abs=EXACT
    )


def test_zero_command_is_all_zero() -> None:
    a = allocate(0.0, 0.0, 0.0)
    assert a.F == (0.0,) * 4 and a.gamma == (0.0,) * 4 and not a.saturated


def test_pure_surge_uses_level_jets_and_no_internal_fight() -> None:
    # No heave asked: common mode n = 0, each jet carries a quarter of τu, γ = 0.
    a = allocate(2.0, 0.0, 0.0)
    np.testing.assert_allclose(a.F, (-0.5, 0.5, 0.5, -0.5), rtol=0, atol=EXACT)
    assert a.gamma == pytest.approx((0.0,) * 4)


def test_hover_heave_uses_the_null_space() -> None:
    # τu = τr = 0, τw = -1.9 N: each pair pushes both jets the same way (h1 = h2 = hc),
    # so surge and yaw cancel while all four jets tilt by 30°.
    a = allocate(0.0, -1.9, 0.0)
    assert not a.saturated
    np.testing.assert_allclose(a.F, (FM,) * 4, rtol=0, atol=EXACT)
    assert a.gamma == pytest.approx((math.pi / 6,) * 4, abs=1e-12)


def test_full_surge_and_full_heave_together() -> None:
    # The capacity's second maximum: |τu| = 4 hc with all jets at Fm, tilted 30°.
    a = allocate(4 * HC, -1.9, 0.0)
    assert not a.saturated
    assert a.achieved.tau_u == pytest.approx(4 * HC, abs=EXACT)
    assert a.achieved.tau_w == pytest.approx(-1.9, abs=EXACT)
    assert all(abs(abs(f) - FM) < 1e-12 for f in a.F)


def test_yaw_alone_and_its_limit() -> None:
    a = allocate(0.0, 0.0, 0.3)
    assert a.achieved.tau_r == pytest.approx(0.3, abs=EXACT) and not a.saturated
    b = allocate(0.0, 0.0, 0.5)  # beyond 4 Fm l = 0.475 N·m
    assert b.sat_yaw and not b.sat_surge and not b.sat_heave
    assert b.achieved.tau_r == pytest.approx(4 * FM * P.lever_arm_m, abs=EXACT)


def _vmax(h: np.ndarray) -> np.ndarray:
    """Largest |v| of one jet with horizontal part h: tilt limit or thrust circle."""
    h = np.abs(h)
    return np.where(h <= FM, np.minimum(T * h, np.sqrt(np.maximum(FM * FM - h * h, 0.0))), -np.inf)


def _brute_pair(a: float, n_grid: int = 20001) -> float:
    """max over the null-space component n of the two jets' heave, by grid search."""
    n = np.linspace(-FM, FM, n_grid)
    return float(np.max(_vmax(a / 2 + n) + _vmax(n - a / 2)))


@pytest.mark.parametrize("a", np.linspace(0.0, 2 * FM - 1e-9, 61).tolist())
def test_pair_capacity_lemma_against_brute_force(a: float) -> None:
    # The closed form P(a) is the maximum over the pair's common mode n; the grid step
    # 2 Fm / 20000 changes |h| by ≤ 9.5e-5 N and the heave by ≤ √3 · that.
    got = pair_heave_capacity(P, a)
    brute = _brute_pair(a)
    assert got >= brute - 1e-12
    assert got <= brute + 2e-4


def test_capacity_shape() -> None:
    assert pair_heave_capacity(P, 0.0) == pytest.approx(FM)
    assert pair_heave_capacity(P, HC) == pytest.approx(FM / 2)  # the dip
    assert pair_heave_capacity(P, 2 * HC) == pytest.approx(FM)
    assert pair_heave_capacity(P, 2 * FM) == 0.0
    assert heave_capacity(0.0, 0.0) == pytest.approx(2 * FM)
    assert heave_capacity(2 * HC, 0.0) == pytest.approx(FM)
    assert heave_capacity(4 * HC, 0.0) == pytest.approx(2 * FM)
    assert heave_capacity(3.0, 0.2) is None  # |τu| + |τr|/l = 4.6 > 3.8 N


@pytest.mark.parametrize(
    ("args", "name"),
    [
        ((math.nan, 0.0, 0.0), "tau_u"),
        ((0.0, math.inf, 0.0), "tau_w"),
        ((0.0, 0.0, True), "tau_r"),
    ],
)
def test_non_finite_input_is_refused(args: tuple[float, float, float], name: str) -> None:
    with pytest.raises(ParameterError, match=name):
        allocate(*args)


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"thrust_max_n": 0.0}, "thrust_max_n"),
        ({"ankle_limit_rad": math.pi / 3}, "ankle_limit_rad"),
        ({"lever_arm_m": 1.5}, "lever_arm_m"),
        ({"lever_arm_m": math.nan}, "lever_arm_m"),
        ({"heave_slack_n": -0.01}, "heave_slack_n"),
        ({"heave_over_surge": 1}, "heave_over_surge"),
    ],
)
def test_bad_params_are_refused(kwargs: dict[str, object], name: str) -> None:
    with pytest.raises(ParameterError, match=name):
        AllocParams(**kwargs)  # type: ignore[arg-type]


def test_other_geometry_parameters() -> None:
    # The algorithm is general in Fm, γmax and l: check B(γ)F and exactness on another set.
    p = AllocParams(thrust_max_n=1.5, ankle_limit_rad=math.pi / 4, lever_arm_m=0.2)
    rng = np.random.default_rng(7)
    for tu, tw, tr in rng.uniform([-6, -6, -1.2], [6, 6, 1.2], size=(300, 3)):
        a = allocate(float(tu), float(tw), float(tr), p)
        got = thrust_geometry(a.F, a.gamma, p.lever_arm_m)
        want = (a.achieved.tau_u, a.achieved.tau_w, a.achieved.tau_r)
        assert got == pytest.approx(want, abs=EXACT)
        assert max(abs(f) for f in a.F) <= 1.5 + EXACT
        assert max(abs(g) for g in a.gamma) <= math.pi / 4 + EXACT
        if not a.saturated:
            assert (a.achieved.tau_u, a.achieved.tau_w, a.achieved.tau_r) == pytest.approx(
                (tu, tw, tr), abs=EXACT
            )
