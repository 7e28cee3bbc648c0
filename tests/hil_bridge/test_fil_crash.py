"""Crash safety of a real ``tasr-fil run``: SIGTERM, Ctrl-C and a crash leave a finished,
readable recording up to the last complete tick; SIGKILL leaves one ``recover`` restores."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from mcap.records import Chunk, Message
from mcap.stream_reader import StreamReader, breakup_chunk

from hil_bridge.commands.replay import replay
from hil_bridge.errors import RecordingError
from hil_bridge.recording import read_messages, recover, summarize

pytestmark = pytest.mark.slow  # runs killed and recovered

REPO_ROOT = Path(__file__).resolve().parents[2]  # the child imports the packages from here
LONG_RUN = ("duration_s=600", "output.figures=false")
STARTED_BYTES = 120_000  # [B] a few closed 64 KiB chunks (compressed) on disk
TICK_US = 20_000  # [µs]


def start_run(out: Path, *overrides: str) -> subprocess.Popen[str]:
    args = [sys.executable, "-m", "hil_bridge", "run", "spiral", "--quiet", "--out", str(out)]
    for o in overrides:
        args += ["--set", o]
    return subprocess.Popen(
        args,
        cwd=REPO_ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONPATH": str(REPO_ROOT)},
    )


def wait_for_recording(proc: subprocess.Popen[str], path: Path, timeout_s: float = 30.0) -> None:
    """Until the run has written a few chunks (it is in its tick loop)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            _, err = proc.communicate()
            raise AssertionError(f"the run ended early ({proc.returncode}): {err}")
        if path.exists() and path.stat().st_size > STARTED_BYTES:
            return
        time.sleep(0.05)
    proc.kill()
    raise AssertionError("the run wrote no recording in time")


def interrupted(tmp_path: Path, signum: int) -> tuple[int, str, Path]:
    path = tmp_path / "run.mcap"
    proc = start_run(tmp_path, *LONG_RUN)
    wait_for_recording(proc, path)
    proc.send_signal(signum)
    _, err = proc.communicate(timeout=30)
    return proc.returncode, err, path


def assert_ticks_contiguous(path: Path) -> int:
    """/tick messages are ticks 0, 1, 2, … with nothing missing; returns their number."""
    ticks = [m for _, _, m in read_messages(path, ["/tick"])]
    assert ticks, "no tick recorded"
    assert [round(m["t_s"] * 1e6) for m in ticks] == [k * TICK_US for k in range(len(ticks))]
    return len(ticks)


def assert_last_tick_complete(path: Path, n: int) -> None:
    # a signal lands between two messages of one tick: every tick before the last is whole
    counts = summarize(path)["topics"]
    assert n - 1 <= counts["/stm32/io"]["count"] <= n
    # /timing of tick k is written at tick k + 1, once tick k is over on every link
    assert n - 2 <= counts["/timing"]["count"] <= n - 1


@pytest.mark.parametrize(("signum", "code"), [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_signal_finishes_the_recording(tmp_path: Path, signum: int, code: int) -> None:
    rc, err, path = interrupted(tmp_path, signum)
    assert rc == code, err
    assert "Traceback" not in err
    summary = summarize(path)  # finished: the indexed reader opens it
    n = assert_ticks_contiguous(path)
    assert 1 <= n < 30_000  # in its tick loop when signalled; how far it got is the machine's
    assert_last_tick_complete(path, n)
    assert summary["message_count"] == sum(1 for _ in read_messages(path))
    res = replay(path)  # and it is replayable, bit for bit
    assert res.identical and res.ticks >= n - 1 and not res.truncated


def test_crash_leaves_a_readable_file(tmp_path: Path) -> None:
    proc = start_run(tmp_path, "duration_s=5", "output.figures=false", "faults.stop_after_s=3")
    _, err = proc.communicate(timeout=60)
    assert proc.returncode not in (0, None)
    assert "faults.stop_after_s" in err
    path = tmp_path / "run.mcap"
    summarize(path)
    # the STM32 tick at 3 s (+ 1 ms phase) raises before it is recorded: ticks 0..149
    assert assert_ticks_contiguous(path) == 150
    # /timing of a tick is written once the tick is over on every link: the crashed run's
    # last tick has none
    assert summarize(path)["topics"]["/timing"]["count"] == 149
    assert replay(path).identical


def closed_chunk_messages(path: Path) -> int:
    """Messages in the file's complete chunks whose CRC checks."""
    count = 0
    with open(path, "rb") as f:
        try:
            for record in StreamReader(f, emit_chunks=True).records:
                if isinstance(record, Chunk):
                    records = breakup_chunk(record, validate_crc=True)
                    count += sum(isinstance(r, Message) for r in records)
        except Exception:  # the truncated tail, whatever it raises
            pass
    return count


def test_sigkill_leaves_a_recoverable_file(tmp_path: Path) -> None:
    rc, _, path = interrupted(tmp_path, signal.SIGKILL)
    assert rc == -signal.SIGKILL
    with pytest.raises(RecordingError):
        summarize(path)
    expected = closed_chunk_messages(path)
    assert expected > 100
    out = tmp_path / "recovered.mcap"
    res = recover(path, out)
    assert not res.complete and res.messages == expected
    assert summarize(out)["message_count"] == expected
    n = assert_ticks_contiguous(out)
    # the killed original replays up to its last intact chunk, without recovery
    rep = replay(path)
    assert rep.identical and rep.truncated and rep.ticks in (n - 1, n)
