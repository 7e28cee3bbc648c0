"""Wall-clock pacing of the real-time mode: deadlines from k, lateness, jitter statistics."""

from __future__ import annotations

import time

import numpy as np
import pytest

from hil_bridge.errors import LinkConfigError
from hil_bridge.pacer import (
    CONTROL_PERIOD_NS,
    PacerParams,
    TickPacer,
    deadline_ns,
    jitter_stats,
    spread,
    wait_until,
)
from hil_bridge.ports.wallclock import WallClock


def test_deadlines_come_from_k_not_from_the_previous_tick() -> None:
    p = PacerParams(t0_ns=1_000, phase_ns=1_000_000)
    assert deadline_ns(p, 0) == 1_001_000
    assert deadline_ns(p, 1) == 1_001_000 + CONTROL_PERIOD_NS
    # no accumulation: the 10^6-th deadline is exact
    assert deadline_ns(p, 1_000_000) == 1_001_000 + 1_000_000 * 20_000_000


@pytest.mark.parametrize(
    ("kwargs", "word"),
    [
        ({"period_ns": 0}, "period_ns"),
        ({"phase_ns": -1}, "phase_ns"),
        ({"phase_ns": CONTROL_PERIOD_NS}, "phase_ns"),
        ({"spin_ns": -5}, "spin_ns"),
    ],
)
def test_pacer_params_refuse_bad_values(kwargs: dict[str, int], word: str) -> None:
    with pytest.raises(LinkConfigError, match=word):
        PacerParams(t0_ns=0, **kwargs)


def test_negative_tick_index_is_refused() -> None:
    with pytest.raises(LinkConfigError, match="tick index"):
        deadline_ns(PacerParams(t0_ns=0), -1)


def test_wait_until_returns_at_or_after_the_deadline() -> None:
    target = time.monotonic_ns() + 5_000_000
    late = wait_until(target, spin_ns=500_000)
    assert time.monotonic_ns() >= target
    assert late >= 0
    # a deadline in the past returns at once with its full lateness
    past = time.monotonic_ns() - 3_000_000
    assert wait_until(past) >= 3_000_000


def test_pacer_records_lateness_and_a_late_tick_does_not_shift_the_next() -> None:
    t0 = time.monotonic_ns() + 2_000_000
    pacer = TickPacer(PacerParams(t0, period_ns=5_000_000, spin_ns=200_000), n_ticks=3)
    pacer.wait(0)
    time.sleep(0.012)  # overrun: tick 1 (due at +5 ms) starts ≥ 7 ms late
    late1 = pacer.wait(1)
    pacer.wait(2)  # due at +10 ms, already past as well
    assert late1 >= 7_000
    assert pacer.lateness_us[2] >= 2_000
    # tick 2 was not pushed back by tick 1's lateness: its own deadline is t0 + 10 ms
    assert pacer.lateness_us[2] < pacer.lateness_us[1]


def test_wall_clock_counts_from_the_common_start() -> None:
    clock = WallClock()
    start = time.monotonic_ns() + 50_000_000
    clock.start(start)
    assert clock.t0_ns == start
    assert -50_001 <= clock.micros() < 0  # before the start: negative
    clock.start(time.monotonic_ns() - 2_000_000)
    assert 2_000 <= clock.micros() < 1_000_000


def test_jitter_stats_percentiles_and_missed_periods() -> None:
    lateness = [0] * 98 + [30_000, 25_000]
    s = jitter_stats(lateness)
    assert s.ticks == 100
    assert s.p50_us == 0
    assert s.max_us == 30_000
    assert s.p99_us == int(np.percentile(lateness, 99))
    assert s.missed_periods == 2  # both started more than one 20 ms period late
    assert s.as_dict()["lateness_max_us"] == 30_000
    assert jitter_stats([20_000]).missed_periods == 0  # exactly one period is not a miss


def test_jitter_stats_of_nothing_and_of_negative_lateness() -> None:
    empty = jitter_stats([])
    assert (empty.ticks, empty.p50_us, empty.missed_periods) == (0, None, 0)
    with pytest.raises(LinkConfigError, match="negative"):
        jitter_stats([5, -1])


def test_spread_of_compute_times() -> None:
    d = spread([1.0, 2.0, 3.0, 100.0])
    assert d["p50"] == 2.5
    assert d["max"] == 100.0
    assert spread([]) == {"p50": None, "p99": None, "max": None}
