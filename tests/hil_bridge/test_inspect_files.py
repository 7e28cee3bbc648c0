"""``tasr-fil inspect`` on bad input: missing, empty, non-MCAP and truncated files; the
scenario rebuilt from a recording's metadata."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from hil_bridge import cli, config
from hil_bridge.commands.inspect import inspect
from hil_bridge.commands.inspect_scan import (
    RecordingScan,
    check_mcap,
    scenario_from_metadata,
    sibling_recovered,
)
from hil_bridge.errors import RecordingError
from hil_bridge.modes import lockstep
from hil_bridge.recording import read_messages, recover, summarize


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("files")
    scn = config.load("spiral").with_overrides(("duration_s=6", "seed=3"))
    lockstep.run(scn, None, out)
    return out / "run.mcap"


def cut(src: Path, dst: Path, fraction: float) -> Path:
    data = src.read_bytes()
    dst.write_bytes(data[: int(len(data) * fraction)])
    return dst


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (None, "does not exist"),
        (b"", "is empty"),
        (b"[build-system]\nrequires = []\n", "is not an MCAP recording"),
        (b"\x89MC", "is not an MCAP recording"),
    ],
)
def test_bad_files_are_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], content: bytes | None, message: str
) -> None:
    path = tmp_path / "x.mcap"
    if content is not None:
        path.write_bytes(content)
    with pytest.raises(RecordingError, match=message):
        check_mcap(path)
    assert cli.main(["inspect", str(path)]) == 2
    err = capsys.readouterr().err
    assert message in err and "x.mcap" in err


def test_directory_is_refused(tmp_path: Path) -> None:
    with pytest.raises(RecordingError, match="is not a file"):
        inspect(tmp_path)


@pytest.mark.parametrize("fraction", [0.35, 0.8, 0.999])
def test_truncated_file_is_reported_and_recovered(
    recording: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], fraction: float
) -> None:
    path = cut(recording, tmp_path / "run.mcap", fraction)
    before = path.read_bytes()
    with pytest.raises(RecordingError):
        summarize(path)  # the indexed reader cannot open it
    assert cli.main(["inspect", str(path)]) == 0
    text = capsys.readouterr().out
    sibling = tmp_path / "run.recovered.mcap"
    assert sibling == sibling_recovered(path)
    assert "TRUNCATED" in text and str(sibling) in text
    assert path.read_bytes() == before  # the original is never touched
    recovered = list(read_messages(sibling))
    s = inspect(path)  # no recover_to: only reports
    assert s["truncated"] and s["recovered_to"] is None
    assert s["messages"] == len(recovered) == summarize(sibling)["message_count"]
    assert s["ticks"]["recorded"] == sum(1 for t, _, _ in recovered if t == "/tick") > 0
    assert s["ticks"]["contiguous"] and s["ticks"]["planned"] == 300
    assert s["scenario"]["name"] == "spiral"  # the metadata precedes every chunk
    whole = inspect(recording)
    assert s["ticks"]["recorded"] <= whole["ticks"]["recorded"]


def test_no_recover_only_suggests(
    recording: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = cut(recording, tmp_path / "run.mcap", 0.5)
    assert cli.main(["inspect", str(path), "--no-recover", "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["truncated"] and s["stopped_at"] and s["recovered_to"] is None
    assert not sibling_recovered(path).exists()
    assert cli.main(["inspect", str(path), "--no-recover"]) == 0
    assert "recover it:" in capsys.readouterr().out


def test_scan_of_a_finished_file_equals_the_indexed_reader(recording: Path) -> None:
    scan = RecordingScan(recording)
    assert scan.finished
    assert list(scan.messages()) == list(read_messages(recording))
    assert scan.data_complete and scan.stopped_at == ""


def test_scenario_round_trip(recording: Path) -> None:
    meta = RecordingScan(recording).metadata()
    rebuilt = scenario_from_metadata(meta)
    recorded = json.loads(meta["scenario"]["json"])
    assert json.loads(json.dumps(rebuilt.to_dict(), sort_keys=True)) == recorded
    assert rebuilt.source == meta["scenario"]["source"] == "spiral"
    assert rebuilt.seed == 3 and rebuilt.duration_s == 6.0
    assert any(v is None for v in recorded.values())  # derived keys were recorded as null


def _meta(recording: Path, **changes: object) -> dict[str, dict[str, str]]:
    meta = RecordingScan(recording).metadata()
    values = json.loads(meta["scenario"]["json"])
    values.update(changes)
    return {"scenario": {"json": json.dumps(values), "source": "spiral"}}


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"seed": None}, "seed = null, but seed is not a derived parameter"),
        ({"no.such_key": 1}, "no.such_key"),
        ({"beta": "strong"}, "beta"),
    ],
)
def test_bad_scenario_metadata(recording: Path, changes: dict[str, object], message: str) -> None:
    with pytest.raises(RecordingError, match=message):
        scenario_from_metadata(_meta(recording, **changes))


def test_missing_scenario_metadata() -> None:
    with pytest.raises(RecordingError, match="no 'scenario' metadata"):
        scenario_from_metadata({})
    with pytest.raises(RecordingError, match="not JSON"):
        scenario_from_metadata({"scenario": {"json": "{", "source": "x"}})


def test_recover_keeps_the_scenario_metadata(recording: Path, tmp_path: Path) -> None:
    path = cut(recording, tmp_path / "run.mcap", 0.6)
    recover(path, tmp_path / "out.mcap")
    assert "scenario" in RecordingScan(tmp_path / "out.mcap").metadata()
