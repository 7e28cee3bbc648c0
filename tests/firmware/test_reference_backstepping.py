"""Outer and inner loops of the golden model (SPEC §3-5)."""

from __future__ import annotations

import math

import pytest

from firmware_py.reference.backstepping import (
    Desired,
    Pose,
    Velocities,
    body_errors,
    desired_heave,
    desired_surge,
    desired_yaw_rate,
    desired_yaw_rate_dot,
    leso_inner_loop,
    saturate,
)
from firmware_py.reference.params import BacksteppingGains, NominalModel

G = BacksteppingGains()
M = NominalModel()


def test_body_errors_rotate_into_the_body_frame() -> None:
    # robot at the origin facing +y; reference 1 m ahead (+y) and 2 m to its right (+x)
    e = body_errors(Pose(2.0, 1.0, -1.0, math.pi / 2), Pose(0.0, 0.0, 0.0, math.pi / 2))
    assert e.x_e == pytest.approx(1.0)
    assert e.y_e == pytest.approx(-2.0)
    assert e.z_e == -1.0
    assert e.theta_e == 0.0


def test_heading_error_turns_the_short_way() -> None:
    e = body_errors(Pose(0, 0, 0, 3.0), Pose(0, 0, 0, -3.0))
    assert e.theta_e == pytest.approx(6.0 - 2 * math.pi)


def test_zero_error_gives_the_reference_velocities() -> None:
    e = body_errors(Pose(1.0, 2.0, 3.0, 0.4), Pose(1.0, 2.0, 3.0, 0.4))
    r_d = desired_yaw_rate(G, e, u_ref=0.3, r_ref=0.2)
    assert r_d == 0.2
    assert desired_surge(G, e, 0.3, r_d, 0.0) == pytest.approx(0.3)
    assert desired_heave(G, e, -0.1) == -0.1


def test_eq26_matches_a_numerical_derivative_along_the_error_dynamics() -> None:
    """Propagate Eq. 16 with r = r_d and u = u_ref·cosθ_e: dr_d/dt equals Eq. 26."""
    u_ref, u_ref_dot, r_ref, r_ref_dot = 0.4, 0.01, 0.2, 0.0
    x_e, y_e, th_e = 0.05, -0.1, 0.3
    dt = 1e-6

    def r_d_of(x: float, y: float, th: float, t: float) -> float:
        e = body_errors(Pose(x, y, 0.0, th), Pose(0.0, 0.0, 0.0, 0.0))
        return desired_yaw_rate(G, e, u_ref + u_ref_dot * t, r_ref + r_ref_dot * t)

    e0 = body_errors(Pose(x_e, y_e, 0.0, th_e), Pose(0.0, 0.0, 0.0, 0.0))
    r_d = r_d_of(x_e, y_e, th_e, 0.0)
    # Eq. 16 with r = r_d; x_e does not enter ṙ_d except through ẏ_e
    y_dot = -r_d * x_e + u_ref * math.sin(th_e)
    th_dot = r_ref - r_d
    x_dot = r_d * y_e - u_ref * math.cos(th_e) + u_ref * math.cos(th_e)
    numeric = (
        r_d_of(x_e + x_dot * dt, y_e + y_dot * dt, th_e + th_dot * dt, dt)
        - r_d_of(x_e - x_dot * dt, y_e - y_dot * dt, th_e - th_dot * dt, -dt)
    ) / (2 * dt)
    analytic = desired_yaw_rate_dot(
        G, e0, u_ref=u_ref, u_ref_dot=u_ref_dot, r_ref=r_ref, r_ref_dot=r_ref_dot
    )
    assert analytic == pytest.approx(numeric, rel=1e-6, abs=1e-9)


def test_inner_loop_cancels_the_estimated_disturbance() -> None:
    e = body_errors(Pose(0, 0, 0, 0), Pose(0, 0, 0, 0))
    d = Desired(x_bar=0.0, u_d=0.3, u_d_dot=0.0, r_d=0.1, r_d_dot=0.0, w_d=0.0, w_d_dot=0.0)
    v = Velocities(u=0.3, r=0.1, w=0.0, f_u=-1.2, f_r=-0.5, f_w=0.7)
    tau_u, tau_w, tau_r = leso_inner_loop(G, M, e, d, v)
    assert tau_u == pytest.approx(1.2 / M.a3)
    assert tau_r == pytest.approx(0.5 / M.b3)
    assert tau_w == pytest.approx(-0.7 / M.c3)


def test_saturate() -> None:
    assert saturate(5.0, 4.0) == 4.0
    assert saturate(-5.0, 4.0) == -4.0
    assert saturate(0.3, 4.0) == 0.3
