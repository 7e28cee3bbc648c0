"""The nodes' persistent storage and the session's start: files, errors, the command line."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from hil_bridge import config
from hil_bridge.cli import main
from hil_bridge.errors import ScenarioError, StateError
from hil_bridge.ports.nvstorage import FileNvStorage, MemoryNvStorage
from protocols.signing_time import STORAGE_KEY, decode_stored

FAST = ["--quiet", "--set", "output.figures=false", "--set", "output.mcap=false"]


def test_file_storage_round_trips_and_refuses_a_foreign_file(tmp_path: Path) -> None:
    nv = FileNvStorage(tmp_path / "state", "stm32")
    assert nv.read("k") is None
    nv.write("k", b"\x01\x02")
    assert FileNvStorage(tmp_path / "state", "stm32").read("k") == b"\x01\x02"
    bad = tmp_path / "state" / "jetson.json"
    bad.write_text("{not json", encoding="utf-8")
    with pytest.raises(StateError, match=r"jetson\.json.*not allowed"):
        FileNvStorage(tmp_path / "state", "jetson")
    mem = MemoryNvStorage({"a": b"x"})
    mem.write("b", b"y")
    assert mem.snapshot() == {"a": b"x", "b": b"y"} and mem.writes == 1


def test_a_bad_session_start_is_refused_with_the_key() -> None:
    with pytest.raises(ScenarioError, match=r"clock\.start"):
        config.load("spiral").with_overrides(["clock.start=last tuesday"])
    with pytest.raises(ScenarioError, match=r"clock\.start"):
        config.load("spiral").with_overrides(["clock.start=2014-06-01"])
    cfg = config.load("spiral").with_overrides(["clock.start=2025-06-01T09:30:00+02:00"])
    assert cfg.clock.start == "2025-06-01T09:30:00+02:00"


def test_a_run_leaves_its_storage_and_the_next_starts_past_it(tmp_path: Path) -> None:
    state = tmp_path / "state"
    for k in (1, 2):
        out = tmp_path / f"run{k}"
        argv = ["run", "spiral", "--out", str(out), "--state", str(state), *FAST]
        assert main([*argv, "--set", "duration_s=1"]) == 0
        summary = json.loads((out / "summary.json").read_text())
        assert summary["parameters"]["clock.state_dir"] == str(state)
        assert summary["firmware_state"]["final"] == "TRACKING"
        stamps = {
            node: decode_stored(FileNvStorage(state, node).read(STORAGE_KEY))
            for node in ("stm32", "jetson", "act")
        }
        assert all(v is not None for v in stamps.values())
        if k == 1:
            first = stamps
    # the same clock.start twice: the second session's clocks ran on from the first's
    assert all(stamps[n] > first[n] + 99_000 for n in stamps)  # type: ignore[operator]
