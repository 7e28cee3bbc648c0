"""Lockstep scheduler: an integer-microsecond event loop that owns simulated time.

As PX4's ``LockstepScheduler::set_absolute_time`` and ArduPilot SITL's stopped clock, the
scheduler is the only thing that moves time. Events sit in a heap keyed by
``(time_us, priority, sequence)``: at equal times the lower priority number runs first,
then the event created first. A periodic task keeps the sequence number it was created
with, so two tasks due at the same instant always run in creation order. No wall clock,
no threads: the same set of tasks gives the same trace, run after run.
"""

from __future__ import annotations

import heapq
from collections.abc import Callable
from dataclasses import dataclass, field

from firmware_py.stm32.hal import Clock
from hil_bridge.errors import SchedulerError, StopRun

__all__ = [
    "EventHandle",
    "RunResult",
    "Scheduler",
    "StopRun",
    "TraceEntry",
    "VirtualClock",
]

Callback = Callable[[int], None]  # called with the current time [µs]


def _check_time(name: str, value: object, minimum: int = 0) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise SchedulerError(f"{name} = {value!r} is not allowed: expected an integer ≥ {minimum}")
    return value


class VirtualClock(Clock):
    """The simulated clock: ``micros()`` returns the time the scheduler set, never the wall."""

    def __init__(self, start_us: int = 0) -> None:
        self._t_us = _check_time("start_us", start_us)

    def micros(self) -> int:
        """Current simulated time [µs]."""
        return self._t_us

    def set(self, t_us: int) -> None:
        """Move the clock to ``t_us`` [µs]; time never goes backwards."""
        _check_time("t_us", t_us)
        if t_us < self._t_us:
            raise SchedulerError(
                f"t_us = {t_us} is not allowed: the clock is at {self._t_us} µs and "
                "never goes backwards"
            )
        self._t_us = t_us


@dataclass(eq=False)
class EventHandle:
    """A scheduled one-shot event or periodic task; ``cancel()`` removes it."""

    name: str
    priority: int
    period_us: int | None  # [µs] None for a one-shot event
    callback: Callback
    cancelled: bool = False
    runs: int = 0  # times the callback has been called

    def cancel(self) -> None:
        """Stop the event from running (again)."""
        self.cancelled = True


@dataclass(frozen=True, slots=True)
class TraceEntry:
    """One executed event: when, at which priority, which one."""

    t_us: int  # [µs]
    priority: int
    name: str


@dataclass(frozen=True, slots=True)
class RunResult:
    """What ``run_until`` did."""

    t_us: int  # [µs] clock at return (t_end_us, or the stopping event's time)
    events_run: int
    stopped: bool  # True when a callback raised StopRun
    stop_reason: str = ""


@dataclass(order=True)
class _Entry:
    t_us: int
    priority: int
    seq: int
    handle: EventHandle = field(compare=False)


class Scheduler:
    """Deterministic discrete-event loop over integer microseconds.

    Callbacks receive the current time [µs]; they may schedule further events (at the
    current time or later), cancel events, or raise :class:`StopRun` to end the run
    cleanly. Any other exception propagates out of :meth:`run_until` with the clock left
    at the failing event's time.
    """

    def __init__(self, start_us: int = 0, *, trace: bool = False) -> None:
        self._clock = VirtualClock(start_us)
        self._heap: list[_Entry] = []
        self._seq = 0
        self._trace: list[TraceEntry] | None = [] if trace else None

    @property
    def clock(self) -> VirtualClock:
        """The clock this scheduler owns; hand it to every emulated link and HAL end."""
        return self._clock

    @property
    def now_us(self) -> int:
        """Current simulated time [µs]."""
        return self._clock.micros()

    @property
    def trace(self) -> list[TraceEntry]:
        """Executed events in order (empty unless built with ``trace=True``)."""
        return list(self._trace) if self._trace is not None else []

    @property
    def pending(self) -> int:
        """Number of events and tasks still scheduled (cancelled ones excluded)."""
        return sum(1 for e in self._heap if not e.handle.cancelled)

    def at(
        self, t_us: int, callback: Callback, *, priority: int = 0, name: str = ""
    ) -> EventHandle:
        """Run ``callback(t_us)`` once at absolute time ``t_us`` [µs]."""
        _check_time("t_us", t_us)
        if t_us < self.now_us:
            raise SchedulerError(
                f"t_us = {t_us} is not allowed: it is in the past (now {self.now_us} µs)"
            )
        handle = EventHandle(name or _callback_name(callback), priority, None, callback)
        self._push(t_us, handle)
        return handle

    def after(
        self, delay_us: int, callback: Callback, *, priority: int = 0, name: str = ""
    ) -> EventHandle:
        """Run ``callback`` once, ``delay_us`` [µs] from now."""
        _check_time("delay_us", delay_us)
        return self.at(self.now_us + delay_us, callback, priority=priority, name=name)

    def every(
        self,
        period_us: int,
        callback: Callback,
        *,
        phase_us: int = 0,
        priority: int = 0,
        name: str = "",
    ) -> EventHandle:
        """Run ``callback`` at every ``phase_us + k·period_us`` [µs] from now on.

        The phase is absolute (relative to t = 0), so a 20,000 µs task with phase 0 runs
        on the control-tick boundaries whenever it is added.
        """
        _check_time("period_us", period_us, minimum=1)
        _check_time("phase_us", phase_us)
        if phase_us >= period_us:
            raise SchedulerError(
                f"phase_us = {phase_us} is not allowed: expected 0 ≤ phase_us < period_us "
                f"({period_us})"
            )
        now = self.now_us
        first = phase_us if now <= phase_us else now + (phase_us - now) % period_us
        handle = EventHandle(name or _callback_name(callback), priority, period_us, callback)
        self._push(first, handle)
        return handle

    def run_until(self, t_end_us: int) -> RunResult:
        """Run every event due at or before ``t_end_us`` [µs], then leave the clock there.

        Returns early (clock at the stopping event) if a callback raises :class:`StopRun`.
        """
        _check_time("t_end_us", t_end_us)
        if t_end_us < self.now_us:
            raise SchedulerError(
                f"t_end_us = {t_end_us} is not allowed: it is in the past (now {self.now_us} µs)"
            )
        events = 0
        heap = self._heap
        clock = self._clock
        while heap and heap[0].t_us <= t_end_us:
            entry = heapq.heappop(heap)
            handle = entry.handle
            if handle.cancelled:
                continue
            # entries were checked when pushed and leave the heap in time order, never
            # before now: the clock moves without checking again
            clock._t_us = entry.t_us
            if handle.period_us is not None:
                # Re-arm before the call, so a callback that raises leaves the task scheduled.
                heapq.heappush(
                    heap, _Entry(entry.t_us + handle.period_us, handle.priority, entry.seq, handle)
                )
            if self._trace is not None:
                self._trace.append(TraceEntry(entry.t_us, handle.priority, handle.name))
            handle.runs += 1
            events += 1
            try:
                handle.callback(entry.t_us)
            except StopRun as stop:
                return RunResult(entry.t_us, events, True, str(stop))
        self._clock.set(t_end_us)
        return RunResult(t_end_us, events, False)

    def _push(self, t_us: int, handle: EventHandle) -> None:
        heapq.heappush(self._heap, _Entry(t_us, handle.priority, self._seq, handle))
        self._seq += 1


def _callback_name(callback: Callback) -> str:
    return getattr(callback, "__qualname__", None) or repr(callback)
