"""Tracking differentiator with Han's fhan (SPEC §6, Eqs. 36-39; Han 2009).

v1 tracks the input v, v2 tracks its derivative. The TD integrates with step h = 0.01 s,
twice per 0.02 s control tick with the input held.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from firmware_py.reference.params import TdParams


@dataclass(frozen=True, slots=True)
class TdState:
    """TD state: v1 tracks the signal, v2 its derivative."""

    v1: float = 0.0
    v2: float = 0.0


def fhan(x1: float, x2: float, r: float, h0: float) -> float:
    """Han's time-optimal synthesis function fhan(x1, x2, r, h0) (SPEC §6)."""
    d = r * h0
    d0 = h0 * d
    y = x1 + h0 * x2
    a0 = math.sqrt(d * d + 8.0 * r * abs(y))
    if abs(y) > d0:
        a = x2 + 0.5 * (a0 - d) * math.copysign(1.0, y)
    else:
        a = x2 + y / h0
    if abs(a) <= d:
        return -r * a / d
    return -r * math.copysign(1.0, a)


def td_init(v: float) -> TdState:
    """Start the TD on the signal's first value with zero derivative."""
    return TdState(v1=v, v2=0.0)


def td_step(p: TdParams, s: TdState, v: float) -> TdState:
    """Advance one control tick: ``steps_per_tick`` steps of Eq. 38/39 with ``v`` held."""
    v1, v2 = s.v1, s.v2
    h = p.h
    for _ in range(p.steps_per_tick):
        fh = fhan(v1 - v, v2, p.R, p.h0)  # Eq. 38
        v1, v2 = v1 + h * v2, v2 + h * fh  # Eq. 39 (typo corrected: v1(k), v2(k) on the right)
    return TdState(v1=v1, v2=v2)
