"""Jetson (companion computer) side: trajectory generation and the planner.

Float64 throughout. The planner is pure; sending its references as MAVLink is done by the
Jetson app with the codecs of :mod:`protocols`.
"""

from firmware_py.jetson.planner import Planner
from firmware_py.jetson.trajectories import (
    TRAJECTORIES,
    Helix,
    Hover,
    RasterScan,
    Spiral,
    Trajectory,
    Waypoints,
    make_trajectory,
)

__all__ = [
    "TRAJECTORIES",
    "Helix",
    "Hover",
    "Planner",
    "RasterScan",
    "Spiral",
    "Trajectory",
    "Waypoints",
    "make_trajectory",
]
