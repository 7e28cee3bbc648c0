"""Real-time runs end cleanly: a dead process is named, Ctrl-C and SIGTERM stop the rest."""

from __future__ import annotations

import multiprocessing
import os
import select
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from hil_bridge import config
from hil_bridge.errors import RealtimeChildError
from hil_bridge.modes import realtime

pytestmark = [pytest.mark.realtime, pytest.mark.slow]

REPO_ROOT = Path(__file__).resolve().parents[2]


def _scn(duration_s: float) -> config.Config:
    return config.load("spiral").with_overrides(
        ["mode=realtime", f"duration_s={duration_s}", "output.figures=false"]
    )


def _children_named(prefix: str) -> list[multiprocessing.process.BaseProcess]:
    return [p for p in multiprocessing.active_children() if p.name.startswith(prefix)]


def _gone(pids: list[int], timeout_s: float = 10.0) -> bool:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        alive = []
        for pid in pids:
            try:
                os.kill(pid, 0)
            except ProcessLookupError:
                continue
            alive.append(pid)
        if not alive:
            return True
        time.sleep(0.05)
    return False


def test_a_killed_firmware_process_is_named_and_the_world_is_stopped() -> None:
    killed: list[int] = []

    def progress(k: int, n: int) -> None:
        if not killed:
            (fw,) = _children_named("tasr-fil-firmware")
            assert fw.pid is not None
            os.kill(fw.pid, signal.SIGKILL)
            killed.append(fw.pid)

    with pytest.raises(RealtimeChildError) as err:
        realtime.run(_scn(5.0), progress)
    assert killed
    assert err.value.process == "firmware"
    assert err.value.exitcode == -signal.SIGKILL
    assert "firmware" in str(err.value)
    assert _children_named("tasr-fil-") == []


def test_ctrl_c_stops_every_process() -> None:
    seen: list[int] = []

    def progress(k: int, n: int) -> None:
        seen.extend(p.pid or 0 for p in _children_named("tasr-fil-"))
        raise KeyboardInterrupt  # as Ctrl-C arriving in the coordinator

    with pytest.raises(KeyboardInterrupt):
        realtime.run(_scn(5.0), progress)
    assert len(seen) == 2
    assert _children_named("tasr-fil-") == []
    assert _gone(seen)


def _child_pids(pid: int) -> list[int]:
    out = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
        except OSError:
            continue
        ppid = int(stat.rsplit(")", 1)[1].split()[1])
        if ppid == pid:
            out.append(int(entry.name))
    return out


def test_sigterm_to_the_command_stops_its_processes_and_exits_143(tmp_path: Path) -> None:
    station = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)  # telemetry = it is ticking
    station.bind(("127.0.0.1", 0))
    settings = {
        "mode": "realtime",
        "duration_s": "30",
        "output.figures": "false",
        "gcs.url": f'"udpout:127.0.0.1:{station.getsockname()[1]}"',
    }
    cmd = [sys.executable, "-m", "hil_bridge", "run", "spiral", "--out", str(tmp_path / "o")]
    for key, value in settings.items():
        cmd += ["--set", f"{key}={value}"]
    proc = subprocess.Popen(
        cmd, cwd=REPO_ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    try:
        ready, _, _ = select.select([station], [], [], 60.0)
        assert ready, "no telemetry within 60 s"
        children = _child_pids(proc.pid)
        assert len(children) >= 2  # world, firmware (and multiprocessing's tracker)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=20)
    finally:
        station.close()
        if proc.poll() is None:
            proc.kill()
            proc.wait(5)
    assert proc.returncode == 128 + signal.SIGTERM
    assert "interrupted by signal 15" in err
    assert _gone(children)
