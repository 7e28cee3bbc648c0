"""Helix and the paper's spiral (Eq. 47)."""

from __future__ import annotations

import itertools
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from firmware_py.errors import ParameterError
from firmware_py.jetson.trajectories import Helix, Spiral
from tests.firmware.test_trajectories_checks import angle_difference, assert_consistent

US = 1_000_000  # [µs/s]


def eq47(t_s: float) -> tuple[float, float, float]:
    """Eq. 47 written out independently of the implementation."""
    a = math.pi * t_s / 15.0 - math.pi / 2.0
    return (2.0 * math.cos(a), 2.0 * math.sin(a), -0.1 * t_s)


@pytest.mark.parametrize("t_s", [0.0, 0.02, 3.7, 15.0, 29.98, 45.5, 99.98])
def test_spiral_position_is_eq47(t_s: float) -> None:
    ref = Spiral().sample(round(t_s * US))
    assert (ref.x, ref.y, ref.z) == pytest.approx(eq47(t_s), abs=1e-12)


def test_spiral_constants_are_exact() -> None:
    for t_us in (0, 1, 7_500_000, 15_000_000, 60_000_000, 100_000_000):
        ref = Spiral().sample(t_us)
        assert ref.u == 2.0 * math.pi / 15.0
        assert ref.r == math.pi / 15.0
        assert ref.w == -0.1
        assert ref.u_dot == 0.0
        assert ref.r_dot == 0.0
        assert ref.w_dot == 0.0


def test_spiral_heading_starts_at_zero_not_two_pi() -> None:
    assert Spiral().sample(0).theta == 0.0


@pytest.mark.parametrize("t_s", [0.5, 7.5, 14.99, 15.0, 20.0, 29.99, 30.0, 45.0, 77.7, 100.0])
def test_spiral_heading_is_pi_t_over_15_past_the_branch(t_s: float) -> None:
    ref = Spiral().sample(round(t_s * US))
    assert ref.theta == pytest.approx(math.pi * t_s / 15.0, abs=1e-12)


def test_spiral_heading_has_no_jumps_over_the_run() -> None:
    thetas = [Spiral().sample(k * 20_000).theta for k in range(5001)]
    steps = [b - a for a, b in itertools.pairwise(thetas)]
    assert min(steps) == pytest.approx(max(steps), abs=1e-12)
    assert steps[0] == pytest.approx(math.pi / 15.0 * 0.02, abs=1e-15)


@pytest.mark.parametrize("t_us", [1_000, 2_345_678, 14_999_000, 15_000_000, 31_000_000, 99_000_000])
def test_spiral_is_consistent(t_us: int) -> None:
    assert_consistent(Spiral(), t_us)


def test_spiral_is_the_documented_helix() -> None:
    helix = Helix(2.0, 30.0, -0.1, phase_rad=-math.pi / 2.0)
    assert Spiral().helix == helix
    for t_us in (0, 1_234_567, 50_000_000):
        assert Spiral().sample(t_us) == helix.sample(t_us)


def test_spiral_paper_initial_pose() -> None:
    assert Spiral.paper_initial_pose == (0.0, -1.5, 0.0, math.pi / 4.0)
    assert Spiral().initial_pose == Spiral.paper_initial_pose
    assert Spiral().default_duration_s == 100.0


def test_clockwise_helix_turns_negative() -> None:
    helix = Helix(1.5, 20.0, 0.05, center=(1.0, -2.0, -3.0), phase_rad=0.3, direction=-1)
    ref = helix.sample(5 * US)
    omega = -2.0 * math.pi / 20.0
    assert ref.r == pytest.approx(omega, abs=1e-15)
    assert ref.theta == pytest.approx(helix.theta0_rad + omega * 5.0, abs=1e-12)
    assert (ref.x, ref.y, ref.z) == pytest.approx(
        (1.0 + 1.5 * math.cos(omega * 5.0 + 0.3), -2.0 + 1.5 * math.sin(omega * 5.0 + 0.3), -2.75),
        abs=1e-12,
    )
    assert_consistent(helix, 5 * US)


