"""Linear extended state observer, one channel (SPEC §7, Eqs. 42-45; Gao 2003).

For a channel ÿ = f(t, ·) + b τ with only y measured, the LESO estimates z1 ≈ y,
z2 ≈ ẏ (the velocity) and z3 ≈ f (the lumped disturbance: model terms plus Ω).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from firmware_py.reference.params import LesoChannel

TWO_PI = 2.0 * math.pi  # [rad]


@dataclass(frozen=True, slots=True)
class LesoState:
    """Observer state: z1 [unit], z2 [unit/s], z3 [unit/s²]."""

    z1: float = 0.0
    z2: float = 0.0
    z3: float = 0.0


def leso_init(y: float) -> LesoState:
    """Start the observer at the first measurement, at rest, with no disturbance."""
    return LesoState(z1=y, z2=0.0, z3=0.0)


def wrap_pi(angle: float) -> float:
    """Wrap an angle [rad] to (-π, π]."""
    a = math.fmod(angle + math.pi, TWO_PI)
    if a <= 0.0:
        a += TWO_PI
    return a - math.pi


def leso_step(p: LesoChannel, s: LesoState, y: float, tau: float, wrap: bool = False) -> LesoState:
    """One forward-Euler step of Eq. 44 with measurement ``y`` and applied input ``tau``.

    ``wrap`` wraps the innovation to (-π, π] (yaw channel, SPEC §7).
    """
    e = s.z1 - y  # Eq. 44: innovation
    if wrap:
        e = wrap_pi(e)
    T = p.T
    return LesoState(
        z1=s.z1 + T * (s.z2 - p.beta1 * e),
        z2=s.z2 + T * (s.z3 - p.beta2 * e + p.b * tau),
        z3=s.z3 + T * (-p.beta3 * e),
    )
