"""Tick pacing of the real-time mode by the wall clock, and jitter statistics.

This drives time; it is not a port. Tick ``k`` is due at ``t0 + phase + k·20 ms``,
computed from ``k`` (never accumulated, so a late tick does not push the next ones); the
wall clock is ``time.monotonic_ns`` (CLOCK_MONOTONIC, one time base for every process on
the machine), read here and nowhere in the lockstep path. Times are integer ns.

- :func:`deadline_ns` / :class:`TickPacer`: when each tick is due, and waiting for it.
- :func:`jitter_stats`: start lateness p50 / p99 / max and missed periods.
- :func:`spread`: p50 / p99 / max of any per-tick measurement.
"""

from __future__ import annotations

import time
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from firmware_py.signals import CONTROL_PERIOD_US
from hil_bridge.errors import LinkConfigError

__all__ = [
    "CONTROL_PERIOD_NS",
    "DEFAULT_SPIN_US",
    "JitterStats",
    "PacerParams",
    "TickPacer",
    "deadline_ns",
    "jitter_stats",
    "spread",
    "wait_until",
]

CONTROL_PERIOD_NS = CONTROL_PERIOD_US * 1000  # [ns] one control tick
DEFAULT_SPIN_US = 200  # [µs] busy-wait before a deadline: time.sleep overshoots ~100 µs


@dataclass(frozen=True, slots=True)
class PacerParams:
    """When the ticks of one process are due."""

    t0_ns: int  # [ns, CLOCK_MONOTONIC] common start
    phase_ns: int = 0  # [ns] this process's offset after each tick instant
    period_ns: int = CONTROL_PERIOD_NS  # [ns]
    spin_ns: int = DEFAULT_SPIN_US * 1000  # [ns] busy-wait window before each deadline

    def __post_init__(self) -> None:
        if self.period_ns <= 0:
            raise LinkConfigError(f"period_ns = {self.period_ns} is not allowed: > 0")
        if not 0 <= self.phase_ns < self.period_ns:
            raise LinkConfigError(
                f"phase_ns = {self.phase_ns} is not allowed: 0 ≤ phase < {self.period_ns} ns"
            )
        if not 0 <= self.spin_ns <= self.period_ns:
            raise LinkConfigError(
                f"spin_ns = {self.spin_ns} is not allowed: 0..{self.period_ns} ns"
            )


def deadline_ns(params: PacerParams, k: int) -> int:
    """Deadline of tick ``k``: t0 + phase + k·period [ns] (from k: no drift)."""
    if k < 0:
        raise LinkConfigError(f"tick index {k} is not allowed: ≥ 0")
    return params.t0_ns + params.phase_ns + k * params.period_ns


def wait_until(deadline: int, spin_ns: int = DEFAULT_SPIN_US * 1000) -> int:
    """Sleep, then spin the last ``spin_ns``, until ``deadline`` [ns]; return the lateness [ns].

    The lateness is how long after its deadline the caller starts (≥ 0; a deadline already
    past returns at once with its full lateness).
    """
    now = time.monotonic_ns()
    if deadline - spin_ns > now:
        time.sleep((deadline - spin_ns - now) * 1e-9)
    now = time.monotonic_ns()
    while now < deadline:
        now = time.monotonic_ns()
    return now - deadline


class TickPacer:
    """Paces one process's ticks by the wall clock and records each tick's start lateness."""

    def __init__(self, params: PacerParams, n_ticks: int) -> None:
        if n_ticks < 0:
            raise LinkConfigError(f"n_ticks = {n_ticks} is not allowed: ≥ 0")
        self.params = params
        self.lateness_us = np.zeros(n_ticks, dtype=np.int64)  # [µs] per tick

    def wait(self, k: int) -> int:
        """Wait for tick ``k``'s deadline; return (and record) its start lateness [µs]."""
        late_us = wait_until(deadline_ns(self.params, k), self.params.spin_ns) // 1000
        self.lateness_us[k] = late_us
        return late_us


@dataclass(frozen=True, slots=True)
class JitterStats:
    """Start lateness of a process's ticks."""

    ticks: int
    p50_us: int | None  # [µs]
    p99_us: int | None  # [µs]
    max_us: int | None  # [µs]
    missed_periods: int  # ticks that started more than one period after their deadline

    def as_dict(self) -> dict[str, int | None]:
        """JSON form for summary.json."""
        return {
            "ticks": self.ticks,
            "lateness_p50_us": self.p50_us,
            "lateness_p99_us": self.p99_us,
            "lateness_max_us": self.max_us,
            "missed_periods": self.missed_periods,
        }


def jitter_stats(lateness_us: Iterable[int], period_us: int = CONTROL_PERIOD_US) -> JitterStats:
    """p50, p99 and max of the start lateness, and the ticks later than one period."""
    a = np.fromiter(lateness_us, dtype=np.int64)
    if a.size == 0:
        return JitterStats(0, None, None, None, 0)
    if (a < 0).any():
        raise LinkConfigError("a tick lateness is negative: lateness is measured from ≥ 0")
    return JitterStats(
        int(a.size),
        int(np.percentile(a, 50)),
        int(np.percentile(a, 99)),
        int(a.max()),
        int((a > period_us).sum()),
    )


def spread(values: Iterable[float]) -> dict[str, float | None]:
    """p50, p99 and max of a per-tick measurement (e.g. compute time [µs])."""
    a = np.fromiter(values, dtype=np.float64)
    if a.size == 0:
        return {"p50": None, "p99": None, "max": None}
    return {
        "p50": float(np.percentile(a, 50)),
        "p99": float(np.percentile(a, 99)),
        "max": float(a.max()),
    }
