"""The three modes on one short scenario: one summary layout, recordings any command reads.

Each mode runs the same 3 s spiral through the command line. Their ``summary.json`` files
have the same keys (a mode's own facts live in the one sub-section named after it, here
only ``realtime``), with the same keys inside the common sections; ``tasr-fil inspect``
accepts each recording, and ``tasr-fil replay`` reproduces the firmware's outputs bit for
bit from the lockstep and the real-time recordings (the in-process mode has no links and
no firmware HAL to record, so it writes none).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from hil_bridge.cli import main

MODES = ("inprocess", "lockstep", "realtime")
pytestmark = [pytest.mark.realtime, pytest.mark.slow]
SECTIONS = ("rms", "rms_settled", "tau", "td_rms_settled", "leso_after_10s", "parameters")


def _keys(obj: Any, prefix: str = "") -> set[str]:
    if not isinstance(obj, dict):
        return set()
    out = set()
    for k, v in obj.items():
        out.add(prefix + k)
        out |= _keys(v, f"{prefix}{k}.")
    return out


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("modes")
    out = {}
    for mode in MODES:
        d = root / mode
        argv = ["run", "spiral", "--out", str(d), "--quiet", "--set", "duration_s=3"]
        argv += ["--set", "output.figures=false", "--set", f"mode={mode}"]
        assert main(argv) == 0, mode
        out[mode] = d
    return out


def _summary(d: Path) -> dict[str, Any]:
    loaded: dict[str, Any] = json.loads((d / "summary.json").read_text(encoding="utf-8"))
    return loaded


def test_every_mode_writes_the_same_top_level_keys(runs: dict[str, Path]) -> None:
    keys = {m: set(_summary(d)) - {m} for m, d in runs.items()}
    assert keys["inprocess"] == keys["lockstep"] == keys["realtime"]
    assert "realtime" in _summary(runs["realtime"])
    assert {_summary(d)["mode"] for d in runs.values()} == set(MODES)


def test_the_common_sections_have_the_same_keys(runs: dict[str, Path]) -> None:
    for section in SECTIONS:
        got = {m: _keys(_summary(d)[section]) for m, d in runs.items()}
        assert got["inprocess"] == got["lockstep"] == got["realtime"], section
    # the sections only a run with links fills: the same keys in lockstep and real time
    for section in ("timing", "links", "firmware_state"):
        ls, rt = (_keys(_summary(runs[m])[section]) for m in ("lockstep", "realtime"))
        # links.can.nodes maps the emulated bus's node names to their counters: data, not
        # layout (the real-time hub has no per-node view and reports null)
        ls = {k for k in ls if not k.startswith("can.nodes.")}
        assert ls == rt, (section, ls ^ rt)
        assert _summary(runs["inprocess"])[section] is None


def test_the_recording_modes_write_the_same_files(runs: dict[str, Path]) -> None:
    for mode in ("lockstep", "realtime"):
        names = {p.name for p in runs[mode].iterdir()}
        assert {"summary.json", "timeseries.npz", "run.mcap", "run.tlog", "run.log"} <= names
    assert not (runs["inprocess"] / "run.mcap").exists()


@pytest.mark.parametrize("mode", ["lockstep", "realtime"])
def test_inspect_and_replay_accept_the_recording(
    runs: dict[str, Path], mode: str, capsys: pytest.CaptureFixture[str]
) -> None:
    path = str(runs[mode] / "run.mcap")
    assert main(["inspect", path, "--no-recover"]) == 0
    text = capsys.readouterr().out
    assert "/tick" in text
    assert main(["replay", path]) == 0, capsys.readouterr()
    assert "identical" in capsys.readouterr().out
