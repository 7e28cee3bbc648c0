"""The host's other work beside a real-time run, from Linux's CPU accounting.

A real-time run is paced by the wall clock: when other work on the host takes the CPUs its
processes (the world, the firmware, QEMU) need, a tick starts late and the run measures the
host rather than the firmware. The run's own CPU time is known exactly (``getrusage`` of the
coordinator and of its reaped descendants, QEMU included); the machine's busy time, steal
included, is in ``/proc/stat``. The difference over the run, per second of wall time, is the
CPUs' worth of other work the run shared the machine with: about 0 on an idle machine, 1
beside one CPU-bound process.
"""

from __future__ import annotations

import os
import resource
import time
from dataclasses import dataclass
from pathlib import Path

USER_HZ = os.sysconf("SC_CLK_TCK")  # [1/s] the unit of /proc/stat's figures
# /proc/stat's cpu line: user nice system idle iowait irq softirq steal ... (idle, iowait out)
BUSY_FIELDS = (0, 1, 2, 5, 6, 7)


@dataclass(frozen=True)
class CpuSnapshot:
    """The machine's busy CPU time and this process tree's, at one instant."""

    wall_ns: int  # [ns] monotonic
    machine_busy_s: float | None  # [s] all CPUs, steal included; None without /proc/stat
    own_s: float  # [s] this process and its reaped descendants, user + system


@dataclass(frozen=True)
class HostLoad:
    """CPUs' worth of work over an interval: the run's own and the host's other work."""

    cpus: int
    wall_s: float
    own_cpus: float  # the run's processes, per second of wall time
    other_cpus: float  # everything else on the machine (steal included)

    def as_dict(self) -> dict[str, float | int]:
        return {
            "cpus": self.cpus,
            "wall_s": round(self.wall_s, 3),
            "own_cpus": round(self.own_cpus, 3),
            "other_cpus": round(self.other_cpus, 3),
        }


def machine_busy_s(stat: Path = Path("/proc/stat")) -> float | None:
    """All CPUs' busy time since boot [s], or None where the file is not Linux's."""
    try:
        first = stat.read_text().split("\n", 1)[0].split()
    except OSError:
        return None
    if not first or first[0] != "cpu" or len(first) <= max(BUSY_FIELDS) + 1:
        return None
    try:
        return sum(int(first[1 + i]) for i in BUSY_FIELDS) / USER_HZ
    except ValueError:
        return None


def snapshot() -> CpuSnapshot:
    """The machine's and this process tree's CPU time now."""
    me = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    own = me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime
    return CpuSnapshot(time.monotonic_ns(), machine_busy_s(), own)


def between(before: CpuSnapshot, after: CpuSnapshot) -> HostLoad | None:
    """The load over ``before`` → ``after`` (the descendants reaped by then), or None where
    the machine's figures are unknown or the interval is empty."""
    wall = (after.wall_ns - before.wall_ns) * 1e-9
    if before.machine_busy_s is None or after.machine_busy_s is None or wall <= 0:
        return None
    own = after.own_s - before.own_s
    other = max(0.0, after.machine_busy_s - before.machine_busy_s - own)
    return HostLoad(os.cpu_count() or 1, wall, own / wall, other / wall)


__all__ = ["CpuSnapshot", "HostLoad", "between", "machine_busy_s", "snapshot"]
