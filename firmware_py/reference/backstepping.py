"""Double closed-loop backstepping laws (SPEC §3-5; Eqs. 15-16, 24, 26-28, 34, 46).

Pure functions of floats. Angles in rad, positions in m, speeds in m/s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from firmware_py.reference.leso import wrap_pi
from firmware_py.reference.params import BacksteppingGains, NominalModel


@dataclass(frozen=True, slots=True)
class BodyErrors:
    """Pose error in the body frame (Eq. 15 with the corrected 4×4 T(θ))."""

    x_e: float  # [m] along-track error
    y_e: float  # [m] cross-track error
    z_e: float  # [m] depth error (z up)
    theta_e: float  # [rad] heading error, wrapped to (-π, π]


@dataclass(frozen=True, slots=True)
class Pose:
    """Position and continuous yaw (world frame, z up)."""

    x: float  # [m]
    y: float  # [m]
    z: float  # [m]
    theta: float  # [rad]


@dataclass(frozen=True, slots=True)
class Desired:
    """Outer-loop outputs (Eq. 24) and the derivatives the inner loop uses."""

    x_bar: float  # [m] Eq. 17
    u_d: float  # [m/s] Eq. 24a
    u_d_dot: float  # [m/s²]
    r_d: float  # [rad/s] Eq. 24b
    r_d_dot: float  # [rad/s²]
    w_d: float  # [m/s] Eq. 24c
    w_d_dot: float  # [m/s²]


@dataclass(frozen=True, slots=True)
class Velocities:
    """Body velocities (u, r, w) and lumped disturbances (f_u, f_r, f_w) fed to the inner loop.

    For TDs-LESO-BSC these are the LESO's z2 and z3; for BSC the measured velocities (the
    paper: the true ones) and zero.
    """

    u: float  # [m/s]
    r: float  # [rad/s]
    w: float  # [m/s]
    f_u: float = 0.0  # [m/s²]
    f_r: float = 0.0  # [rad/s²]
    f_w: float = 0.0  # [m/s²]


def body_errors(ref: Pose, pose: Pose) -> BodyErrors:
    """Eq. 15: rotate the world-frame position error into the body frame."""
    c = math.cos(pose.theta)
    s = math.sin(pose.theta)
    dx = ref.x - pose.x
    dy = ref.y - pose.y
    return BodyErrors(
        x_e=c * dx + s * dy,
        y_e=-s * dx + c * dy,
        z_e=ref.z - pose.z,
        theta_e=wrap_pi(ref.theta - pose.theta),  # this project's choice: short way round
    )


def desired_yaw_rate(g: BacksteppingGains, e: BodyErrors, u_ref: float, r_ref: float) -> float:
    """Eq. 24b: r_d = r_ref + 2 k3 cos(θ_e/2) u_ref y_e + k4 sin(θ_e/2)."""
    half = 0.5 * e.theta_e
    return r_ref + 2.0 * g.k3 * math.cos(half) * u_ref * e.y_e + g.k4 * math.sin(half)


def x_bar(g: BacksteppingGains, e: BodyErrors, r_d: float) -> float:
    """Eq. 17: x̄ = x_e − k1 tanh(r_d) y_e (r_d in place of the unmeasured r)."""
    return e.x_e - g.k1 * math.tanh(r_d) * e.y_e


def desired_surge(
    g: BacksteppingGains, e: BodyErrors, u_ref: float, r_d: float, r_d_dot: float
) -> float:
    """Eq. 24a: u_d, with ṙ_d supplied by the caller (TD, Eq. 26 or backward difference)."""
    th = math.tanh(r_d)
    return (
        u_ref * math.cos(e.theta_e)
        - g.k1 * (1.0 - th * th) * r_d_dot * e.y_e
        - g.k1 * th * (-r_d * e.x_e + u_ref * math.sin(e.theta_e))
        + g.k2 * (e.x_e - g.k1 * th * e.y_e)
    )


def desired_heave(g: BacksteppingGains, e: BodyErrors, w_ref: float) -> float:
    """Eq. 24c: w_d = w_ref + k5 z_e."""
    return w_ref + g.k5 * e.z_e


def desired_yaw_rate_dot(
    g: BacksteppingGains,
    e: BodyErrors,
    *,
    u_ref: float,
    u_ref_dot: float,
    r_ref: float,
    r_ref_dot: float,
) -> float:
    """Eq. 26 with Eqs. 27-28: the analytic ṙ_d, assuming r = r_d (no TD).

    ẏ_e = −r_d x_e + u_ref sin θ_e (Eq. 27, r_d expanded); θ̇_e = r_ref − r_d (Eq. 28).
    """
    half = 0.5 * e.theta_e
    c_half = math.cos(half)
    s_half = math.sin(half)
    r_d = r_ref + 2.0 * g.k3 * e.y_e * u_ref * c_half + g.k4 * s_half
    y_e_dot = -r_d * e.x_e + u_ref * math.sin(e.theta_e)  # Eq. 27
    theta_e_dot = -2.0 * g.k3 * e.y_e * u_ref * c_half - g.k4 * s_half  # Eq. 28 (ν_ref = u_ref)
    return (
        r_ref_dot
        + 2.0 * g.k3 * (y_e_dot * u_ref + e.y_e * u_ref_dot) * c_half
        - g.k3 * u_ref * e.y_e * s_half * theta_e_dot
        + 0.5 * g.k4 * c_half * theta_e_dot
    )


def leso_inner_loop(
    g: BacksteppingGains, m: NominalModel, e: BodyErrors, d: Desired, v: Velocities
) -> tuple[float, float, float]:
    """Eq. 46a-c: (τu, τw, τr) before saturation, with LESO velocities and disturbances."""
    tau_u = (d.x_bar + d.u_d_dot + g.k6 * (d.u_d - v.u) - v.f_u) / m.a3  # Eq. 46a
    tau_r = (  # Eq. 46b
        math.sin(0.5 * e.theta_e) / g.k3 + d.r_d_dot + g.k7 * (d.r_d - v.r) - v.f_r
    ) / m.b3
    tau_w = (e.z_e + d.w_d_dot + g.k8 * (d.w_d - v.w) - v.f_w) / m.c3  # Eq. 46c
    return tau_u, tau_w, tau_r


def bsc_inner_loop(
    g: BacksteppingGains, m: NominalModel, e: BodyErrors, d: Desired, v: Velocities
) -> tuple[float, float, float]:
    """Eq. 34a-c (baseline BSC): measured velocities and the nominal model, no observer.

    u|u| replaces the paper's u² (SPEC §1), and b3 the misprinted h2 of Eq. 34b.
    """
    u, r, w = v.u, v.r, v.w
    tau_u = (d.x_bar + d.u_d_dot + g.k6 * (d.u_d - u) - m.a1 * u - m.a2 * u * abs(u)) / m.a3
    tau_r = (
        math.sin(0.5 * e.theta_e) / g.k3
        + d.r_d_dot
        + g.k7 * (d.r_d - r)
        - m.b1 * r
        - m.b2 * r * abs(r)
    ) / m.b3
    tau_w = (e.z_e + d.w_d_dot + g.k8 * (d.w_d - w) - m.c1 * w - m.c2 * w * abs(w)) / m.c3
    return tau_u, tau_w, tau_r


def saturate(value: float, limit: float) -> float:
    """Clamp to [−limit, limit]."""
    if value > limit:
        return limit
    if value < -limit:
        return -limit
    return value
