"""The Jetson planner: one trajectory turned into the per-tick reference stream.

Pure: no I/O, no clock. The caller (the Jetson app) asks for the reference of the tick it
is about to send; encoding it as MAVLink and writing it to the UART happen elsewhere.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from typing import Any

from firmware_py.errors import ParameterError
from firmware_py.jetson.trajectories import (
    US_PER_S,
    Pose,
    Trajectory,
    make_trajectory,
    seconds_from_us,
)
from firmware_py.signals import CONTROL_PERIOD_US, Reference


class Planner:
    """A trajectory with a run length, sampled on the 50 Hz control grid.

    ``duration_s`` defaults to the trajectory's ``default_duration_s`` (spiral 100 s,
    raster 220 s, waypoints until the last point, helix one turn, hover 60 s). A run
    covers the half-open interval [0, duration): its ticks are k · 20 ms for
    k = 0 … ``tick_count`` − 1. Sampling past the run is allowed and returns what the
    trajectory defines there (a hold for the raster and waypoints).
    """

    __slots__ = ("_duration_s", "_trajectory")

    def __init__(self, trajectory: Trajectory, duration_s: float | None = None) -> None:
        if not isinstance(trajectory, Trajectory):
            raise ParameterError(
                "trajectory",
                trajectory,
                "a trajectory with sample(t_us), default_duration_s and initial_pose "
                "(e.g. Spiral(), RasterScan())",
            )
        if duration_s is None:
            duration = float(trajectory.default_duration_s)
        elif isinstance(duration_s, bool) or not isinstance(duration_s, int | float):
            raise ParameterError("duration_s", duration_s, "a finite number > 0 [s] or None")
        else:
            duration = float(duration_s)
        if not (math.isfinite(duration) and duration > 0.0):
            raise ParameterError("duration_s", duration_s, "a finite number > 0 [s] or None")
        self._trajectory = trajectory
        self._duration_s = duration

    @classmethod
    def from_name(cls, name: str, duration_s: float | None = None, **params: Any) -> Planner:
        """A planner for the registered trajectory ``name`` built from ``params``."""
        return cls(make_trajectory(name, **params), duration_s)

    @property
    def trajectory(self) -> Trajectory:
        """The trajectory being planned."""
        return self._trajectory

    @property
    def default_duration_s(self) -> float:
        """The trajectory's default run length [s] (spiral 100 s, raster 220 s)."""
        return float(self._trajectory.default_duration_s)

    @property
    def duration_s(self) -> float:
        """This run's length [s]: the one given, else the default."""
        return self._duration_s

    @property
    def duration_us(self) -> int:
        """This run's length [µs], rounded to the nearest microsecond."""
        return round(self._duration_s * US_PER_S)

    @property
    def tick_count(self) -> int:
        """Control ticks in [0, duration): ⌈duration_us / 20 000⌉."""
        return -(-self.duration_us // CONTROL_PERIOD_US)

    @property
    def initial_pose(self) -> Pose:
        """Where the robot starts (the paper's start state for the spiral and raster)."""
        return self._trajectory.initial_pose

    def reference(self, t_us: int) -> Reference:
        """The reference valid at ``t_us`` [µs since the start of the run, ≥ 0]."""
        return self._trajectory.sample(t_us)

    def reference_at_tick(self, tick: int) -> Reference:
        """The reference of control tick ``tick`` (t = tick · 20 000 µs)."""
        if isinstance(tick, bool) or not isinstance(tick, int) or tick < 0:
            raise ParameterError("tick", tick, "an integer tick index >= 0")
        return self._trajectory.sample(tick * CONTROL_PERIOD_US)

    def references(self) -> Iterator[Reference]:
        """The references of every tick of the run, in order."""
        for tick in range(self.tick_count):
            yield self._trajectory.sample(tick * CONTROL_PERIOD_US)

    def is_finished(self, t_us: int) -> bool:
        """Whether ``t_us`` [µs] is at or past the end of the run."""
        seconds_from_us(t_us)
        return int(t_us) >= self.duration_us

    def __repr__(self) -> str:
        return f"Planner({self._trajectory!r}, duration_s={self._duration_s!r})"
