"""Waypoint polylines: timing, continuity, heading unwrapping, vertical legs, validation."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from firmware_py.errors import ParameterError
from firmware_py.jetson.trajectories import Waypoints
from tests.firmware.test_trajectories_checks import angle_difference, assert_consistent

US = 1_000_000  # [µs/s]


def corner_us(t_s: float) -> tuple[int, int]:
    """The microseconds just before and at-or-after a corner time."""
    return math.floor(t_s * US), math.ceil(t_s * US)


def test_leg_timing_and_3d_components() -> None:
    # Leg 1: 3-4-0 horizontal, dz = -12: |Δp| = 13 m, at 1.3 m/s takes 10 s.
    path = Waypoints([(0.0, 0.0, 0.0), (3.0, 4.0, -12.0), (3.0, 4.0 + 2.6, -12.0)], 1.3)
    ref = path.sample(5 * US)
    assert (ref.vx, ref.vy, ref.vz) == pytest.approx((0.3, 0.4, -1.2), abs=1e-15)
    assert ref.u == pytest.approx(0.5, abs=1e-15)
    assert ref.w == pytest.approx(-1.2, abs=1e-15)
    assert ref.theta == pytest.approx(math.atan2(4.0, 3.0), abs=1e-15)
    assert (ref.x, ref.y, ref.z) == pytest.approx((1.5, 2.0, -6.0), abs=1e-12)
    assert path.corner_times_s == pytest.approx((10.0,), abs=1e-12)
    assert path.end_time_s == pytest.approx(12.0, abs=1e-12)
    assert path.default_duration_s == path.end_time_s
    assert_consistent(path, 5 * US)
    assert_consistent(path, 11 * US)


def test_position_is_continuous_and_passes_through_every_point() -> None:
    points = [
        (0.0, 0.0, -1.0),
        (4.0, 0.0, -1.5),
        (4.0, 3.0, -1.5),
        (-2.0, 5.0, -3.0),
        (0.0, 0.0, -1.0),
    ]
    path = Waypoints(points, 0.4, start_time_s=2.5)
    arrivals = [2.5, *path.corner_times_s, path.end_time_s]
    assert len(arrivals) == len(points)
    for point, t_s in zip(points, arrivals, strict=True):
        lo, hi = corner_us(t_s)
        for t_us in (lo, hi):
            ref = path.sample(t_us)
            assert math.dist((ref.x, ref.y, ref.z), point) <= 0.4e-6 + 1e-9


def test_heading_unwraps_counter_clockwise_through_pi() -> None:
    # Leg 1 heads just below +π, leg 2 just above: θ_ref continues past π, not to −π.
    path = Waypoints([(0.0, 0.0, 0.0), (-1.0, 0.1, 0.0), (-2.0, 0.0, 0.0)], 0.5)
    leg1 = path.sample(1 * US).theta
    leg2 = path.sample(round(path.corner_times_s[0] * US) + 1 * US).theta
    assert leg1 == pytest.approx(math.pi - math.atan(0.1), abs=1e-12)
    assert leg2 == pytest.approx(math.pi + math.atan(0.1), abs=1e-12)


def test_heading_unwraps_clockwise_through_minus_pi() -> None:
    path = Waypoints([(0.0, 0.0, 0.0), (-1.0, -0.1, 0.0), (-2.0, 0.0, 0.0)], 0.5)
    leg2 = path.sample(round(path.corner_times_s[0] * US) + 1 * US).theta
    assert path.sample(0).theta == pytest.approx(-math.pi + math.atan(0.1), abs=1e-12)
    assert leg2 == pytest.approx(-math.pi - math.atan(0.1), abs=1e-12)


def test_two_laps_of_a_square_accumulate_heading() -> None:
    square = [(0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (1.0, 1.0, 0.0), (0.0, 1.0, 0.0)]
    path = Waypoints([*square, *square, (0.0, 0.0, 0.0)], 0.25)
    leg_thetas = [path.sample(2 * US + k * 4 * US).theta for k in range(8)]
    assert leg_thetas == pytest.approx([k * math.pi / 2 for k in range(8)], abs=1e-12)


def test_corner_sample_belongs_to_the_next_leg() -> None:
    path = Waypoints([(0.0, 0.0, 0.0), (2.0, 0.0, 0.0), (2.0, 2.0, 0.0)], 0.5)
    assert path.corner_times_s == (4.0,)
    assert path.sample(4 * US - 1).theta == 0.0
    assert path.sample(4 * US).theta == pytest.approx(math.pi / 2, abs=1e-15)
    assert path.sample(4 * US).vy == pytest.approx(0.5, abs=1e-15)


def test_vertical_leg_holds_heading_with_zero_surge() -> None:
    path = Waypoints([(0.0, 0.0, 0.0), (1.0, 1.0, 0.0), (1.0, 1.0, -2.0), (2.0, 1.0, -2.0)], 0.5)
    t1 = math.sqrt(2.0) / 0.5  # [s] end of leg 1
    ref = path.sample(round((t1 + 2.0) * US))
    assert (ref.vx, ref.vy, ref.vz) == (0.0, 0.0, -0.5)
    assert (ref.u, ref.w) == (0.0, -0.5)
    assert ref.theta == pytest.approx(math.pi / 4, abs=1e-15)
    assert_consistent(path, round((t1 + 2.0) * US))
    after = path.sample(round((t1 + 4.0 + 1.0) * US))
    assert after.theta == pytest.approx(0.0, abs=1e-15)  # short way from π/4 to 0


def test_leading_vertical_leg_takes_the_first_horizontal_heading() -> None:
    path = Waypoints([(0.0, 0.0, 0.0), (0.0, 0.0, -1.0), (0.0, 1.0, -1.0)], 0.5)
    assert path.sample(1 * US).theta == pytest.approx(math.pi / 2, abs=1e-15)
    assert path.initial_pose == pytest.approx((0.0, 0.0, 0.0, math.pi / 2), abs=1e-15)


def test_initial_heading_is_the_reference_for_unwrapping() -> None:
    start = 2.0 * math.pi + 0.1  # [rad] e.g. the robot's continuous yaw after a lap
    path = Waypoints([(0.0, 0.0, 0.0), (1.0, 0.0, 0.0)], 0.5, initial_theta_rad=start)
    assert path.sample(1 * US).theta == pytest.approx(2.0 * math.pi, abs=1e-12)


def test_purely_vertical_path_needs_an_initial_heading() -> None:
    with pytest.raises(ParameterError, match="initial_theta_rad"):
        Waypoints([(0.0, 0.0, 0.0), (0.0, 0.0, -3.0)], 0.2)
    path = Waypoints([(0.0, 0.0, 0.0), (0.0, 0.0, -3.0)], 0.2, initial_theta_rad=1.0)
    ref = path.sample(5 * US)
    assert (ref.theta, ref.u, ref.w, ref.z) == pytest.approx((1.0, 0.0, -0.2, -1.0), abs=1e-12)


def test_holds_before_start_and_after_end() -> None:
    path = Waypoints([(1.0, 2.0, -3.0), (3.0, 2.0, -3.0)], 0.5, start_time_s=10.0)
    before = path.sample(9 * US)
    assert (before.x, before.y, before.z, before.u, before.w) == (1.0, 2.0, -3.0, 0.0, 0.0)
    assert before.theta == 0.0
    assert path.sample(10 * US).u == 0.5
    for t_us in (14 * US, 100 * US):
        end = path.sample(t_us)
        assert (end.x, end.y, end.z) == (3.0, 2.0, -3.0)
        assert (end.vx, end.vy, end.vz, end.u, end.w) == (0.0,) * 5
    assert path.end_time_s == 14.0
    assert path.corner_times_s == ()


@st.composite
def polylines(draw: st.DrawFn) -> list[tuple[float, float, float]]:
    n = draw(st.integers(2, 7))
    points = [(0.0, 0.0, 0.0)]
    for _ in range(n - 1):
        heading = draw(st.floats(-math.pi, math.pi))
        run = draw(st.floats(0.5, 20.0))
        dz = draw(st.floats(-5.0, 5.0))
        x, y, z = points[-1]
        points.append((x + run * math.cos(heading), y + run * math.sin(heading), z + dz))
    return points


@settings(max_examples=50, deadline=None)
@given(points=polylines(), speed=st.floats(0.05, 2.0), start=st.floats(0.0, 30.0))
def test_any_polyline_is_continuous_with_short_turns(
    points: list[tuple[float, float, float]], speed: float, start: float
) -> None:
    path = Waypoints(points, speed, start_time_s=start)
    arrivals = [start, *path.corner_times_s, path.end_time_s]
    for point, t_s in zip(points, arrivals, strict=True):
        lo, hi = corner_us(t_s)
        a, b = path.sample(lo), path.sample(hi)
        assert math.dist((a.x, a.y, a.z), (b.x, b.y, b.z)) <= 2.0 * speed * 1e-6 + 1e-9
        assert math.dist((b.x, b.y, b.z), point) <= speed * 1e-6 + 1e-9
        assert abs(b.theta - a.theta) <= math.pi + 1e-12  # each turn the short way
    for k in range(len(points) - 1):
        mid_us = round((arrivals[k] + arrivals[k + 1]) / 2.0 * US)
        ref = path.sample(mid_us)
        (x0, y0, z0), (x1, y1, z1) = points[k], points[k + 1]
        length = math.dist(points[k], points[k + 1])
        assert ref.u == pytest.approx(speed * math.hypot(x1 - x0, y1 - y0) / length, abs=1e-12)
        assert ref.w == pytest.approx(speed * (z1 - z0) / length, abs=1e-12)
        heading = math.atan2(y1 - y0, x1 - x0)
        assert angle_difference(ref.theta, heading) == pytest.approx(0.0, abs=1e-12)
        if arrivals[k + 1] - arrivals[k] > 0.01:
            assert_consistent(path, mid_us)


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"points": [(0.0, 0.0, 0.0)]}, "points"),
        ({"points": []}, "points"),
        ({"points": "abc"}, "points"),
        ({"points": [(0.0, 0.0, 0.0), (1.0, 0.0)]}, "points[1]"),
        ({"points": [(0.0, 0.0, 0.0), (1.0, math.nan, 0.0)]}, "points[1]"),
        ({"points": [(0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (1.0, 0.0, 0.0)]}, "points[2]"),
        ({"speed_m_s": 0.0}, "speed_m_s"),
        ({"speed_m_s": -0.5}, "speed_m_s"),
        ({"speed_m_s": math.inf}, "speed_m_s"),
        ({"start_time_s": -1.0}, "start_time_s"),
        ({"initial_theta_rad": math.nan}, "initial_theta_rad"),
    ],
)
def test_bad_waypoint_parameters_are_named(kwargs: dict[str, object], name: str) -> None:
    params: dict[str, object] = {"points": [(0.0, 0.0, 0.0), (1.0, 0.0, 0.0)], "speed_m_s": 0.5}
    params.update(kwargs)
    with pytest.raises(ParameterError) as info:
        Waypoints(**params)  # type: ignore[arg-type]
    assert info.value.name == name
    assert "expected" in str(info.value)


def test_zero_length_leg_message_names_both_points() -> None:
    with pytest.raises(ParameterError, match=r"points\[2\].*points\[1\].*zero-length leg"):
        Waypoints([(0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (1.0, 0.0, 0.0)], 0.5)


def test_waypoints_equality_ignores_the_derived_legs() -> None:
    a = Waypoints([[0, 0, 0], [1, 0, 0]], 0.5)
    b = Waypoints([(0.0, 0.0, 0.0), (1.0, 0.0, 0.0)], 0.5)
    assert a == b
    assert hash(a) == hash(b)
    assert a.points == ((0.0, 0.0, 0.0), (1.0, 0.0, 0.0))
