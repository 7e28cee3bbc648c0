"""Linear extended state observer, one channel (SPEC §7, Eqs. 42-45; Gao 2003).

For a channel ÿ = f(t, ·) + b τ with only y measured, the LESO estimates z1 ≈ y,
z2 ≈ ẏ (the velocity) and z3 ≈ f (the lumped disturbance: model terms plus Ω).

A missed sample: the firmware feeds the observer its own prediction (e = 0, an open-loop
step). Gao's gains are designed for a sample every tick: with ω0 T = 0.7 (surge) the
error over two missed ticks and a sample grows 2.5× (the spectral radius of
(A − L C) A²), so a sensor that drops samples in runs makes the observer diverge.
The first sample after n missed ticks is therefore corrected with the gains
:func:`gap_gains` places for that cycle: the error over the n + 1 ticks decays as
(1 − ω0 T)^(n+1), as n + 1 sampled ticks would (a deviation from the paper, which
samples every tick: docs/deviations.md).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from fractions import Fraction

from firmware_py.reference.params import LesoChannel
from firmware_py.stm32.qformats import LESO_GAP_MAX

TWO_PI = 2.0 * math.pi  # [rad]
GAP_MAX = LESO_GAP_MAX  # [ticks] the longest run of missed samples with gains of its own


def gap_gains(omega0: Fraction, T: Fraction, n: int) -> tuple[Fraction, Fraction, Fraction]:
    """The correction gains (K1, K2, K3) of the first sample after ``n`` missed ticks.

    Exact (rational). Over the cycle of n open-loop steps and one corrected step the
    observer error moves by Φ − K C_n, with Φ = A^(n+1), A = [[1, T, 0], [0, 1, T],
    [0, 0, 1]] the forward-Euler transition and C_n = C A^n = [1, p, q] (C = [1, 0, 0]).
    With w = z − 1, a = (n+1) T, b = (n+1) n T²/2, p = n T, q = n (n−1) T²/2, its
    characteristic polynomial is w³ + (K1 + p K2 + q K3) w² + (a K2 + (b + p a) K3) w
    + a² K3; matching (w + d)³, d = 1 − (1 − ω0 T)^(n+1), places the three eigenvalues at
    (1 − ω0 T)^(n+1), the decay of n + 1 sampled ticks. n = 0 gives Gao's gains
    T (β1, β2, β3) = T (3ω0, 3ω0², ω0³). The step is then z ← A z − K e + T b τ (Eq. 44
    with T βi replaced by Ki).
    """
    if n < 0:
        raise ValueError(f"gap_gains: n = {n}, a count of missed ticks (>= 0)")
    m = n + 1
    d = 1 - (1 - omega0 * T) ** m
    a, b = m * T, Fraction(m * n, 2) * T * T
    p, q = n * T, Fraction(n * (n - 1), 2) * T * T
    k3 = d**3 / (a * a)
    k2 = (3 * d * d - (b + p * a) * k3) / a
    k1 = 3 * d - p * k2 - q * k3
    return k1, k2, k3


@functools.cache
def gap_gains_exact(omega0: float, T: float) -> tuple[tuple[Fraction, Fraction, Fraction], ...]:
    """(K1, K2, K3) of gaps 1..GAP_MAX, exact (computed once per channel tuning)."""
    w0, t = Fraction(omega0), Fraction(T)
    return tuple(gap_gains(w0, t, n) for n in range(1, GAP_MAX + 1))


def gap_gain_table(p: LesoChannel) -> tuple[tuple[float, float, float], ...]:
    """(K1, K2, K3) of gaps 1..GAP_MAX for the float law."""
    return tuple((float(k1), float(k2), float(k3)) for k1, k2, k3 in gap_gains_exact(p.omega0, p.T))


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


def leso_step(
    p: LesoChannel,
    s: LesoState,
    y: float,
    tau: float,
    wrap: bool = False,
    *,
    gap: int = 0,
    gains: tuple[tuple[float, float, float], ...] = (),
) -> LesoState:
    """One forward-Euler step of Eq. 44 with measurement ``y`` and applied input ``tau``.

    ``wrap`` wraps the innovation to (-π, π] (yaw channel, SPEC §7). ``gap``: the ticks
    missed before this sample; > 0 corrects with ``gains[min(gap, GAP_MAX) − 1]``
    (:func:`gap_gain_table`) in place of T (β1, β2, β3).
    """
    e = s.z1 - y  # Eq. 44: innovation
    if wrap:
        e = wrap_pi(e)
    T = p.T
    if gap > 0:
        k1, k2, k3 = gains[min(gap, GAP_MAX) - 1]
        return LesoState(
            z1=s.z1 + T * s.z2 - k1 * e,
            z2=s.z2 + T * (s.z3 + p.b * tau) - k2 * e,
            z3=s.z3 - k3 * e,
        )
    return LesoState(
        z1=s.z1 + T * (s.z2 - p.beta1 * e),
        z2=s.z2 + T * (s.z3 - p.beta2 * e + p.b * tau),
        z3=s.z3 + T * (-p.beta3 * e),
    )
