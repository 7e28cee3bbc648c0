"""Kernels of the fixed-point control step: trig, yaw unwrap, arc length, saturation."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from firmware_py.reference.controller import ControllerState, control_step
from firmware_py.reference.params import ControllerKind, ControllerParams
from firmware_py.signals import Measurement, Reference
from firmware_py.stm32.binding import (
    SIN_COS_ERROR,
    measurement_from_q,
    measurement_q,
    params_q,
    reference_from_q,
    reference_q,
)
from firmware_py.stm32.control_q import (
    ControlStateQ,
    MeasurementQ,
    control_step_q,
    tick_q,
)
from firmware_py.stm32.leso_q import LesoStateQ
from firmware_py.stm32.qformats import (
    ANGLE_FRAC,
    DOT_FRAC,
    FORCE_FRAC,
    MOMENT_FRAC,
    N_SAT,
    POS_FRAC,
    Sat,
)
from firmware_py.stm32.qmath import INT32_MAX, arm_sin_cos_q31, pi_q, sin_cos_rad_q, wrap32

PQ = params_q()
P, A = 1 << POS_FRAC, 1 << ANGLE_FRAC
Q31 = float(1 << 31)


def _ref(
    t_us: int, x: float = 0.0, y: float = 0.0, z: float = 0.0, theta: float = 0.0
) -> Reference:
    return Reference(
        t_us, x, y, z, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, theta, 0.2, 0.0, 0.0, 0.0, 0.0, 0.0
    )


@pytest.mark.parametrize("frac", [ANGLE_FRAC, ANGLE_FRAC + 1])
def test_sin_cos_error_is_within_its_bound_on_the_whole_circle(frac: int) -> None:
    pi = pi_q(frac)
    worst = 0.0
    step = max(1, (2 * pi) // 60_000)
    angles = [*range(-pi + 1, pi + 1, step), -pi // 2, -pi // 2 + 1, pi // 2, pi, 0, 1, -1]
    for q in angles:
        s, c = sin_cos_rad_q(q, frac)
        a = q / (1 << frac)
        worst = max(worst, abs(s / Q31 - math.sin(a)), abs(c / Q31 - math.cos(a)))
    assert worst <= SIN_COS_ERROR


def test_the_law_s_trig_avoids_the_cmsis_cos_defect_near_minus_90_degrees() -> None:
    # θ_e reaches −π/2 at the raster's corners: the bound above must hold there too.
    q = -pi_q(ANGLE_FRAC) // 2 + round(0.003 * A)  # 0.17° from −90°
    a = q / A
    _, c_cmsis = arm_sin_cos_q31(round(a / math.pi * Q31))
    _, c = sin_cos_rad_q(q, ANGLE_FRAC)
    assert abs(c_cmsis / Q31 - math.cos(a)) > 1e-3  # the library kernel's defect
    assert abs(c / Q31 - math.cos(a)) <= SIN_COS_ERROR


def _meas(t_us: int, x: float, y: float, yaw: float, z: float = 0.0) -> Measurement:
    return Measurement(t_us, x, y, z, yaw)


def test_yaw_is_unwrapped_across_plus_minus_pi_like_the_float_model() -> None:
    p = ControllerParams()
    sf, sq = ControllerState(), ControlStateQ()
    yaws = [3.0, 3.1, -3.1, -3.0, 3.12, 3.13]  # crosses +π twice, −π once
    for k, yaw in enumerate(yaws):
        mq = measurement_q(_meas(k * 20_000, 0.0, 0.0, yaw))
        rq = reference_q(_ref(k * 20_000))
        sf, of = control_step(p, sf, measurement_from_q(mq), reference_from_q(rq))
        sq, oq = control_step_q(PQ, sq, mq, rq)
        assert abs(oq.theta / A - of.theta) <= 2.0 / A  # 2·PI_Q differs from 2π by < 1 LSB
    assert math.isclose(sq.theta / A, 3.13, abs_tol=1e-6)  # net: one turn up, one down


def test_continuous_yaw_saturates_at_512_rad_and_counts() -> None:
    s = ControlStateQ(started=True, yaw_raw_prev=round(3.0 * A), theta=INT32_MAX - 1000)
    mq = measurement_q(_meas(20_000, 0.0, 0.0, 3.1))
    s2, out = control_step_q(PQ, s, mq, reference_q(_ref(20_000)))
    assert out.theta == INT32_MAX
    assert s2.sat[Sat.THETA] == 1


def test_arc_length_is_modular_and_the_surge_observer_does_not_notice() -> None:
    # A straight run along x at 0.5 m/s, starting 1 cm before the 512 m wrap of s.
    s0 = INT32_MAX - P // 100
    state = ControlStateQ(
        started=True, yaw_raw_prev=0, s=s0, leso_u=replace(ControlStateQ().leso_u, z1=s0)
    )
    line = s0
    for k in range(1, 6):
        x = 0.01 * k
        mq = MeasurementQ(k * 20_000, round(x * P), 0, 0, 0)
        state, out = tick_q(PQ, state, mq, reference_q(_ref(k * 20_000, x=x)))
        line += wrap32(out.s - line)
        assert out.s == wrap32(s0 + k * (P // 100))  # exact increments, modulo 2^32
    assert state.s < 0 < s0  # it wrapped
    assert line == s0 + 5 * (P // 100)
    assert abs(wrap32(state.leso_u.z1 - state.s)) < P // 20  # z1u follows s, no 512 m jump
    formats = [n for i, n in enumerate(state.sat) if i not in (Sat.TAU_U, Sat.TAU_W, Sat.TAU_R)]
    assert formats == [0] * (N_SAT - 3)  # nothing clamped: modular by design


def test_tau_is_clamped_to_the_bounds_and_counted() -> None:
    mq = measurement_q(_meas(20_000, 0.0, 0.0, 0.0))
    rq = reference_q(_ref(20_000, x=10.0, z=-10.0))  # far away: large commands
    # a yaw disturbance estimate of −300 rad/s² asks for (300/476.2) N·m > 0.5 N·m
    z3r = -300 << DOT_FRAC
    state = ControlStateQ(started=True, leso_r=LesoStateQ(0, 0, z3r))
    s, out = control_step_q(PQ, state, mq, rq)
    assert out.tau_u_cmd > out.tau_u == 4 << FORCE_FRAC
    assert out.tau_w_cmd < out.tau_w == -4 << FORCE_FRAC
    assert out.tau_r_cmd > out.tau_r == 1 << (MOMENT_FRAC - 1)  # +0.5 N·m
    assert (s.sat[Sat.TAU_U], s.sat[Sat.TAU_W], s.sat[Sat.TAU_R]) == (1, 1, 1)
    assert sum(s.sat) == 3


def test_counters_are_sticky_and_do_not_wrap() -> None:
    sat = [0] * N_SAT
    sat[Sat.TAU_U] = 2**32 - 1
    state = ControlStateQ(sat=tuple(sat))
    mq = measurement_q(_meas(0, 0.0, 0.0, 0.0))
    s, _ = control_step_q(PQ, state, mq, reference_q(_ref(0, x=20.0)))
    assert s.sat[Sat.TAU_U] == 2**32 - 1


@pytest.mark.parametrize("kind", list(ControllerKind), ids=lambda k: k.value)
def test_first_tick_matches_the_float_model(kind: ControllerKind) -> None:
    p = ControllerParams(kind=kind)
    pq = params_q(p)
    meas = Measurement(0, 0.0, -1.5, -25.0, math.pi / 4, 0.1, 0.05, -0.02)
    ref = Reference(
        0, 0.0, 0.0, -30.0, 0.5, 0.0, 0.1, 0.0, 0.0, 0.0, 0.0, 0.5, 0.0, 0.1, 0.0, 0.0, 0.0
    )
    mq, rq = measurement_q(meas), reference_q(ref)
    _, of = control_step(p, ControllerState(), measurement_from_q(mq), reference_from_q(rq))
    _, oq = control_step_q(pq, ControlStateQ(), mq, rq)
    assert oq.s == 0
    assert oq.z1r == mq.yaw and oq.z1w == mq.z and oq.z1u == 0
    assert (oq.z2u, oq.z3u, oq.z2r, oq.z3r, oq.z2w, oq.z3w) == (0,) * 6
    assert abs(oq.x_e / P - of.x_e) < 1e-6
    assert abs(oq.y_e / P - of.y_e) < 1e-6
    assert abs(oq.theta_e / A - of.theta_e) < 1e-6
    assert abs(oq.tau_u / (1 << FORCE_FRAC) - of.tau_u) < 1e-4
    assert abs(oq.tau_w / (1 << FORCE_FRAC) - of.tau_w) < 1e-4
    assert abs(oq.tau_r / (1 << MOMENT_FRAC) - of.tau_r) < 1e-6
