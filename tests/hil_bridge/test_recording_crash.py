"""Crash safety: truncated files recover to their closed chunks; SIGTERM/SIGINT finish the file."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from mcap.records import Chunk, Message
from mcap.stream_reader import StreamReader, breakup_chunk

from hil_bridge.errors import RecordingError
from hil_bridge.recording import Recorder, read_messages, recover, summarize

SCHEMA = {"title": "seq", "type": "object", "properties": {"i": {"type": "integer"}}}

REPO_ROOT = Path(__file__).resolve().parents[2]  # children import the packages from here


def message(i: int) -> dict[str, object]:
    return {"i": i, "x": i * 0.25, "pad": "abcdefghij" * (i % 7)}


def closed_chunk_messages(path: Path) -> int:
    """Messages inside the chunks of ``path`` that are complete and pass their CRC."""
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


def assert_prefix(path: Path, n_min: int) -> int:
    got = list(read_messages(path))
    assert len(got) >= n_min
    for i, (topic, t_ns, m) in enumerate(got):
        assert (topic, t_ns, m) == ("/seq", i * 1_000, message(i))
    return len(got)


def write_file(path: Path, n: int) -> None:
    with Recorder(path, chunk_size=8 * 1024) as rec:
        rec.channel("/seq", SCHEMA)
        for i in range(n):
            rec.write("/seq", i * 1_000, message(i))


def test_recover_a_finished_file_is_a_copy(tmp_path: Path) -> None:
    src, dst = tmp_path / "a.mcap", tmp_path / "b.mcap"
    write_file(src, 2_000)
    res = recover(src, dst)
    assert res.complete and res.messages == 2_000 and res.channels == 1 and res.schemas == 1
    assert list(read_messages(dst)) == list(read_messages(src))
    with pytest.raises(RecordingError, match="different"):
        recover(src, src)
    with pytest.raises(RecordingError, match="cannot open"):
        recover(tmp_path / "missing.mcap", tmp_path / "c.mcap")
    assert not (tmp_path / "c.mcap").exists()


@pytest.mark.parametrize("fraction", [0.0, 0.01, 0.3, 0.55, 0.8, 0.97])
def test_truncated_file_recovers_every_closed_chunk(tmp_path: Path, fraction: float) -> None:
    full, cut, out = tmp_path / "full.mcap", tmp_path / "cut.mcap", tmp_path / "out.mcap"
    write_file(full, 3_000)
    data = full.read_bytes()
    cut.write_bytes(data[: int(len(data) * fraction)])
    with pytest.raises(RecordingError):
        summarize(cut)
    expected = closed_chunk_messages(cut)
    res = recover(cut, out)
    # A cut in the summary section still leaves the whole data section readable.
    assert res.complete == (expected == 3_000)
    assert bool(res.stopped_at) != res.complete
    assert res.messages == expected
    assert assert_prefix(out, expected) == expected
    assert summarize(out)["message_count"] == expected
    if fraction >= 0.3:
        assert expected > 0


WRITER = """
import sys
from hil_bridge.errors import RecordingInterrupted
from hil_bridge.recording import Recorder
SCHEMA = {"title": "seq", "type": "object", "properties": {"i": {"type": "integer"}}}
def message(i):
    return {"i": i, "x": i * 0.25, "pad": "abcdefghij" * (i % 7)}
rec = Recorder(sys.argv[1])
try:
    with rec:
        rec.channel("/seq", SCHEMA)
        i = 0
        while True:
            rec.write("/seq", i * 1_000, message(i))  # a signal raises after the message
            i += 1
except RecordingInterrupted as exc:
    print(rec.messages_written, flush=True)
    sys.exit(128 + exc.signum)
except KeyboardInterrupt:
    print(rec.messages_written, flush=True)
    sys.exit(130)
"""


def start_writer(path: Path, min_bytes: int) -> subprocess.Popen[str]:
    child = subprocess.Popen(
        [sys.executable, "-c", WRITER, str(path)],
        stdout=subprocess.PIPE,
        text=True,
        cwd=REPO_ROOT,
    )
    deadline = time.monotonic() + 20
    while not (path.exists() and path.stat().st_size >= min_bytes):
        assert child.poll() is None, "writer exited early"
        assert time.monotonic() < deadline, "writer too slow"
        time.sleep(0.01)
    return child


def test_sigkilled_writer_recovers_at_least_its_closed_chunks(tmp_path: Path) -> None:
    path, out = tmp_path / "killed.mcap", tmp_path / "recovered.mcap"
    child = start_writer(path, 60_000)
    child.send_signal(signal.SIGKILL)
    child.wait(timeout=10)
    assert child.returncode == -signal.SIGKILL
    snapshot = tmp_path / "snapshot.mcap"
    shutil.copyfile(path, snapshot)
    expected = closed_chunk_messages(snapshot)
    assert expected > 1_000  # several 64 KiB chunks reached the disk
    res = recover(snapshot, out)
    assert res.messages >= expected and not res.complete
    assert assert_prefix(out, expected) == res.messages


@pytest.mark.parametrize(("sig", "code"), [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_signalled_writer_leaves_a_valid_file(tmp_path: Path, sig: int, code: int) -> None:
    path = tmp_path / "term.mcap"
    child = start_writer(path, 30_000)
    child.send_signal(sig)
    stdout, _ = child.communicate(timeout=10)
    assert child.returncode == code
    written = int(stdout.strip())
    s = summarize(path)  # has a footer and summary: finished
    assert s["message_count"] == written
    assert assert_prefix(path, written) == written
    assert os.path.getsize(path) > 0
