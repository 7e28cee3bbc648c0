"""The planner: run lengths, the tick grid and delegation to the trajectory."""

from __future__ import annotations

import math

import pytest

from firmware_py.errors import ParameterError
from firmware_py.jetson import Helix, Hover, Planner, RasterScan, Spiral, Trajectory, Waypoints
from firmware_py.signals import CONTROL_PERIOD_US


@pytest.mark.parametrize(
    ("trajectory", "seconds"),
    [
        (Spiral(), 100.0),
        (RasterScan(), 220.0),
        (Helix(1.0, 40.0, 0.0), 40.0),
        (Hover(0.0, 0.0, -1.0, 0.0), 60.0),
        (Waypoints([(0.0, 0.0, 0.0), (3.0, 4.0, 0.0)], 0.5, start_time_s=2.0), 12.0),
    ],
)
def test_default_run_lengths(trajectory: Trajectory, seconds: float) -> None:
    planner = Planner(trajectory)
    assert planner.default_duration_s == seconds
    assert planner.duration_s == seconds
    assert planner.duration_us == round(seconds * 1e6)


def test_given_duration_overrides_the_default() -> None:
    planner = Planner(Spiral(), duration_s=30)
    assert planner.duration_s == 30.0
    assert planner.default_duration_s == 100.0
    assert planner.tick_count == 1_500


@pytest.mark.parametrize(
    ("seconds", "ticks"), [(100.0, 5_000), (220.0, 11_000), (0.03, 2), (0.02, 1)]
)
def test_tick_count_covers_the_half_open_run(seconds: float, ticks: int) -> None:
    assert Planner(Hover(0.0, 0.0, 0.0, 0.0), seconds).tick_count == ticks


def test_references_are_the_trajectory_on_the_tick_grid() -> None:
    planner = Planner(RasterScan(), duration_s=1.0)
    refs = list(planner.references())
    assert [r.t_us for r in refs] == [k * CONTROL_PERIOD_US for k in range(50)]
    assert refs == [RasterScan().sample(k * CONTROL_PERIOD_US) for k in range(50)]
    assert planner.reference_at_tick(17) == planner.reference(17 * CONTROL_PERIOD_US)
    assert planner.reference(123_456) == RasterScan().sample(123_456)


def test_raster_run_ends_before_the_hold() -> None:
    last = list(Planner(RasterScan()).references())[-1]
    assert last.t_us == 219_980_000
    assert last.u == 0.5
    assert Planner(RasterScan()).reference(220_000_000).u == 0.0


def test_is_finished_at_the_end_of_the_run() -> None:
    planner = Planner(Spiral(), duration_s=2.0)
    assert not planner.is_finished(0)
    assert not planner.is_finished(1_999_999)
    assert planner.is_finished(2_000_000)
    with pytest.raises(ParameterError, match="t_us"):
        planner.is_finished(-5)


def test_initial_pose_is_the_papers_start() -> None:
    assert Planner(Spiral()).initial_pose == (0.0, -1.5, 0.0, math.pi / 4)
    assert Planner(RasterScan()).initial_pose == (0.0, -1.5, -25.0, math.pi / 4)
    assert Planner(Hover(1.0, 2.0, 3.0, 4.0)).initial_pose == (1.0, 2.0, 3.0, 4.0)


def test_from_name_builds_the_registered_trajectory() -> None:
    planner = Planner.from_name("raster")
    assert planner.trajectory == RasterScan()
    assert planner.duration_s == 220.0
    helix = Planner.from_name("helix", 5.0, radius_m=1.0, period_s=10.0, climb_m_s=0.1)
    assert helix.trajectory == Helix(1.0, 10.0, 0.1)
    assert helix.duration_s == 5.0
    with pytest.raises(ParameterError, match="'spiral'"):
        Planner.from_name("circle")


@pytest.mark.parametrize("duration", [0.0, -1.0, math.nan, math.inf, "10", True])
def test_bad_duration_is_refused(duration: object) -> None:
    with pytest.raises(ParameterError) as info:
        Planner(Spiral(), duration)  # type: ignore[arg-type]
    assert info.value.name == "duration_s"
    assert "> 0 [s]" in str(info.value)


def test_non_trajectory_is_refused() -> None:
    with pytest.raises(ParameterError, match=r"'trajectory'.*sample"):
        Planner(object())  # type: ignore[arg-type]


@pytest.mark.parametrize("tick", [-1, 1.0, True])
def test_bad_tick_is_refused(tick: object) -> None:
    with pytest.raises(ParameterError, match="'tick'"):
        Planner(Spiral()).reference_at_tick(tick)  # type: ignore[arg-type]


def test_planner_is_read_only() -> None:
    planner = Planner(Spiral())
    with pytest.raises(AttributeError):
        planner.duration_s = 5.0  # type: ignore[misc]
    with pytest.raises(AttributeError):
        planner.extra = 1  # type: ignore[attr-defined]
