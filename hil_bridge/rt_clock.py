"""Wall-clock pieces of the real-time mode: the Clock HAL, tick pacing, jitter statistics
and the UART meter that charges a pty's bytes against the line's baud rate.

Only the real-time path uses this module. Times are integer µs (ns inside the pacer and
the meter, so nothing drifts); the wall clock is ``time.monotonic_ns`` (CLOCK_MONOTONIC,
one time base for every process on the machine), read here and nowhere in the lockstep path.

- :class:`WallClock`: µs since a common start ``t0_ns`` shared by all processes of a run.
- :func:`deadline_ns` / :class:`TickPacer`: tick ``k`` is due at ``t0 + phase + k·20 ms``,
  computed from ``k`` (never accumulated, so a late tick does not push the next ones).
- :func:`jitter_stats`: start lateness p50 / p99 / max and missed periods.
- :func:`charge` / :class:`MeteredSerial`: a pty moves megabytes per second whatever the
  baud rate, so the line is modelled in software: each write is serialized after the
  previous one at ``bits_per_byte / baud`` per byte, a transmit buffer of
  ``tx_buffer_bytes`` holds what is not serialized yet (the rest is dropped and counted,
  as the MCU's DMA ring would), and the bytes whose serialization *starts* in each 20 ms
  window are counted against ``baud / 10 · 0.02 s`` -- the same arithmetic as the
  emulated link of the lockstep run. The bytes themselves cross the pty at once.
"""

from __future__ import annotations

import time
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from firmware_py.signals import CONTROL_PERIOD_US
from firmware_py.stm32.hal import Clock, SerialPort
from hil_bridge.errors import LinkConfigError
from protocols.timing import UART_8N1_BITS_PER_BYTE, uart_budget_bytes, uart_byte_time_ns

CONTROL_PERIOD_NS = CONTROL_PERIOD_US * 1000  # [ns] one control tick
DEFAULT_SPIN_US = 200  # [µs] busy-wait before a deadline: time.sleep overshoots ~100 µs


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


# --- pacing ---------------------------------------------------------------------------------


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


# --- the UART meter -------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class UartMeterParams:
    """The line a pty stands for."""

    baud: int  # [bit/s]
    tx_buffer_bytes: int = 1024  # [B] transmit buffer of the sender
    bits_per_byte: int = UART_8N1_BITS_PER_BYTE  # 8N1: start + 8 data + stop
    tick_us: int = CONTROL_PERIOD_US  # [µs] window the budget is counted in

    def __post_init__(self) -> None:
        if self.baud <= 0:
            raise LinkConfigError(f"baud = {self.baud} is not allowed: > 0")
        if self.tx_buffer_bytes < 1:
            raise LinkConfigError(f"tx_buffer_bytes = {self.tx_buffer_bytes} is not allowed: ≥ 1")
        if self.tick_us <= 0:
            raise LinkConfigError(f"tick_us = {self.tick_us} is not allowed: > 0")

    @property
    def byte_ns(self) -> int:
        """Time on the line of one character [ns]."""
        return uart_byte_time_ns(self.baud, self.bits_per_byte)

    @property
    def budget_bytes(self) -> int:
        """Characters one tick carries: baud / bits_per_byte · tick [B]."""
        return uart_budget_bytes(self.baud, self.bits_per_byte, self.tick_us)


@dataclass(frozen=True, slots=True)
class UartMeterState:
    """The modelled line."""

    free_ns: int = 0  # [ns] end of the serialization of the last accepted byte


@dataclass(frozen=True, slots=True)
class UartCharge:
    """What one write cost."""

    accepted: int  # [B] fitted the transmit buffer
    dropped: int  # [B] did not fit
    starts: tuple[tuple[int, int], ...]  # (tick, bytes whose serialization starts in it)


def charge(
    params: UartMeterParams, state: UartMeterState, t_ns: int, n_bytes: int
) -> tuple[UartMeterState, UartCharge]:
    """Charge a write of ``n_bytes`` at ``t_ns`` to the modelled line.

    A byte occupies the transmit buffer from its write until its serialization ends, as
    in the emulated link: the buffer holds ⌈(free − t) / byte_time⌉ bytes at ``t``.
    """
    if n_bytes < 0:
        raise LinkConfigError(f"n_bytes = {n_bytes} is not allowed: ≥ 0")
    b = params.byte_ns
    pending = -(-(state.free_ns - t_ns) // b) if state.free_ns > t_ns else 0
    accepted = max(0, min(n_bytes, params.tx_buffer_bytes - pending))
    if accepted == 0:
        return state, UartCharge(0, n_bytes, ())
    start = max(t_ns, state.free_ns)
    tick_ns = params.tick_us * 1000
    starts: list[tuple[int, int]] = []
    first, last = start // tick_ns, (start + (accepted - 1) * b) // tick_ns
    for j in range(first, last + 1):
        # byte i starts at start + i·b; those in [j·T, (j+1)·T)
        lo = max(0, -(-(j * tick_ns - start) // b))
        hi = min(accepted, -(-((j + 1) * tick_ns - start) // b))
        if hi > lo:
            starts.append((j, hi - lo))
    return UartMeterState(start + accepted * b), UartCharge(
        accepted, n_bytes - accepted, tuple(starts)
    )


class MeteredSerial(SerialPort):
    """A serial port whose writes are charged to a modelled line (see :func:`charge`).

    Bytes beyond the modelled transmit buffer are dropped and counted in
    ``bytes_dropped``; bytes the OS refused (a full pty) in ``os_dropped``. ``tick_bytes``
    maps each tick to the bytes whose serialization started in it.
    """

    def __init__(self, inner: SerialPort, clock: Clock, params: UartMeterParams) -> None:
        self.inner = inner
        self.clock = clock
        self.params = params
        self.state = UartMeterState()
        self.tick_bytes: dict[int, int] = {}
        self.bytes_written = 0  # [B] handed to the OS
        self.bytes_dropped = 0  # [B] did not fit the modelled transmit buffer
        self.os_dropped = 0  # [B] the OS buffer refused

    def write(self, data: bytes) -> int:
        """Charge, then write what the modelled buffer accepted; return that count."""
        data = bytes(data)
        if not data:
            return 0
        self.state, c = charge(self.params, self.state, self.clock.micros() * 1000, len(data))
        self.bytes_dropped += c.dropped
        for tick, n in c.starts:
            self.tick_bytes[tick] = self.tick_bytes.get(tick, 0) + n
        if c.accepted == 0:
            return 0
        n_os = self.inner.write(data[: c.accepted])
        self.bytes_written += n_os
        self.os_dropped += c.accepted - n_os
        return n_os

    def read(self, max_bytes: int = 4096) -> bytes:
        """Read through (received bytes are not charged: the sender pays)."""
        return self.inner.read(max_bytes)

    def over_budget_ticks(self) -> list[int]:
        """Ticks whose serialization starts exceed the per-tick budget."""
        budget = self.params.budget_bytes
        return sorted(k for k, n in self.tick_bytes.items() if n > budget)


__all__ = [
    "CONTROL_PERIOD_NS",
    "DEFAULT_SPIN_US",
    "JitterStats",
    "MeteredSerial",
    "PacerParams",
    "TickPacer",
    "UartCharge",
    "UartMeterParams",
    "UartMeterState",
    "WallClock",
    "charge",
    "deadline_ns",
    "jitter_stats",
    "spread",
    "wait_until",
]
