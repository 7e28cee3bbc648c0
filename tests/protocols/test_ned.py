"""The one world (z up) ↔ LOCAL_NED mapping: round trips, exactness, heading consistency."""

from __future__ import annotations

import math

from hypothesis import given
from hypothesis import strategies as st

from protocols.ned import ned_to_world, world_to_ned, yaw_ned_to_world, yaw_world_to_ned
from tests.protocols.conftest import f32

finite = st.floats(allow_nan=False, allow_infinity=False)


@given(finite, finite, finite)
def test_vector_round_trip_is_exact(x: float, y: float, z: float) -> None:
    assert ned_to_world(*world_to_ned(x, y, z)) == (x, y, z)
    assert world_to_ned(*ned_to_world(x, y, z)) == (x, y, z)


@given(finite)
def test_yaw_round_trip_is_exact(theta: float) -> None:
    assert yaw_ned_to_world(yaw_world_to_ned(theta)) == theta


def test_axes() -> None:
    # z up → z down, y (west) → east with a sign flip, x (north) unchanged.
    assert world_to_ned(1.0, 2.0, 3.0) == (1.0, -2.0, -3.0)
    assert yaw_world_to_ned(0.5) == -0.5


def test_zero_never_becomes_negative_zero() -> None:
    for v in world_to_ned(0.0, 0.0, 0.0) + ned_to_world(0.0, -0.0, 0.0):
        assert math.copysign(1.0, v) == 1.0
    assert math.copysign(1.0, yaw_world_to_ned(0.0)) == 1.0


@given(st.floats(-50.0, 50.0), st.floats(0.01, 5.0))
def test_heading_and_velocity_map_consistently(theta: float, u: float) -> None:
    # A robot moving forward at speed u with yaw θ moves along (cos ψ, sin ψ) in NED,
    # ψ = yaw_ned: the yaw map and the vector map must agree.
    vn = world_to_ned(u * math.cos(theta), u * math.sin(theta), 0.0)
    psi = yaw_world_to_ned(theta)
    assert math.isclose(vn[0], u * math.cos(psi), abs_tol=1e-9)
    assert math.isclose(vn[1], u * math.sin(psi), abs_tol=1e-9)


def test_map_is_a_proper_rotation() -> None:
    cols = [world_to_ned(*e) for e in ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))]
    (a, b, c), (d, e, f), (g, h, i) = cols
    det = a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)
    assert det == 1.0


@given(finite, finite, finite)
def test_map_commutes_with_float32_rounding(x: float, y: float, z: float) -> None:
    # Only sign flips: rounding to float32 before or after the map gives the same bits.
    if max(abs(x), abs(y), abs(z)) > 3e38:
        return
    assert tuple(f32(v) for v in world_to_ned(x, y, z)) == world_to_ned(f32(x), f32(y), f32(z))
