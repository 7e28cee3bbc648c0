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

TWO_PI = 2.0 * math.pi  # [rad]
# [ticks] the longest run of missed samples with gains of its own (0.64 s: longer than the
# 0.5 s after which the fix, the input missed longest, is lost and no longer fed back);
# a longer run takes the last entry
GAP_MAX = 32

Matrix3 = list[list[Fraction]]


def _euler_power(m: int, T: Fraction) -> Matrix3:
    """A^m of the LESO's forward-Euler transition A = [[1, T, 0], [0, 1, T], [0, 0, 1]]."""
    one, zero = Fraction(1), Fraction(0)
    return [[one, m * T, Fraction(m * (m - 1), 2) * T * T], [zero, one, m * T], [zero, zero, one]]


def _det3(m: Matrix3) -> Fraction:
    return (
        m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
        - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
        + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
    )


def gap_gains(omega0: Fraction, T: Fraction, n: int) -> tuple[Fraction, Fraction, Fraction]:
    """The correction gains (K1, K2, K3) of the first sample after ``n`` missed ticks.

    Exact (rational). Over the cycle of n open-loop steps and one corrected step the
    observer error moves by Φ − K C_n, with Φ = A^(n+1) and C_n = C A^n (C = [1, 0, 0]);
    Ackermann's formula places its three eigenvalues at (1 − ω0 T)^(n+1), the decay of
    n + 1 sampled ticks. n = 0 gives Gao's gains T (β1, β2, β3) = T (3ω0, 3ω0², ω0³).
    The step is then z ← A z − K e + T b τ (Eq. 44 with T βi replaced by Ki).
    """
    if n < 0:
        raise ValueError(f"gap_gains: n = {n}, a count of missed ticks (>= 0)")
    mu = (1 - omega0 * T) ** (n + 1)
    phi = _euler_power(n + 1, T)
    # the observability matrix's rows C_n Φ^j = the first row of A^(n + j (n + 1))
    rows = [_euler_power(n + j * (n + 1), T)[0] for j in range(3)]
    d = _det3(rows)
    e3 = (Fraction(0), Fraction(0), Fraction(1))
    # v = O⁻¹ e3 by Cramer's rule
    v = [
        _det3([[e3[i] if j == c else rows[i][j] for j in range(3)] for i in range(3)]) / d
        for c in range(3)
    ]
    # K = (Φ − μ I)³ v: the characteristic polynomial (z − μ)³ evaluated at Φ
    pm = [[phi[i][j] - (mu if i == j else Fraction(0)) for j in range(3)] for i in range(3)]
    zero = Fraction(0)
    p2 = [[sum((pm[i][k] * pm[k][j] for k in range(3)), zero) for j in range(3)] for i in range(3)]
    p3 = [[sum((p2[i][k] * pm[k][j] for k in range(3)), zero) for j in range(3)] for i in range(3)]
    k1, k2, k3 = (sum((p3[i][k] * v[k] for k in range(3)), zero) for i in range(3))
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
