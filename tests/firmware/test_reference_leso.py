"""LESO of the golden model (SPEC §7)."""

from __future__ import annotations

import math

import pytest

from firmware_py.errors import ParameterError
from firmware_py.reference.leso import leso_init, leso_step, wrap_pi
from firmware_py.reference.params import LesoChannel


def test_gains_follow_bandwidth_parametrization() -> None:
    ch = LesoChannel(omega0=35.0, b=2.4)
    assert (ch.beta1, ch.beta2, ch.beta3) == (105.0, 3675.0, 42875.0)


def test_unstable_bandwidth_is_refused() -> None:
    with pytest.raises(ParameterError, match="omega0"):
        LesoChannel(omega0=100.0, b=1.0)


def test_leso_estimates_velocity_and_constant_disturbance() -> None:
    """Double integrator ÿ = f + b τ, f = −0.8, under a PD law plus a sine: z2 → ẏ, z3 → f."""
    ch = LesoChannel(omega0=30.0, b=2.8)
    f_true = -0.8
    y, v = 0.5, 0.0
    s = leso_init(y)
    dt = 0.0005
    for k in range(4000):  # 80 s of control ticks
        tau = (-4.0 * y - 4.0 * v) / ch.b + 0.2 * math.sin(0.05 * k)
        s = leso_step(ch, s, y, tau)
        for _ in range(40):  # the true plant, finely integrated over the tick
            a = f_true + ch.b * tau
            y += v * dt + 0.5 * a * dt * dt
            v += a * dt
    assert s.z2 == pytest.approx(v, abs=2e-3)
    assert s.z3 == pytest.approx(f_true, abs=0.05)


def test_wrapped_innovation_handles_pi_crossing() -> None:
    ch = LesoChannel(omega0=24.0, b=476.2)
    s = leso_init(math.pi - 0.01)
    wrapped = leso_step(ch, s, -math.pi + 0.01, 0.0, wrap=True)
    # the innovation is −0.02 rad, not 2π − 0.02
    assert wrapped.z1 == pytest.approx(math.pi - 0.01 + 0.02 * 0.02 * 72.0)


@pytest.mark.parametrize(
    ("angle", "wrapped"),
    [
        (0.0, 0.0),
        (math.pi, math.pi),
        (-math.pi, math.pi),
        (3 * math.pi, math.pi),
        (2 * math.pi + 0.1, 0.1),
        (-0.1, -0.1),
    ],
)
def test_wrap_pi_range(angle: float, wrapped: float) -> None:
    assert wrap_pi(angle) == pytest.approx(wrapped, abs=1e-12)
