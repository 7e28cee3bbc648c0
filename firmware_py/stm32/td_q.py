"""Tracking differentiator with Han's fhan in fixed point (SPEC §6, Eqs. 36-39; Han 2009).

The integer twin of :mod:`firmware_py.reference.td`. The tracked signal v and v1 are
Q5.26 (:data:`VEL_FRAC`), the derivative v2 and fhan Q10.21 (:data:`DOT_FRAC`). fhan needs
no division: with d = R h0, −R a / d = −a / h0, and y / h0 is a product with the constant
1/h0. Its square root is the exact integer root of an int64 (d² + 8 R |y|, Q20.42), so
the only rounding is the floor of that root. Everything is an int64 product or sum of
int32 operands; the only clamps (counted) are x1 = v1 − v and y, and the state.
"""

from __future__ import annotations

from dataclasses import dataclass

from firmware_py.stm32.qformats import DOT_FRAC, VEL_FRAC
from firmware_py.stm32.qmath import (
    INT32_MAX,
    INT32_MIN,
    isqrt_u64,
    q_mac,
    rshift_round,
    sat_clamp,
    sat_round32,
)

_SHIFT_Y = 31 + DOT_FRAC - VEL_FRAC  # h0 (Q0.31) · x2 (Q21) = Q52 → y in Q26: shift 26
_SHIFT_V1 = 31 + DOT_FRAC - VEL_FRAC  # h (Q0.31) · v2 (Q21) = Q52, v1 << 26 is Q52
_SHIFT_V2 = 31  # h (Q0.31) · fh (Q21) = Q52, v2 << 31 is Q52
_SHIFT_INV_Y = VEL_FRAC - DOT_FRAC  # y/h0: Q26 · Q(f) → Q21: shift f + 5


@dataclass(frozen=True, slots=True)
class TdParamsQ:
    """Integer constants of one TD (built from :class:`TdParams` at the HAL edge)."""

    h_q: int  # h [s] in Q0.31, the integration step (0.01 s)
    h0_q: int  # h0 [s] in Q0.31, fhan's filter factor
    inv_h0_q: int  # 1/h0 [1/s] in Q(31 − f).f, f = inv_h0_frac
    inv_h0_frac: int  # fraction bits of inv_h0_q
    d_q: int  # d = R h0 [unit/s] in Q10.21
    d_sq: int  # d_q² (int64, Q20.42): d² exactly as the root sees it
    d0_q: int  # d0 = h0 d [unit] in Q5.26
    r8_q: int  # 8R [unit/s²] in Q15.16, so that 8R|y| is Q20.42 like d²
    r_q: int  # R [unit/s²] in Q10.21, fhan's bound
    steps: int  # TD steps per control tick (2: h = 0.01 s, T = 0.02 s)
    sat_index: int  # first of this TD's 3 saturation counters (v1, v2, fhan arguments)


@dataclass(frozen=True, slots=True)
class TdStateQ:
    """TD state: v1 [unit, Q5.26] tracks the signal, v2 [unit/s, Q10.21] its derivative."""

    v1: int = 0
    v2: int = 0


def td_init_q(v: int) -> TdStateQ:
    """Start the TD on the signal's first value (Q5.26) with zero derivative."""
    return TdStateQ(v1=v, v2=0)


# int64 accumulator → int32: rounded shift, counted clamp (C: ``__SSAT`` + count)
_sat_round = sat_round32


def fhan_q(p: TdParamsQ, x1: int, x2: int, counters: list[int], index: int) -> int:
    """Han's fhan(x1, x2, R, h0) in Q10.21 for x1 in Q5.26 and x2 in Q10.21 (SPEC §6).

    Same branches as the float fhan: y = x1 + h0 x2; a = x2 + (a0 − d)/2 · sign(y) when
    |y| > d0, else x2 + y/h0; fhan = −a/h0 when |a| ≤ d, else −R sign(a). A clamped y
    increments ``counters[index]``. The error bound against the real fhan is derived in
    ``docs/fixed_point.md`` (:func:`firmware_py.stm32.binding.fhan_error_bound`).
    """
    y = _sat_round(q_mac(x1 << _SHIFT_Y, p.h0_q, x2), _SHIFT_Y, counters, index)  # [Q26]
    ay = -y if y < 0 else y  # |y| ≤ 2^31: fits int64
    if ay > p.d0_q:
        # a0 = sqrt(d² + 8R|y|): Q42 → Q21; floor root, |error| < 1 LSB. Sum < 2^63.
        a0 = isqrt_u64(q_mac(p.d_sq, p.r8_q, ay))
        half = rshift_round(a0 - p.d_q, 1)  # (a0 − d)/2 [Q21]
        a = x2 + half if y > 0 else x2 - half  # int64: never clamped, only compared
    else:
        a = x2 + rshift_round(q_mac(0, p.inv_h0_q, y), p.inv_h0_frac + _SHIFT_INV_Y)  # y/h0
    if -p.d_q <= a <= p.d_q:
        return rshift_round(q_mac(0, -p.inv_h0_q, a), p.inv_h0_frac)  # −a/h0 = −R a/d
    return -p.r_q if a > 0 else p.r_q  # −R sign(a)


def td_step_q(p: TdParamsQ, s: TdStateQ, v: int, counters: list[int]) -> TdStateQ:
    """Advance one control tick: ``steps`` steps of Eqs. 38-39 with ``v`` (Q5.26) held.

    Counters (consecutive from ``p.sat_index``, see
    :class:`~firmware_py.stm32.qformats.Sat`): v1, v2, fhan's arguments x1 and y.
    """
    v1, v2 = s.v1, s.v2
    index_v1 = p.sat_index
    i_v2 = index_v1 + 1
    i_fh = index_v1 + 2
    for _ in range(p.steps):
        x1 = sat_clamp(v1 - v, INT32_MIN, INT32_MAX, counters, i_fh)  # Eq. 38: v1(k) − v(k)
        fh = fhan_q(p, x1, v2, counters, i_fh)
        # Eq. 39 (typo corrected): both updates from v1(k), v2(k)
        v1, v2 = (
            _sat_round(q_mac(v1 << _SHIFT_V1, p.h_q, v2), _SHIFT_V1, counters, index_v1),
            _sat_round(q_mac(v2 << _SHIFT_V2, p.h_q, fh), _SHIFT_V2, counters, i_v2),
        )
    return TdStateQ(v1=v1, v2=v2)
