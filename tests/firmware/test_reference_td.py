"""Tracking differentiator of the golden model (SPEC §6)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from firmware_py.reference.params import TdParams
from firmware_py.reference.td import TdState, fhan, td_init, td_step


def _sign(x: float) -> float:
    return (x > 0) - (x < 0)


def fhan_fsg(x1: float, x2: float, r: float, h: float) -> float:
    """Han (2009, IEEE TIE 56(3)) fsg form of fhan, written independently of fhan()."""

    def fsg(x: float, d: float) -> float:
        return (_sign(x + d) - _sign(x - d)) / 2.0

    d = r * h * h
    a0 = h * x2
    y = x1 + a0
    a1 = math.sqrt(d * (d + 8.0 * abs(y)))
    a2 = a0 + _sign(y) * (a1 - d) / 2.0
    a = (a0 + y) * fsg(y, d) + a2 * (1.0 - fsg(y, d))
    return -r * (a / d) * fsg(a, d) - r * _sign(a) * (1.0 - fsg(a, d))


def test_fhan_agrees_with_fsg_form_on_random_inputs() -> None:
    rng = np.random.default_rng(20090301)
    n = 20000
    x1 = rng.normal(0.0, 1.0, n) * 10.0 ** rng.uniform(-4, 1, n)
    x2 = rng.normal(0.0, 1.0, n) * 10.0 ** rng.uniform(-4, 1, n)
    r = 10.0 ** rng.uniform(-1, 2, n)
    h0 = 10.0 ** rng.uniform(-3, -0.5, n)
    worst = 0.0
    for a, b, rr, hh in zip(x1, x2, r, h0, strict=True):
        ours = fhan(float(a), float(b), float(rr), float(hh))
        ref = fhan_fsg(float(a), float(b), float(rr), float(hh))
        worst = max(worst, abs(ours - ref) / max(1.0, abs(ref)))
    assert worst <= 1e-12


@pytest.mark.parametrize(
    ("x1", "x2"), [(0.0, 0.0), (1.0, 0.0), (-1.0, 0.0), (0.0, 5.0), (1e-9, -1e-9)]
)
def test_fhan_edge_cases_agree(x1: float, x2: float) -> None:
    assert fhan(x1, x2, 10.0, 0.08) == pytest.approx(fhan_fsg(x1, x2, 10.0, 0.08), abs=1e-12)


def test_fhan_is_bounded_by_r() -> None:
    rng = np.random.default_rng(1)
    for a, b in rng.normal(0, 100, (2000, 2)):
        assert abs(fhan(float(a), float(b), 10.0, 0.06)) <= 10.0 + 1e-12


def test_td_tracks_a_sine_and_its_derivative() -> None:
    p = TdParams(R=10.0, h0=0.08)
    s = td_init(0.0)
    errs = []
    for k in range(3000):
        t = k * 0.02
        s = td_step(p, s, 0.3 * math.sin(0.5 * t))
        if t > 10.0:
            errs.append(s.v2 - 0.15 * math.cos(0.5 * t))
    # v2 lags the true derivative (h0 = 0.08 s filter factor): about 7 % of its amplitude
    assert max(abs(e) for e in errs) < 0.02


def test_td_at_rest_stays_at_rest() -> None:
    p = TdParams(R=10.0, h0=0.06)
    s = TdState(v1=0.7, v2=0.0)
    for _ in range(100):
        s = td_step(p, s, 0.7)
    assert s == TdState(v1=0.7, v2=0.0)


def test_td_runs_two_steps_per_tick() -> None:
    one = TdParams(R=10.0, h0=0.08, steps_per_tick=1)
    two = TdParams(R=10.0, h0=0.08)
    s1 = td_step(one, td_step(one, TdState(), 1.0), 1.0)
    assert td_step(two, TdState(), 1.0) == s1
