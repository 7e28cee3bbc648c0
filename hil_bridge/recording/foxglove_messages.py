"""Message builders of the Foxglove channels: the robot in 3D, and the run's log. No I/O.

Frames (``foxglove.FrameTransform``): ``world`` is the scenario's world frame (x, y
horizontal, z up, yaw counter-clockwise about z, as docs/trajectories.md); its children
are ``truth`` (the plant), ``reference`` (the planner) and ``leso`` (the firmware's view:
the x, y of the position fix it used, the LESO's z1w and z1r). The scene
(``foxglove.SceneUpdate``) is written once: the reference path as a line in ``world``, and
spheres locked to ``truth`` and ``reference``, so Foxglove's 3D panel shows the robot
following its path. Timestamps are simulated time.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from hil_bridge.recording.foxglove_schemas import LINE_TYPE, LOG_LEVEL
from sim_plant.actuators import LEVER_ARM_M

__all__ = [
    "LESO_FRAME",
    "REFERENCE_FRAME",
    "ROBOT_DIAMETER_M",
    "TRUTH_FRAME",
    "WORLD_FRAME",
    "decimate",
    "frame_transform",
    "log_message",
    "scene_update",
    "timestamp",
    "yaw_quaternion",
]

NS_PER_S = 1_000_000_000
WORLD_FRAME = "world"
TRUTH_FRAME = "truth"
REFERENCE_FRAME = "reference"
LESO_FRAME = "leso"
ROBOT_DIAMETER_M = 2 * LEVER_ARM_M  # [m] drawn size: the lever arm is ~ the hull radius
PATH_THICKNESS_M = 0.02  # [m] the reference path's line
MAX_PATH_POINTS = 2_000  # points of the path line: a 220 s raster at 50 Hz has 11,000 ticks
ROBOT_RGBA = (1.0, 0.55, 0.0, 1.0)  # orange
REFERENCE_RGBA = (0.1, 0.8, 0.3, 0.5)  # translucent green
PATH_RGBA = (0.2, 0.5, 1.0, 1.0)  # blue

Point = tuple[float, float, float]


def timestamp(t_ns: int) -> dict[str, int]:
    """Foxglove ``time`` of simulated time ``t_ns`` [ns]."""
    sec, nsec = divmod(t_ns, NS_PER_S)
    return {"sec": sec, "nsec": nsec}


def yaw_quaternion(theta: float) -> dict[str, float]:
    """Rotation by ``theta`` [rad] about +z as a unit quaternion (x, y, z, w)."""
    half = 0.5 * theta
    return {"x": 0.0, "y": 0.0, "z": math.sin(half), "w": math.cos(half)}


def frame_transform(t_ns: int, child: str, position: Point, theta: float) -> dict[str, Any]:
    """``foxglove.FrameTransform`` of frame ``child`` in ``world`` at ``t_ns`` [ns]:
    ``position`` (x, y, z) [m], yaw ``theta`` [rad]."""
    x, y, z = position
    return {
        "timestamp": timestamp(t_ns),
        "parent_frame_id": WORLD_FRAME,
        "child_frame_id": child,
        "translation": {"x": x, "y": y, "z": z},
        "rotation": yaw_quaternion(theta),
    }


def log_message(t_ns: int, level: str, message: str, name: str) -> dict[str, Any]:
    """``foxglove.Log`` at ``t_ns`` [ns]; ``level`` is a name of ``LOG_LEVEL``."""
    return {
        "timestamp": timestamp(t_ns),
        "level": LOG_LEVEL[level],
        "message": message,
        "name": name,
        "file": "",
        "line": 0,
    }


def decimate(points: Sequence[Point], max_points: int = MAX_PATH_POINTS) -> list[Point]:
    """At most ``max_points`` evenly strided points, the first and the last kept."""
    if max_points < 2:
        raise ValueError(f"max_points = {max_points!r} is not allowed: 2 or more")
    if len(points) <= max_points:
        return list(points)
    step = math.ceil((len(points) - 1) / (max_points - 1))
    out = list(points[::step])
    if out[-1] != points[-1]:
        out.append(points[-1])
    return out


def _color(rgba: tuple[float, float, float, float]) -> dict[str, float]:
    r, g, b, a = rgba
    return {"r": r, "g": g, "b": b, "a": a}


_IDENTITY_POSE = {
    "position": {"x": 0.0, "y": 0.0, "z": 0.0},
    "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0},
}


def _sphere(diameter_m: float, rgba: tuple[float, float, float, float]) -> dict[str, Any]:
    return {
        "pose": _IDENTITY_POSE,
        "size": {"x": diameter_m, "y": diameter_m, "z": diameter_m},
        "color": _color(rgba),
    }


def _entity(t_ns: int, frame_id: str, entity_id: str, **primitives: Any) -> dict[str, Any]:
    # every field of foxglove.SceneEntity, the unused primitive lists empty
    entity: dict[str, Any] = {
        "timestamp": timestamp(t_ns),
        "frame_id": frame_id,
        "id": entity_id,
        "lifetime": {"sec": 0, "nsec": 0},  # zero: until replaced
        "frame_locked": frame_id != WORLD_FRAME,  # markers move with their frame
        "metadata": [],
    }
    for kind in ("arrows", "cubes", "spheres", "cylinders", "lines", "triangles", "texts"):
        entity[kind] = primitives.get(kind, [])
    entity["models"] = []
    return entity


def scene_update(
    t_ns: int, path: Sequence[Point], robot_diameter_m: float = ROBOT_DIAMETER_M
) -> dict[str, Any]:
    """``foxglove.SceneUpdate``: the reference path, the robot and the reference marker.

    ``path`` is the reference position (x, y, z) [m] in ``world``, in time order (give it
    already :func:`decimate`-d). The robot is a sphere with a heading arrow, locked to the
    ``truth`` frame; the reference is a smaller translucent sphere on ``reference``.
    """
    line = {
        "type": LINE_TYPE["LINE_STRIP"],
        "pose": _IDENTITY_POSE,
        "thickness": PATH_THICKNESS_M,
        "scale_invariant": False,
        "points": [{"x": x, "y": y, "z": z} for x, y, z in path],
        "color": _color(PATH_RGBA),
        "colors": [],
        "indices": [],
    }
    arrow = {
        "pose": _IDENTITY_POSE,  # +x of the body frame: the heading
        "shaft_length": robot_diameter_m,
        "shaft_diameter": 0.1 * robot_diameter_m,
        "head_length": 0.3 * robot_diameter_m,
        "head_diameter": 0.25 * robot_diameter_m,
        "color": _color(ROBOT_RGBA),
    }
    return {
        "deletions": [],
        "entities": [
            _entity(t_ns, WORLD_FRAME, "reference_path", lines=[line]),
            _entity(
                t_ns,
                TRUTH_FRAME,
                "robot",
                spheres=[_sphere(robot_diameter_m, ROBOT_RGBA)],
                arrows=[arrow],
            ),
            _entity(
                t_ns,
                REFERENCE_FRAME,
                "reference_marker",
                spheres=[_sphere(0.5 * robot_diameter_m, REFERENCE_RGBA)],
            ),
        ],
    }
