"""The one mapping between the project's z-up world frame and MAVLink's LOCAL_NED.

World frame (``firmware_py.signals``): x, y horizontal, z up (depth = −z), yaw θ about z,
counter-clockwise from x. MAVLink ``MAV_FRAME_LOCAL_NED``: x north, y east, z down, yaw
clockwise from north (seen from above).

Convention: the world frame is NED turned by π about its x axis, so our x is north and our
y is west::

    x_ned = x        y_ned = −y        z_ned = −z        yaw_ned = −θ

Velocities and accelerations map like positions (ẋ_ned = ẋ, ẏ_ned = −ẏ, ż_ned = −ż) and the
yaw rate like the yaw (r_ned = −r). The map is a proper rotation (determinant +1), it is
its own inverse, and it only flips signs: it is exact in float32 as in float64, so a value
that survives the float32 wire survives the frame change bit for bit. A continuous
(unwrapped) θ stays continuous. Every conversion returns +0.0 for a zero input (``0.0 − v``,
not ``−v``), so a zero never becomes −0.0 on the wire, where it would defeat MAVLink 2's
trailing-zero trimming.
"""

from __future__ import annotations


def world_to_ned(x: float, y: float, z: float) -> tuple[float, float, float]:
    """Map a world (z-up) position, velocity or acceleration vector to LOCAL_NED."""
    return (x + 0.0, 0.0 - y, 0.0 - z)


def ned_to_world(x_ned: float, y_ned: float, z_ned: float) -> tuple[float, float, float]:
    """Map a LOCAL_NED vector back to the world (z-up) frame (the inverse of world_to_ned)."""
    return (x_ned + 0.0, 0.0 - y_ned, 0.0 - z_ned)


def yaw_world_to_ned(theta: float) -> float:
    """Map the world yaw θ (CCW from x) or yaw rate r to the NED yaw (CW from north)."""
    return 0.0 - theta


def yaw_ned_to_world(yaw_ned: float) -> float:
    """Map a NED yaw or yaw rate back to the world θ or r (the inverse of yaw_world_to_ned)."""
    return 0.0 - yaw_ned
