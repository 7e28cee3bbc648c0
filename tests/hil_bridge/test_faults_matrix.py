"""``tasr-fil faults SCENARIO --out DIR --only PATTERN``: a baseline, one lockstep run per
matching entry on the worker processes, and matrix.json, matrix.md and matrix.png."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from hil_bridge.cli import main
from hil_bridge.faults.catalogue import BY_NAME
from hil_bridge.faults.matrix import map_runs

ARGS = ["--set", "duration_s=3", "--start", "1", "--quiet"]


def _square(x: int) -> int:
    return x * x


def test_map_runs_keeps_the_order_on_worker_processes() -> None:
    assert map_runs(_square, [3, 1, 2], workers=2) == [9, 1, 4]
    assert map_runs(_square, [5], workers=4) == [25]  # one item: no pool


def test_the_matrix_of_a_subset_writes_its_three_files(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "m"
    code = main(["faults", "spiral", *ARGS, "--only", "stm32:*", "--out", str(out),
                 "--workers", "1"])  # fmt: skip
    printed = capsys.readouterr().out
    doc = json.loads((out / "matrix.json").read_text(encoding="utf-8"))
    rows = doc["entries"]
    assert [r["entry"] for r in rows] == ["stm32:brownout", "stm32:overrun", "stm32:hang"]
    assert doc["scenario"] == "spiral" and doc["start_s"] == 1.0 and doc["duration_s"] == 3.0
    for r in rows:
        assert r["expected"] == BY_NAME[r["entry"]].reaction.text()
        assert r["error"] == "" and r["worst_error_m"] is not None
        assert set(r) >= {"detected", "detected_by", "detect_latency_s", "state_after",
                          "recovered", "as_expected"}  # fmt: skip
    brownout, overrun, hang = rows
    assert brownout["detected_by"] == "reset" and brownout["state_after"] == "BOOT"
    assert brownout["recovered"] is None  # an event: nothing to recover from in the run
    assert overrun["detected_by"] == "overrun" and overrun["recovered"] is True
    assert hang["final_state"] == "BOOT"
    assert code == (0 if all(r["as_expected"] for r in rows) else 1)
    assert "3 of 3 entries reacted as documented" in printed
    md = (out / "matrix.md").read_text(encoding="utf-8")
    assert md.startswith("# Fault matrix: spiral") and md.count("| `stm32:") == 3
    assert (out / "matrix.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (out / "baseline" / "run.tlog").is_file()  # what the replay faults replay


def test_the_replay_faults_replay_the_baselines_recordings(tmp_path: Path) -> None:
    out = tmp_path / "r"
    assert main(["faults", "spiral", *ARGS, "--only", "*:replay", "--out", str(out),
                 "--workers", "1"]) in (0, 1)  # fmt: skip
    rows = json.loads((out / "matrix.json").read_text(encoding="utf-8"))["entries"]
    assert [r["entry"] for r in rows] == ["uart.jetson:replay", "can.bus:replay"]
    assert all(r["error"] == "" for r in rows)


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["faults", "spiral", "--only", "nothing:*"], "--only = 'nothing:*' is not allowed"),
        (["faults"], "give a SCENARIO"),
        (["faults", "spiral", "--set", "mode=inprocess"], "the fault matrix runs in lockstep"),
        (["faults", "spiral", "--set", "duration_s=3", "--start", "5"], "--start = 5.0"),
    ],
)
def test_a_bad_matrix_request_is_refused_in_one_line(
    argv: list[str], message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main([*argv, "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err
