"""The host's other work beside a real-time run (hil_bridge.hostload)."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import pytest

from hil_bridge import hostload

STAT = "cpu  {user} 0 {system} 9000 10 0 0 {steal} 0 0\ncpu0 1 2 3 4 5 6 7 8 9 10\n"


def test_the_busy_time_counts_user_system_and_steal_not_idle(tmp_path: Path) -> None:
    stat = tmp_path / "stat"
    stat.write_text(STAT.format(user=300, system=100, steal=50))
    assert hostload.machine_busy_s(stat) == (300 + 100 + 50) / hostload.USER_HZ


def test_a_file_that_is_not_linuxs_gives_none(tmp_path: Path) -> None:
    stat = tmp_path / "stat"
    stat.write_text("intr 1 2 3\n")
    assert hostload.machine_busy_s(stat) is None
    assert hostload.machine_busy_s(tmp_path / "missing") is None
    stat.write_text("cpu  a b c d e f g h\n")
    assert hostload.machine_busy_s(stat) is None


def test_the_runs_own_work_is_not_the_hosts_other_work() -> None:
    before = hostload.CpuSnapshot(0, 100.0, 10.0)
    after = hostload.CpuSnapshot(2_000_000_000, 103.0, 11.5)  # 2 s: 3 s busy, 1.5 s own
    load = hostload.between(before, after)
    assert load is not None
    assert (load.own_cpus, load.other_cpus) == (0.75, 0.75)
    assert hostload.between(hostload.CpuSnapshot(0, None, 0.0), after) is None
    assert hostload.between(after, after) is None


def test_a_reaped_child_counts_as_the_runs_own() -> None:
    """A CPU-bound child the run waited for is its own work, not the host's."""
    if hostload.machine_busy_s() is None:
        pytest.skip(
            "this machine has no Linux /proc/stat: the run's host figures are null "
            "(the platform: no issue removes this skip)"
        )
    before = hostload.snapshot()
    spin = "import time\nt = time.process_time()\nwhile time.process_time() - t < 0.4: pass"
    subprocess.run([sys.executable, "-c", spin], check=True)
    time.sleep(0.05)
    after = hostload.snapshot()
    load = hostload.between(before, after)
    assert load is not None
    wall = load.wall_s
    assert load.own_cpus * wall >= 0.4  # the child's 0.4 s of CPU, reaped: counted as own
    assert load.as_dict()["cpus"] >= 1
