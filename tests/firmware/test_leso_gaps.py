"""The LESO's correction after missed samples (reference.leso.gap_gains, the gap constants).

A missed sample is replaced by the observer's prediction (an open-loop step); the first
sample after n missed ticks is corrected with gains placed for that cycle.
"""

from __future__ import annotations

from fractions import Fraction

import numpy as np
import pytest

from firmware_py.reference.leso import (
    GAP_MAX,
    LesoState,
    gap_gain_table,
    gap_gains,
    gap_gains_exact,
    leso_step,
)
from firmware_py.reference.params import ControllerParams, LesoChannel
from firmware_py.stm32.binding import params_q
from firmware_py.stm32.leso_q import LesoStateQ, leso_step_q
from firmware_py.stm32.qformats import DOT_FRAC, INNOV_FRAC, LESO_GAP_MAX, VEL_FRAC

CHANNELS = {
    "surge": ControllerParams().leso_u,
    "yaw": ControllerParams().leso_r,
    "heave": ControllerParams().leso_w,
}


def _euler(m: int, T: Fraction) -> list[list[Fraction]]:
    return [
        [Fraction(1), m * T, Fraction(m * (m - 1), 2) * T * T],
        [Fraction(0), Fraction(1), m * T],
        [Fraction(0), Fraction(0), Fraction(1)],
    ]


def _charpoly(m: list[list[Fraction]]) -> tuple[Fraction, Fraction, Fraction]:
    """(c2, c1, c0) of det(zI − M) = z³ + c2 z² + c1 z + c0."""
    tr = m[0][0] + m[1][1] + m[2][2]
    minors = sum(
        (m[i][i] * m[j][j] - m[i][j] * m[j][i] for i, j in ((0, 1), (0, 2), (1, 2))),
        Fraction(0),
    )
    det = (
        m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
        - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
        + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
    )
    return -tr, minors, -det


def test_no_gap_is_gaos_tuning() -> None:
    w0, T = Fraction(35), Fraction(1, 50)
    assert gap_gains(w0, T, 0) == (3 * w0 * T, 3 * w0 * w0 * T, w0**3 * T)


@pytest.mark.parametrize("name", sorted(CHANNELS))
@pytest.mark.parametrize("n", [1, 2, 3, 7, GAP_MAX])
def test_the_cycle_decays_as_n_plus_one_sampled_ticks(name: str, n: int) -> None:
    """Φ − K C_n (n open-loop steps, one corrected) has the triple eigenvalue
    (1 − ω0 T)^(n+1), exactly."""
    ch = CHANNELS[name]
    w0, T = Fraction(ch.omega0), Fraction(ch.T)
    k = gap_gains(w0, T, n)
    phi, cn = _euler(n + 1, T), _euler(n, T)[0]
    cycle = [[phi[i][j] - k[i] * cn[j] for j in range(3)] for i in range(3)]
    mu = (1 - w0 * T) ** (n + 1)
    assert _charpoly(cycle) == (-3 * mu, 3 * mu * mu, -(mu**3))


def test_the_gap_tables_agree() -> None:
    assert GAP_MAX == LESO_GAP_MAX
    pq = params_q()
    for name, p in (("surge", pq.leso_u), ("yaw", pq.leso_r), ("heave", pq.leso_w)):
        ch = CHANNELS[name]
        assert len(p.gap_nb) == 3 * GAP_MAX
        fracs = (
            p.y_frac + p.g1 - INNOV_FRAC,
            VEL_FRAC + p.g2 - INNOV_FRAC,
            DOT_FRAC + p.g3 - INNOV_FRAC,
        )
        for n, gains in enumerate(gap_gains_exact(ch.omega0, ch.T), 1):
            for i, (k, f) in enumerate(zip(gains, fracs, strict=True)):
                raw = p.gap_nb[3 * (n - 1) + i]
                assert abs(Fraction(raw, 1 << f) + k) <= Fraction(1, 1 << (f + 1)), (name, n, i)


def _observe(ch: LesoChannel, pattern: list[bool], gap_aware: bool, seed: int) -> float:
    """Largest |z1 − y| over the last quarter of a run of a double integrator with a
    constant disturbance, sampled where ``pattern`` is True (missed ticks: the
    prediction fed back, as the firmware does)."""
    rng = np.random.default_rng(seed)
    gains = gap_gain_table(ch)
    T, accel = ch.T, 0.3  # [s], [unit/s²] the lumped disturbance
    y, v = 0.0, 0.2
    s = LesoState(0.0, 0.0, 0.0)
    gap, worst = 0, 0.0
    for k, sampled in enumerate(pattern):
        meas = y + 0.002 * rng.standard_normal()
        if sampled:
            s = leso_step(ch, s, meas, 0.0, gap=gap if gap_aware else 0, gains=gains)
            gap = 0
        else:
            s = leso_step(ch, s, s.z1, 0.0)  # the prediction: e = 0
            gap += 1
        y, v = y + T * v, v + T * accel
        if k >= 3 * len(pattern) // 4:
            worst = max(worst, abs(s.z1 - y))
        if worst > 1e3:
            break
    return worst


@pytest.mark.parametrize("name", sorted(CHANNELS))
def test_half_the_samples_lost_at_random_the_observer_holds(name: str) -> None:
    ch = CHANNELS[name]
    rng = np.random.default_rng([11, sorted(CHANNELS).index(name)])
    pattern = [bool(b) for b in rng.random(2000) >= 0.5]
    held = _observe(ch, pattern, gap_aware=True, seed=1)
    assert held < 0.15  # [unit] (0.02-0.10 measured: 2 mm noise through gaps of up to 11 ticks)
    # Gao's gains alone: surge (ω0 T = 0.7) diverges, heave (0.6) swings to 0.4-1 m, yaw
    # (0.48) holds
    lost = {"surge": 1.0, "heave": 3 * held, "yaw": 0.0}[name]
    assert _observe(ch, pattern, gap_aware=False, seed=1) > lost


def test_two_missed_ticks_in_three_diverge_without_the_gap_gains() -> None:
    """The surge channel's (A − L C) A² has spectral radius 2.49: the defect fixed."""
    ch = CHANNELS["surge"]
    pattern = [k % 3 == 0 for k in range(600)]
    assert _observe(ch, pattern, gap_aware=False, seed=2) > 1.0
    assert _observe(ch, pattern, gap_aware=True, seed=2) < 0.05


@pytest.mark.parametrize("gap", [1, 2, 31, 32, 33, 500])
def test_the_fixed_step_takes_the_gap_constants(gap: int) -> None:
    """A gap past the table takes its last entry; gap 0 is the regular step."""
    p = params_q().leso_u
    s = LesoStateQ(1 << 23, 3 << 24, -(1 << 20))
    y = (1 << 23) + (5 << 16)
    n = min(gap, LESO_GAP_MAX)
    regular = leso_step_q(p, s, y, 1 << 22, [0] * 80)
    with_gap = leso_step_q(p, s, y, 1 << 22, [0] * 80, gap=gap)
    assert with_gap != regular
    table = p.gap_nb[3 * (n - 1) : 3 * n]
    replaced = type(p)(**{**{f: getattr(p, f) for f in p.__dataclass_fields__},
                          "nb1": table[0], "nb2": table[1], "nb3": table[2]})  # fmt: skip
    assert with_gap == leso_step_q(replaced, s, y, 1 << 22, [0] * 80)