@pytest.mark.parametrize(
    ("phase", "direction", "theta0"),
    [
        (math.pi / 2.0, 1, math.pi),  # φ + π/2 = π: kept as +π, not −π
        (0.0, -1, -math.pi / 2.0),
        (math.pi, -1, math.pi / 2.0),
        (3.0 * math.pi, 1, -math.pi / 2.0),
    ],
)
def test_helix_initial_heading_is_wrapped_to_half_open_interval(
    phase: float, direction: int, theta0: float
) -> None:
    helix = Helix(1.0, 10.0, 0.0, phase_rad=phase, direction=direction)
    assert helix.sample(0).theta == pytest.approx(theta0, abs=1e-12)
    assert -math.pi < helix.theta0_rad <= math.pi


helices = st.builds(
    Helix,
    radius_m=st.floats(0.1, 5.0),
    period_s=st.floats(10.0, 200.0),
    climb_m_s=st.floats(-0.5, 0.5),
    center=st.tuples(st.floats(-50, 50), st.floats(-50, 50), st.floats(-50, 0)),
    phase_rad=st.floats(-10.0, 10.0),
    direction=st.sampled_from([1, -1]),
)


@settings(max_examples=60, deadline=None)
@given(helix=helices, t_us=st.integers(1_000, 400_000_000))
def test_any_helix_is_consistent(helix: Helix, t_us: int) -> None:
    assert_consistent(helix, t_us)
    ref = helix.sample(t_us)
    cx, cy, _ = helix.center
    assert math.hypot(ref.x - cx, ref.y - cy) == pytest.approx(helix.radius_m, abs=1e-9)
    # θ_ref tracks the polar angle plus a quarter turn: unwrapped, never reset.
    polar = math.atan2(ref.y - cy, ref.x - cx)
    quarter = helix.direction * math.pi / 2.0
    assert angle_difference(ref.theta, polar + quarter) == pytest.approx(0.0, abs=1e-9)
    omega = helix.direction * 2.0 * math.pi / helix.period_s
    assert ref.theta == pytest.approx(helix.theta0_rad + omega * t_us / US, abs=1e-9)


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"radius_m": 0.0}, "radius_m"),
        ({"radius_m": -1.0}, "radius_m"),
        ({"radius_m": math.nan}, "radius_m"),
        ({"radius_m": "2"}, "radius_m"),
        ({"period_s": 0.0}, "period_s"),
        ({"period_s": math.inf}, "period_s"),
        ({"climb_m_s": math.nan}, "climb_m_s"),
        ({"center": (0.0, 0.0)}, "center"),
        ({"center": (0.0, math.inf, 0.0)}, "center"),
        ({"phase_rad": math.inf}, "phase_rad"),
        ({"direction": 0}, "direction"),
        ({"direction": 2}, "direction"),
        ({"direction": True}, "direction"),
    ],
)
def test_bad_helix_parameters_are_named(kwargs: dict[str, object], name: str) -> None:
    params: dict[str, object] = {"radius_m": 2.0, "period_s": 30.0, "climb_m_s": -0.1}
    params.update(kwargs)
    with pytest.raises(ParameterError) as info:
        Helix(**params)  # type: ignore[arg-type]
    assert info.value.name == name
    assert repr(name) in str(info.value)
    assert "expected" in str(info.value)


def test_helix_range_message_states_the_range() -> None:
    with pytest.raises(ParameterError, match=r"radius_m.*> 0 \[m\]"):
        Helix(0.0, 30.0, -0.1)
    with pytest.raises(ParameterError, match=r"direction.*\+1.*-1"):
        Helix(1.0, 30.0, 0.0, direction=3)


def test_helix_coerces_integer_parameters_to_float() -> None:
    helix = Helix(2, 30, 0, center=[0, 0, 0])
    assert helix == Helix(2.0, 30.0, 0.0, (0.0, 0.0, 0.0))
    assert isinstance(helix.radius_m, float)
    assert helix.center == (0.0, 0.0, 0.0)
