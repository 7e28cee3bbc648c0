"""The paper's raster scan (Eq. 49)."""

from __future__ import annotations

import math

import pytest

from firmware_py.jetson.trajectories import RasterScan
from tests.firmware.test_trajectories_checks import assert_consistent

US = 1_000_000  # [µs/s]
CORNERS_S = (60, 80, 140, 160)  # [s]


def eq49(t_s: float) -> tuple[float, float, float]:
    """Eq. 49 as printed, intervals closed on the right."""
    z = 0.1 * t_s - 30.0
    if t_s <= 60:
        return (0.5 * t_s, 0.0, z)
    if t_s <= 80:
        return (30.0, 0.5 * t_s - 30.0, z)
    if t_s <= 140:
        return (70.0 - 0.5 * t_s, 10.0, z)
    if t_s <= 160:
        return (0.0, 0.5 * t_s - 60.0, z)
    return (0.5 * t_s - 80.0, 20.0, z)


def test_positions_follow_eq49_over_the_whole_run() -> None:
    raster = RasterScan()
    for k in range(0, 11_001, 7):  # every 7th control tick, corners included
        t_us = k * 20_000
        ref = raster.sample(t_us)
        assert (ref.x, ref.y, ref.z) == pytest.approx(eq49(t_us / US), abs=1e-9), t_us


@pytest.mark.parametrize(
    ("t_s", "point"),
    [
        (0, (0.0, 0.0, -30.0)),
        (60, (30.0, 0.0, -24.0)),
        (80, (30.0, 10.0, -22.0)),
        (140, (0.0, 10.0, -16.0)),
        (160, (0.0, 20.0, -14.0)),
        (220, (30.0, 20.0, -8.0)),
    ],
)
def test_positions_at_leg_boundaries(t_s: int, point: tuple[float, float, float]) -> None:
    raster = RasterScan()
    at = raster.sample(t_s * US)
    assert (at.x, at.y, at.z) == pytest.approx(point, abs=1e-12)
    if t_s > 0:  # continuous: one microsecond earlier is 0.5 µm away
        before = raster.sample(t_s * US - 1)
        assert math.dist((before.x, before.y, before.z), point) < 1e-6


@pytest.mark.parametrize(
    ("corner_s", "theta_before", "theta_after", "v_after"),
    [
        (60, 0.0, math.pi / 2, (0.0, 0.5)),
        (80, math.pi / 2, math.pi, (-0.5, 0.0)),
        (140, math.pi, math.pi / 2, (0.0, 0.5)),
        (160, math.pi / 2, 0.0, (0.5, 0.0)),
    ],
)
def test_heading_steps_at_corners_and_the_corner_belongs_to_the_next_leg(
    corner_s: int, theta_before: float, theta_after: float, v_after: tuple[float, float]
) -> None:
    raster = RasterScan()
    before = raster.sample(corner_s * US - 1)
    at = raster.sample(corner_s * US)
    assert before.theta == pytest.approx(theta_before, abs=1e-15)
    assert at.theta == pytest.approx(theta_after, abs=1e-15)
    assert (at.vx, at.vy) == v_after
    assert abs(at.theta - before.theta) == pytest.approx(math.pi / 2, abs=1e-15)


def test_heading_never_wraps_to_minus_pi() -> None:
    thetas = {RasterScan().sample(k * 20_000).theta for k in range(11_001)}
    assert thetas == {0.0, math.pi / 2, math.pi}


def test_t0_belongs_to_leg_one() -> None:
    ref = RasterScan().sample(0)
    assert (ref.vx, ref.vy, ref.vz, ref.theta) == (0.5, 0.0, 0.1, 0.0)


@pytest.mark.parametrize(
    "t_s", [0.5, 30.0, 59.9, 60.1, 70.0, 100.0, 139.0, 141.0, 150.0, 190.0, 219.9]
)
def test_legs_are_consistent(t_s: float) -> None:
    raster = RasterScan()
    t_us = round(t_s * US)
    assert_consistent(raster, t_us)
    ref = raster.sample(t_us)
    assert (ref.u, ref.r, ref.w) == (0.5, 0.0, 0.1)
    assert (ref.ax, ref.ay, ref.az, ref.u_dot, ref.r_dot, ref.w_dot) == (0.0,) * 6


@pytest.mark.parametrize("t_us", [220 * US, 220 * US + 1, 300 * US, 10_000 * US])
def test_after_220_s_the_end_point_is_held(t_us: int) -> None:
    ref = RasterScan().sample(t_us)
    assert ref.t_us == t_us
    assert (ref.x, ref.y, ref.z) == pytest.approx((30.0, 20.0, -8.0), abs=1e-12)
    assert (ref.vx, ref.vy, ref.vz, ref.u, ref.r, ref.w) == (0.0,) * 6
    assert ref.theta == 0.0


def test_paper_start_and_run_length() -> None:
    assert RasterScan.paper_initial_pose == (0.0, -1.5, -25.0, math.pi / 4)
    assert RasterScan().initial_pose == RasterScan.paper_initial_pose
    assert RasterScan().default_duration_s == 220.0
    assert RasterScan.corner_times_s == (60.0, 80.0, 140.0, 160.0)
    # 5 m start error in z, as the paper says.
    assert RasterScan().sample(0).z - RasterScan.paper_initial_pose[2] == -5.0
