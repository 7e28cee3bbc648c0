"""``tasr-fil inspect`` and ``replay`` on files that are not a good recording: one line on
stderr and exit 2 for what cannot be read; a truncated recording is read up to its last
intact chunk."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from hil_bridge import cli
from hil_bridge.commands.inspect_scan import MCAP_MAGIC, RecordingScan
from hil_bridge.recording import Recorder


def one_line(err: str) -> str:
    """The single stderr line of an error path (asserting it is one and no traceback)."""
    assert "Traceback" not in err
    lines = err.splitlines()
    assert len(lines) == 1, err
    return lines[0]


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 1 s lockstep run's recording, written through the command line."""
    out = tmp_path_factory.mktemp("rec")
    argv = ["run", "spiral", "--set", "duration_s=1", "--set", "output.figures=false"]
    assert cli.main([*argv, "--quiet", "--out", str(out)]) == 0
    return out / "run.mcap"


def _bad(tmp_path: Path, kind: str, recording: Path) -> Path:
    path = tmp_path / "x.mcap"
    data = recording.read_bytes()
    contents = {
        "empty": b"",
        "text": b"[build-system]\nrequires = []\n",
        "short": MCAP_MAGIC[:3],
        "magic-only": MCAP_MAGIC,
        "magic-and-garbage": MCAP_MAGIC + b"\x01" * 4000,
        "magic-and-random": MCAP_MAGIC + os.urandom(4000),
        "header-cut": data[:20],
        "truncated-1%": data[: len(data) // 100],
        "truncated-50%": data[: len(data) // 2],
    }
    if kind == "directory":
        path.mkdir()
    elif kind == "under-a-file":
        (tmp_path / "file").write_bytes(b"x")
        path = tmp_path / "file" / "x.mcap"
    elif kind != "missing":
        path.write_bytes(contents[kind])
    return path


@pytest.mark.parametrize(
    "case",
    [
        ("missing", "does not exist"),
        ("under-a-file", "does not exist"),
        ("directory", "is not a file"),
        ("empty", "is empty"),
        ("text", "is not an MCAP recording"),
        ("short", "is not an MCAP recording"),
    ],
    ids=lambda case: case[0],
)
@pytest.mark.parametrize("command", ["inspect", "replay"])
def test_unreadable_file_is_one_line_exit_2(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    recording: Path,
    command: str,
    case: tuple[str, str],
) -> None:
    kind, message = case
    path = _bad(tmp_path, kind, recording)
    assert cli.main([command, str(path)]) == 2
    captured = capsys.readouterr()
    line = one_line(captured.err)
    assert line.startswith(f"tasr-fil {command}: error: ") and "x.mcap" in line
    assert message in line and captured.out == ""


@pytest.mark.parametrize(
    "kind",
    ["magic-only", "magic-and-garbage", "magic-and-random", "header-cut", "truncated-1%"],
)
def test_damaged_recording_is_reported_truncated_and_not_replayed(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], recording: Path, kind: str
) -> None:
    path = _bad(tmp_path, kind, recording)
    assert cli.main(["inspect", str(path), "--no-recover"]) == 0
    captured = capsys.readouterr()
    assert "TRUNCATED" in captured.out and captured.err == ""
    assert cli.main(["replay", str(path)]) == 2
    line = one_line(capsys.readouterr().err)
    assert line.startswith("tasr-fil replay: error: ")
    assert "no 'scenario' metadata" in line or "no /stm32/io ticks" in line


def test_truncated_recording_is_inspected_recovered_and_replayed(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], recording: Path
) -> None:
    path = _bad(tmp_path, "truncated-50%", recording)
    assert cli.main(["inspect", str(path)]) == 0
    out = capsys.readouterr().out
    assert "TRUNCATED" in out and "x.recovered.mcap" in out
    assert (tmp_path / "x.recovered.mcap").stat().st_size > 0
    assert cli.main(["replay", str(path)]) == 0
    out = capsys.readouterr().out
    assert "recording truncated" in out and "identical" in out


def test_recovery_that_cannot_be_written_is_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], recording: Path
) -> None:
    path = _bad(tmp_path, "truncated-50%", recording)
    (tmp_path / "x.recovered.mcap").mkdir()  # where the recovered copy would go
    assert cli.main(["inspect", str(path)]) == 2
    line = one_line(capsys.readouterr().err)
    assert line.startswith("tasr-fil inspect: error: ") and "--no-recover" in line


def test_a_finished_recording_inspects_and_replays(
    capsys: pytest.CaptureFixture[str], recording: Path
) -> None:
    assert cli.main(["inspect", str(recording)]) == 0
    assert "TRUNCATED" not in capsys.readouterr().out
    assert cli.main(["replay", str(recording)]) == 0
    assert "50 ticks replayed, identical" in capsys.readouterr().out


@pytest.mark.parametrize("command", ["inspect", "replay"])
def test_malformed_messages_are_one_line_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], recording: Path, command: str
) -> None:
    """A recording whose /tick and /stm32/io messages lack their fields."""
    path = tmp_path / "x.mcap"
    metadata = RecordingScan(recording).metadata()
    with Recorder(path, metadata=metadata) as rec:
        for topic in ("/tick", "/stm32/io"):
            rec.channel(topic, {"title": "test.Empty", "type": "object"})
            rec.write(topic, 0, {"t_s": 0.0})
    assert cli.main([command, str(path)]) == 2
    line = one_line(capsys.readouterr().err)
    assert line.startswith(f"tasr-fil {command}: error: recording ")
    assert "message at 0 ns is malformed (KeyError" in line
