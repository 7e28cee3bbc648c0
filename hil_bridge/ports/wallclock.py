"""The Clock HAL of a real-time process: the monotonic wall clock since a common start.

Only the real-time path uses this module. The wall clock is ``time.monotonic_ns``
(CLOCK_MONOTONIC, one time base for every process on the machine), read here and nowhere
in the lockstep path; the HAL speaks integer µs.
"""

from __future__ import annotations

import time

from firmware_py.stm32.hal import Clock

__all__ = ["LatchedClock", "WallClock", "signing_time_at"]

NS_PER_UNIT = 10_000  # [ns] one signing timestamp unit (10 µs)
SIGNING_EPOCH_UNIX_NS = 1_420_070_400 * 1_000_000_000  # [ns] 2015-01-01T00:00:00Z


def signing_time_at(t0_ns: int) -> int:
    """The real time [10 µs since 2015-01-01] at the monotonic instant ``t0_ns``: what the
    nodes' clocks read at a real-time run's common start."""
    wall_ns = time.time_ns() - (time.monotonic_ns() - t0_ns)
    return (wall_ns - SIGNING_EPOCH_UNIX_NS) // NS_PER_UNIT


class WallClock(Clock):
    """The Clock HAL of a real-time process: wall µs since the run's common start.

    Negative before the start. :meth:`start` sets the start once it is agreed (the
    socketcand hub stamps frames with a clock created before the start is known).
    """

    def __init__(self, t0_ns: int | None = None) -> None:
        self._t0_ns = time.monotonic_ns() if t0_ns is None else int(t0_ns)

    @property
    def t0_ns(self) -> int:
        """The common start [ns, CLOCK_MONOTONIC]."""
        return self._t0_ns

    def start(self, t0_ns: int) -> None:
        """Set the common start [ns, CLOCK_MONOTONIC]."""
        self._t0_ns = int(t0_ns)

    def micros(self) -> int:
        """Wall time since the common start [µs]."""
        return (time.monotonic_ns() - self._t0_ns) // 1000


class LatchedClock(Clock):
    """A clock read once per tick, as C firmware reads its tick counter at the tick's start.

    :meth:`latch` samples the inner clock; :meth:`micros` returns that sample until the
    next latch, so one tick sees one time (the lockstep scheduler's clock behaves the same
    way), and a replay with the recorded tick time reproduces the tick bit for bit.
    """

    def __init__(self, inner: Clock) -> None:
        self.inner = inner
        self._now_us = inner.micros()

    def latch(self) -> int:
        """Sample the inner clock [µs] and hold it."""
        self._now_us = self.inner.micros()
        return self._now_us

    def micros(self) -> int:
        """The time latched at the start of this tick [µs]."""
        return self._now_us
