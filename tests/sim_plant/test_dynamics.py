"""Dynamics and RK4: equilibria, rest, fast vs reference integrator, convergence order."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sim_plant.disturbances import ConstantCurrent, Eq48Disturbance, Sum
from sim_plant.dynamics import (
    ZERO_FORCING,
    PlantState,
    accelerations,
    derivative,
    integrate,
    make_forcing,
    rk4_generic,
    rk4_step,
    rk4_step_reference,
)
from sim_plant.errors import PlantInputError
from sim_plant.params import PlantParams

P = PlantParams()


def terminal_speed(lin: float, quad: float, gain: float, tau: float) -> float:
    """Root of lin·v + quad·v|v| + gain·τ = 0 (lin, quad ≤ 0, gain > 0), closed form."""
    push = gain * abs(tau)
    # quad v² + lin v + push = 0 for v ≥ 0 (the sign of v follows τ)
    v = (-lin - math.sqrt(lin * lin - 4.0 * quad * push)) / (2.0 * quad)
    return math.copysign(v, tau)


def run(
    state: PlantState, tau: tuple[float, float, float], seconds: float, h_s: float = 0.002
) -> PlantState:
    n = round(seconds / h_s)
    return integrate(P, state, [tau] * n, [ZERO_FORCING] * n, h_s)


@pytest.mark.parametrize("tau", [4.0, 0.7, -0.7, -4.0])
def test_terminal_surge_speed(tau: float) -> None:
    s = run(PlantState.at_rest(0, 0, 0, 0.3), (tau, 0.0, 0.0), 30.0)
    assert s.u == pytest.approx(terminal_speed(P.a1, P.a2, P.a3, tau), abs=1e-6)
    assert s.r == 0.0 and s.w == 0.0
    assert math.atan2(s.y, s.x) == pytest.approx(0.3 if tau > 0 else 0.3 - math.pi, abs=1e-12)


def test_full_surge_thrust_gives_one_metre_per_second() -> None:
    # a hand check of the nominal values: 2.4·4 = 1.92·1 + 7.68·1²
    assert terminal_speed(P.a1, P.a2, P.a3, 4.0) == pytest.approx(1.0, abs=1e-12)


@pytest.mark.parametrize("tau", [4.0, 1.2, -1.2, -4.0])
def test_terminal_heave_speed(tau: float) -> None:
    s = run(PlantState.at_rest(0, 0, -5, 0), (0.0, tau, 0.0), 30.0)
    assert s.w == pytest.approx(terminal_speed(P.c1, P.c2, P.c3, tau), abs=1e-6)
    assert s.u == 0.0 and s.x == 0.0


@pytest.mark.parametrize("tau", [0.5, 0.01, -0.01, -0.5])
def test_terminal_yaw_rate(tau: float) -> None:
    s = run(PlantState.at_rest(0, 0, 0, 0), (0.0, 0.0, tau), 30.0)
    assert s.r == pytest.approx(terminal_speed(P.b1, P.b2, P.b3, tau), abs=1e-6)


def test_no_input_no_disturbance_stays_exactly_at_rest() -> None:
    s0 = PlantState.at_rest(1.25, -1.5, -25.0, math.pi / 4)
    assert run(s0, (0.0, 0.0, 0.0), 20.0) == s0


def test_u_abs_u_damps_backwards_motion() -> None:
    # u² (the paper's print) would accelerate a robot moving backwards; u|u| slows it
    s = run(PlantState(0, 0, 0, 0, -0.4, -0.3, -0.2), (0.0, 0.0, 0.0), 5.0)
    assert abs(s.u) < 1e-3 and abs(s.r) < 1e-3 and abs(s.w) < 1e-3
    assert s.x < 0.0


def test_accelerations_follow_eq41() -> None:
    s = PlantState(0.0, 0.0, 0.0, 0.4, 0.3, -0.2, -0.1)
    du, dr, dw = accelerations(P, s, (1.0, -2.0, 0.01), (0.1, 0.2, 0.3))
    assert du == pytest.approx(P.a1 * 0.3 + P.a2 * 0.09 + P.a3 * 1.0 + 0.1, abs=1e-15)
    assert dr == pytest.approx(P.b1 * -0.2 - P.b2 * 0.04 + P.b3 * 0.01 + 0.2, abs=1e-13)
    assert dw == pytest.approx(P.c1 * -0.1 - P.c2 * 0.01 + P.c3 * -2.0 + 0.3, abs=1e-15)


def test_accelerations_with_current_damp_relative_velocity() -> None:
    # moving with the water: no damping at all
    s = PlantState(0.0, 0.0, 0.0, math.pi / 3, 0.5, 0.0, 0.2)
    v = (0.5 * math.cos(math.pi / 3), 0.5 * math.sin(math.pi / 3), 0.2)
    du, dr, dw = accelerations(P, s, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), v)
    assert du == pytest.approx(0.0, abs=1e-15) and dr == 0.0 and dw == 0.0


def test_derivative_kinematics() -> None:
    x = np.array([1.0, 2.0, 3.0, 0.7, 0.4, 0.1, -0.2])
    d = derivative(P, x, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    np.testing.assert_allclose(d[:4], [0.4 * math.cos(0.7), 0.4 * math.sin(0.7), -0.2, 0.1])


def test_rk4_generic_is_exact_for_a_cubic() -> None:
    # RK4 integrates ẋ = t³ exactly (the quadrature is Simpson's rule)
    out = rk4_generic(lambda t, x: np.array([t**3]), 1.0, np.array([0.0]), 0.5)
    assert out[0] == pytest.approx((1.5**4 - 1.0) / 4, rel=1e-15)


_f = st.floats(-3.0, 3.0, allow_nan=False)


@settings(max_examples=300, deadline=None)
@given(
    state=st.tuples(_f, _f, _f, st.floats(-50.0, 50.0), _f, _f, _f),
    tau=st.tuples(st.floats(-4, 4), st.floats(-4, 4), st.floats(-0.5, 0.5)),
    omega=st.tuples(*[st.floats(-5.0, 5.0)] * 9),
    current=st.tuples(*[st.floats(-0.5, 0.5)] * 3),
    h_s=st.sampled_from([0.0005, 0.002, 0.01]),
)
def test_fast_rk4_equals_generic_rk4(
    state: tuple[float, ...],
    tau: tuple[float, float, float],
    omega: tuple[float, ...],
    current: tuple[float, float, float],
    h_s: float,
) -> None:
    s = PlantState(*state)
    # with a current and in still water horizontally (the fast path skips the projection)
    for water in (current, (0.0, 0.0, current[2])):
        f = make_forcing((*omega, *water))
        fast = rk4_step(P, s, tau, f, h_s).as_array()
        ref = rk4_step_reference(P, s, tau, f, h_s).as_array()
        np.testing.assert_allclose(fast, ref, rtol=0.0, atol=1e-12)


def test_fast_rk4_equals_generic_rk4_over_a_long_run() -> None:
    dist = Sum(Eq48Disturbance(3.0), ConstantCurrent(0.1, -0.05, 0.02))
    h_us = 2000
    forcings = dist.forcing(0, h_us, 2000)
    s_fast = s_ref = PlantState(0.0, -1.5, 0.0, math.pi / 4, 0.1, 0.0, 0.0)
    tau = (1.5, -0.8, 0.004)
    for f in forcings:
        s_fast = rk4_step(P, s_fast, tau, f, h_us * 1e-6)
        s_ref = rk4_step_reference(P, s_ref, tau, f, h_us * 1e-6)
    np.testing.assert_allclose(s_fast.as_array(), s_ref.as_array(), rtol=0.0, atol=1e-12)
    # and integrate() over the list is the same as one substep at a time
    s_all = integrate(
        P,
        PlantState(0.0, -1.5, 0.0, math.pi / 4, 0.1, 0.0, 0.0),
        [tau] * 2000,
        forcings,
        h_us * 1e-6,
    )
    assert s_all == s_fast


def test_rk4_global_error_is_fourth_order() -> None:
    """Halving the substep divides the error by ~16 on a turning, disturbed run."""
    dist = Sum(Eq48Disturbance(1.0), ConstantCurrent(0.1, 0.05, 0.0))
    s0 = PlantState(0.0, -1.5, 0.0, 0.5, 0.3, 0.3, 0.2)
    tau = (2.0, 1.0, 0.01)  # keeps u, r, w away from 0 (where u|u| is not smooth)
    total_us = 10_000_000

    def final(h_us: int) -> np.ndarray:
        n = total_us // h_us
        return integrate(P, s0, [tau] * n, dist.forcing(0, h_us, n), h_us * 1e-6).as_array()

    ref = final(1250)
    errors = [float(np.abs(final(h) - ref).max()) for h in (40_000, 20_000, 10_000)]
    assert final(1250)[3] > 5.0  # it did turn (θ from 0.5 to ~6 rad)
    for coarse, fine in itertools.pairwise(errors):
        assert 12.0 < coarse / fine < 20.0, errors


def test_integrate_checks_lengths() -> None:
    with pytest.raises(PlantInputError, match="taus"):
        integrate(P, PlantState.at_rest(0, 0, 0, 0), [(0.0, 0.0, 0.0)], [], 0.002)


def test_state_vector_round_trip() -> None:
    s = PlantState(1, 2, 3, 4, 5, 6, 7)
    assert PlantState.from_array(s.as_array()) == s
    with pytest.raises(PlantInputError, match="shape"):
        PlantState.from_array(np.zeros(6))
