"""Shared consistency checks for trajectories, and tests that the checks can fail.

``assert_consistent`` compares a sample's derivative fields with central differences of
the neighbouring samples, and its u_ref, θ_ref, r_ref, w_ref, u̇_ref, ẇ_ref with the
SPEC §2 formulas evaluated on its own (ẋ_r, ẏ_r, ż_r, ẍ_r, ÿ_r, z̈_r).
"""

from __future__ import annotations

import dataclasses
import math

import pytest

from firmware_py.jetson.trajectories import Helix, Trajectory
from firmware_py.signals import Reference

FD_STEP_US = 1_000  # [µs] central-difference half step
FD_TOL = 1e-6  # tolerance of the finite-difference comparisons
FORMULA_TOL = 1e-12  # tolerance of the SPEC §2 formula comparisons


def angle_difference(a_rad: float, b_rad: float) -> float:
    """a − b wrapped to [−π, π] (test-side wrap, independent of the module's)."""
    return math.remainder(a_rad - b_rad, 2.0 * math.pi)


def central(f_plus: float, f_minus: float, h_us: int = FD_STEP_US) -> float:
    """Central difference (f(t + h) − f(t − h)) / 2h, h in µs, result per second."""
    return (f_plus - f_minus) / (2.0 * h_us * 1e-6)


def assert_spec_formulas(ref: Reference, tol: float = FORMULA_TOL) -> None:
    """u_ref, θ_ref, r_ref, w_ref, u̇_ref, ẇ_ref of ``ref`` follow SPEC §2 from its rates."""
    u = math.hypot(ref.vx, ref.vy)
    assert ref.u == pytest.approx(u, abs=tol), "u_ref != sqrt(vx² + vy²)"
    assert ref.w == pytest.approx(ref.vz, abs=tol), "w_ref != ż_r"
    assert ref.w_dot == pytest.approx(ref.az, abs=tol), "ẇ_ref != z̈_r"
    if u > 1e-9:
        heading = math.atan2(ref.vy, ref.vx)
        assert angle_difference(ref.theta, heading) == pytest.approx(0.0, abs=tol), (
            "θ_ref != atan2(ẏ_r, ẋ_r) mod 2π"
        )
        r = (ref.vx * ref.ay - ref.vy * ref.ax) / u**2
        assert ref.r == pytest.approx(r, abs=tol), "r_ref != (ẋ ÿ − ẏ ẍ)/u²"
        u_dot = (ref.vx * ref.ax + ref.vy * ref.ay) / u
        assert ref.u_dot == pytest.approx(u_dot, abs=tol), "u̇_ref != (ẋ ẍ + ẏ ÿ)/u"


def assert_derivatives_match(
    trajectory: Trajectory, t_us: int, h_us: int = FD_STEP_US, tol: float = FD_TOL
) -> None:
    """Velocity, acceleration and the rate fields of ``trajectory`` at ``t_us`` equal
    central differences of the samples at t ± h (t must be ≥ h away from any corner)."""
    ref = trajectory.sample(t_us)
    plus = trajectory.sample(t_us + h_us)
    minus = trajectory.sample(t_us - h_us)
    pairs = {
        "vx": central(plus.x, minus.x, h_us),
        "vy": central(plus.y, minus.y, h_us),
        "vz": central(plus.z, minus.z, h_us),
        "ax": central(plus.vx, minus.vx, h_us),
        "ay": central(plus.vy, minus.vy, h_us),
        "az": central(plus.vz, minus.vz, h_us),
        "r": central(plus.theta, minus.theta, h_us),
        "u_dot": central(plus.u, minus.u, h_us),
        "r_dot": central(plus.r, minus.r, h_us),
        "w_dot": central(plus.w, minus.w, h_us),
    }
    for name, estimate in pairs.items():
        assert getattr(ref, name) == pytest.approx(estimate, abs=tol), (
            f"{name} at t_us={t_us}: field {getattr(ref, name)!r}, finite difference {estimate!r}"
        )


def assert_consistent(trajectory: Trajectory, t_us: int) -> None:
    """Both checks above at one time."""
    assert_spec_formulas(trajectory.sample(t_us))
    assert_derivatives_match(trajectory, t_us)


_BASE = Helix(2.0, 30.0, -0.1)


@dataclasses.dataclass(frozen=True)
class _Tampered:
    """A helix whose sample has one field off by 0.1 % + 1e-3: the checks must reject it."""

    field_name: str
    base: Helix = _BASE

    @property
    def default_duration_s(self) -> float:
        return self.base.default_duration_s

    @property
    def initial_pose(self) -> tuple[float, float, float, float]:
        return self.base.initial_pose

    def sample(self, t_us: int) -> Reference:
        ref = self.base.sample(t_us)
        value = getattr(ref, self.field_name)
        return dataclasses.replace(ref, **{self.field_name: value + 1e-3 * (1.0 + abs(value))})


def test_checks_accept_a_correct_helix() -> None:
    assert_consistent(Helix(2.0, 30.0, -0.1), 7_000_000)


@pytest.mark.parametrize("name", ["vx", "vy", "vz", "ax", "ay", "az", "r", "u_dot", "w_dot"])
def test_derivative_check_rejects_a_wrong_field(name: str) -> None:
    with pytest.raises(AssertionError):
        assert_derivatives_match(_Tampered(name), 7_000_000)


@pytest.mark.parametrize("name", ["u", "theta", "r", "w", "u_dot", "w_dot"])
def test_formula_check_rejects_a_wrong_field(name: str) -> None:
    with pytest.raises(AssertionError):
        assert_spec_formulas(_Tampered(name).sample(7_000_000))
