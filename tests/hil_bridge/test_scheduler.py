"""Lockstep scheduler: ordering, periodic phases, stop, errors."""

from __future__ import annotations

import pytest

from hil_bridge.errors import SchedulerError
from hil_bridge.scheduler import Scheduler, StopRun, TraceEntry, VirtualClock


def test_virtual_clock_is_set_not_read() -> None:
    clock = VirtualClock(5)
    assert clock.micros() == 5
    clock.set(5)
    clock.set(9)
    assert clock.micros() == 9
    with pytest.raises(SchedulerError, match="backwards"):
        clock.set(8)
    with pytest.raises(SchedulerError, match="integer"):
        VirtualClock(-1)


def test_order_is_time_then_priority_then_insertion() -> None:
    s = Scheduler()
    log: list[str] = []
    s.at(200, lambda t: log.append("late"))
    s.at(100, lambda t: log.append("p5-first"), priority=5)
    s.at(100, lambda t: log.append("p1"), priority=1)
    s.at(100, lambda t: log.append("p5-second"), priority=5)
    s.at(100, lambda t: log.append("p-1"), priority=-1)
    s.run_until(1_000)
    assert log == ["p-1", "p1", "p5-first", "p5-second", "late"]


def test_periodic_phases_and_absolute_alignment() -> None:
    s = Scheduler()
    times: dict[str, list[int]] = {"tick": [], "imu": []}
    s.every(20_000, times["tick"].append, name="tick")
    s.every(10_000, times["imu"].append, phase_us=2_500, name="imu")
    s.run_until(60_000)
    assert times["tick"] == [0, 20_000, 40_000, 60_000]
    assert times["imu"] == [2_500, 12_500, 22_500, 32_500, 42_500, 52_500]
    late: list[int] = []
    s.at(65_000, lambda t: None)
    s.run_until(65_000)
    s.every(20_000, late.append, phase_us=5_000)  # added at 65 ms = 5 ms + 3 periods: now
    s.every(20_000, late.append, phase_us=7_000)  # next 7 ms-phase instant: 67 ms
    s.every(20_000, late.append, phase_us=1_000)  # 61 ms has passed: 81 ms
    s.run_until(110_000)
    assert late == [65_000, 67_000, 81_000, 85_000, 87_000, 101_000, 105_000, 107_000]


def test_equal_time_periodic_tasks_keep_creation_order() -> None:
    s = Scheduler(trace=True)
    s.every(1_000, lambda t: None, name="b-created-first")
    s.every(500, lambda t: None, name="a-created-second")
    s.run_until(2_000)
    at_1000 = [e.name for e in s.trace if e.t_us == 1_000]
    assert at_1000 == ["b-created-first", "a-created-second"]


def test_callbacks_can_schedule_now_and_later() -> None:
    s = Scheduler()
    log: list[tuple[str, int]] = []

    def first(t: int) -> None:
        log.append(("first", t))
        s.at(t, lambda t2: log.append(("same-instant", t2)))
        s.after(10, lambda t2: log.append(("later", t2)))

    s.at(50, first)
    res = s.run_until(60)
    assert log == [("first", 50), ("same-instant", 50), ("later", 60)]
    assert res.events_run == 3 and not res.stopped and res.t_us == 60
    assert s.now_us == 60


def test_run_until_is_inclusive_and_leaves_the_clock_at_the_end() -> None:
    s = Scheduler()
    seen: list[int] = []
    s.at(100, seen.append)
    s.at(101, seen.append)
    s.run_until(100)
    assert seen == [100] and s.now_us == 100
    s.run_until(150)
    assert seen == [100, 101] and s.clock.micros() == 150


def test_stop_run_is_clean_and_resumable() -> None:
    s = Scheduler()
    seen: list[int] = []

    def task(t: int) -> None:
        seen.append(t)
        if t == 30:
            raise StopRun("target reached")

    s.every(10, task)
    res = s.run_until(1_000)
    assert res.stopped and res.stop_reason == "target reached" and res.t_us == 30
    assert s.now_us == 30
    s.run_until(50)  # the periodic task was re-armed before it stopped the run
    assert seen == [0, 10, 20, 30, 40, 50]


def test_exceptions_propagate_with_the_clock_at_the_failure() -> None:
    s = Scheduler()

    def boom(t: int) -> None:
        raise RuntimeError("firmware fault")

    s.at(70, boom)
    with pytest.raises(RuntimeError, match="firmware fault"):
        s.run_until(100)
    assert s.now_us == 70


def test_cancel() -> None:
    s = Scheduler()
    seen: list[int] = []
    h = s.every(10, seen.append)
    one = s.at(5, lambda t: seen.append(-1))
    one.cancel()
    s.run_until(20)
    h.cancel()
    s.run_until(100)
    assert seen == [0, 10, 20]
    assert s.pending == 0
    assert h.runs == 3


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda s: s.at(5, print), "past"),
        (lambda s: s.run_until(5), "past"),
        (lambda s: s.every(0, print), "period_us"),
        (lambda s: s.every(10, print, phase_us=10), "phase_us"),
        (lambda s: s.after(-1, print), "delay_us"),
        (lambda s: s.at(1.5, print), "t_us"),
    ],
)
def test_bad_times_are_refused(call: object, match: str) -> None:
    s = Scheduler(start_us=10)
    with pytest.raises(SchedulerError, match=match):
        call(s)  # type: ignore[operator]


def test_trace_records_every_event() -> None:
    s = Scheduler(trace=True)
    s.every(10, lambda t: None, priority=2, name="p")
    s.run_until(20)
    assert s.trace == [TraceEntry(0, 2, "p"), TraceEntry(10, 2, "p"), TraceEntry(20, 2, "p")]
    assert Scheduler().trace == []
