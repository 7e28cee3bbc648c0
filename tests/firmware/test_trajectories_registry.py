"""Trajectory registry, Hover, sample-time validation and determinism."""

from __future__ import annotations

import math

import numpy as np
import pytest

from firmware_py.errors import ParameterError, TrajectoryError
from firmware_py.jetson.trajectories import (
    TRAJECTORIES,
    Helix,
    Hover,
    RasterScan,
    Spiral,
    Trajectory,
    Waypoints,
    make_trajectory,
    unwrap_heading,
    wrap_to_pi,
)

EXAMPLES: dict[str, dict[str, object]] = {
    "spiral": {},
    "helix": {"radius_m": 1.0, "period_s": 20, "climb_m_s": 0.0, "center": [1, 2, -3]},
    "raster": {},
    "waypoints": {"points": [[0, 0, -1], [5, 0, -1], [5, 5, -2]], "speed_m_s": 0.3},
    "hover": {"x": 1.0, "y": -2.0, "z": -3.0, "theta": 0.5},
}


def test_registry_names_every_trajectory() -> None:
    expected = {
        "spiral": Spiral,
        "helix": Helix,
        "raster": RasterScan,
        "waypoints": Waypoints,
        "hover": Hover,
    }
    assert expected == TRAJECTORIES
    assert set(EXAMPLES) == set(TRAJECTORIES)


@pytest.mark.parametrize("name", sorted(EXAMPLES))
def test_make_trajectory_builds_each_kind(name: str) -> None:
    trajectory = make_trajectory(name, **EXAMPLES[name])
    assert isinstance(trajectory, TRAJECTORIES[name])
    assert isinstance(trajectory, Trajectory)
    assert trajectory.default_duration_s > 0.0
    ref = trajectory.sample(1_000_000)
    assert ref.t_us == 1_000_000
    assert all(math.isfinite(v) for v in (ref.x, ref.y, ref.z, ref.theta, ref.u, ref.r, ref.w))


def test_make_trajectory_equals_direct_construction() -> None:
    made = make_trajectory("helix", radius_m=2, period_s=30, climb_m_s=-0.1, phase_rad=-math.pi / 2)
    assert made == Spiral().helix


def test_unknown_name_lists_the_known_ones() -> None:
    with pytest.raises(ParameterError) as info:
        make_trajectory("lawnmower")
    message = str(info.value)
    assert "'lawnmower'" in message
    for known in TRAJECTORIES:
        assert repr(known) in message


def test_unknown_parameter_is_named_with_the_accepted_ones() -> None:
    with pytest.raises(ParameterError) as info:
        make_trajectory("helix", radius_m=1.0, period_s=10.0, climb_m_s=0.0, radius=3)
    assert info.value.name == "radius"
    assert "radius_m, period_s, climb_m_s, center, phase_rad, direction" in str(info.value)
    with pytest.raises(ParameterError, match="no parameters"):
        make_trajectory("spiral", radius_m=3.0)
    with pytest.raises(ParameterError, match="_segments"):
        make_trajectory("waypoints", points=[[0, 0, 0], [1, 0, 0]], speed_m_s=1, _segments=())


def test_missing_parameter_is_named() -> None:
    with pytest.raises(TrajectoryError, match="needs parameter\\(s\\) period_s, climb_m_s"):
        make_trajectory("helix", radius_m=1.0)


def test_out_of_range_value_is_reported_by_the_trajectory() -> None:
    with pytest.raises(ParameterError, match=r"speed_m_s.*> 0"):
        make_trajectory("waypoints", points=[[0, 0, 0], [1, 0, 0]], speed_m_s=0)


def test_hover_holds_its_pose() -> None:
    hover = Hover(1.0, -2.0, -3.0, 7.0)
    for t_us in (0, 20_000, 3_600_000_000):
        ref = hover.sample(t_us)
        assert (ref.x, ref.y, ref.z, ref.theta) == (1.0, -2.0, -3.0, 7.0)  # θ not wrapped
        rates = (ref.vx, ref.vy, ref.vz, ref.ax, ref.ay, ref.az, ref.u, ref.r, ref.w)
        assert rates == (0.0,) * 9
        assert (ref.u_dot, ref.r_dot, ref.w_dot) == (0.0, 0.0, 0.0)
    assert hover.initial_pose == (1.0, -2.0, -3.0, 7.0)
    assert hover.default_duration_s == 60.0


@pytest.mark.parametrize("name", ["x", "y", "z", "theta"])
def test_bad_hover_parameter_is_named(name: str) -> None:
    params: dict[str, object] = {"x": 0.0, "y": 0.0, "z": 0.0, "theta": 0.0, name: math.nan}
    with pytest.raises(ParameterError) as info:
        Hover(**params)  # type: ignore[arg-type]
    assert info.value.name == name


@pytest.mark.parametrize("name", sorted(EXAMPLES))
@pytest.mark.parametrize("t_us", [-1, 1.5, True, "0", None])
def test_bad_sample_time_is_refused(name: str, t_us: object) -> None:
    trajectory = make_trajectory(name, **EXAMPLES[name])
    with pytest.raises(ParameterError, match=r"'t_us'.*integer time in microseconds >= 0"):
        trajectory.sample(t_us)  # type: ignore[arg-type]


@pytest.mark.parametrize("name", sorted(EXAMPLES))
def test_numpy_integer_time_is_accepted(name: str) -> None:
    trajectory = make_trajectory(name, **EXAMPLES[name])
    ref = trajectory.sample(np.int64(2_500_000))  # type: ignore[arg-type]
    assert type(ref.t_us) is int
    assert ref == trajectory.sample(2_500_000)


@pytest.mark.parametrize("name", sorted(EXAMPLES))
def test_sample_is_deterministic(name: str) -> None:
    first = make_trajectory(name, **EXAMPLES[name])
    second = make_trajectory(name, **EXAMPLES[name])
    times = [k * 20_000 + 7 for k in range(0, 600, 13)]
    assert [first.sample(t) for t in times] == [second.sample(t) for t in times]
    assert [first.sample(t) for t in times] == [first.sample(t) for t in times]


@pytest.mark.parametrize(
    ("angle", "wrapped"),
    [(0.0, 0.0), (math.pi, math.pi), (-math.pi, math.pi), (3 * math.pi, math.pi), (-2.5, -2.5)],
)
def test_wrap_to_pi_is_half_open(angle: float, wrapped: float) -> None:
    assert wrap_to_pi(angle) == pytest.approx(wrapped, abs=1e-12)
    assert -math.pi < wrap_to_pi(angle) <= math.pi


def test_unwrap_heading_takes_the_short_way() -> None:
    assert unwrap_heading(3.0, -3.0) == pytest.approx(2.0 * math.pi - 3.0, abs=1e-12)
    assert unwrap_heading(-3.0, 3.0) == pytest.approx(3.0 - 2.0 * math.pi, abs=1e-12)
    assert unwrap_heading(10.0, 0.0) == pytest.approx(4.0 * math.pi, abs=1e-12)
    assert unwrap_heading(0.0, math.pi) == pytest.approx(math.pi, abs=1e-15)  # reversal: +π
