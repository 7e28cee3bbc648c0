"""Linear extended state observer in fixed point, one channel (SPEC §7, Eqs. 42-45).

The integer twin of :mod:`firmware_py.reference.leso`. Per channel: z1 in the format of
the measurement y (Q8.23 m, or Q9.22 rad for yaw), z2 in Q5.26, z3 in Q10.21, the
innovation e = z1 − y in Q3.28. Each update of Eq. 44 is ONE int64 accumulator::

    z1 ← round((z1 · 2^G1 + [T]·z2 + [−Tβ1]·e) / 2^G1)
    z2 ← round((z2 · 2^G2 + [T]·z3 + [−Tβ2]·e + [T b]·τ) / 2^G2)
    z3 ← round((z3 · 2^G3 + [−Tβ3]·e) / 2^G3)

where each bracketed constant is stored with the fraction bits that put its product in
the accumulator's format (Q(f_out + G)); T·β3 = 857.5 (surge) is thus never formed as
β3 = 42875 times a small e, and T = 0.02 s keeps 27+ significant bits. The guards G are
chosen when the constants are built (:func:`firmware_py.stm32.binding.params_q`) as the
largest for which every constant fits int32 and no accumulator can reach 2^63.

The first sample after n missed ticks (their values the observer's own prediction) is
corrected with the constants ``gap_nb`` holds for that n in place of −Tβ1, −Tβ2, −Tβ3
(:func:`firmware_py.reference.leso.gap_gains`, in the same formats and guards).
"""

from __future__ import annotations

from dataclasses import dataclass

from firmware_py.stm32.qformats import INNOV_FRAC, LESO_GAP_MAX
from firmware_py.stm32.qmath import (
    INT32_MAX,
    INT32_MIN,
    q_mac,
    rshift_round,
    sat_clamp,
    sat_round32,
    wrap32,
    wrap_pi_q,
)


@dataclass(frozen=True, slots=True)
class LesoParamsQ:
    """Integer constants of one LESO channel (built from :class:`LesoChannel`)."""

    y_frac: int  # fraction bits of y and z1 (23: m, 22: rad)
    tau_frac: int  # fraction bits of the applied τ (23: N, 28: N·m)
    modular: bool  # z1 and y wrap modulo 2^32 (surge arc length, SPEC §7)
    wrap: bool  # wrap the innovation to (−π, π] (yaw channel)
    g1: int  # guard bits of the z1 accumulator
    t1: int  # T [s] for z2 (Q26): fraction bits y_frac + g1 − 26
    nb1: int  # −T β1 [-] for e (Q28): fraction bits y_frac + g1 − 28
    g2: int  # guard bits of the z2 accumulator
    t2: int  # T [s] for z3 (Q21): fraction bits 26 + g2 − 21
    nb2: int  # −T β2 [1/s] for e (Q28): fraction bits 26 + g2 − 28
    tb: int  # T b for τ: fraction bits 26 + g2 − tau_frac
    g3: int  # guard bits of the z3 accumulator
    nb3: int  # −T β3 [1/s²] for e (Q28): fraction bits 21 + g3 − 28
    sat_index: int  # first of this channel's 4 saturation counters (e, z1, z2, z3)
    # −K1, −K2, −K3 (formats of nb1, nb2, nb3) of gaps 1..LESO_GAP_MAX: gap n at 3(n−1)
    gap_nb: tuple[int, ...] = ()


@dataclass(frozen=True, slots=True)
class LesoStateQ:
    """Observer state: z1 (format of y), z2 [Q5.26], z3 [Q10.21]."""

    z1: int = 0
    z2: int = 0
    z3: int = 0


def leso_init_q(y: int) -> LesoStateQ:
    """Start the observer at the first measurement, at rest, with no disturbance."""
    return LesoStateQ(z1=y, z2=0, z3=0)


# int64 accumulator → int32: rounded shift, counted clamp (C: ``__SSAT`` + count)
_sat_round = sat_round32


def innovation_q(p: LesoParamsQ, z1: int, y: int, counters: list[int], index: int) -> int:
    """e = z1 − y in Q3.28 (Eq. 44); clamped to ±8 (counted at ``index``).

    Modular channel: the int32 wrap-around difference (exact while |z1 − y| < half the
    wrap period). Yaw: wrapped to (−π, π], which always fits. Otherwise the exact
    difference.
    """
    if p.modular:
        e = wrap32(z1 - y)
    elif p.wrap:
        e = wrap_pi_q(z1 - y, p.y_frac)
    else:
        e = z1 - y  # int64 in C: both operands are int32
    return sat_clamp(e << (INNOV_FRAC - p.y_frac), INT32_MIN, INT32_MAX, counters, index)


def leso_step_q(
    p: LesoParamsQ, s: LesoStateQ, y: int, tau: int, counters: list[int], *, gap: int = 0
) -> LesoStateQ:
    """One forward-Euler step of Eq. 44 with measurement ``y`` and applied input ``tau``.

    ``gap``: the ticks missed before this sample; > 0 takes the correction constants of
    ``min(gap, LESO_GAP_MAX)`` from ``p.gap_nb``. Counters (consecutive from
    ``p.sat_index``): innovation, z1, z2, z3.
    """
    index_e = p.sat_index
    e = innovation_q(p, s.z1, y, counters, index_e)
    nb1, nb2, nb3 = p.nb1, p.nb2, p.nb3
    if gap > 0:
        n = min(gap, LESO_GAP_MAX) - 1
        i = (n << 1) + n  # 3 constants per gap
        nb1, nb2, nb3 = p.gap_nb[i], p.gap_nb[i + 1], p.gap_nb[i + 2]
    acc1 = q_mac(q_mac(s.z1 << p.g1, p.t1, s.z2), nb1, e)  # z1 + T (z2 − β1 e)
    if p.modular:
        z1 = wrap32(rshift_round(acc1, p.g1))  # arc length: modulo 2^32 by design
    else:
        z1 = _sat_round(acc1, p.g1, counters, index_e + 1)
    acc2 = q_mac(q_mac(q_mac(s.z2 << p.g2, p.t2, s.z3), nb2, e), p.tb, tau)
    z2 = _sat_round(acc2, p.g2, counters, index_e + 2)  # z2 + T (z3 − β2 e + b τ)
    z3 = _sat_round(q_mac(s.z3 << p.g3, nb3, e), p.g3, counters, index_e + 3)  # z3 − T β3 e
    return LesoStateQ(z1=z1, z2=z2, z3=z3)
